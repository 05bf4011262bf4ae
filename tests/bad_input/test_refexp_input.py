"""``langnav train / eval refexp`` on bad input: unknown ``--loss`` / ``--scenes`` choices, impossible
config values and checkpoints of another task or another vocabulary each end in one clear line
naming the culprit, and nothing is half-written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from langnav.checkpoints import read_checkpoint, save_checkpoint
from tests.helpers.tiny import PRIOR, REFEXP, sets

from .conftest import assert_clear_error, assert_nothing_written, run_cli

TINY = sets(*REFEXP)


def short(iterations: int) -> list[str]:
    return ["--set", f"train.stages=[{{name: listener, iterations: {iterations}}}]", "--set", f"train.eval_every={iterations}", "--set", f"train.checkpoint_every={iterations}"]


def snapshot(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def one_error_line(code: int, err: str, *culprits: str) -> str:
    """Exit 2 and exactly one ``langnav: error:`` line naming every culprit."""
    assert code == 2, (code, err)
    line = assert_clear_error(code, err, *culprits)
    assert len([x for x in err.strip().splitlines() if x.strip()]) == 1, err
    assert line.startswith("langnav: error: "), line
    return line


# ----- flags -------------------------------------------------------------------------------------------
@pytest.mark.fault("refexp config values")
@pytest.mark.parametrize(
    "flag, value, choices",
    [("--loss", "foo", ("ce", "hinge", "both")), ("--scenes", "all", ("sparse", "dense", "both")), ("--loss", "CE", ("ce", "hinge", "both"))],
    ids=["unknown loss", "unknown scenes", "loss in capitals"],
)
def test_unknown_choice_is_an_argparse_error(tmp_path, capsys, flag: str, value: str, choices) -> None:
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "refexp", "--out", run, *TINY, flag, value], capsys)
    assert code == 2, (code, err)
    line = assert_clear_error(code, err, flag, repr(value), *(repr(c) for c in choices))
    assert "invalid choice" in line
    assert not run.exists()
    assert_nothing_written(tmp_path, set())


# ----- config values ----------------------------------------------------------------------------------
@pytest.mark.fault("refexp config values")
@pytest.mark.parametrize(
    "setting, culprits",
    [
        ("loss.margin=-1", ("loss.margin", ">= 0", "-1")),
        ("loss.kind=triplet", ("loss.kind", "'ce', 'hinge', 'both'", "triplet")),
        ("loss.same_category_prob=1.5", ("loss.same_category_prob", "[0, 1]", "1.5")),
        ("loss.scale=0", ("loss.scale", "> 0")),
        ("loss.visual_weight=-0.5", ("loss.visual_weight", ">= 0")),
        ("scenes.kinds=[room]", ("scenes.kinds", "sparse, dense", "room")),
        ("scenes.kinds=[]", ("scenes.kinds", "sparse, dense")),
        ("scenes.dense_max=3", ("scenes.dense_max", "dense_min (10)", "3")),
        ("scenes.distractor_kinds=[x]", ("scenes.distractor_kinds", "sparse, dense", "x")),
        ("scenes.dense_views=1", ("scenes.dense_views", "[2, 12]")),
        ("scenes.colour_noise=-0.1", ("scenes.colour_noise", ">= 0")),
        ("scenes.scenes_per_house=0", ("scenes.scenes_per_house",)),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_bad_config_value_names_the_key(tmp_path, capsys, setting: str, culprits) -> None:
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "refexp", "--out", run, *TINY, "--set", setting], capsys)
    one_error_line(code, err, *culprits)
    assert not run.exists()
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault("refexp config values")
def test_bad_value_in_a_config_file_names_the_key(tmp_path, capsys) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("scenes:\n  dense_min: 12\n  dense_max: 11\n")
    before = snapshot(tmp_path)
    code, out, err = run_cli(["train", "refexp", "--out", tmp_path / "run", *TINY, "--config", cfg], capsys)
    one_error_line(code, err, "scenes.dense_max", "dense_min (12)")
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("refexp config values")
def test_no_scene_at_all_is_a_clear_error(tmp_path, capsys) -> None:
    code, out, err = run_cli(["train", "refexp", "--out", tmp_path / "run", *TINY, "--scenes", "dense", "--set", "scenes.dense_min=1000", "--set", "scenes.dense_max=1000"], capsys)
    one_error_line(code, err, "no referring-expression scene", "dense_min")
    assert not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.fault("refexp config values", expect="result")
def test_dense_min_equal_dense_max_is_fine(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "refexp", "--out", run, *TINY, *short(2), "--set", "scenes.dense_min=10", "--set", "scenes.dense_max=10"], capsys)
    assert code == 0, err
    results = json.loads((run / "metrics" / "test_results.json").read_text())
    assert all(r["pick"] < 10 for k, r in results.items() if "_dense_" in k)


@pytest.mark.fault("refexp config values")
def test_sparse_max_below_two_is_an_error(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "refexp", "--out", run, *TINY, *short(2), "--set", "scenes.sparse_max=1"], capsys)
    one_error_line(code, err, "scenes.sparse_max")


@pytest.mark.fault("refexp config values")
def test_repeated_kind_is_an_error_or_harmless(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "refexp", "--out", run, *TINY, *short(2), "--set", "scenes.kinds=[sparse, sparse]"], capsys)
    if code != 0:
        one_error_line(code, err, "scenes.kinds")
        return
    for split in ("val", "test"):
        n = json.loads((run / "metrics" / f"{split}.json").read_text())["n"]
        assert len(json.loads((run / "metrics" / f"{split}_results.json").read_text())) == n


# ----- checkpoints ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def refexp_run(tmp_path_factory) -> Path:
    from langnav.cli.main import main

    run = tmp_path_factory.mktemp("refexp-ckpt") / "run"
    assert main(["train", "refexp", "--out", str(run), *TINY, *short(5)]) == 0
    return run


def eval_args(checkpoint: Path, metrics: Path) -> list:
    return ["eval", "refexp", "--checkpoint", checkpoint, "--split", "test", "--metrics", metrics]


@pytest.mark.fault("refexp checkpoint")
def test_checkpoint_of_another_task(tmp_path, capsys) -> None:
    prior = tmp_path / "prior"
    code, _, err = run_cli(["train", "prior", "--out", prior, *sets(*PRIOR, "train.stages=[{name: prior, iterations: 2}]", "train.eval_every=2")], capsys)
    assert code == 0, err
    ckpt = prior / "checkpoints" / "best.pt"
    before = snapshot(tmp_path)
    code, out, err = run_cli(eval_args(ckpt, tmp_path / "m.json"), capsys)
    one_error_line(code, err, str(ckpt), "not a 'refexp' checkpoint", "task prior")
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("refexp checkpoint")
def test_checkpoint_with_another_vocabulary_hash(refexp_run, tmp_path, capsys) -> None:
    ckpt = read_checkpoint(refexp_run / "checkpoints" / "best.pt")
    real = ckpt["extra"]["vocab_hash"]
    ckpt["extra"]["vocab_hash"] = "0123456789abcdef"
    edited = tmp_path / "edited.pt"
    save_checkpoint(edited, ckpt)
    before = snapshot(tmp_path)
    code, out, err = run_cli(eval_args(edited, tmp_path / "m.json"), capsys)
    one_error_line(code, err, str(edited), "0123456789abcdef", real)
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("refexp checkpoint")
def test_checkpoint_whose_scenes_give_another_vocabulary(refexp_run, tmp_path, capsys) -> None:
    """The scenes rebuilt from an edited config (another seed) have another vocabulary than the weights."""
    ckpt = read_checkpoint(refexp_run / "checkpoints" / "best.pt")
    real = ckpt["extra"]["vocab_hash"]
    ckpt["config"]["scenes"]["seed"] = 7
    edited = tmp_path / "seed7.pt"
    save_checkpoint(edited, ckpt)
    before = snapshot(tmp_path)
    code, out, err = run_cli(eval_args(edited, tmp_path / "m.json"), capsys)
    one_error_line(code, err, str(edited), f"built with vocabulary {real}")
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("refexp checkpoint")
def test_checkpoint_with_another_feature_size(refexp_run, tmp_path, capsys) -> None:
    ckpt = read_checkpoint(refexp_run / "checkpoints" / "best.pt")
    ckpt["extra"]["visual_dim"] = 3
    edited = tmp_path / "dim.pt"
    save_checkpoint(edited, ckpt)
    before = snapshot(tmp_path)
    code, out, err = run_cli(eval_args(edited, tmp_path / "m.json"), capsys)
    one_error_line(code, err, str(edited), "3-d")
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("refexp checkpoint")
@pytest.mark.parametrize("damage", ["missing", "folder", "truncated", "text"])
def test_missing_or_damaged_checkpoint(refexp_run, tmp_path, capsys, damage: str) -> None:
    path = tmp_path / "ckpt.pt"
    if damage == "folder":
        path.mkdir()
    elif damage == "truncated":
        data = (refexp_run / "checkpoints" / "best.pt").read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif damage == "text":
        path.write_text("not a checkpoint\n")
    before = snapshot(tmp_path)
    code, out, err = run_cli(eval_args(path, tmp_path / "m.json"), capsys)
    one_error_line(code, err, str(path))
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("refexp checkpoint")
def test_unknown_split(refexp_run, tmp_path, capsys) -> None:
    ckpt = refexp_run / "checkpoints" / "best.pt"
    code, out, err = run_cli(["eval", "refexp", "--checkpoint", ckpt, "--split", "val_seen", "--metrics", tmp_path / "m.json"], capsys)
    one_error_line(code, err, "'val_seen'", "val, test")
    assert not (tmp_path / "m.json").exists()


@pytest.mark.fault("refexp checkpoint", expect="result")
def test_good_checkpoint_evaluates(refexp_run, tmp_path, capsys) -> None:
    metrics = tmp_path / "m.json"
    code, out, err = run_cli(eval_args(refexp_run / "checkpoints" / "best.pt", metrics), capsys)
    assert code == 0, err
    assert json.loads(metrics.read_text())["test"] == json.loads((refexp_run / "metrics" / "test.json").read_text())


@pytest.mark.fault("refexp scenes")
@pytest.mark.parametrize("objects, target, culprit", [([], 0, "no candidate object"), ([0, 1], 5, "target 5 is not one of its 2 candidates")], ids=["no candidates", "target outside"])
def test_a_scene_without_candidates_is_named(objects, target, culprit) -> None:
    """A scene built by hand (or a loader) with no candidate, or a target that is none of them, is
    refused naming the scene, before any array is made."""
    import numpy as np

    from langnav.errors import DataError
    from langnav.tasks.refexp.data import SceneConfig, to_arrays

    scene = {"id": "h1_sparse_3_4", "house": "h1", "kind": "sparse", "objects": np.array(objects, dtype=np.int64), "boxes": np.zeros((len(objects), 4)), "distance": np.ones(len(objects)), "target": target, "expression": "the cup", "width": 640}
    with pytest.raises(DataError) as err:
        to_arrays([scene], {}, SceneConfig(), np.random.default_rng(0))
    assert str(err.value).startswith("scene h1_sparse_3_4: ") and culprit in str(err.value)
