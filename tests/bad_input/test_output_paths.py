"""Output paths of every command that writes: a folder where a file goes (or the reverse), a parent
that is a file, an unwritable folder — one line naming the path, exit 2, before any work, nothing
half-written. Missing parent folders are created (a correct result). An ``OSError`` that escapes
any command is one line ``langnav: error: <path>: <reason>``."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from .conftest import assert_clear_error, assert_nothing_written, run_cli

OUT = "output paths"
SMALL_SYNTH = ["--houses", "3", "--train-routes", "2", "--val-routes", "1"]
GEN = ["--agent", "stop", "--gen-scans", "2", "--gen-episodes", "5"]

def lock(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``folder`` unwritable: chmod 555, and for root (whom permissions do not stop) the same
    answer from ``os.access``, which is what langnav asks before it writes."""
    folder.chmod(0o555)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        real = os.access

        def access(path, mode, *args, **kwargs):
            if mode & os.W_OK and Path(path).resolve() == folder.resolve():
                return False
            return real(path, mode, *args, **kwargs)

        monkeypatch.setattr(os, "access", access)


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory) -> Path:
    """A tiny exported procedural dataset (input of ``data stats``)."""
    out = tmp_path_factory.mktemp("synth") / "data"
    from langnav.cli.main import main

    assert main(["data", "synth", "--out", str(out), *SMALL_SYNTH]) == 0
    return out


def _commands(tmp: Path, synth: Path) -> dict:
    """Every command that writes a file, as a function of that file's path."""
    return {
        "data stats --json": lambda p: ["data", "stats", synth, "--json", p],
        "eval r2r --metrics": lambda p: ["eval", "r2r", *GEN, "--metrics", p],
        "eval r2r --results": lambda p: ["eval", "r2r", *GEN, "--results", p],
        "data augment --out": lambda p: ["data", "augment", "--speaker", tmp / "missing-speaker.pt", "--out", p],
        "eval speaker --metrics": lambda p: ["eval", "speaker", "--checkpoint", tmp / "missing.pt", "--metrics", p],
        "eval speaker --results": lambda p: ["eval", "speaker", "--checkpoint", tmp / "missing.pt", "--results", p],
        "eval pointnav --metrics": lambda p: ["eval", "pointnav", "--checkpoint", tmp / "missing.pt", "--metrics", p],
    }


FILE_COMMANDS = list(_commands(Path(), Path()))


def _setup(tmp_path: Path) -> Path:
    work = tmp_path / "work"
    work.mkdir()
    return work


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_output_file_that_is_a_folder(command, tmp_path, synth_dir, capsys):
    work = _setup(tmp_path)
    target = work / "out.json"
    target.mkdir()
    code, _, err = run_cli(_commands(tmp_path, synth_dir)[command](target), capsys)
    assert_clear_error(code, err, str(target), "is a folder, not a file")
    assert_nothing_written(work, {"out.json"})


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_output_file_whose_parent_is_a_file(command, tmp_path, synth_dir, capsys):
    work = _setup(tmp_path)
    (work / "notes.txt").write_text("a file\n")
    target = work / "notes.txt" / "sub" / "out.json"
    code, _, err = run_cli(_commands(tmp_path, synth_dir)[command](target), capsys)
    assert_clear_error(code, err, str(target), "is a file, not a folder")
    assert_nothing_written(work, {"notes.txt"})
    assert (work / "notes.txt").read_text() == "a file\n"


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_output_file_in_an_unwritable_folder(command, tmp_path, synth_dir, capsys, monkeypatch):
    work = _setup(tmp_path)
    locked = work / "locked"
    locked.mkdir()
    lock(locked, monkeypatch)
    try:
        code, _, err = run_cli(_commands(tmp_path, synth_dir)[command](locked / "out.json"), capsys)
    finally:
        locked.chmod(0o755)
    assert_clear_error(code, err, str(locked / "out.json"), "permission denied")
    assert_nothing_written(work, {"locked"})


@pytest.mark.fault(OUT, expect="result")
@pytest.mark.parametrize("command", ["data stats --json", "eval r2r --metrics", "eval r2r --results"])
def test_output_file_in_missing_folders_creates_them(command, tmp_path, synth_dir, capsys):
    target = tmp_path / "new" / "deeper" / "out.json"
    code, _, err = run_cli(_commands(tmp_path, synth_dir)[command](target), capsys)
    assert code == 0, err
    json.loads(target.read_text())  # complete, strict JSON
    assert [p.name for p in target.parent.iterdir()] == ["out.json"]  # no temporary files left


