"""scripts/reproduce_tables.py: every run of the thesis tables is a command `langnav train r2r`
accepts; the script's lock and log lie beside the run folder (langnav trains only into a new or
empty folder), an interrupted run is trained again over its own folder, and a lock whose process is
gone is taken over while a live one is respected."""

from __future__ import annotations

import argparse
import importlib.util
import os
from pathlib import Path

import pytest

from langnav.cli.main import build_parser
from langnav.cli.train_cmd import resolve_config
from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("reproduce_tables", REPO / "scripts" / "reproduce_tables.py")
tables = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(tables)

CONFIGS = tables.configs(2400)


def _args(tmp_path: Path, **kw) -> argparse.Namespace:
    return argparse.Namespace(world="procedural", connectivity=None, r2r_dir=None, iterations=2400, runs=tmp_path / "runs", force=False, **kw)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_every_run_is_a_command_the_follower_accepts(name, tmp_path) -> None:
    cmd = tables.command(name, CONFIGS[name], 2, tmp_path / "run", _args(tmp_path))
    assert cmd[:3] == [cmd[0], "-m", "langnav.cli.main"]
    args = build_parser().parse_args(cmd[3:])
    cls = args.task_class
    cfg = resolve_config(cls.name, cls.config_class(), args)
    cls.apply_train_options(cfg, args)
    task = cls(cfg)  # validated and checked against the task's option rules
    assert task.config.train.seed == 2 and task.config.train.threads == 1
    assert sum(s.iterations for s in task.config.train.stages) == 2400


def test_the_lock_and_log_lie_beside_the_run_and_an_interrupted_run_is_trained_again(tmp_path, monkeypatch) -> None:
    seen = []

    def fake_call(cmd, stdout, stderr):
        run_dir = Path(cmd[cmd.index("--out") + 1])
        seen.append((list(cmd), run_dir.exists() and any(run_dir.iterdir())))
        (run_dir / "metrics").mkdir(parents=True, exist_ok=True)
        (run_dir / "metrics" / "test.episodes.json").write_text("{}")
        stdout.write("trained\n")
        return 0

    monkeypatch.setattr(tables.subprocess, "call", fake_call)
    args = _args(tmp_path)
    assert tables.try_run("default", CONFIGS["default"], 0, args)
    cmd, had_files = seen[-1]
    assert not had_files and "--force" not in cmd  # a new folder, nothing of the script's in it
    run_dir = tables.run_dir_of("default", 0, args)
    assert sorted(p.name for p in run_dir.parent.iterdir()) == ["default_seed0", "default_seed0.log"]
    assert (run_dir.parent / "default_seed0.log").read_text() == "trained\n"
    assert tables.try_run("default", CONFIGS["default"], 0, args) and len(seen) == 1  # finished: not trained again

    early = tables.run_dir_of("teacher", 0, args)
    (early / "checkpoints").mkdir(parents=True)  # stopped before its first checkpoint
    assert tables.try_run("teacher", CONFIGS["teacher"], 0, args)
    assert "--force" in seen[-1][0] and "--resume" not in seen[-1][0]  # over its own folder (langnav refuses --force on one it did not make)
    stopped = tables.run_dir_of("student", 0, args)
    (stopped / "checkpoints").mkdir(parents=True)
    (stopped / "checkpoints" / "last.pt").write_bytes(b"x")  # a stopped session: SIGTERM saved last.pt
    (stopped.parent / "student_seed0.log").write_text("before\n")
    assert tables.try_run("student", CONFIGS["student"], 0, args)
    assert "--resume" in seen[-1][0] and "--force" not in seen[-1][0]
    assert (stopped.parent / "student_seed0.log").read_text() == "before\ntrained\n"  # the log goes on


def test_a_lock_of_a_process_that_is_gone_is_taken_over_and_a_live_one_is_not(tmp_path) -> None:
    lock = tmp_path / ".run.training"
    lock.write_text(f"{os.getpid()}\n")
    assert not tables._claim(lock)  # held by a live process (this one)
    lock.write_text("999999999\n")  # no such process
    assert tables._claim(lock) and lock.read_text().strip() == str(os.getpid())
    lock.write_text("")  # a lock written by an older script: no process id
    assert tables._claim(lock)


def test_two_workers_claiming_one_run_at_once_never_both_win(tmp_path) -> None:
    """The workers are threads of one process: a lock is never seen half-written (empty) and
    taken over by the second one, which once trained one run twice into the same folder."""
    import threading

    for i in range(100):
        lock = tmp_path / f".run{i}.training"
        wins, start = [], threading.Barrier(4)

        def claim() -> None:
            start.wait()
            wins.append(tables._claim(lock))

        threads = [threading.Thread(target=claim) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert wins.count(True) == 1, (i, wins)
    assert sorted(p.name for p in tmp_path.iterdir() if ".training." in p.name) == []  # no private files left


def test_every_claim_compares_two_rows_of_its_table() -> None:
    for table, claims in tables.CLAIMS.items():
        names = {name for _, name in tables.TABLES[table][1]}
        for text, a, b, reference in claims:
            assert {a, b} <= names and a != b and reference and " > " in text, (table, text)
    assert set(tables.CLAIMS) == set(tables.TABLES)


def test_the_footer_says_which_runs_were_trained_and_which_reused(monkeypatch) -> None:
    monkeypatch.setattr(tables, "TRAINED", [])
    assert tables.wall_note(30.0, 39) == "0 min wall for all tables of the command; 39 finished runs were reused from earlier invocations"
    monkeypatch.setattr(tables, "TRAINED", [14.2, 9.0])
    note = tables.wall_note(1500.0, 2)
    assert note == "25 min wall for all tables of the command; it trained 2 of the 2 runs, 9–14 min each"
