"""Real R2R's held-out buildings in two parts: ``val_unseen`` (the checkpoint is chosen on it) and
``test`` (reported only), split alternately in the MD5 order of the buildings' ids
(:func:`langnav.tasks.kit.route_data.heldout_parts`), on a tiny dataset in the real formats and on
the real data in ``../shared/data`` when it is there."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from langnav.tasks.kit.episode_results import read_episodes
from langnav.tasks.kit.route_data import RouteSource, heldout_parts, heldout_scans, md5_order
from langnav.tasks.r2r.config import R2RFollowerConfig
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.speaker.config import SpeakerTaskConfig
from langnav.tasks.speaker.task import SpeakerTask
from tests.helpers.cli import run_cli
from tests.helpers.runs import read_csv
from tests.helpers.tiny import sets


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    """Ten procedural houses exported in the real formats: six buildings in ``R2R_train.json``."""
    from langnav.cli.main import main

    out = tmp_path_factory.mktemp("real") / "data"
    assert main(["data", "synth", "--out", str(out), "--houses", "10", "--train-routes", "60", "--val-routes", "6"]) == 0
    return out


def real_config(config, connectivity: Path, r2r: Path, **world):
    """``config`` on the real world of ``connectivity`` and ``r2r`` (then ``world`` settings)."""
    config.world.source, config.world.connectivity, config.data.r2r_dir = "real", str(connectivity), str(r2r)
    for key, value in world.items():
        setattr(config.world, key, value)
    return config


def load(data: Path, run_dir: Path | None = None, *, seed: int = 0, train_fraction: float = 1.0, **world) -> RouteSource:
    """The follower's R2R data of the exported dataset ``data`` (its run folder files in ``run_dir``)."""
    cfg = real_config(R2RFollowerConfig(), data / "connectivity", data, **world)
    cfg.train.seed, cfg.data.train_fraction = seed, train_fraction
    source = RouteSource(cfg)
    source.load_routes(run_dir)
    return source


def scans_of(source: RouteSource, split: str) -> set[str]:
    return {e.scan for e in source.splits[split].episodes}


def train_scans(data: Path) -> list[str]:
    return [it["scan"] for it in json.loads((data / "R2R_train.json").read_text())]


# ----- the rule ----------------------------------------------------------------------------------------
def test_parts_alternate_in_md5_order_and_a_larger_count_moves_no_building():
    names = [f"scan{i:02d}" for i in range(30)]
    order = md5_order(names)
    assert heldout_parts(names) == (order[0::2], order[1::2])
    assert heldout_parts(reversed(names + names[:5])) == heldout_parts(names)  # the order and repeats of a list do not matter
    previous = ([], [])
    for count in range(1, 31):
        selection, report = heldout_parts(heldout_scans(names, count))
        assert not set(selection) & set(report) and set(selection) | set(report) == set(heldout_scans(names, count))
        assert len(selection) == (count + 1) // 2
        assert set(previous[0]) <= set(selection) and set(previous[1]) <= set(report)  # a building never changes part
        previous = (selection, report)


# ----- the splits ------------------------------------------------------------------------------------
def test_heldout_buildings_are_val_unseen_and_test_and_nowhere_else(synth):
    source = load(synth, heldout_count=4)
    held = heldout_scans(train_scans(synth), 4)
    selection, report = heldout_parts(held)
    assert len(set(train_scans(synth))) == 6 and (len(selection), len(report)) == (2, 2)
    assert scans_of(source, "val_unseen") == set(selection) and scans_of(source, "test") == set(report)
    assert not scans_of(source, "val_unseen") & scans_of(source, "test")
    assert scans_of(source, "val_unseen") | scans_of(source, "test") == set(held)  # they cover the held-out buildings
    test_ids = {e.instr_id for e in source.splits["test"].episodes}
    for split in ("train", "val_seen", "val_unseen"):
        assert not scans_of(source, split) & set(report), split
        assert not {e.instr_id for e in source.splits[split].episodes} & test_ids, split
    in_train = sum(len(it["instructions"]) for it in json.loads((synth / "R2R_train.json").read_text()))
    assert sum(len(source.splits[s].episodes) for s in ("train", "val_unseen", "test")) == in_train  # every training item once


def test_parts_are_the_same_for_every_seed(synth):
    runs = [load(synth, seed=seed, train_fraction=0.5, heldout_count=5) for seed in (0, 1, 2)]
    assert len({tuple(e.instr_id for e in r.splits["train"].episodes) for r in runs}) > 1  # the seed does draw the training share
    for split in ("val_unseen", "test", "val_seen"):
        assert len({tuple(e.instr_id for e in r.splits[split].episodes) for r in runs}) == 1, split


def test_listed_heldout_scans_are_split_by_the_same_rule(synth):
    held = heldout_scans(train_scans(synth), 6)[1:4]  # three buildings that are not the heldout_count rule's first three
    selection, report = heldout_parts(held)
    assert (len(selection), len(report)) == (2, 1)
    for listed in (held, held[::-1]):
        source = load(synth, heldout_scans=listed)
        assert scans_of(source, "val_unseen") == set(selection) and scans_of(source, "test") == set(report)