# ----- folders: data synth --out, train --out ---------------------------------------------------------
@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("command", ["data synth", "train r2r", "train pointnav"])
def test_output_folder_that_is_a_file(command, tmp_path, capsys):
    target = tmp_path / "out"
    target.write_text("not a folder\n")
    args = ["data", "synth", "--out", target, *SMALL_SYNTH] if command == "data synth" else [*command.split(), "--out", target]
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, str(target))
    assert target.read_text() == "not a folder\n"
    assert_nothing_written(tmp_path, {"out"})


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("command", ["data synth", "train r2r", "train speaker", "train pointnav"])
def test_output_folder_whose_parent_is_a_file(command, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("a file\n")
    target = tmp_path / "notes.txt" / "run"
    args = ["data", "synth", "--out", target, *SMALL_SYNTH] if command == "data synth" else [*command.split(), "--out", target]
    code, _, err = run_cli(args, capsys)
    line = assert_clear_error(code, err, str(target))
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, {"notes.txt"})


@pytest.mark.fault(OUT, expect="error")
def test_synth_into_an_unwritable_folder(tmp_path, capsys, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    lock(locked, monkeypatch)
    try:
        code, _, err = run_cli(["data", "synth", "--out", locked / "data", *SMALL_SYNTH], capsys)
    finally:
        locked.chmod(0o755)
    assert_clear_error(code, err, str(locked / "data"), "permission denied")
    assert_nothing_written(tmp_path, {"locked"})


@pytest.mark.fault(OUT, expect="result")
def test_synth_into_missing_folders_creates_them(tmp_path, capsys):
    target = tmp_path / "a" / "b" / "data"
    code, _, err = run_cli(["data", "synth", "--out", target, *SMALL_SYNTH], capsys)
    assert code == 0, err
    assert (target / "R2R_train.json").is_file() and (target / "features.tsv").is_file()
    assert not [p for p in target.rglob("*") if p.name.endswith(".tmp")]


@pytest.mark.fault(OUT, expect="error")
def test_synth_that_fails_midway_leaves_no_folder(tmp_path, capsys, monkeypatch):
    import langnav.features.tsv as tsv

    def full_disk(path, rows, **kwargs):
        Path(path).write_text("half a feature file")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(tsv, "write_tsv", full_disk)
    target = tmp_path / "fresh" / "data"
    code, _, err = run_cli(["data", "synth", "--out", target, *SMALL_SYNTH], capsys)
    assert_clear_error(code, err, "features.tsv", "No space left on device")
    assert_nothing_written(tmp_path, set())


# ----- the top-level OSError handler ---------------------------------------------------------------
@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize(
    "error, says",
    [
        (PermissionError(13, "Permission denied", "/data/connectivity"), "/data/connectivity: Permission denied"),
        (IsADirectoryError(21, "Is a directory", "/data/R2R_train.json"), "/data/R2R_train.json: is a folder, not a file"),
        (FileNotFoundError(2, "No such file or directory", "/data/scans.txt"), "/data/scans.txt: No such file or directory"),
    ],
    ids=["unreadable", "folder", "missing"],
)
def test_any_os_error_escaping_a_command_is_one_line(error, says, tmp_path, synth_dir, capsys, monkeypatch):
    import langnav.world

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(langnav.world, "load_world", fail)
    code, _, err = run_cli(["data", "stats", synth_dir], capsys)
    assert code == 2
    assert err == f"langnav: error: {says}\n"


# ----- an output is never an input, nor another output of the same command -------------------------------
from tests.plugins import toy_task  # noqa: E402,F401  (registers "toy")

TOY_RUN = ["train", "toy", "--set", "train.stages=[{name: fit, iterations: 10}]", "--set", "train.eval_every=10", "--set", "train.checkpoint_every=10"]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def toy_ckpt(tmp_path_factory) -> Path:
    """A trained toy run's best checkpoint (input of ``eval toy``)."""
    from langnav.cli.main import main

    run = tmp_path_factory.mktemp("toy") / "run"
    assert main([str(a) for a in [*TOY_RUN, "--out", run]]) == 0
    return run / "checkpoints" / "best.pt"


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("alias", ["same", "relative", "symlink", "hard link"])
def test_metrics_that_is_the_checkpoint_is_refused(alias, toy_ckpt, tmp_path, capsys, monkeypatch):
    before = sha(toy_ckpt)
    if alias == "same":
        target = toy_ckpt
    elif alias == "relative":
        monkeypatch.chdir(toy_ckpt.parent.parent)
        target = Path("metrics") / ".." / "checkpoints" / "best.pt"
    elif alias == "symlink":
        target = tmp_path / "metrics.json"
        target.symlink_to(toy_ckpt)
    else:
        target = tmp_path / "metrics.json"
        os.link(toy_ckpt, target)
    code, _, err = run_cli(["eval", "toy", "--checkpoint", toy_ckpt, "--metrics", target], capsys)
    assert_clear_error(code, err, str(target), "--metrics", "--checkpoint")
    assert sha(toy_ckpt) == before


@pytest.mark.fault(OUT, expect="result")
def test_metrics_beside_the_checkpoint_is_written(toy_ckpt, tmp_path, capsys):
    target = tmp_path / "best.json"
    code, _, err = run_cli(["eval", "toy", "--checkpoint", toy_ckpt, "--metrics", target], capsys)
    assert code == 0, err
    assert "val" in json.loads(target.read_text())


def _collisions(tmp: Path, synth: Path) -> dict:
    """Commands whose output names an input or another output: (args, flags the error names, the file that must stay)."""
    speaker = tmp / "speaker.pt"
    return {
        "eval r2r --results = --metrics": (["eval", "r2r", *GEN, "--results", tmp / "x.json", "--metrics", tmp / "x.json"], ["--results", "--metrics"], None),
        "eval r2r --metrics = scored --results": (["eval", "r2r", "--results", tmp / "r.json", "--metrics", tmp / "r.json"], ["--metrics", "--results"], tmp / "r.json"),
        "eval r2r --metrics = --data": (["eval", "r2r", "--results", tmp / "r.json", "--data", synth / "R2R_val_unseen.json", "--connectivity", synth / "connectivity", "--metrics", synth / "R2R_val_unseen.json"], ["--metrics", "--data"], synth / "R2R_val_unseen.json"),
        "eval speaker --metrics = --results": (["eval", "speaker", "--checkpoint", tmp / "missing.pt", "--metrics", tmp / "x.json", "--results", tmp / "x.json"], ["--metrics", "--results"], None),
        "eval speaker --results = --checkpoint": (["eval", "speaker", "--checkpoint", speaker, "--results", speaker], ["--results", "--checkpoint"], speaker),
        "eval objectnav --results = --metrics": (["eval", "objectnav", "--agent", "random", "--split", "val_unseen", "--results", tmp / "x.json", "--metrics", tmp / "x.json"], ["--results", "--metrics"], None),
        "eval objectnav --metrics in the report": (["eval", "objectnav", "--agent", "random", "--failures", tmp / "rep", "--metrics", tmp / "rep" / "failures.json"], ["--metrics", "--failures"], None),
        "data augment --out = --speaker": (["data", "augment", "--speaker", speaker, "--out", speaker], ["--out", "--speaker"], speaker),
        "data stats --json = its input": (["data", "stats", synth, "--json", synth / "R2R_train.json"], ["--json", "DIR"], synth / "R2R_train.json"),
        "data hzg --out = --agent": (["data", "hzg", "--agent", speaker, "--out", speaker], ["--out", "--agent"], speaker),
        "data hzg --out is its own picture": (["data", "hzg", "--out", tmp / "hzg.png"], ["--out", "hzg.png"], None),
    }


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("case", list(_collisions(Path(), Path())))
def test_output_that_names_an_input_or_another_output_is_refused(case, tmp_path, synth_dir, capsys):
    (tmp_path / "speaker.pt").write_bytes(b"a checkpoint")
    (tmp_path / "r.json").write_text("[]")
    args, flags, kept = _collisions(tmp_path, synth_dir)[case]
    before = sha(kept) if kept else None
    files = {p for p in tmp_path.rglob("*")}
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, *flags)
    if kept:
        assert sha(kept) == before
    assert {p for p in tmp_path.rglob("*")} == files  # refused before any work


