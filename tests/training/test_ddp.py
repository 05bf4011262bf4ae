"""Data-parallel training on CPU: two gloo processes must agree on gradients; the trainer under torchrun."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from langnav.config import parse_set
from tests.helpers.runs import read_csv
from tests.helpers.tiny import R2R, R2R_WORLD, sets

PYTHON = sys.executable
TORCHRUN = str(Path(sys.executable).with_name("torchrun"))

WORKER = textwrap.dedent(
    """
    import json, os, sys
    import numpy as np
    import torch
    from torch import nn

    torch.set_num_threads(1)
    rank, world = int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"])
    out, overrides = sys.argv[1], json.loads(sys.argv[2])

    from langnav.config import apply_overrides
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask

    cfg = apply_overrides(R2RFollowerConfig(), overrides)
    task = R2RFollowerTask(cfg)
    task.setup(None, splits=["train"])
    stage = cfg.train.stages[0]

    def gradient(model):
        return torch.cat([p.grad.reshape(-1) if p.grad is not None else torch.zeros(p.numel()) for p in model.parameters()]).numpy()

    # The same initial weights on every rank (as the trainer does).
    torch.manual_seed(cfg.train.seed)
    single = task.build_model()
    torch.manual_seed(cfg.train.seed)
    model = task.build_model()

    # This rank's batch alone, without DDP (dropout seeded so the DDP pass below sees the same masks).
    torch.manual_seed(1000 + rank)
    loss, _ = task.loss(single, stage, np.random.default_rng(rank))
    loss.backward()

    torch.distributed.init_process_group("gloo")
    from langnav.training import Trainer

    trainer = Trainer(task, out)  # only its gradient averaging is used here
    torch.manual_seed(1000 + rank)
    loss, _ = task.loss(model, stage, np.random.default_rng(rank))  # a different batch on each rank
    loss.backward()
    trainer._average_gradients(model)
    np.savez(os.path.join(out, f"rank{rank}.npz"), ddp=gradient(model), single=gradient(single), loss=float(loss))
    torch.distributed.barrier()
    torch.distributed.destroy_process_group()
    """
)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dist_env(port: int) -> dict[str, str]:
    env = os.environ.copy()
    env.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), GLOO_SOCKET_IFNAME="lo", OMP_NUM_THREADS="1")
    return env


@pytest.fixture(scope="module")
def gradients(tmp_path_factory):
    """Each rank's DDP gradient and its own single-process gradient, from two real gloo processes."""
    out = tmp_path_factory.mktemp("ddp")
    script = out / "worker.py"
    script.write_text(WORKER)
    env = dist_env(free_port())
    procs = []
    for rank in range(2):
        procs.append(
            subprocess.Popen(
                [PYTHON, str(script), str(out), json.dumps(parse_set(list(R2R)))],
                env={**env, "RANK": str(rank), "LOCAL_RANK": str(rank), "WORLD_SIZE": "2"},
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            )
        )
    logs = []
    try:
        for p in procs:
            logs.append(p.communicate(timeout=300)[0])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    return [np.load(out / f"rank{r}.npz") for r in range(2)]


@pytest.mark.slow
def test_ranks_see_different_batches(gradients):
    g0, g1 = gradients
    assert g0["single"].shape == g1["single"].shape and g0["single"].size > 1000
    assert np.abs(g0["single"]).sum() > 0
    assert not np.allclose(g0["single"], g1["single"])  # the two batches really differ


@pytest.mark.slow
def test_ddp_ranks_agree_on_gradients(gradients):
    # The trainer all-reduces gradients itself: task rollouts call the model's encode/step directly,
    # which would bypass DistributedDataParallel's forward hooks.
    g0, g1 = gradients
    np.testing.assert_allclose(g0["ddp"], g1["ddp"], rtol=1e-5, atol=1e-7)
    assert not np.allclose(g0["ddp"], g0["single"])  # not just rank 0's batch
    np.testing.assert_allclose(g0["ddp"], (g0["single"] + g1["single"]) / 2, rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_trainer_under_torchrun_writes_one_set_of_run_files(tmp_path: Path):
    run = tmp_path / "run"
    port = free_port()
    pairs = [
        *R2R_WORLD,
        "model.hidden=64", "model.view_dim=32", "model.word_dim=32", "train.batch_size=8",
        "train.stages=[{name: teacher, iterations: 20}]", "train.eval_every=20", "train.checkpoint_every=20",
        "train.log_every=10", "train.threads=1",
    ]
    cmd = [TORCHRUN, "--nproc_per_node", "2", "--master_addr", "127.0.0.1", "--master_port", str(port),
           "-m", "langnav", "train", "r2r", "--out", str(run), *sets(*pairs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=dist_env(port), cwd=tmp_path)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])

    meta = json.loads((run / "meta.json").read_text())
    assert meta["world_size"] == 2
    assert len((run / "command.txt").read_text().splitlines()) == 1  # written once, by rank 0
    assert [int(r["iteration"]) for r in read_csv(run / "log.csv")] == [1, 10, 20]
    assert [int(r["iteration"]) for r in read_csv(run / "eval.csv")] == [20]
    for name in ["config.yaml", "vocab.txt", "checkpoints/best.pt", "checkpoints/last.pt", "metrics/val_seen.json", "metrics/val_unseen.json"]:
        assert (run / name).is_file(), name
    assert sorted(p.name for p in run.iterdir()) == sorted([".langnav-run.json", "checkpoints", "command.txt", "config.yaml", "curves.png", "eval.csv", "log.csv", "meta.json", "metrics", "report.html", "vocab.txt"])
    assert not list(run.glob("checkpoints/*.tmp"))
    # nothing written beside the run folder, and the results table printed once
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert proc.stdout.count("val_unseen (best checkpoint)") == 1
    assert proc.stdout.count("val_seen (best checkpoint)") == 1
