"""A run folder is never overwritten by accident: an existing run needs --resume (continue) or
--force (replace); a folder that is not a run is never removed."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import pytest

from .conftest import assert_clear_error, run_cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))
import toy_task  # noqa: E402,F401  (registers "toy")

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
    (finished / "stale.txt").write_text("from the old run")
    code, _, err = run_cli([*TOY, "--force", "--out", finished], capsys)
    assert code == 0, err
    assert "replacing" in err
    assert not (finished / "stale.txt").exists() and (finished / "checkpoints" / "best.pt").exists()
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
