"""Seconds per IL + RL iteration of a follower checkpoint's last stage, with ``task.active_only``
off (the baseline) and on, measured in the same run, and their ratio.

The iteration is the trainer's: both rollouts (teacher-forced and sampled) as one batch, the
losses, backward and an Adam step. Run it on one torch thread with nothing else on the cores.

    python scripts/bench_r2r_il_rl.py --checkpoint RUN/checkpoints/best.pt [--iterations 10] [--set KEY=VALUE ...] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from benchutil import report  # noqa: E402  (scripts/ is on sys.path when run as a script)


def seconds_per_iteration(checkpoint: Path, overrides: dict, iterations: int, warmup: int = 3) -> float:
    """Mean wall seconds of ``iterations`` IL + RL iterations after ``warmup`` (seed 0)."""
    from langnav.config import apply_overrides
    from langnav.tasks.r2r.task import R2RFollowerTask, load_follower

    cfg, tokenizer, ckpt = load_follower(checkpoint)
    cfg = apply_overrides(cfg, overrides, source="--set")
    stage = cfg.train.stages[-1]
    if stage.feedback != "il_rl":
        raise SystemExit(f"{checkpoint}: its last stage {stage.name!r} is {stage.feedback!r}, not il_rl")
    task = R2RFollowerTask(cfg)
    task.setup(None, tokenizer=tokenizer)
    model = task.build_model()
    model.load_state_dict(ckpt["model"])
    model.train()
    optim = torch.optim.Adam(model.parameters(), 1e-4)
    rng = np.random.default_rng(0)
    torch.manual_seed(0)

    def step() -> None:
        terms, _ = task.losses(model, stage, rng)
        optim.zero_grad()
        sum(terms.values()).backward()
        optim.step()

    for _ in range(warmup):
        step()
    t0 = time.perf_counter()
    for _ in range(iterations):
        step()
    return (time.perf_counter() - t0) / iterations


def main(argv: list[str] | None = None) -> int:
    from langnav.config import parse_set

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", type=Path, required=True, help="a follower run with an il_rl stage")
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    extra = parse_set(args.overrides)
    full = seconds_per_iteration(args.checkpoint, {**extra, "task.active_only": False}, args.iterations)
    active = seconds_per_iteration(args.checkpoint, {**extra, "task.active_only": True}, args.iterations)
    report({"iterations": args.iterations, "full_s_per_it": round(full, 4), "active_only_s_per_it": round(active, 4), "ratio": round(full / active, 3)}, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