# ----- report folders: a new report leaves nothing of the old one, and only langnav's files go ----------------
REPORT = "report folders"


def report(folder: Path, *splits: str) -> list[str]:
    args = ["eval", "objectnav", "--agent", "random", *(a for s in splits for a in ("--split", s)), "--failures", folder]
    return [str(a) for a in args]


@pytest.mark.fault(REPORT, expect="result")
def test_a_second_failures_report_leaves_no_file_of_the_first(tmp_path, capsys):
    folder = tmp_path / "report"
    code, _, err = run_cli(report(folder, "val_seen", "val_unseen"), capsys)
    assert code == 0, err
    first = {p.name for p in folder.iterdir()}
    assert any(n.startswith("val_seen_") for n in first)
    code, _, err = run_cli(report(folder, "val_unseen"), capsys)
    assert code == 0, err
    second = {p.name for p in folder.iterdir()}
    assert not any(n.startswith(("val_seen_", "val_unseen_")) for n in second)
    fresh = tmp_path / "fresh"
    code, _, err = run_cli(report(fresh, "val_unseen"), capsys)
    assert code == 0, err
    assert second == {p.name for p in fresh.iterdir()}
    assert (folder / "failures.md").read_text() == (fresh / "failures.md").read_text()


@pytest.mark.fault(REPORT)
def test_a_report_into_a_folder_of_other_files_is_refused(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "loop.png").write_bytes(b"my holiday picture")
    (folder / "failures.md").write_text("my notes on failures")
    code, _, err = run_cli(report(folder, "val_unseen"), capsys)
    assert_clear_error(code, err, str(folder), "--failures", ".langnav-report.json")
    assert (folder / "loop.png").read_bytes() == b"my holiday picture" and (folder / "failures.md").read_text() == "my notes on failures"
    assert sorted(p.name for p in folder.iterdir()) == ["failures.md", "loop.png"]


