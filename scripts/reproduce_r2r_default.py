"""The README's main job: ``langnav train r2r`` on the procedural houses, its figures under the
experiment protocol.

Trains the default follower once per seed (``langnav train r2r --out RUNS/seed<k> --set
train.seed=k --set train.threads=1``; a finished run is reused), refuses a run that chose its
checkpoint on the reported split, and writes ``r2r_default.md`` / ``.json``: every R2R metric of
val_seen, val_unseen (which chooses the checkpoint) and the unseen ``test`` houses (reported only),
the SR and SPL cells with their 95 % interval over seeds and episodes
(:func:`langnav.stats.row_interval`; with one seed, over the episodes only), and the wall minutes.

    python scripts/reproduce_r2r_default.py --seeds 0 --runs runs/r2r_default --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, check_selection, icell, interval_json, run_episodes, selection_of  # noqa: E402

SPLITS = ("val_seen", "val_unseen", "test")
REPORT = "test"
KEYS = ("NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS")


def train(seed: int, runs: Path) -> Path:
    """One default run (skipped when its test results exist); its folder."""
    out = runs / f"seed{seed}"
    if not (out / "metrics" / f"{REPORT}.episodes.json").exists():
        t0 = time.time()
        call([bin_path("langnav"), "train", "r2r", "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"])
        (out / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0")
    p.add_argument("--runs", type=Path, default=Path("runs/r2r_default"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    runs = {s: train(s, args.runs) for s in seeds}
    for s, run in runs.items():
        check_selection(f"seed {s} ({run})", selection_of(run), REPORT)
    rows = {split: {s: run_episodes(run, split) for s, run in runs.items()} for split in SPLITS}
    minutes = [float((r / "wall_s.txt").read_text()) / 60 for r in runs.values() if (r / "wall_s.txt").exists()]
    n = len(rows[REPORT][seeds[0]])
    lines = [
        f"`langnav train r2r` (the default follower) on the procedural houses, {len(seeds)} seed(s) {args.seeds}, {n} episodes per split: "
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
        label = f"**{split}** (reported)" if split == REPORT else f"{split} (chooses)" if split == "val_unseen" else split
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        table[split] = {k: interval_json(rows[split], k) for k in KEYS}
    text = "\n".join(lines)
    print(text)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "r2r_default.md").write_text(text + "\n")
    body = {"seeds": seeds, "episodes": n, "selection": "val_unseen/SR", "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)", "rows": table, "minutes": minutes}
    (args.out_dir / "r2r_default.json").write_text(json.dumps(body, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
