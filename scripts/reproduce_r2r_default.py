"""The README's main job: ``langnav train r2r`` on the procedural houses (or a preset on real R2R),
its figures under the experiment protocol.

Trains the follower once per seed (``langnav train r2r [--preset P] --out RUNS/seed<k> --set
train.seed=k --set train.threads=1``; a finished run is reused), refuses a run that chose its
checkpoint on the reported split, and writes ``<name>.md`` / ``.json``: every R2R metric of
val_seen, val_unseen (which chooses the checkpoint) and ``test`` (the unseen test houses, or real
R2R's report buildings: reported only), the SR and SPL cells with their 95 % interval over seeds and
episodes (:func:`langnav.stats.row_interval`; with one seed, over the episodes only), and the wall
minutes; then the evaluations during training (val_seen and val_unseen SR / SPL at each evaluation
of ``eval.csv``, the mean over the seeds that reached it).

    python scripts/reproduce_r2r_default.py --seeds 0 --runs runs/r2r_default --out-dir docs/tables
    python scripts/reproduce_r2r_default.py --seeds 0 --preset fast --connectivity ../shared/data/connectivity \
        --r2r-dir ../shared/data/r2r --runs runs/r2r_real_fast --name r2r_real_fast --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, check_selection, eval_rows, icell, interval_json, run_episodes, selection_of  # noqa: E402

SPLITS = ("val_seen", "val_unseen", "test")
REPORT = "test"
KEYS = ("NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS")


def train(seed: int, runs: Path, extra: list[str]) -> Path:
    """One run (skipped when its test results exist); its folder."""
    out = runs / f"seed{seed}"
    if not (out / "metrics" / f"{REPORT}.episodes.json").exists():
        t0 = time.time()
        call([bin_path("langnav"), "train", "r2r", *extra, "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"])
        (out / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return out


CURVE = ("val_seen/SR", "val_seen/SPL", "val_unseen/SR", "val_unseen/SPL")


def evaluations(runs: dict[int, Path]) -> list[dict]:
    """The evaluations during training: per iteration, its stage, the mean of each :data:`CURVE`
    column over the seeds whose ``eval.csv`` has that iteration, and how many seeds did."""
    by_iter: dict[int, list[dict]] = {}
    for run in runs.values():
        for rec in eval_rows(run):
            by_iter.setdefault(int(rec["iteration"]), []).append(rec)
    return [
        {"iteration": it, "stage": recs[0]["stage"], **{k: sum(float(r[k]) for r in recs) / len(recs) for k in CURVE}, "seeds": len(recs)}
        for it, recs in sorted(by_iter.items())
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0")
    p.add_argument("--runs", type=Path, default=Path("runs/r2r_default"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--preset", help="a follower preset (e.g. fast)")
    p.add_argument("--connectivity", help="real R2R: the connectivity folder")
    p.add_argument("--r2r-dir", help="real R2R: the folder of R2R_train.json / R2R_val_seen.json")
    p.add_argument("--name", default="r2r_default", help="file name of the table in --out-dir")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    extra = (["--preset", args.preset] if args.preset else []) + (["--connectivity", args.connectivity, "--r2r-dir", args.r2r_dir] if args.connectivity else [])
    runs = {s: train(s, args.runs, extra) for s in seeds}
    for s, run in runs.items():
        check_selection(f"seed {s} ({run})", selection_of(run), REPORT)
    rows = {split: {s: run_episodes(run, split) for s, run in runs.items()} for split in SPLITS}
    minutes = [float((r / "wall_s.txt").read_text()) / 60 for r in runs.values() if (r / "wall_s.txt").exists()]
    n = len(rows[REPORT][seeds[0]])
    sizes = {split: len(rows[split][seeds[0]]) for split in SPLITS}
    lines = [
        f"`langnav train r2r{' --preset ' + args.preset if args.preset else ''}` on {'real R2R (geometry only)' if args.connectivity else 'the procedural houses'}, "
        f"{len(seeds)} seed(s) {args.seeds}, {n} {REPORT} episodes: "
        f"mean [95 % interval over seeds and episodes] (langnav.stats.row_interval{'; one seed: over the episodes only' if len(seeds) == 1 else ''}); "
        f"best checkpoint by val_unseen SR, `{REPORT}` evaluated once at the end and reported. NE, TL in m; the rest in %."
        + (f" Minutes per run (one torch thread): {sum(minutes) / len(minutes):.1f}." if minutes else ""),
        "",
        "| split | " + " | ".join(KEYS) + " |",
        "|---|" + "---|" * len(KEYS),
    ]
    table = {}
    for split in SPLITS:
        cells = [icell(rows[split], k, 1, 100.0) if k in ("SR", "SPL") else f"{interval_json(rows[split], k)['mean'] * (1 if k in ('NE', 'TL') else 100):.{2 if k in ('NE', 'TL') else 1}f}" for k in KEYS]
        label = (f"**{split}** (reported)" if split == REPORT else f"{split} (chooses)" if split == "val_unseen" else split) + f", {sizes[split]}"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        table[split] = {k: interval_json(rows[split], k) for k in KEYS}
    curve = evaluations(runs)
    lines += [
        "", "Evaluations during training (SR / SPL in %, the mean over the seeds that reached the iteration; val_unseen chooses the checkpoint):", "",
        "| iteration | stage | val_seen SR | val_seen SPL | val_unseen SR | val_unseen SPL | seeds |", "|---|---|---|---|---|---|---|",
    ]
    lines += [f"| {r['iteration']:,} | {r['stage']} | " + " | ".join(f"{100 * r[k]:.1f}" for k in CURVE) + f" | {r['seeds']} |" for r in curve]
    text = "\n".join(lines)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / f"{args.name}.md").write_text(text + "\n")
    body = {"seeds": seeds, "episodes": n, "selection": "val_unseen/SR", "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)", "rows": table, "minutes": minutes, "evaluations": curve}
    (args.out_dir / f"{args.name}.json").write_text(json.dumps(body, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
