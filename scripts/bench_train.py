"""Training throughput against the bare model: is the environment / batching overhead small?

Prints ``train_episodes_per_s`` (the real training step: batched env rollout with teacher
forcing, losses, backward, optimiser step), ``bare_episodes_per_s`` (the same model's forward and
backward on random tensors of exactly the shapes that rollout produced, measured in the same run)
and their ratio ``ratio`` (target ≥ 0.75).

    python scripts/bench_train.py [--iterations 30] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from benchutil import report  # noqa: E402  (scripts/ is on sys.path when run as a script)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)

    from langnav.env import CANDIDATE_DIM
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask
    from langnav.training.config import StageConfig

    cfg = R2RFollowerConfig()
    cfg.train.batch_size = args.batch_size
    task = R2RFollowerTask(cfg)
    task.setup(None)
    model = task.build_model()
    optim = torch.optim.Adam(model.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    stage = StageConfig(feedback="teacher")
    shapes: list[tuple[int, int, int]] = []  # (batch, tokens, steps)

    original = task.rollout

    def recording_rollout(model, data, index, **kw):
        total, decisions, env = original(model, data, index, **kw)
        shapes.append((len(index), int(data.lengths[index].max()), int(env.steps.max())))
        return total, decisions, env

    task.rollout = recording_rollout
    for _ in range(3):  # warm-up
        loss, _ = task.loss(model, stage, rng)
        loss.backward()
    shapes.clear()
    t0 = time.perf_counter()
    for _ in range(args.iterations):
        loss, _ = task.loss(model, stage, rng)
        optim.zero_grad()
        loss.backward()
        optim.step()
    train_s = time.perf_counter() - t0
    episodes = sum(b for b, _, _ in shapes)

    k = task.world.max_degree
    d = task.features.shape[2]
    vocab = len(task.tokenizer)
    gen = torch.Generator().manual_seed(0)

    def bare(b: int, length: int, steps: int) -> None:
        tokens = torch.randint(4, vocab, (b, length), generator=gen)
        lengths = torch.full((b,), length)
        ctx, mask, state = model.encode(tokens, lengths)
        prev = model.start_action(b)
        total = torch.zeros(())
        rows = torch.arange(b)
        for _ in range(steps):
            pano = torch.randn(b, 36, d, generator=gen)
            angles = torch.randn(b, 36, 4, generator=gen)
            cand = torch.randn(b, k, d + CANDIDATE_DIM + int(model.config.visited_flag), generator=gen)
            amask = torch.ones(b, k + 1, dtype=torch.bool)
            target = torch.randint(0, k + 1, (b,), generator=gen)
            out = model.step(ctx, mask, state, prev, pano, angles, cand, amask)
            state = out.hidden
            total = total + torch.nn.functional.cross_entropy(out.logits, target, reduction="sum")
            prev = out.extras["options"][rows, target]
        optim.zero_grad()
        (total / (b * steps)).backward()
        optim.step()

    bare(*shapes[0])
    t1 = time.perf_counter()
    for shape in shapes:
        bare(*shape)
    bare_s = time.perf_counter() - t1
    out = {
        "batch_size": args.batch_size,
        "iterations": args.iterations,
        "mean_steps": float(np.mean([s for _, _, s in shapes])),
        "train_episodes_per_s": episodes / train_s,
        "bare_episodes_per_s": episodes / bare_s,
        "ratio": (episodes / train_s) / (episodes / bare_s),
        "torch_threads": torch.get_num_threads(),
    }
    report(out, args.json, indent=None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