@pytest.mark.fault(REPORT, expect="result")
def test_a_new_report_keeps_the_users_files_in_a_report_folder(tmp_path, capsys):
    folder = tmp_path / "report"
    code, _, err = run_cli(report(folder, "val_unseen"), capsys)
    assert code == 0, err
    (folder / "notes.txt").write_text("mine")
    code, _, err = run_cli(report(folder, "val_unseen"), capsys)
    assert code == 0, err
    assert (folder / "notes.txt").read_text() == "mine" and "kept 1 file" in err


@pytest.mark.fault(REPORT, expect="result")
def test_a_second_synth_into_its_folder_leaves_no_file_of_the_first(tmp_path, capsys):
    folder, fresh = tmp_path / "data", tmp_path / "fresh"
    code, _, err = run_cli(["data", "synth", "--out", folder, "--houses", "4", "--train-routes", "2", "--val-routes", "1", "--features", "both"], capsys)
    assert code == 0, err
    for out in (folder, fresh):
        code, _, err = run_cli(["data", "synth", "--out", out, *SMALL_SYNTH], capsys)
        assert code == 0, err
    rel = lambda d: {str(p.relative_to(d)) for p in d.rglob("*")}
    assert rel(folder) == rel(fresh) and not (folder / "features.h5").exists()
    assert (folder / "R2R_train.json").read_text() == (fresh / "R2R_train.json").read_text()


@pytest.mark.fault(REPORT)
def test_synth_into_a_folder_of_other_files_is_refused(tmp_path, capsys):
    (tmp_path / "thesis.tex").write_text("years of work")
    code, _, err = run_cli(["data", "synth", "--out", tmp_path, *SMALL_SYNTH], capsys)
    assert_clear_error(code, err, str(tmp_path), "--out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]


@pytest.mark.fault(OUT, expect="error")
def test_augment_out_that_is_the_speaker_runs_own_data_is_refused(tmp_path, capsys, monkeypatch):
    """Without --r2r-dir the speaker run's R2R files are read: --out may not be one of them."""
    import langnav.tasks.speaker.task as speaker_task

    r2r = tmp_path / "r2r"
    r2r.mkdir()
    (r2r / "R2R_train.json").write_text("[]")
    cfg = speaker_task.SpeakerTaskConfig()
    cfg.world.source, cfg.world.connectivity, cfg.data.r2r_dir = "real", str(tmp_path / "conn"), str(r2r)
    monkeypatch.setattr(speaker_task, "load_speaker", lambda path: (cfg, None, {}))
    (tmp_path / "speaker.pt").write_bytes(b"a checkpoint")
    code, _, err = run_cli(["data", "augment", "--speaker", tmp_path / "speaker.pt", "--out", r2r / "R2R_train.json"], capsys)
    assert_clear_error(code, err, str(r2r / "R2R_train.json"), "--out", "--r2r-dir of the speaker run")
    assert (r2r / "R2R_train.json").read_text() == "[]"
