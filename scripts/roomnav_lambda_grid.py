"""RoomNav: the grid over the heads' loss weights (λ) that chose the default, on val_unseen.

Trains the full navigator (every head on) once per (λ_CP, λ_SG) pair: λ_CP weighs ``next_room``
and ``room_sequence``, λ_SG weighs ``current_room`` and ``passed_room``; ``action`` and
``recognizer`` keep λ = 1 (the recognizer's outputs are detached, so its λ only scales its own
steps). Seed 0, the default stages otherwise; finished runs are reused. Prints a markdown table of
val_unseen SR / SPL / SR by difficulty (the split model selection uses; the table of
``reproduce_roomnav.py`` reports the held-out test houses).

    python scripts/roomnav_lambda_grid.py --runs runs/roomnav_grid --out docs/tables/roomnav_lambda_grid.md
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

GRID = ((0.25, 0.25), (0.5, 0.5), (1.0, 1.0), (0.5, 1.0), (1.0, 0.5))


def stages(cp: float, sg: float) -> str:
    w = f"{{next_room: {cp}, room_sequence: {cp}, current_room: {sg}, passed_room: {sg}}}"
    return f"train.stages=[{{name: teacher, iterations: 600, feedback: teacher, loss_weights: {w}}}, {{name: mix, iterations: 600, feedback: mix, teacher_prob: 0.5, loss_weights: {w}}}]"


def run(cp: float, sg: float, runs: Path) -> dict:
    out = runs / f"cp{cp:g}_sg{sg:g}"
    done = out / "metrics" / "val_unseen.json"
    if not done.exists():
        cmd = [str(Path(sys.executable).parent / "langnav"), "train", "roomnav", "--preset", "full", "--out", str(out), "--set", stages(cp, sg), "--set", "train.threads=1", "--force"]
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return json.loads(done.read_text())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, default=Path("runs/roomnav_grid"))
    p.add_argument("--out", type=Path, default=None, help="also write the table here")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from tableutil import check_out

    check_out(args.out, [args.runs / f"cp{cp:g}_sg{sg:g}" for cp, sg in GRID])
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda g: run(g[0], g[1], args.runs), GRID))
    lines = ["| λ_CP | λ_SG | val_unseen SR | SPL | SR_easy | SR_medium | SR_hard |", "|---|---|---|---|---|---|---|"]
    best = max(range(len(GRID)), key=lambda k: results[k]["SR"])
    for k, ((cp, sg), m) in enumerate(zip(GRID, results)):
        mark = "**" if k == best else ""
        lines.append(f"| {cp:g} | {sg:g} | {mark}{m['SR']:.3f}{mark} | {m['SPL']:.3f} | {m['SR_easy']:.3f} | {m['SR_medium']:.3f} | {m['SR_hard']:.3f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
