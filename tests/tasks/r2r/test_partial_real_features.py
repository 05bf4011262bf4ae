"""Image features of some viewpoints only: the 36 real views of one Matterport viewpoint, encoded by
``langnav data features``, read by the feature stores with zeros at the scan's other viewpoints
(``world.features_missing: zeros``; the default is an error naming the first viewpoint missing),
trained on by a follower on real R2R routes and loaded by the REPL on that scan."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from langnav.cli.main import main
from langnav.errors import DataError, LangnavError
from langnav.features import HDF5Features, TSVFeatures
from langnav.features.hdf5 import write_hdf5
from langnav.tasks.r2r.repl import FollowerSession
from langnav.world import load_world
from tests.helpers.tiny import sets

SCAN, VIEWPOINT = "17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c"
SCANS = (SCAN, "gZ6f7yhEvPG", "YmJkqBEsHnH")
"""The scan of the real views and two small training scans of R2R."""


@pytest.fixture(scope="module")
def views_file(real_views: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("views") / "views.tsv"
    assert main(["data", "features", "--views", str(real_views), "--out", str(out), "--threads", "1"]) == 0
    return out


@pytest.fixture(scope="module")
def three_scans(shared_data: Path, tmp_path_factory) -> Path:
    """Real R2R on three real scans: their connectivity graphs and routes."""
    root = tmp_path_factory.mktemp("r2r3")
    (root / "connectivity").mkdir()
    for scan in SCANS:
        (root / "connectivity" / f"{scan}_connectivity.json").symlink_to(shared_data / "connectivity" / f"{scan}_connectivity.json")
    for split in ("train", "val_seen"):
        items = json.loads((shared_data / "r2r" / f"R2R_{split}.json").read_text())
        (root / f"R2R_{split}.json").write_text(json.dumps([it for it in items if it["scan"] in SCANS]))
    return root


def test_the_stores_read_one_viewpoint_and_zeros_elsewhere(views_file: Path, connectivity_dir: Path, tmp_path: Path) -> None:
    world = load_world(connectivity_dir, [SCAN])
    store = TSVFeatures(views_file)
    table = store.table(world, "zeros")
    assert table.shape == (world.num_viewpoints, 36, 1280) and store.covered == 1
    have = np.flatnonzero(np.abs(table).sum(axis=(1, 2)) > 0)
    assert have.tolist() == [world.global_index(SCAN, VIEWPOINT)]
    assert np.array_equal(table[have[0]], store.features[(SCAN, VIEWPOINT)])
    with pytest.raises(DataError, match=rf"{world.num_viewpoints - 1} of {world.num_viewpoints} world viewpoints missing"):
        store.table(world)
    other = load_world(connectivity_dir, ["gZ6f7yhEvPG"])  # none of its viewpoints: a file of another world
    with pytest.raises(DataError, match="world viewpoints missing"):
        store.table(other, "zeros")
    h5 = tmp_path / "views.h5"
    write_hdf5(h5, [(SCAN, VIEWPOINT, store.features[(SCAN, VIEWPOINT)])])
    assert np.array_equal(HDF5Features(h5).table(world, "zeros"), table)


def test_a_follower_trains_on_them_and_the_repl_loads_them(views_file: Path, three_scans: Path, tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    tiny = sets("world.heldout_count=1", "model.hidden=16", "model.view_dim=16", "model.word_dim=16", "train.batch_size=4",
                "train.stages=[{name: teacher, iterations: 2}]", "train.eval_every=2", "train.checkpoint_every=2", "train.threads=1")  # fmt: skip
    base = ["train", "r2r", "--r2r-dir", str(three_scans), "--connectivity", str(three_scans / "connectivity"), "--features", str(views_file), *tiny]
    assert main([*base, "--out", str(tmp_path / "refused")]) != 0
    err = capsys.readouterr().err
    assert str(views_file) in err and "world viewpoints missing" in err, err
    assert main([*base, "--out", str(run), "--features-missing", "zeros"]) == 0
    err = capsys.readouterr().err
    assert "at 1 of" in err and "zeros at the others" in err, err
    meta = json.loads((run / "meta.json").read_text())
    assert "zeros at the others" in json.dumps(meta)

    args = argparse.Namespace(checkpoint=run / "checkpoints" / "best.pt", house_seed=0, connectivity=three_scans / "connectivity", scan=SCAN,
                              start=VIEWPOINT, features=views_file, features_missing="zeros")  # fmt: skip
    session = FollowerSession(args)
    session.reset()
    assert session.task.features.shape[2] == 1280 and np.abs(session.task.features[session.viewpoint]).sum() > 0
    out = session.handle("walk past the sofa and stop at the kitchen door.")
    assert out.splitlines()[-1].startswith("stopped at ")
    with pytest.raises(LangnavError, match="world viewpoints missing"):
        FollowerSession(argparse.Namespace(**{**vars(args), "features_missing": "error"}))
    with pytest.raises(LangnavError, match="--features-missing is read with --features"):
        FollowerSession(argparse.Namespace(**{**vars(args), "features": None}))


def test_features_missing_without_a_feature_file_is_refused(tmp_path: Path, capsys) -> None:
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--set", "world.features_missing=zeros"]) != 0
    err = capsys.readouterr().err
    assert "'world.features_missing' is read with world.features" in err, err
    assert not (tmp_path / "run").exists()
