"""Exact resume: a run killed (SIGKILL) or interrupted (SIGINT / SIGTERM) and resumed ends with the
same weights, logs and metrics, bit for bit, as one that ran through (one process)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from langnav.checkpoints import read_checkpoint

FAULTS = Path(__file__).parent / "_faults.py"

# A tiny R2R follower on six procedural houses: 40 iterations, checkpoints every 10, evaluations every 20.
R2R = [
    "train", "r2r", "--set", "world.houses=6", "--set", "data.train_routes=150", "--set", "data.val_routes=40",
    "--set", "model.hidden=32", "--set", "model.view_dim=16", "--set", "model.word_dim=16", "--set", "train.batch_size=8",
    "--set", "train.stages=[{name: teacher, iterations: 20, feedback: teacher}, {name: student, iterations: 20, feedback: student}]",
    "--set", "train.eval_every=20", "--set", "train.checkpoint_every=10", "--set", "train.log_every=1", "--set", "train.threads=1",
    "--set", "train.optim.ema=0.9",
]
TOY = ["train", "toy", "--set", "train.stages=[{name: fit, iterations: 30}]", "--set", "train.eval_every=10",
       "--set", "train.checkpoint_every=10", "--set", "train.log_every=1", "--set", "train.threads=1"]


def langnav(args: list[str], run: Path, *, fault_at: int = 0, signal: str = "SIGKILL") -> subprocess.CompletedProcess:
    """``langnav ARGS --out RUN`` in a fresh process, sent ``signal`` after optimiser step ``fault_at`` (0: never)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "FAULT_AT_STEP": str(fault_at), "FAULT_SIGNAL": signal}
    return subprocess.run([sys.executable, str(FAULTS), *args, "--out", str(run)], env=env, capture_output=True, text=True, timeout=600)


def rows(path: Path) -> list[dict[str, str]]:
    """A log's rows without its wall-clock columns (``*_per_s``)."""
    with open(path) as f:
        return [{k: v for k, v in r.items() if not k.endswith("_per_s")} for r in csv.DictReader(f)]


def assert_same_run(a: Path, b: Path) -> None:
    for name in ("last.pt", "best.pt"):
        wa, wb = read_checkpoint(a / "checkpoints" / name), read_checkpoint(b / "checkpoints" / name)
        assert wa["state"]["iteration"] == wb["state"]["iteration"]
        for k, v in wa["model"].items():
            assert torch.equal(v, wb["model"][k]), f"{name}: {k} differs"
    assert rows(a / "log.csv") == rows(b / "log.csv")
    assert rows(a / "eval.csv") == rows(b / "eval.csv")
    for metrics in sorted((a / "metrics").glob("*.json")):
        assert metrics.read_text() == (b / "metrics" / metrics.name).read_text(), metrics.name


# PPO on point-goal navigation: episodes run on across collects, so the env is part of last.pt.
POINTNAV = [
    "train", "pointnav", "--set", "world.houses=8", "--set", "data.val_routes=20", "--set", "train.threads=1",
    "--set", "train.stages=[{name: ppo, loop: on_policy, iterations: 12, ppo: {num_envs: 6, rollout_steps: 16, epochs: 2, minibatches: 2}}]",
    "--set", "train.eval_every=6", "--set", "train.checkpoint_every=4", "--set", "train.log_every=1",
]


@pytest.fixture(scope="module")
def r2r_reference(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("resume") / "straight"
    done = langnav(R2R, run)
    assert done.returncode == 0, done.stderr
    return run


@pytest.mark.fault("kill and resume", expect="result")
def test_r2r_killed_mid_run_resumes_bit_for_bit(r2r_reference: Path, tmp_path: Path):
    run = tmp_path / "killed"
    killed = langnav(R2R, run, fault_at=25)  # past the checkpoint of iteration 20, in the sampling stage
    assert killed.returncode == -9
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["iteration"] == 20
    assert max(int(r["iteration"]) for r in rows(run / "log.csv")) == 24  # rows past the checkpoint...
    resumed = langnav([*R2R, "--resume"], run)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_run(r2r_reference, run)  # ...are written once, with the uninterrupted run's values


@pytest.mark.fault("kill and resume", expect="result")
@pytest.mark.parametrize("signal", ["SIGINT", "SIGTERM"])
def test_signal_writes_a_checkpoint_and_resume_is_exact(signal: str, tmp_path: Path):
    straight = tmp_path / "straight"
    assert langnav(TOY, straight).returncode == 0
    run = tmp_path / "stopped"
    stopped = langnav(TOY, run, fault_at=13, signal=signal)
    assert stopped.returncode == 130, stopped.stderr
    assert "Traceback" not in stopped.stderr
    assert f"{signal} at iteration 13" in stopped.stderr and "--resume" in stopped.stderr
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["iteration"] == 13  # nothing since the last checkpoint lost
    assert langnav([*TOY, "--resume"], run).returncode == 0
    assert_same_run(straight, run)


def torchrun(args: list[str], run: Path, *, fault_at: int = 0) -> subprocess.CompletedProcess:
    """``langnav ARGS --out RUN`` on two gloo ranks; every rank SIGKILLs itself after step ``fault_at``."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "GLOO_SOCKET_IFNAME": "lo", "FAULT_AT_STEP": str(fault_at), "FAULT_SIGNAL": "SIGKILL"}
    cmd = [str(Path(sys.executable).with_name("torchrun")), "--nproc_per_node", "2", "--master_addr", "127.0.0.1", "--master_port", str(port),
           str(FAULTS), *args, "--out", str(run)]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.fault("kill and resume", expect="result")
def test_ddp_killed_mid_run_resumes_bit_for_bit(tmp_path: Path):
    """Under DDP (no preemption: that one depends on wall-clock time) every rank gets its own
    generators back, so two ranks resume exactly too."""
    straight = tmp_path / "straight"
    done = torchrun(TOY, straight)
    assert done.returncode == 0, done.stderr[-3000:]
    run = tmp_path / "killed"
    assert torchrun(TOY, run, fault_at=15).returncode != 0
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["iteration"] == 10
    resumed = torchrun([*TOY, "--resume"], run)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert_same_run(straight, run)


@pytest.mark.fault("kill and resume", expect="result")
def test_on_policy_run_killed_mid_run_resumes_bit_for_bit(tmp_path: Path):
    straight = tmp_path / "straight"
    done = langnav(POINTNAV, straight)
    assert done.returncode == 0, done.stderr[-3000:]
    run = tmp_path / "killed"
    assert langnav(POINTNAV, run, fault_at=4 * 6 + 2).returncode == -9  # mid-update of iteration 7; last.pt at 4
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["iteration"] == 4
    resumed = langnav([*POINTNAV, "--resume"], run)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert_same_run(straight, run)
