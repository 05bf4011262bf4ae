"""Output paths of every command that writes: a folder where a file goes (or the reverse), a parent
that is a file, an unwritable folder — one line naming the path, exit 2, before any work, nothing
half-written. Missing parent folders are created (a correct result). An ``OSError`` that escapes
any command is one line ``langnav: error: <path>: <reason>``."""

from __future__ import annotations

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
