"""``langnav report`` on bad input: a path that is no run folder, a run folder without metrics, a
damaged log, a run of an unknown task, a damaged meta.json and neither runs nor --tables each end
in one clear line naming the file; nothing is written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from langnav.cli.main import main
from tests.bad_input.conftest import assert_clear_error, assert_nothing_written, run_cli
from tests.helpers.tiny import R2R, sets

FAULT = "report"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("report_input") / "run"
    assert main(["train", "r2r", "--out", str(run), *sets(*R2R)]) == 0
    return run


def _copy(run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(run, out, ignore=shutil.ignore_patterns("checkpoints"))
    return out


def _report(capsys, tmp_path: Path, *args) -> tuple[int, str]:
    code, _, err = run_cli(["report", *args, "--out", tmp_path / "page"], capsys)
    return code, err


@pytest.mark.fault(FAULT, expect="error")
def test_a_path_that_is_no_run_folder(tmp_path: Path, capsys) -> None:
    code, err = _report(capsys, tmp_path, tmp_path / "nowhere")
    assert_clear_error(code, err, str(tmp_path / "nowhere"), "not a run folder")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(FAULT, expect="error")
def test_a_run_without_metrics(tiny_run: Path, tmp_path: Path, capsys) -> None:
    run = _copy(tiny_run, tmp_path)
    shutil.rmtree(run / "metrics")
    code, err = _report(capsys, tmp_path, run)
    assert_clear_error(code, err, str(run / "metrics"), "holds no metrics")
    assert not (tmp_path / "page").exists()


@pytest.mark.fault(FAULT, expect="error")
def test_a_damaged_log_names_the_file_and_the_line(tiny_run: Path, tmp_path: Path, capsys) -> None:
    run = _copy(tiny_run, tmp_path)
    lines = (run / "log.csv").read_text().splitlines()
    lines[1] = lines[1].rsplit(",", 2)[0]  # a row cut short
    (run / "log.csv").write_text("\n".join(lines) + "\n")
    code, err = _report(capsys, tmp_path, run)
    assert_clear_error(code, err, str(run / "log.csv"), "line 2", "a damaged or truncated log")


@pytest.mark.fault(FAULT, expect="error")
def test_a_run_of_an_unknown_task(tiny_run: Path, tmp_path: Path, capsys) -> None:
    run = _copy(tiny_run, tmp_path)
    meta = json.loads((run / "meta.json").read_text())
    (run / "meta.json").write_text(json.dumps({**meta, "task": "teleport"}))
    code, err = _report(capsys, tmp_path, run)
    assert_clear_error(code, err, str(run / "meta.json"), "unknown task 'teleport'")


@pytest.mark.fault(FAULT, expect="error")
def test_a_damaged_meta_file(tiny_run: Path, tmp_path: Path, capsys) -> None:
    run = _copy(tiny_run, tmp_path)
    (run / "meta.json").write_text('{"task": "r2r",')
    code, err = _report(capsys, tmp_path, run)
    assert_clear_error(code, err, str(run / "meta.json"), "not valid JSON")


@pytest.mark.fault(FAULT, expect="error")
def test_neither_runs_nor_tables(tmp_path: Path, capsys) -> None:
    code, err = _report(capsys, tmp_path)
    assert_clear_error(code, err, "run folders or --tables FOLDER")


@pytest.mark.fault(FAULT, expect="error")
def test_a_tables_folder_without_tables(tmp_path: Path, capsys) -> None:
    (tmp_path / "tables").mkdir()
    code, err = _report(capsys, tmp_path, "--tables", tmp_path / "tables")
    assert_clear_error(code, err, str(tmp_path / "tables"), "holds no tables")
