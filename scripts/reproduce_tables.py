"""Reproduce the thesis' navigation tables (ch. 3) with langnav's trainer, on either world.

Tables (each variant trained with several seeds; mean ± std of val_seen / val_unseen metrics):

* ``3.1`` teacher vs student forcing;
* ``3.2`` word embeddings: learned, GloVe (fixed / fine-tuned), word2vec (fixed / fine-tuned);
* ``3.3`` previous-action embedding size 32 / 200 / 500 / 800.

    python scripts/reproduce_tables.py --table 3.1 --seeds 3 --iterations 1500 --out docs/tables/table_3_1_procedural.md
    python scripts/reproduce_tables.py --table 3.3 --world real --connectivity ../shared/data/connectivity \\
        --r2r-dir ../shared/data/r2r --seeds 1 --iterations 3000 --out docs/tables/table_3_3_real.md

Every run is a normal run folder under ``--runs`` (config, log, checkpoints, metrics).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

KEYS = ("NE", "SR", "SPL", "nDTW")


def variants(table: str, iterations: int) -> dict[str, dict]:
    """Config overrides of each row of a table."""
    teacher = [{"name": "teacher", "iterations": iterations, "feedback": "teacher"}]
    student = [{"name": "student", "iterations": iterations, "feedback": "student"}]
    mixed = [
        {"name": "teacher", "iterations": iterations // 2, "feedback": "teacher"},
        {"name": "student", "iterations": iterations - iterations // 2, "feedback": "student"},
    ]
    if table == "3.1":
        return {
            "teacher forcing": {"train.stages": teacher},
            "student forcing": {"train.stages": student},
            "teacher → student": {"train.stages": mixed},
        }
    if table == "3.2":
        return {
            "learned": {"train.stages": mixed, "text.embeddings": "learned"},
            "GloVe, fixed": {"train.stages": mixed, "text.embeddings": "glove", "text.freeze_embeddings": True},
            "GloVe, fine-tuned": {"train.stages": mixed, "text.embeddings": "glove", "text.freeze_embeddings": False},
            "word2vec, fixed": {"train.stages": mixed, "text.embeddings": "word2vec", "text.freeze_embeddings": True},
            "word2vec, fine-tuned": {"train.stages": mixed, "text.embeddings": "word2vec", "text.freeze_embeddings": False},
        }
    if table == "3.3":
        return {f"previous action {d}": {"train.stages": mixed, "model.prev_action_dim": d} for d in (32, 200, 500, 800)}
    raise SystemExit(f"unknown table {table!r} (3.1, 3.2, 3.3)")


def run_one(overrides: dict, seed: int, run_dir: Path, args: argparse.Namespace) -> dict[str, dict]:
    """Train one variant with one seed (or reuse a finished run folder); returns its metrics."""
    from langnav.config import apply_overrides
    from langnav.tasks.r2r.follower_task import R2RFollowerConfig, R2RFollowerTask
    from langnav.training import Trainer

    done = run_dir / "metrics" / "val_unseen.json"
    if done.exists() and not args.force:
        return {s: json.loads((run_dir / "metrics" / f"{s}.json").read_text()) for s in ("val_seen", "val_unseen")}
    cfg = R2RFollowerConfig()
    base = {"train.seed": seed, "train.eval_every": max(1, args.iterations // 2), "train.checkpoint_every": args.iterations}
    if args.world == "real":
        base.update({"data.world": "real", "data.connectivity": args.connectivity, "data.r2r_dir": args.r2r_dir})
    apply_overrides(cfg, {**base, **overrides}, source="reproduce_tables")
    return Trainer(R2RFollowerTask(cfg), run_dir, command=sys.argv).fit()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", required=True, choices=("3.1", "3.2", "3.3"))
    parser.add_argument("--world", default="procedural", choices=("procedural", "real"))
    parser.add_argument("--connectivity")
    parser.add_argument("--r2r-dir")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=1500)
    parser.add_argument("--runs", type=Path, default=Path("runs/tables"))
    parser.add_argument("--out", type=Path, required=True, help="markdown table to write")
    parser.add_argument("--force", action="store_true", help="retrain even when a run folder has metrics")
    args = parser.parse_args(argv)
    if args.world == "real" and not (args.connectivity and args.r2r_dir):
        parser.error("--world real needs --connectivity and --r2r-dir")

    rows = []
    t0 = time.time()
    for name, overrides in variants(args.table, args.iterations).items():
        per_seed = []
        for seed in range(args.seeds):
            slug = name.replace(" ", "_").replace(",", "").replace("→", "to")
            run_dir = args.runs / f"table_{args.table}_{args.world}" / f"{slug}_seed{seed}"
            per_seed.append(run_one(overrides, seed, run_dir, args))
        rows.append((name, per_seed))
    header = "| variant | seeds | " + " | ".join(f"{s} {k}" for s in ("val_seen", "val_unseen") for k in KEYS) + " |"
    lines = [
        f"Table {args.table} on the {args.world} world ({args.iterations} iterations per run, {args.seeds} seeds; "
        "NE in m, SR / SPL / nDTW in %; mean ± std over seeds)",
        "",
        header,
        "|" + "---|" * (2 + 2 * len(KEYS)),
    ]
    for name, per_seed in rows:
        cells = []
        for split in ("val_seen", "val_unseen"):
            for k in KEYS:
                vals = np.array([m[split][k] for m in per_seed], dtype=float) * (1 if k == "NE" else 100)
                cells.append(f"{vals.mean():.2f} ± {vals.std():.2f}" if k == "NE" else f"{vals.mean():.1f} ± {vals.std():.1f}")
        lines.append(f"| {name} | {len(per_seed)} | " + " | ".join(cells) + " |")
    lines += ["", f"Command: `python {' '.join(sys.argv)}` ({(time.time() - t0) / 60:.1f} min)"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
