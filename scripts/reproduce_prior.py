"""The object→room prior: the thesis' Tables 2.1 (accuracy) and 2.2 (the room predicted for each object).

Trains ``langnav train prior`` once per seed (normal run folders, one torch thread; finished runs are
reused) and prints:

* Table 2.1 — train / val / test accuracy and balanced accuracy of the best checkpoint (val and test
  houses unseen; val picks the checkpoint), mean [95 % interval over seeds and views] from each run's
  per-view results, beside the thesis' 73.7 / 70.7 / 71.7 %;
* Table 2.2 — for every object category alone (a one-hot input), the most likely room and its
  probability under the first seed's trained prior and under the zero-shot GloVe prior, and how
  often the two agree; objects the houses never place in one of the six rooms are marked.

    python scripts/reproduce_prior.py --seeds 0,1,2,3,4 --runs runs/prior --out docs/tables/prior.md
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import check_out, check_selection, houses_of, icell, interval_json, run_episodes, selection_of, with_balanced  # noqa: E402

THESIS = {"train": 0.737, "val": 0.707, "test": 0.717}


def train(seed: int, runs: Path) -> Path:
    out = runs / f"prior_s{seed}"
    if not (out / "metrics" / "test.episodes.json").exists():
        cmd = [str(Path(sys.executable).parent / "langnav"), "train", "prior", "--out", str(out), "--set", f"train.seed={seed}", "--force"]
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--runs", type=Path, default=Path("runs/prior"))
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    check_out(args.out, [args.runs / f"prior_s{s}" for s in seeds])
    runs = [train(s, args.runs) for s in seeds]
    for s, r in zip(seeds, runs):
        check_selection(f"seed {s} ({r})", selection_of(r), "test")
    lines = [
        f"Object→room prior (view presence vectors of the procedural houses; {len(seeds)} seeds {args.seeds}; %, mean [95 % interval over seeds and views], "
        "langnav.stats.row_interval; best checkpoint by val accuracy, test reported only):", "",
        "| split | n | accuracy | balanced accuracy | thesis (Table 2.1) |", "|---|---|---|---|---|",
    ]
    table = {}
    for split in ("train", "val", "test"):
        rows = {s: with_balanced(run_episodes(r, split), "room") for s, r in zip(seeds, runs)}
        n = len(rows[seeds[0]])
        table[split] = {"n": n, "accuracy": interval_json(rows, "accuracy"), "balanced_accuracy": interval_json(rows, "balanced")}
        lines.append(f"| {split} | {n} | {icell(rows, 'accuracy', 1, 100.0)} | {icell(rows, 'balanced', 1, 100.0)} | {100 * THESIS[split]:.1f} |")

    import torch

    from langnav.tasks.prior.glove import glove_prior
    from langnav.tasks.prior.task import PriorTask

    torch.set_num_threads(1)
    task, model = PriorTask.from_checkpoint(runs[0] / "checkpoints" / "best.pt")
    cats, rooms = task.categories, task.rooms
    with torch.no_grad():
        trained = model(torch.eye(len(cats))).softmax(1).numpy()
    glove = glove_prior(cats, rooms)
    seen = task.splits["train"].x.sum(0) > 0
    lines += ["", "Table 2.2 layout: the room predicted for each object alone (seed 0's trained prior; zero-shot GloVe).", "", "| object | trained prior | GloVe prior |", "|---|---|---|"]
    agree = 0
    for k, c in enumerate(cats):
        t, g = int(trained[k].argmax()), int(glove[k].argmax())
        agree += t == g
        mark = "" if seen[k] else " (never seen in these rooms)"
        lines.append(f"| {c}{mark} | {rooms[t]} ({trained[k, t]:.2f}) | {rooms[g]} ({glove[k, g]:.2f}) |")
    lines += ["", f"The two priors name the same room for {agree} of {len(cats)} objects."]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
        body = {"seeds": seeds, "houses": houses_of(runs), "selection": "val/accuracy", "report": "test", "interval": "seeds × views (langnav.stats.row_interval)", "table_2_1": table, "objects_same_room": int(agree)}
        args.out.with_suffix(".json").write_text(json.dumps(body, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
