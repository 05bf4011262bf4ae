"""Reproduce the scene-graph ablation of object search (issue 16): no graph, HZG + a plain graph
network, HZG + RTNet (PPO and A2C), RTNet without attention, a co-occurrence-only graph, and 25 /
50 / 75 % of the HZG.

Builds the HZG once (``langnav data hzg``), then trains every row once per seed with
``langnav train objectnav --preset rtnet --set model.hzg=HZG …`` (one torch thread each, ``--jobs``
at a time; a run whose metrics exist is kept), evaluates each best checkpoint (selected on
val_seen) on the unseen ``test`` houses and prints / writes ``scene_graph_table.md`` and ``.json``:
SR, SPL and SPL on episodes whose optimal path is longer than 5 steps, each mean [95 % bootstrap
CI] over seeds, with the training minutes per run. Then checks the issue's targets.

    python scripts/reproduce_scene_graph.py --seeds 0,1,2 --runs runs/scene_graph --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, cell, ci  # noqa: E402

ROWS = (
    ("Object search, no graph", "none", ["--set", "model.graph=none"]),
    ("+ HZG, plain graph network (GCN)", "gcn", ["--set", "model.graph=gcn"]),
    ("+ HZG + RTNet", "rtnet", []),
    ("+ HZG + RTNet, A2C", "rtnet_a2c", ["--preset", "rtnet_a2c"]),
    ("RTNet without attention", "rtnet_noattn", ["--set", "model.attention=false"]),
    ("RTNet, co-occurrence-only graph", "cooccurrence", ["--set", "model.graph_source=cooccurrence"]),
    ("RTNet, 25 % of the HZG", "hzg25", ["--set", "model.hzg_fraction=0.25"]),
    ("RTNet, 50 % of the HZG", "hzg50", ["--set", "model.hzg_fraction=0.5"]),
    ("RTNet, 75 % of the HZG", "hzg75", ["--set", "model.hzg_fraction=0.75"]),
)
"""Rows: label, run key, flags beyond ``--preset rtnet``."""
SEEN, UNSEEN = "val_seen", "test"
COLUMNS = ((UNSEEN, "SR"), (UNSEEN, "SPL"), (UNSEEN, "SPL_long"), (SEEN, "SR"))


def build_hzg(runs: Path) -> Path:
    """The HZG of the training houses: kept only when it was built with these settings, for these
    houses and detector, by this code (``langnav data hzg --reuse``), else built again."""
    path = runs / "hzg.json"
    call([bin_path("langnav"), "data", "hzg", "--out", str(path), "--reuse"])
    return path


def train(key: str, flags: list[str], seed: int, runs: Path, hzg: Path) -> Path:
    """Train one row and seed (skipped when its metrics exist); the run folder."""
    out = runs / f"{key}_s{seed}"
    if not (out / "metrics" / "val_unseen.json").exists():
        preset = [] if "--preset" in flags else ["--preset", "rtnet"]
        t0 = time.time()
        call([bin_path("langnav"), "train", "objectnav", *preset, *flags, "--set", f"model.hzg={hzg}", "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"])
        (out / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return out


def evaluate(run: Path) -> dict[str, dict[str, float]]:
    """val_seen and test metrics of the run's best checkpoint (cached in the run folder)."""
    path = run / "metrics" / "table_best.json"
    if not path.exists():
        call([bin_path("langnav"), "eval", "objectnav", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", SEEN, "--split", UNSEEN, "--metrics", str(path)])
    return json.loads(path.read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--runs", type=Path, default=Path("runs/scene_graph"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (each one torch thread)")
    p.add_argument("--rows", default="", help="comma-separated row keys to run (default: all)")
    p.add_argument("--report", action="store_true", help="train nothing: the table of the finished runs (each row over the seeds it has)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    rows = [r for r in ROWS if not args.rows or r[1] in args.rows.split(",")]
    args.runs.mkdir(parents=True, exist_ok=True)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    hzg = None if args.report else build_hzg(args.runs)

    jobs = [(key, flags, seed) for seed in seeds for _, key, flags in rows]
    if args.report:  # no training: every row over the seeds whose runs are finished
        jobs = [(k, f, s) for k, f, s in jobs if (args.runs / f"{k}_s{s}" / "checkpoints" / "best.pt").exists() and (args.runs / f"{k}_s{s}" / "metrics" / "val_unseen.json").exists()]
        folders = {(k, s): args.runs / f"{k}_s{s}" for k, _, s in jobs}
    else:
        with ThreadPoolExecutor(args.jobs) as pool:
            folders = dict(zip([(k, s) for k, _, s in jobs], pool.map(lambda j: train(j[0], j[1], j[2], args.runs, hzg), jobs)))
    with ThreadPoolExecutor(args.jobs) as pool:
        metrics = dict(zip(folders, pool.map(evaluate, folders.values())))
    have = {key: [s for s in seeds if (key, s) in metrics] for _, key, _ in rows}
    rows = [r for r in rows if have[r[1]]]

    def vals(key: str, split: str, m: str) -> list[float]:
        return [float(metrics[(key, s)][split][m]) for s in have[key]]

    def minutes(key: str) -> list[float]:
        return [float((folders[(key, s)] / "wall_s.txt").read_text()) / 60 for s in have[key] if (folders[(key, s)] / "wall_s.txt").exists()]

    first = metrics[next(iter(metrics))]
    lines = [
        f"Scene-graph object search on the unseen `{UNSEEN}` houses ({first[UNSEEN]['n']} episodes, {first[UNSEEN]['n_long']} with an optimal path "
        f"longer than 5 steps): mean [95 % bootstrap CI] over seeds (the last column says which); `{SEEN}` = training houses, held-out starts; best "
        "checkpoint by val_seen SR. Every row: `--preset rtnet` (the reference's reward, PPO, 400,000 env steps) with one change. Minutes: "
        "wall time of one training run, one torch thread, two runs side by side on the 2 cores.",
        "",
        "| model | unseen SR | unseen SPL | unseen SPL (optimal > 5 steps) | train SR | minutes per run | seeds |",
        "|---|---|---|---|---|---|---|",
    ]
    table = {}
    for label, key, _ in rows:
        cells = [cell(vals(key, sp, m), single=True) for sp, m in COLUMNS]
        mins = minutes(key)
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {np.mean(mins):.1f} | " if mins else f"| {label} | " + " | ".join(cells) + " | — | ")
        lines[-1] += ",".join(str(s) for s in have[key]) + " |"
        table[key] = {f"{sp}/{m}": dict(zip(("mean", "low", "high"), ci(vals(key, sp, m)))) for sp, m in COLUMNS}
        table[key]["minutes"] = float(np.mean(mins)) if mins else None
        table[key]["seeds"] = have[key]
    text = "\n".join(lines)
    print(text)
    (args.out_dir / "scene_graph_table.md").write_text(text + "\n")
    (args.out_dir / "scene_graph_table.json").write_text(json.dumps({"seeds": seeds, "rows": table}, indent=2) + "\n")

    keys = {key for _, key, _ in rows}

    def common(*ks: str) -> list[int]:
        """The seeds every one of these rows has (comparisons are made on them only)."""
        return [s for s in seeds if all((k, s) in metrics for k in ks)]

    def mean_on(key: str, on: list[int]) -> float:
        return float(np.mean([metrics[(key, s)][UNSEEN]["SR"] for s in on]))

    print("\nTargets (each comparison on the seeds both rows have):")
    if {"rtnet", "none"} <= keys:
        on = common("rtnet", "none")
        a, b = mean_on("rtnet", on), mean_on("none", on)
        print(f"  HZG + RTNet beats no graph on unseen SR (seeds {on}): {a:.3f} vs {b:.3f} ({a - b:+.3f}) -> {'holds' if a > b else 'does not hold'}")
    fr = [k for k in ("hzg25", "hzg50", "hzg75", "rtnet") if k in keys]
    if len(fr) > 1:
        on = common(*fr)
        sr = [mean_on(k, on) for k in fr]
        slope = np.polyfit([{"hzg25": 0.25, "hzg50": 0.5, "hzg75": 0.75, "rtnet": 1.0}[k] for k in fr], sr, 1)[0]
        worse = [f"{fr[i + 1]} < {fr[i]}" for i in range(len(fr) - 1) if sr[i + 1] < sr[i]]
        print(f"  more graph is not worse (seeds {on}): SR {' / '.join(f'{k} {v:.3f}' for k, v in zip(fr, sr))}; slope {slope:+.3f} per unit of graph "
              f"-> {'holds' if slope >= 0 else 'does not hold'}{' (but ' + ', '.join(worse) + ')' if worse and slope >= 0 else ''}")
    budget = [m for key in keys for m in minutes(key)]
    if budget:
        print(f"  default run (rtnet) minutes: {np.mean(minutes('rtnet')) if 'rtnet' in keys and minutes('rtnet') else float('nan'):.1f} (target <= 20); longest row {max(budget):.1f}")
    print(f"wrote {args.out_dir / 'scene_graph_table.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
