"""Reproduce the scene-graph ablation of object search (issue 16): no graph, HZG + a plain graph
network, HZG + RTNet (PPO and A2C), RTNet without attention, a co-occurrence-only graph, and 25 /
50 / 75 % of the HZG.

Builds the HZG once (``langnav data hzg``), then trains every row once per seed with
``langnav train objectnav --preset rtnet --set model.hzg=HZG …`` (one torch thread each, ``--jobs``
at a time; a run whose metrics exist is kept), evaluates each best checkpoint (selected on
val_seen) on the unseen ``test`` houses and prints / writes ``scene_graph_table.md`` and ``.json``:
SR, SPL and SPL on episodes whose optimal path is longer than 5 steps, each mean [95 % interval over
seeds and episodes] (:func:`langnav.stats.row_interval`), with the training minutes per run; a run
that chose its checkpoint on ``test`` is refused. Then the precondition — whether the left / right
relations of object pairs in the training houses hold in the unseen ones
(:func:`~langnav.tasks.objectnav.scene_graph.hzg.relation_transfer`) — and the seed's claims (RTNet
> no graph; more graph > less), each judged on the paired interval of the difference.

    python scripts/reproduce_scene_graph.py --seeds 0,1,2,3,4 --runs runs/scene_graph --out-dir docs/tables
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
from tableutil import bin_path, call, check_selection, claim, claim_line, icell, interval, interval_json, run_episodes, selection_of  # noqa: E402

from langnav.stats import Precondition  # noqa: E402
from langnav.tasks.objectnav.search.metrics import LONG_STEPS as LONG  # noqa: E402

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
TRANSFER = 0.70
TRANSFER_WHY = (
    "RTNet's edge decoder and relation head learn directed relations between objects (left, right, front, behind); they help "
    "a search in unseen houses only if the relations of the training houses hold there. Above / below transfers trivially "
    "(fixed heights per category) and gives no direction on one floor, so the left / right relation of the frequent pairs must "
    "agree between training and unseen houses for at least 70 % of them (chance: 50 %)"
)


def build_hzg(runs: Path) -> Path:
    """The HZG of the training houses: kept only when it was built with these settings, for these
    houses and detector, by this code (``langnav data hzg --reuse``), else built again."""
    path = runs / "hzg.json"
    call([bin_path("langnav"), "data", "hzg", "--out", str(path), "--reuse"])
    return path


def train_command(key: str, flags: list[str], seed: int, runs: Path, hzg: Path) -> list[str]:
    """The ``langnav train objectnav`` arguments of one row and seed (after the program name): the
    row's flags on ``--preset rtnet``, the HZG for a row that reads a graph (a row without one is
    refused a ``model.hzg``), one torch thread."""
    preset = [] if "--preset" in flags else ["--preset", "rtnet"]
    graph = [] if "model.graph=none" in flags else ["--set", f"model.hzg={hzg}"]
    out = runs / f"{key}_s{seed}"
    return ["train", "objectnav", *preset, *flags, *graph, "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"]


def train(key: str, flags: list[str], seed: int, runs: Path, hzg: Path) -> Path:
    """Train one row and seed (skipped when its metrics exist); the run folder."""
    out = runs / f"{key}_s{seed}"
    if not (out / "metrics" / "val_unseen.json").exists():
        t0 = time.time()
        call([bin_path("langnav"), *train_command(key, flags, seed, runs, hzg)])
        (out / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return out


def evaluate(run: Path) -> dict:
    """Per-episode val_seen and test results of the run's best checkpoint ({split: EpisodeResults}; cached in the run folder)."""
    path = run / "metrics" / "table_best.json"
    episodes = path.with_suffix(".episodes.json")
    if not episodes.exists():
        call([bin_path("langnav"), "eval", "objectnav", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", SEEN, "--split", UNSEEN, "--metrics", str(path), "--episodes", str(episodes)])
    return {split: run_episodes(run, split, episodes) for split in (SEEN, UNSEEN)}


def transfer() -> dict:
    """Relation-direction transfer between the training and the unseen test houses (random walks of ``langnav data hzg``'s defaults)."""
    from langnav.tasks.objectnav.scene_graph.hzg import HZGConfig, relation_transfer
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    cfg = ObjectNavConfig()
    cfg.model.graph = "none"
    task = ObjectNavTask(cfg)
    task.setup(None)
    return relation_transfer(task, HZGConfig(), split=UNSEEN)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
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
    for (key, s), run in folders.items():
        check_selection(f"{key} seed {s} ({run})", selection_of(run), UNSEEN)
    with ThreadPoolExecutor(args.jobs) as pool:
        done = dict(zip(folders, pool.map(evaluate, folders.values())))
    have = {key: [s for s in seeds if (key, s) in done] for _, key, _ in rows}
    rows = [r for r in rows if have[r[1]]]

    def row(key: str, split: str) -> dict:
        return {s: done[(key, s)][split] for s in have[key]}

    def minutes(key: str) -> list[float]:
        return [float((folders[(key, s)] / "wall_s.txt").read_text()) / 60 for s in have[key] if (folders[(key, s)] / "wall_s.txt").exists()]

    first = next(iter(done.values()))[UNSEEN]
    long_ids = {i for i, n in zip(first.ids, first.column("optimal_steps")) if n > LONG}
    metric = {"SR": ("SR", None), "SPL": ("SPL", None), "SPL_long": ("SPL", long_ids)}
    lines = [
        f"Scene-graph object search on the unseen `{UNSEEN}` houses ({len(first)} episodes, {len(long_ids)} with an optimal path "
        f"longer than {LONG} steps): mean [95 % interval over seeds and episodes] (langnav.stats.row_interval; the last column says which seeds); "
        f"`{SEEN}` = training houses, held-out starts; best checkpoint by val_seen SR. Every row: `--preset rtnet` (the reference's reward, PPO, "
        "400,000 env steps) with one change. Minutes: wall time of one training run, one torch thread, two runs side by side on the 2 cores.",
        "",
        "| model | unseen SR | unseen SPL | unseen SPL (optimal > 5 steps) | train SR | minutes per run | seeds |",
        "|---|---|---|---|---|---|---|",
    ]
    table = {}
    for label, key, _ in rows:
        cells = [icell(row(key, sp), metric[m][0], subset=metric[m][1]) for sp, m in COLUMNS]
        mins = minutes(key)
        lines.append(f"| {label} | " + " | ".join(cells) + (f" | {np.mean(mins):.1f} | " if mins else " | — | ") + ",".join(str(s) for s in have[key]) + " |")
        table[key] = {f"{sp}/{m}": interval_json(row(key, sp), metric[m][0], metric[m][1]) for sp, m in COLUMNS}
        table[key]["minutes"] = float(np.mean(mins)) if mins else None
        table[key]["seeds"] = have[key]

    keys = {key for _, key, _ in rows}
    moved = transfer()
    pre = Precondition("left / right relation agreement of frequent object pairs, training vs unseen houses", moved["left_right_agreement"], TRANSFER, why=TRANSFER_WHY)
    lines += [
        "", "Precondition:", "",
        f"- {pre.line()} ({moved['left_right_pairs']} pairs seen >= {moved['min_count']} times in both; correlation {moved['left_right_correlation']:.2f}; "
        f"above / below: {moved['above_below_agreement']:.2f} of {moved['above_below_pairs']} pairs, correlation {moved['above_below_correlation']:.2f})",
        "", "Claims (paired over the seeds both rows have and the episodes):", "",
    ]
    claims = []
    for name, a, b, reference in (
        ("Scene graph: HZG + RTNet > no graph (unseen SR)", "rtnet", "none", "RTNet +23.4 % SR over its no-graph baseline (AI2-THOR)"),
        ("Scene graph: more graph (the whole HZG) > less graph (25 %) (unseen SR)", "rtnet", "hzg25", "SR grows with the share of the HZG"),
    ):
        if {a, b} <= keys:
            c = claim(name, row(a, UNSEEN), row(b, UNSEEN), "SR", seed_direction="A > B", reference=reference, precondition=pre)
            claims.append(c)
            lines.append(f"- {claim_line(c)}")
    # Where the relations do hold: the same comparison in the training houses (val_seen, held-out
    # starts) the HZG was built from — an explanation of the unseen verdict, not a claim.
    seen = None
    if {"rtnet", "none"} <= keys:
        seen = claim("HZG + RTNet > no graph in the training houses (val_seen SR)", row("rtnet", SEEN), row("none", SEEN), "SR", seed_direction="A > B")
        lines += ["", "In the training houses, whose relations the HZG holds (not a claim: the split chose the checkpoints):", "", f"- {claim_line(seen)}"]
    text = "\n".join(lines)
    print(text)
    (args.out_dir / "scene_graph_table.md").write_text(text + "\n")
    body = {
        "seeds": seeds, "episodes": len(first), "selection": f"{SEEN}/SR", "report": UNSEEN, "interval": "seeds × episodes (langnav.stats.row_interval)",
        "rows": table, "relation_transfer": moved, "claims": claims, "training_houses": seen,
    }
    (args.out_dir / "scene_graph_table.json").write_text(json.dumps(body, indent=2) + "\n")

    fr = [k for k in ("hzg25", "hzg50", "hzg75", "rtnet") if k in keys]
    if len(fr) > 1:
        on = [s for s in seeds if all(s in have[k] for k in fr)]
        sr = [interval({s: done[(k, s)][UNSEEN] for s in on}, "SR").mean for k in fr]
        slope = np.polyfit([{"hzg25": 0.25, "hzg50": 0.5, "hzg75": 0.75, "rtnet": 1.0}[k] for k in fr], sr, 1)[0]
        print(f"  SR against the share of the graph (seeds {on}): {' / '.join(f'{k} {v:.3f}' for k, v in zip(fr, sr))}; slope {slope:+.3f} per unit of graph")
    budget = [m for key in keys for m in minutes(key)]
    if budget:
        print(f"  default run (rtnet) minutes: {np.mean(minutes('rtnet')) if 'rtnet' in keys and minutes('rtnet') else float('nan'):.1f} (target <= 20); longest row {max(budget):.1f}")
    print(f"wrote {args.out_dir / 'scene_graph_table.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
