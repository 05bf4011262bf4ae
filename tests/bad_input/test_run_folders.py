"""A run folder is never overwritten by accident: an existing run needs --resume (continue) or
--force (replace); a folder that is not a run is never removed."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import pytest

from langnav.errors import LangnavError
from tests.helpers.tiny import ROOMNAV, sets
from tests.plugins import toy_task  # noqa: F401  (registers "toy")

from .conftest import assert_clear_error, run_cli

TOY = ["train", "toy", "--set", "train.stages=[{name: fit, iterations: 20}]", "--set", "train.eval_every=10", "--set", "train.checkpoint_every=10", "--set", "train.log_every=1"]


def digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def finished(tmp_path: Path, capsys) -> Path:
    run = tmp_path / "run"
    code, _, err = run_cli([*TOY, "--out", run], capsys)
    assert code == 0, err
    return run


@pytest.mark.fault("run folders")
@pytest.mark.parametrize("extra", [[], ["--set", "train.seed=3"], ["--preset", "nonexistent"]], ids=["same", "other-seed", "bad-preset"])
def test_existing_run_is_refused_and_untouched(finished: Path, extra: list[str], capsys):
    before = digest(finished)
    code, _, err = run_cli([*TOY, *extra, "--out", finished], capsys)
    assert_clear_error(code, err, "nonexistent" if "--preset" in extra else str(finished))
    assert digest(finished) == before


@pytest.mark.fault("run folders")
def test_refusal_says_how_to_continue_or_replace(finished: Path, capsys):
    code, _, err = run_cli([*TOY, "--out", finished], capsys)
    line = assert_clear_error(code, err, str(finished), "--resume", "--force")
    assert "holds a run" in line


@pytest.mark.fault("run folders", expect="result")
def test_force_replaces_the_run(finished: Path, capsys):
    # (This test used to expect a user's stale.txt in the run folder to be deleted: --force removed
    # the whole folder. Now it removes only the files langnav wrote, listed in .langnav-run.json.)
    (finished / "stale.txt").write_text("not written by langnav")
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert code == 0, err
    assert "replacing" in err
    assert (finished / "stale.txt").read_text() == "not written by langnav" and (finished / "checkpoints" / "best.pt").exists()
    assert (finished / "command.txt").read_text().count("\n") == 1


@pytest.mark.fault("run folders")
def test_force_never_removes_a_folder_that_is_not_a_run(tmp_path: Path, capsys):
    (tmp_path / "thesis.tex").write_text("years of work")
    code, _, err = run_cli([*TOY, "--force", "--out", tmp_path], capsys)
    assert_clear_error(code, err, str(tmp_path))
    assert (tmp_path / "thesis.tex").read_text() == "years of work"


@pytest.mark.fault("run folders")
def test_non_empty_folder_without_a_run_is_refused(tmp_path: Path, capsys):
    (tmp_path / "notes.txt").write_text("keep")
    code, _, err = run_cli([*TOY, "--out", tmp_path], capsys)
    assert_clear_error(code, err, str(tmp_path), "not empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.fault("run folders", expect="result")
def test_empty_existing_folder_is_used(tmp_path: Path, capsys):
    run = tmp_path / "empty"
    run.mkdir()
    code, _, err = run_cli([*TOY, "--out", run], capsys)
    assert code == 0, err
    assert (run / "metrics" / "val.json").exists()


@pytest.mark.fault("run folders")
@pytest.mark.parametrize("case", ["resume-and-force", "resume-nothing", "out-is-a-file", "parent-is-a-file"])
def test_contradictory_or_impossible_run_folders(case: str, tmp_path: Path, capsys):
    out = tmp_path / "run"
    args = [*TOY]
    if case == "resume-and-force":
        args += ["--resume", "--force"]
        culprit = "--force"
    elif case == "resume-nothing":
        out.mkdir()
        args += ["--resume"]
        culprit = "last.pt"
    elif case == "out-is-a-file":
        out.write_text("x")
        culprit = str(out)
    else:
        (tmp_path / "file").write_text("x")
        out = tmp_path / "file" / "run"
        culprit = str(out)
    before = digest(tmp_path)
    code, _, err = run_cli([*args, "--out", out], capsys)
    assert_clear_error(code, err, culprit)
    assert digest(tmp_path) == before


@pytest.mark.fault("run folders", expect="result")
def test_resume_continues_with_one_row_per_iteration(finished: Path, capsys):
    code, _, err = run_cli([*TOY, "--set", "train.stages=[{name: fit, iterations: 30}]", "--resume", "--out", finished], capsys)
    assert code == 0, err
    iterations = [int(line.split(",")[0]) for line in (finished / "log.csv").read_text().splitlines()[1:]]
    assert iterations == sorted(set(iterations)) and iterations[-1] == 30


# ----- the marker: --force removes only what langnav wrote -------------------------------------------
MARKER = ".langnav-run.json"
TWO_STAGES = ["--set", "train.stages=[{name: warm, iterations: 10}, {name: fit, iterations: 10}]"]


def names(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


@pytest.mark.fault("run folders")
def test_force_refuses_a_user_project_and_keeps_every_byte(tmp_path: Path, capsys):
    project = tmp_path / "project"
    (project / "src").mkdir(parents=True)
    (project / "config.yaml").write_text("my: settings\n")
    (project / "meta.json").write_text('{"task": "mine"}\n')
    (project / "checkpoints").mkdir()
    (project / "src" / "main.py").write_text("print('years of work')\n")
    before = digest(project)
    code, _, err = run_cli([*TOY, "--force", "--out", project], capsys)
    assert_clear_error(code, err, str(project), "--force", MARKER)
    assert digest(project) == before and (project / "checkpoints").is_dir()


@pytest.mark.fault("run folders", expect="result")
def test_force_keeps_the_users_files_in_a_run_folder(finished: Path, capsys):
    (finished / "notes.txt").write_text("what I tried")
    (finished / "checkpoints" / "mine.pt").write_bytes(b"my own weights")
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert code == 0, err
    assert (finished / "notes.txt").read_text() == "what I tried"
    assert (finished / "checkpoints" / "mine.pt").read_bytes() == b"my own weights"
    assert "kept 2 files" in err


@pytest.mark.fault("run folders", expect="result")
def test_force_removes_everything_the_old_run_wrote(tmp_path: Path, capsys):
    run, fresh = tmp_path / "run", tmp_path / "fresh"
    code, _, err = run_cli([*TOY, *TWO_STAGES, "--out", run], capsys)
    assert code == 0, err
    assert (run / "checkpoints" / "stage_0_warm.pt").exists()
    (run / "metrics" / ".val.json.abc123.tmp").write_text("a crashed write")  # langnav's own temporary file
    for out in (run, fresh):
        code, _, err = run_cli([*TOY, "--set", "train.seed=3", *(["--force"] if out == run else []), "--out", out], capsys)
        assert code == 0, err
    assert names(run) == names(fresh)  # no stale stage checkpoint, metrics or temporary file
    assert (run / "log.csv").read_text() == (fresh / "log.csv").read_text()
    assert (run / "metrics" / "val.json").read_text() == (fresh / "metrics" / "val.json").read_text()


@pytest.mark.fault("run folders")
def test_force_never_follows_a_marker_out_of_the_folder(finished: Path, capsys):
    outside = finished.parent / "outside.txt"
    outside.write_text("keep")
    marker = json.loads((finished / MARKER).read_text())
    marker["files"].append("../outside.txt")
    (finished / MARKER).write_text(json.dumps(marker))
    before = digest(finished)
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert_clear_error(code, err, "../outside.txt", MARKER)
    assert outside.read_text() == "keep" and digest(finished) == before


@pytest.mark.fault("run folders")
def test_force_refuses_to_remove_an_input_of_the_command(finished: Path, capsys, monkeypatch):
    config = finished / "config.yaml"
    before = digest(finished)
    args = [*TOY, "--config", config, "--force", "--out", finished]
    monkeypatch.setattr(sys, "argv", ["langnav", *map(str, args)])  # the command line the trainer reads
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, str(config), "--force")
    assert digest(finished) == before


@pytest.mark.fault("run folders")
def test_force_on_a_legacy_run_without_a_marker_is_refused(finished: Path, capsys):
    (finished / MARKER).unlink()
    before = digest(finished)
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert_clear_error(code, err, str(finished), MARKER, "--resume")
    assert digest(finished) == before


@pytest.mark.fault("run folders", expect="result")
def test_resume_of_a_legacy_run_writes_the_marker(finished: Path, capsys):
    (finished / MARKER).unlink()
    code, _, err = run_cli([*TOY, "--set", "train.stages=[{name: fit, iterations: 30}]", "--resume", "--out", finished], capsys)
    assert code == 0, err
    assert MARKER in err and "--resume" in err  # the warning
    listed = set(json.loads((finished / MARKER).read_text())["files"])
    assert names(finished) - {MARKER} <= listed
    (finished / "notes.txt").write_text("mine")
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)  # now --force may replace it
    assert code == 0, err
    assert (finished / "notes.txt").read_text() == "mine"


@pytest.mark.fault("run folders")
def test_resume_refuses_a_marker_of_another_task(finished: Path, capsys):
    marker = json.loads((finished / MARKER).read_text())
    (finished / MARKER).write_text(json.dumps({**marker, "task": "r2r"}))
    before = digest(finished)
    code, _, err = run_cli([*TOY, "--resume", "--out", finished], capsys)
    assert_clear_error(code, err, MARKER, "'r2r'")
    assert digest(finished) == before


@pytest.mark.fault("run folders", expect="result")
def test_files_the_tasks_setup_writes_are_the_runs(tmp_path: Path, capsys, monkeypatch):
    writes = toy_task.ToyTask.setup

    def setup(self, run_dir):
        writes(self, run_dir)
        if run_dir is not None:
            (run_dir / "data").mkdir()
            (run_dir / "data" / "split.json").write_text("[]")
            (run_dir / "vocab.txt").write_text("a\nb\n")

    monkeypatch.setattr(toy_task.ToyTask, "setup", setup)
    run = tmp_path / "run"
    code, _, err = run_cli([*TOY, "--out", run], capsys)
    assert code == 0, err
    listed = json.loads((run / MARKER).read_text())
    assert {"data/split.json", "vocab.txt"} <= set(listed["files"]) and "data" in listed["folders"]
    monkeypatch.setattr(toy_task.ToyTask, "setup", writes)
    code, _, err = run_cli([*TOY, "--force", "--out", run], capsys)
    assert code == 0, err
    assert not (run / "data").exists() and not (run / "vocab.txt").exists()


@pytest.mark.fault("run folders")
def test_failed_set_up_after_force_removes_only_its_own_files(finished: Path, capsys, monkeypatch):
    def setup(self, run_dir):
        (run_dir / "half.json").write_text("{")
        raise LangnavError("set-up failed on purpose")

    monkeypatch.setattr(toy_task.ToyTask, "setup", setup)
    (finished / "notes.txt").write_text("mine")
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert_clear_error(code, err, "on purpose")
    assert names(finished) == {"notes.txt", MARKER}  # an empty marker: the folder is still langnav's to --force
    assert json.loads((finished / MARKER).read_text())["files"] == []
    monkeypatch.undo()
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)  # the same command, once the error is fixed
    assert code == 0, err
    assert (finished / "notes.txt").read_text() == "mine"


@pytest.mark.fault("run folders")
def test_failed_set_up_removes_the_folder_it_made(tmp_path: Path, capsys, monkeypatch):
    def setup(self, run_dir):
        (run_dir / "half.json").write_text("{")
        raise LangnavError("set-up failed on purpose")

    monkeypatch.setattr(toy_task.ToyTask, "setup", setup)
    code, _, err = run_cli([*TOY, "--out", tmp_path / "run"], capsys)
    assert_clear_error(code, err, "on purpose")
    assert not (tmp_path / "run").exists()


@pytest.mark.fault("run folders", expect="result")
def test_the_marker_lists_every_file_of_a_real_run(tmp_path: Path, capsys):
    """RoomNav's set-up writes vocab.txt and difficulty.json: they are the run's like the trainer's files."""
    run = tmp_path / "run"
    tiny = sets(*ROOMNAV, "train.stages=[{name: nav, iterations: 2}]", "train.eval_every=2", "train.checkpoint_every=2")
    code, _, err = run_cli(["train", "roomnav", *tiny, "--out", run], capsys)
    assert code == 0, err
    listed = set(json.loads((run / MARKER).read_text())["files"])
    assert names(run) - {MARKER} <= listed and {"vocab.txt", "difficulty.json"} <= listed
    (run / "notes.txt").write_text("mine")
    code, _, err = run_cli(["train", "roomnav", *tiny, "--set", "train.seed=1", "--force", "--out", run], capsys)
    assert code == 0, err
    assert (run / "notes.txt").read_text() == "mine"


@pytest.mark.fault("run folders")
@pytest.mark.parametrize("damage", ["not json", "other format", "newer version", "files not a list"])
def test_a_damaged_marker_is_refused_and_nothing_removed(damage: str, finished: Path, capsys):
    marker = json.loads((finished / MARKER).read_text())
    text = {
        "not json": "{",
        "other format": json.dumps({**marker, "format": "something"}),
        "newer version": json.dumps({**marker, "version": 99}),
        "files not a list": json.dumps({**marker, "files": "config.yaml"}),
    }[damage]
    (finished / MARKER).write_text(text)
    before = digest(finished)
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert_clear_error(code, err, MARKER)
    assert digest(finished) == before
