"""Referring expressions: cross-entropy against the hinge loss (and both), on sparse and dense scenes.

Tunes each loss on ``val`` with the same budget before comparing them (:data:`GRID`: four
settings each — the cross-entropy's temperature ``loss.scale``; the hinge's margin and its
negatives per scene — every one trained for the default iterations): trains ``langnav train
refexp --loss L`` once per setting and seed (scenes of both kinds; normal run folders, one torch
thread, ``--jobs`` at a time; finished runs are reused), each choosing its checkpoint on ``val``
(refused if a run chose on the reported split); per loss the setting with the best mean ``val``
accuracy over the seeds is the loss' row, read from each run's per-scene results on the unseen
``test`` houses (``both`` runs once, at the defaults). The tuning table (every setting's ``val``
accuracy) is printed too. Prints and writes a markdown table and JSON —
accuracy overall, on sparse (RefCOCO-like, about 3 candidates) and dense (about 15) scenes, on
relational expressions and the others, mean [95 % interval over seeds and scenes]
(:func:`langnav.stats.row_interval`) — then, per subset, the precondition (the better loss' distance
from 100 %, at least 10 points) and the verdict on the seed's direction (hinge > CE) from the paired
interval of the difference; and a plot of test accuracy against the number of candidates.

The reference thesis reports CE 42.4 / 40.2 / 39.9 % on RefCOCO val / testA / testB against
77.48 / 76.58 / 78.94 % it quotes for Yu et al.'s hinge loss, without running the hinge itself.

    python scripts/reproduce_listener.py --seeds 0,1,2,3,4 --runs runs/refexp --out-dir docs/tables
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
from tableutil import check_selection, claim, claim_line, houses_of, icell, interval, interval_json, run_episodes, selection_of  # noqa: E402

from langnav.stats import Precondition  # noqa: E402
from langnav.tasks.refexp.data import KINDS  # noqa: E402

LOSSES = ("ce", "hinge", "both")
COLUMNS = ("accuracy", "accuracy_sparse", "accuracy_dense")
GRID: dict[str, tuple[tuple[str, ...], ...]] = {
    "ce": tuple((f"loss.scale={v}",) for v in (5, 10, 20, 40)),
    "hinge": tuple((f"loss.margin={m}", f"loss.negatives={k}") for k in (1, 4) for m in (0.1, 0.2)),
    "both": ((),),
}
"""Each loss' settings tuned on val, the same number for cross-entropy and hinge (the defaults,
scale 10 and margin 0.1 with one negative, among them); ``both`` at its defaults."""


def tag(setting: tuple[str, ...]) -> str:
    """A setting's part of a run folder's name ("" for the defaults)."""
    return "".join("_" + kv.split(".", 1)[1].replace("=", "") for kv in setting)


def train(loss: str, setting: tuple[str, ...], seed: int, runs: Path) -> Path:
    out = runs / f"{loss}{tag(setting)}_s{seed}"
    if not (out / "metrics" / "test.episodes.json").exists():
        cmd = [str(Path(sys.executable).parent / "langnav"), "train", "refexp", "--loss", loss, "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1",
               *[x for kv in setting for x in ("--set", kv)], "--force"]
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


CEILING_HEADROOM = 0.10
CEILING_HEADROOM_WHY = (
    "the better loss must leave at least 10 points of errors: the seed's gap is 35 points, and where both losses solve more "
    "than 90 % of the scenes a loss that fixes a class of errors has no room to show it (their difference measures a few hard scenes)"
)
"""The precondition of CE vs hinge, and why."""
SEED_DIRECTION = "hinge > CE"
REFERENCE = "CE 42.4 % (thesis, RefCOCO val) vs 77.5 % quoted for Yu et al.'s hinge"
SELECTION, REPORT = "val", "test"


def headroom(rows: dict, subset: set[str] | None) -> Precondition:
    """1 − the better loss' accuracy on ``subset``: the listener's distance from its ceiling."""
    best = max(interval(rows[loss], "accuracy", subset).mean for loss in ("ce", "hinge"))
    return Precondition("distance of the better loss from 100 % accuracy", 1.0 - best, CEILING_HEADROOM, why=CEILING_HEADROOM_WHY)


def relational(run: Path) -> set[str]:
    """Ids of the test scenes whose expression compares the target with other candidates."""
    import re

    from langnav.tasks.refexp.task import RefexpTask

    task, _ = RefexpTask.from_checkpoint(run / "checkpoints" / "best.pt")
    s = task.splits[REPORT]
    return {i for i, e in zip(s.ids, s.expressions) if re.search(RELATIONAL, e)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--runs", type=Path, default=Path("runs/refexp"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(loss, setting, s) for s in seeds for loss in LOSSES for setting in GRID[loss]]
    with ThreadPoolExecutor(args.jobs) as pool:
        trained = dict(zip(jobs, pool.map(lambda j: train(*j, args.runs), jobs)))
    for (loss, setting, s), run in trained.items():
        check_selection(f"{loss}{tag(setting)} seed {s} ({run})", selection_of(run), REPORT)
    val = {(loss, setting): float(np.mean([json.loads((trained[(loss, setting, s)] / "metrics" / f"{SELECTION}.json").read_text())["accuracy"] for s in seeds]))
           for loss in LOSSES for setting in GRID[loss]}
    chosen = {loss: max(GRID[loss], key=lambda st: val[(loss, st)]) for loss in LOSSES}
    runs = {(loss, s): trained[(loss, chosen[loss], s)] for loss in LOSSES for s in seeds}
    rows = {loss: {s: run_episodes(runs[(loss, s)], REPORT) for s in seeds} for loss in LOSSES}
    first = rows[LOSSES[0]][seeds[0]]
    kinds = {kind: {i for i, k in zip(first.ids, first.column("kind")) if k == n} for n, kind in enumerate(KINDS)}
    relational_ids = relational(runs[(LOSSES[0], seeds[0])])
    subsets = {"accuracy": None, "accuracy_sparse": kinds["sparse"], "accuracy_dense": kinds["dense"]}
    n = len(first)
    lines = [
        f"Tuning on {SELECTION} (mean {SELECTION} accuracy % over the seeds; the chosen setting of each loss in bold, the same number of settings for ce and hinge):",
        "", "| loss | setting | " + f"{SELECTION} accuracy |", "|---|---|---|",
        *[f"| {loss} | {' '.join(st) or 'defaults'} | " + (f"**{100 * val[(loss, st)]:.1f}**" if st == chosen[loss] else f"{100 * val[(loss, st)]:.1f}") + " |" for loss in LOSSES for st in GRID[loss]],
        "",
        f"Listener on the unseen test houses ({n} scenes, {len(seeds)} seeds): accuracy %, mean [95 % interval over seeds and scenes] "
        f"(langnav.stats.row_interval); best checkpoint by {SELECTION} accuracy, each loss at its setting chosen on {SELECTION}, reported on {REPORT}.",
        "", "| loss | " + " | ".join(COLUMNS) + " | relational | others |", "|---|" + "---|" * (len(COLUMNS) + 2),
    ]
    table = {}
    others = set(first.ids) - relational_ids
    for loss in LOSSES:
        cols = {c: interval_json(rows[loss], "accuracy", sub) for c, sub in subsets.items()}
        cols["relational"] = interval_json(rows[loss], "accuracy", relational_ids)
        cols["others"] = interval_json(rows[loss], "accuracy", others)
        table[loss] = {**cols, "setting": list(chosen[loss])}
        lines.append(f"| {loss} ({' '.join(chosen[loss]) or 'defaults'}) | " + " | ".join(icell(rows[loss], "accuracy", 1, 100.0, sub) for sub in [*subsets.values(), relational_ids, others]) + " |")
    claims = []
    for label, sub in (("all scenes", None), ("sparse scenes", kinds["sparse"]), ("dense scenes", kinds["dense"]), (f"relational expressions ({len(relational_ids)})", relational_ids)):
        pre = headroom(rows, sub)
        c = claim(f"listener: hinge > CE, {label} (accuracy)", rows["hinge"], rows["ce"], "accuracy", seed_direction=SEED_DIRECTION, reference=REFERENCE, precondition=pre, subset=sub)
        claims.append(c)
        lines += ["", pre.line(), claim_line(c)]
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
    for loss in LOSSES:
        counts: dict[int, list[int]] = {}
        for s in seeds:
            for c, (r, t) in by_count(runs[(loss, s)])[0].items():
                counts.setdefault(c, [0, 0])
                counts[c][0] += r
                counts[c][1] += t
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
    text = "\n".join(lines)
    print(text)
    (args.out_dir / "listener.md").write_text(text + "\n")
    tuning = {loss: [{"setting": list(st), f"{SELECTION}_accuracy": val[(loss, st)], "chosen": st == chosen[loss]} for st in GRID[loss]] for loss in LOSSES}
    body = {"seeds": seeds, "houses": houses_of(trained.values()), "episodes": n, "selection": f"{SELECTION}/accuracy", "report": REPORT, "interval": "seeds × scenes (langnav.stats.row_interval)", "rows": table, "claims": claims,
            "tuning": tuning}
    (args.out_dir / "listener.json").write_text(json.dumps(body, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
