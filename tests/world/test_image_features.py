"""Image features from real views (``langnav data features``): EfficientNet-Lite0 loads the
shipped ImageNet weights and sees the 36 real views of one Matterport viewpoint as a trained
network does; the command writes them in the TSV and HDF5 layouts the feature stores read back."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.features import HDF5Features, TSVFeatures
from langnav.features.hdf5 import dataset_name
from langnav.features.images import encode_views, find_view_folders, read_views
from langnav.features.efficientnet_lite import EfficientNetLite0, load_efficientnet_lite0, preprocess

SCAN, VIEWPOINT = "17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c"


@pytest.fixture(scope="module")
def encoded(real_views: Path):
    torch.set_num_threads(1)
    folders = find_view_folders(real_views)
    (scan, vp, feats), = list(encode_views(folders, progress=False))
    return folders, scan, vp, feats


def test_the_rgb_folder_is_the_viewpoint_and_the_segmentations_are_ignored(real_views: Path) -> None:
    folders = find_view_folders(real_views)
    assert [(f.scan, f.viewpoint) for f in folders] == [(SCAN, VIEWPOINT)]
    assert [p.name for p in folders[0].files] == [f"{i}.jpg" for i in range(36)]
    assert all(p.parent.name == f"{VIEWPOINT}_rgb" for p in folders[0].files)


def test_the_shipped_weights_recognise_real_rooms(real_views: Path) -> None:
    """A network with its weights loaded right is confident on real photographs (a random one is
    near uniform over the 1,000 classes), and the weights are not a random network's."""
    torch.set_num_threads(1)
    images, size = read_views(find_view_folders(real_views)[0], 224)
    assert size == (640, 480) and images.shape == (36, 224, 299, 3) and images.dtype == np.uint8
    x = preprocess(images)
    with torch.inference_mode():
        trained = torch.softmax(load_efficientnet_lite0()(x), -1).max(-1).values.mean().item()
        torch.manual_seed(0)
        random = torch.softmax(EfficientNetLite0().eval()(x), -1).max(-1).values.mean().item()
    assert trained > 0.1 and random < 0.01, (trained, random)


def test_neighbouring_views_look_alike(encoded) -> None:
    """Views 30 degrees apart overlap (a 60-degree field of view), so their features are closer
    than those of views that face opposite ways."""
    *_, feats = encoded
    assert feats.shape == (36, 1280) and feats.dtype == np.float32 and np.isfinite(feats).all()
    unit = feats / np.linalg.norm(feats, axis=1, keepdims=True)
    cos = unit @ unit.T
    level = np.arange(12, 24)  # elevation 0: headings 0, 30, ... 330 degrees
    beside = np.mean([cos[i, 12 + (i - 12 + 1) % 12] for i in level])
    opposite = np.mean([cos[i, 12 + (i - 12 + 6) % 12] for i in level])
    assert beside > opposite + 0.05, (beside, opposite)


@pytest.mark.parametrize("suffix", [".tsv", ".h5"])
def test_the_command_writes_a_file_the_stores_read(suffix: str, real_views: Path, encoded, tmp_path: Path, capsys) -> None:
    out = tmp_path / f"views{suffix}"
    assert main(["data", "features", "--views", str(real_views), "--out", str(out), "--threads", "1", "--batch-size", "12"]) == 0
    assert "views/s" in capsys.readouterr().out
    store = TSVFeatures(out) if suffix == ".tsv" else HDF5Features(out)
    assert store.dim == 1280
    if suffix == ".tsv":
        got = store.features[(SCAN, VIEWPOINT)]
    else:
        with h5py.File(out, "r") as f:
            got = f[dataset_name(SCAN, VIEWPOINT)][()]
    # batches of 12 or of 36 give the same features (to float rounding)
    np.testing.assert_allclose(got, encoded[3], rtol=1e-4, atol=1e-5)
    if suffix == ".tsv":
        columns = out.read_text().split("\t")[:5]
        assert columns == [SCAN, VIEWPOINT, "640", "480", "60.0"]