def test_one_heldout_building_is_val_unseen_and_there_is_no_test(synth, tmp_path, capsys):
    source = load(synth, tmp_path / "run", heldout_count=1)
    assert "test" not in source.splits and scans_of(source, "val_unseen") == set(heldout_scans(train_scans(synth), 1))
    assert "no test split to report" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "run" / "data").iterdir()) == ["R2R_val_unseen.json", "heldout_scans.txt"]


# ----- the run folder ------------------------------------------------------------------------------------
def listing(run_dir: Path) -> dict[str, str]:
    """``RUN/data/heldout_scans.txt`` as {scan: split} (its ``#`` lines say how they were chosen)."""
    lines = (run_dir / "data" / "heldout_scans.txt").read_text().splitlines()
    assert lines[0].startswith("# ") and "MD5" in lines[0]
    return dict(line.split() for line in lines if not line.startswith("#"))


def test_run_folder_lists_both_parts(synth, tmp_path):
    run = tmp_path / "run"
    source = load(synth, run, heldout_count=5)
    selection, report = heldout_parts(heldout_scans(train_scans(synth), 5))
    assert listing(run) == {**{s: "val_unseen" for s in selection}, **{s: "test" for s in report}}
    assert list(listing(run)) == md5_order(selection + report)  # in the order the rule takes them
    items = json.loads((synth / "R2R_train.json").read_text())
    for split, part in (("val_unseen", selection), ("test", report)):
        written = json.loads((run / "data" / f"R2R_{split}.json").read_text())
        assert written == [it for it in items if it["scan"] in part], split
        assert [f"{it['path_id']}_{k}" for it in written for k in range(len(it["instructions"]))] == [e.instr_id for e in source.splits[split].episodes]


def test_follower_and_speaker_report_test_on_real_r2r(synth):
    for task_class, config in ((R2RFollowerTask, R2RFollowerConfig()), (SpeakerTask, SpeakerTaskConfig())):
        task = task_class(real_config(config, synth / "connectivity", synth, heldout_count=4))
        task.setup(None)
        assert (task.eval_splits(), task.report_splits()) == (["val_seen", "val_unseen"], ["test"]), task.name
        task = task_class(real_config(type(config)(), synth / "connectivity", synth, heldout_count=1))
        task.setup(None)
        assert task.report_splits() == [], task.name


TINY = sets(
    "world.heldout_count=4", "model.hidden=16", "model.view_dim=16", "model.word_dim=16", "train.batch_size=8",
    "train.stages=[{name: teacher, iterations: 4}]", "train.eval_every=2", "train.checkpoint_every=2", "train.threads=1",
)  # fmt: skip


def test_training_on_real_r2r_chooses_on_val_unseen_and_reports_test_once(synth, tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "r2r", "--out", run, "--r2r-dir", synth, "--connectivity", synth / "connectivity", *TINY], capsys)
    assert code == 0, err
    assert not any(k.startswith("test/") for k in read_csv(run / "eval.csv")[0])  # never evaluated during training
    written = json.loads((run / "data" / "R2R_test.json").read_text())
    test = json.loads((run / "metrics" / "test.json").read_text())
    assert test["n"] == sum(len(it["instructions"]) for it in written) > 0
    ids = read_episodes(run / "metrics" / "test.episodes.json").split("test").ids
    assert ids == tuple(f"{it['path_id']}_{k}" for it in written for k in range(len(it["instructions"])))
    code, _, err = run_cli(["train", "r2r", "--out", tmp_path / "other", "--r2r-dir", synth, "--connectivity", synth / "connectivity", *TINY,
                            "--set", "train.select_metric=test/SR"], capsys)  # fmt: skip
    assert code != 0 and "train.select_metric" in err and "'test'" in err, err


# ----- the real data -----------------------------------------------------------------------------------------
REAL_PARTS = {
    "val_unseen": ["rPc6DW4iMge", "VLzqgDo317F", "ac26ZMwG7aT", "e9zR4mvMWw7", "JeFG25nYj2p", "ZMojNkEp431"],
    "test": ["ULsKaCPVFJR", "PX4nDJXEHrG", "mJXqzFtmKg4", "cV4RVeZvu5T", "XcA2TqTSSAj"],
}
"""The parts of the default ``world.heldout_count`` 11 on real R2R, in MD5 order (documented in the docs)."""
REAL_COUNTS = {"train": 11065, "val_seen": 786, "val_unseen": 1600, "test": 1374}
"""Instructions (episodes) per split of real R2R with the default held-out buildings."""


def test_real_r2r_parts_of_the_default_heldout_count(connectivity_dir, r2r_train, r2r_val_seen, tmp_path):
    """The buildings of each part and the episodes of each split (the fixtures skip the test, saying
    where they looked, without ``../shared/data``)."""
    source = RouteSource(real_config(R2RFollowerConfig(), connectivity_dir, r2r_train.parent))
    source.load_routes(tmp_path / "run")
    parts = {split: md5_order(scans_of(source, split)) for split in ("val_unseen", "test")}
    counts = {split: len(data.episodes) for split, data in source.splits.items()}
    print(f"val_unseen ({counts['val_unseen']} instructions): {' '.join(parts['val_unseen'])}")
    print(f"test ({counts['test']} instructions): {' '.join(parts['test'])}")
    assert source.config.world.heldout_count == 11
    assert parts == REAL_PARTS and counts == REAL_COUNTS
    assert listing(tmp_path / "run") == {s: split for split, scans in REAL_PARTS.items() for s in scans}
