"""Referring expressions: cross-entropy against the hinge loss (and both), on sparse and dense scenes.

Trains ``langnav train refexp --loss L`` once per loss and seed (scenes of both kinds; normal run
folders, one torch thread, ``--jobs`` at a time; finished runs are reused) and evaluates each best
checkpoint (chosen on val) on the unseen ``test`` houses. Prints and writes a markdown table —
accuracy overall, on sparse (RefCOCO-like, about 3 candidates) and on dense (about 15) scenes,
mean [95 % bootstrap CI] over seeds — the CE − hinge gap per kind with its CI (over seeds), and
a plot of test accuracy against the number of candidates, one line per loss.

The reference thesis reports CE 42.4 / 40.2 / 39.9 % on RefCOCO val / testA / testB against
77.48 / 76.58 / 78.94 % it quotes for Yu et al.'s hinge loss, without running the hinge itself.

    python scripts/reproduce_listener.py --seeds 0,1,2 --runs runs/refexp --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import cell as _cell  # noqa: E402
from tableutil import ci  # noqa: E402


def cell(values) -> str:
    """Percent, one decimal."""
    return _cell(values, 1, 100.0)


LOSSES = ("ce", "hinge", "both")
COLUMNS = ("accuracy", "accuracy_sparse", "accuracy_dense")


def train(loss: str, seed: int, runs: Path) -> Path:
    out = runs / f"{loss}_s{seed}"
    if not (out / "metrics" / "test.json").exists():
        cmd = [str(Path(sys.executable).parent / "langnav"), "train", "refexp", "--loss", loss, "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"]
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return out


RELATIONAL = r"\b(left|right|next|nearest|closest|farthest|furthest|from the|of the two|larger|smaller|bigger)\b"
"""Words of the expressions that compare the target with other candidates (position, distance, size)."""


def by_count(run: Path) -> tuple[dict[int, tuple[int, int]], tuple[float, float, int]]:
    """(right, total) of test scenes per candidate count, and the accuracy on relational /
    comparative expressions, on the others, and how many are relational (best checkpoint)."""
    import re

    import torch

    from langnav.tasks.refexp.task import RefexpTask

    torch.set_num_threads(1)
    task, model = RefexpTask.from_checkpoint(run / "checkpoints" / "best.pt")
    s = task.splits["test"]
    right = task.predict(model, "test") == s.target
    rel = np.array([bool(re.search(RELATIONAL, e)) for e in s.expressions])
    counts = {int(c): (int(right[s.count == c].sum()), int((s.count == c).sum())) for c in np.unique(s.count)}
    return counts, (float(right[rel].mean()), float(right[~rel].mean()), int(rel.sum()))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--runs", type=Path, default=Path("runs/refexp"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(loss, s) for s in seeds for loss in LOSSES]
    with ThreadPoolExecutor(args.jobs) as pool:
        runs = dict(zip(jobs, pool.map(lambda j: train(j[0], j[1], args.runs), jobs)))
    metrics = {j: json.loads((r / "metrics" / "test.json").read_text()) for j, r in runs.items()}
    n = metrics[jobs[0]]["n"]
    lines = [f"Listener on the unseen test houses ({n} scenes): accuracy %, mean [95 % bootstrap CI] over seeds {args.seeds}; best checkpoint by val accuracy.", "", "| loss | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    table = {}
    for loss in LOSSES:
        vals = {c: [metrics[(loss, s)][c] for s in seeds] for c in COLUMNS}
        table[loss] = {c: dict(zip(("mean", "low", "high"), ci(v))) for c, v in vals.items()}
        lines.append(f"| {loss} | " + " | ".join(cell(vals[c]) for c in COLUMNS) + " |")
    lines += ["", "CE − hinge (points; per-seed differences, mean [95 % CI]):", ""]
    gaps = {}
    for c in COLUMNS:
        d = [metrics[("ce", s)][c] - metrics[("hinge", s)][c] for s in seeds]
        gaps[c] = dict(zip(("mean", "low", "high"), ci(d)))
        lines.append(f"- {c}: {cell(d)}")
    best = {kind: max(LOSSES, key=lambda loss: table[loss][f"accuracy_{kind}"]["mean"]) for kind in ("sparse", "dense")}
    lines += [
        "",
        f"Targets: the better loss on sparse scenes ({best['sparse']}) {100 * table[best['sparse']]['accuracy_sparse']['mean']:.1f} % (target >= 90), "
        f"on dense ({best['dense']}) {100 * table[best['dense']]['accuracy_dense']['mean']:.1f} % (target >= 80).",
    ]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    relational = []
    for loss in LOSSES:
        counts: dict[int, list[int]] = {}
        split = []
        for s in seeds:
            per_count, rel = by_count(runs[(loss, s)])
            split.append(rel)
            for c, (r, t) in per_count.items():
                counts.setdefault(c, [0, 0])
                counts[c][0] += r
                counts[c][1] += t
        relational.append(f"{loss}: relational {cell([r[0] for r in split])}, others {cell([r[1] for r in split])}")
        xs = sorted(c for c in counts if counts[c][1] >= 20)
        ax.plot(xs, [counts[c][0] / counts[c][1] for c in xs], marker="o", label=loss)
    ax.set_xlabel("candidates in the scene")
    ax.set_ylabel("test accuracy (all seeds pooled)")
    ax.set_title("Listener accuracy against the number of candidates")
    ax.legend()
    fig.tight_layout()
    plot = args.out_dir / "listener_by_candidates.png"
    fig.savefig(plot, dpi=100)
    plt.close(fig)
    lines += ["", f"Accuracy against candidate count (counts with >= 20 scenes): {plot}"]
    lines += ["", f"Expressions that compare the target with other candidates ({split[0][2]} of {n}: left / right, nearest, larger, ...) against the others (%, mean [95 % CI]):", ""]
    lines += [f"- {r}" for r in relational]
    text = "\n".join(lines)
    print(text)
    (args.out_dir / "listener.md").write_text(text + "\n")
    (args.out_dir / "listener.json").write_text(json.dumps({"seeds": seeds, "rows": table, "ce_minus_hinge": gaps}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
