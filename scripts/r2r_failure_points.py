"""Where along the route does an R2R follower go wrong? A results file against its reference paths.

For every episode of a results file (``langnav eval r2r … --results`` or a run's
``metrics/<split>_results.json``) the trajectory, with repeated viewpoints merged, is compared
with the reference path: whether the episode succeeded (ends within ``--radius`` metres of the goal), whether
it passed within that radius (oracle success), at which hop it first left the reference path, and
where it ended. Printed: the share of failures that passed the goal, the hop at which failures
leave the reference, the first-move accuracy and the SR after a right and after a wrong first move,
and the first-move accuracy by what the instruction's opening clause says (:func:`opening_kind`).

    python scripts/r2r_failure_points.py RUN/metrics/val_unseen_results.json \\
        --connectivity ../shared/data/connectivity --data ../shared/data/r2r/R2R_train.json
"""

from __future__ import annotations

import argparse
import json
import re
from collections import Counter
from pathlib import Path

import numpy as np

from langnav.tasks.kit.episodes import episode_indices, load_r2r
from langnav.tasks.kit.results import check_trajectories, load_results, match_results
from langnav.world.connectivity import load_world


def failure_points(world, refs: list[np.ndarray], trajectories: list[np.ndarray], radius: float) -> dict[str, np.ndarray]:
    """Per-episode arrays: ``success``, ``oracle``, ``left_at`` (index of the first hop that differs
    from the reference; when none differs, the shorter one's length: all of the reference when the
    trajectory followed it to the goal, the trajectory's own length when it stopped on the way),
    ``first_right``, ``end_distance`` (m) and ``hop_ratio`` (trajectory hops / reference hops)."""
    out: dict[str, list] = {k: [] for k in ("success", "oracle", "left_at", "first_right", "end_distance", "hop_ratio")}
    for ref, tr in zip(refs, trajectories):
        tr = tr[np.r_[True, tr[1:] != tr[:-1]]]
        goal = np.full(len(tr), ref[-1])
        d = world.distance(tr, goal)
        n = min(len(tr), len(ref))
        differ = np.flatnonzero(tr[:n] != ref[:n])
        left = int(differ[0]) if len(differ) else n
        out["success"].append(d[-1] <= radius)
        out["oracle"].append(d.min() <= radius)
        out["left_at"].append(left)
        out["first_right"].append(len(tr) > 1 and len(ref) > 1 and tr[1] == ref[1])
        out["end_distance"].append(float(d[-1]))
        out["hop_ratio"].append(len(tr) / max(1, len(ref)))
    return {k: np.asarray(v) for k, v in out.items()}


OPENING_KINDS = {
    "stairs": {"stairs", "staircase", "stair", "steps", "upstairs", "downstairs"},
    "turn": {"turn", "left", "right", "around"},
    "straight": {"straight", "forward", "ahead"},
}
"""Word sets of :func:`opening_kind`, checked in this order."""


def opening_kind(instruction: str) -> str:
    """What the instruction's opening clause (its words before the first ``,``, ``.``, ``and`` or
    ``then``, at most 8) says about the first move: ``stairs`` if it names stairs or steps, else
    ``turn`` if it names a turn (turn, left, right, around), else ``straight`` (straight, forward,
    ahead), else ``other`` (it names only a room, an object or a doorway: "exit the bedroom")."""
    words = []
    for w in re.findall(r"[a-z]+|[,.]", instruction.lower()):
        if w in (",", ".", "and", "then") and words:
            break
        if w not in (",", "."):
            words.append(w)
        if len(words) == 8:
            break
    found = set(words)
    return next((kind for kind, vocab in OPENING_KINDS.items() if found & vocab), "other")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path)
    p.add_argument("--connectivity", type=Path, default=Path("../shared/data/connectivity"))
    p.add_argument("--data", type=Path, default=Path("../shared/data/r2r/R2R_train.json"), help="the R2R file the results' episodes come from")
    p.add_argument("--radius", type=float, default=3.0)
    p.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = p.parse_args()
    from langnav.errors import LangnavError
    from langnav.io import check_distinct

    try:
        check_distinct({"RESULTS": args.results, "--data": args.data, "--connectivity": sorted(args.connectivity.glob("*.json")) if args.connectivity.is_dir() else None}, {"--json": args.json})
    except LangnavError as err:
        raise SystemExit(str(err)) from None

    results = load_results(args.results)
    data = load_r2r(args.data)
    scans = sorted({e.scan for e in data.episodes if e.instr_id in results})
    world = load_world(args.connectivity, scans)
    episodes, _, _ = match_results(results, [e for e in data.episodes if e.scan in set(scans)], file=str(args.results), allow_partial=True)
    _, _, refs = episode_indices(world, episodes)
    f = failure_points(world, refs, check_trajectories(world, episodes, results, file=str(args.results)), args.radius)

    fail = ~f["success"]
    first = f["first_right"]
    left = Counter(np.minimum(f["left_at"][fail], 7).tolist())
    figures = {
        "n": int(len(fail)),
        "SR": float(f["success"].mean()),
        "failures": int(fail.sum()),
        "failures_that_passed_the_goal": float(f["oracle"][fail].mean()),
        "failure_end_distance_quartiles_m": np.percentile(f["end_distance"][fail], [25, 50, 75]).round(2).tolist() if fail.any() else None,
        "failures_leaving_the_reference_at_hop": {str(k) + ("+" if k == 7 else ""): int(v) for k, v in sorted(left.items())},
        "first_move_right": float(first.mean()),
        "SR_after_a_right_first_move": float(f["success"][first].mean()),
        "SR_after_a_wrong_first_move": float(f["success"][~first].mean()),
        "hop_ratio_success": float(f["hop_ratio"][~fail].mean()),
        "hop_ratio_failure": float(f["hop_ratio"][fail].mean()),
    }
    kinds = np.array([opening_kind(e.instruction) for e in episodes])
    by_opening = {}
    for k in (*OPENING_KINDS, "other"):
        m = kinds == k
        if m.any():
            by_opening[k] = {"share": round(float(m.mean()), 3), "first_move_right": round(float(first[m].mean()), 3), "SR": round(float(f["success"][m].mean()), 3)}
    figures["first_move_right_by_opening"] = by_opening
    for k, v in figures.items():
        print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
