"""``langnav data features`` on bad input: a views folder that is not one, a viewpoint missing
views, an unreadable or damaged image, views of different sizes, an output it cannot write and
weights that are not the network's each end in one clear line naming the file; a failure midway
leaves an earlier feature file as it was."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from langnav.errors import LangnavError
from langnav.features.efficientnet_lite import load_efficientnet_lite0
from tests.bad_input.conftest import assert_clear_error, assert_nothing_written, run_cli

FAULT = "image features"
SCAN, VIEWPOINT = "17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c"


def _copy_views(real_views: Path, root: Path, viewpoints: tuple[str, ...] = ("vp_a",)) -> list[Path]:
    """A views folder with ``viewpoints`` of the real scan, each the real 36 views (linked)."""
    src = real_views / SCAN / f"{VIEWPOINT}_rgb"
    out = []
    for vp in viewpoints:
        folder = root / SCAN / f"{vp}_rgb"
        folder.mkdir(parents=True)
        for i in range(36):
            (folder / f"{i}.jpg").symlink_to(src / f"{i}.jpg")
        out.append(folder)
    return out


def _features(views: Path, out: Path, capsys, *extra: str):
    return run_cli(["data", "features", "--views", views, "--out", out, "--threads", "1", *extra], capsys)


@pytest.mark.fault(FAULT, expect="error")
def test_a_views_folder_that_does_not_exist(tmp_path: Path, capsys) -> None:
    code, _, err = _features(tmp_path / "nowhere", tmp_path / "f.tsv", capsys)
    assert_clear_error(code, err, str(tmp_path / "nowhere"), "not a folder of views")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(FAULT, expect="error")
def test_a_views_folder_without_viewpoints(tmp_path: Path, capsys) -> None:
    (tmp_path / "views" / SCAN).mkdir(parents=True)
    code, _, err = _features(tmp_path / "views", tmp_path / "f.tsv", capsys)
    assert_clear_error(code, err, str(tmp_path / "views"), "holds no viewpoint folders")


@pytest.mark.fault(FAULT, expect="error")
def test_a_viewpoint_missing_views_names_the_folder_and_the_views(real_views: Path, tmp_path: Path, capsys) -> None:
    (folder,) = _copy_views(real_views, tmp_path / "views")
    (folder / "7.jpg").unlink()
    (folder / "35.jpg").unlink()
    code, _, err = _features(tmp_path / "views", tmp_path / "f.tsv", capsys)
    assert_clear_error(code, err, str(folder), "missing the images of 2 of the 36 views (7, 35")
    assert not (tmp_path / "f.tsv").exists()


@pytest.mark.fault(FAULT, expect="error")
def test_a_damaged_image_names_the_file_and_an_earlier_file_survives(real_views: Path, tmp_path: Path, capsys) -> None:
    """The second viewpoint's image is found damaged only when it is read, after the first
    viewpoint was encoded: the earlier feature file at --out is left as it was."""
    _, second = _copy_views(real_views, tmp_path / "views", ("vp_a", "vp_b"))
    (second / "5.jpg").unlink()
    (second / "5.jpg").write_bytes(b"\xff\xd8 not a jpeg")
    for name in ("f.tsv", "f.h5"):
        out = tmp_path / name
        out.write_text("earlier features\n")
        code, _, err = _features(tmp_path / "views", out, capsys)
        assert_clear_error(code, err, str(second / "5.jpg"), "cannot read this image")
        assert out.read_text() == "earlier features\n"
        assert {p.name for p in tmp_path.iterdir()} <= {"views", "f.tsv", "f.h5"}  # no half-written file beside it


@pytest.mark.fault(FAULT, expect="error")
def test_views_of_different_sizes(real_views: Path, tmp_path: Path, capsys) -> None:
    import cv2

    (folder,) = _copy_views(real_views, tmp_path / "views")
    small = cv2.resize(cv2.imread(str(folder / "3.jpg")), (320, 240))
    (folder / "3.jpg").unlink()
    cv2.imwrite(str(folder / "3.jpg"), small)
    code, _, err = _features(tmp_path / "views", tmp_path / "f.tsv", capsys)
    assert_clear_error(code, err, str(folder / "3.jpg"), "is 320×240, but view 0 of its viewpoint is 640×480")


@pytest.mark.fault(FAULT, expect="error")
def test_two_images_of_one_view(real_views: Path, tmp_path: Path, capsys) -> None:
    (folder,) = _copy_views(real_views, tmp_path / "views")
    shutil.copy(folder / "4.jpg", folder / "4.png")
    code, _, err = _features(tmp_path / "views", tmp_path / "f.tsv", capsys)
    assert_clear_error(code, err, str(folder), "two images of view 4")


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("flags", "says"), [(("--batch-size", "0"), "argument --batch-size: must be an integer in [1, 1024], got 0"), (("--height", "8"), "argument --height: must be an integer in [32, 2048], got 8")])
def test_a_setting_out_of_range(flags, says, real_views: Path, tmp_path: Path, capsys) -> None:
    code, _, err = _features(real_views, tmp_path / "f.tsv", capsys, *flags)
    assert_clear_error(code, err, says)


@pytest.mark.fault(FAULT, expect="error")
def test_an_output_that_is_no_feature_file(real_views: Path, tmp_path: Path, capsys) -> None:
    code, _, err = _features(real_views, tmp_path / "f.npy", capsys)
    assert_clear_error(code, err, str(tmp_path / "f.npy"), "must end in .tsv, .h5 or .hdf5")


@pytest.mark.fault(FAULT, expect="error")
def test_weights_of_another_network_name_the_file(tmp_path: Path) -> None:
    import torch

    path = tmp_path / "other.pth"
    torch.save({"conv.weight": torch.zeros(3, 3)}, path)
    with pytest.raises(LangnavError, match=rf"{path}: not EfficientNet-Lite0 weights"):
        load_efficientnet_lite0(str(path))
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(LangnavError, match=rf"{path}: cannot read the EfficientNet-Lite0 weights"):
        load_efficientnet_lite0(str(path))
