"""How much does the layout alone say about an R2R route's first hop? Language-free guesses.

A follower's first move is where most of its failures start (``scripts/r2r_failure_points.py``).
This script asks how far the first hop can be guessed *without the instruction*, from what
different agents know of the building: for every distinct path of an R2R file (by default the
package's 11 held-out buildings of ``R2R_train.json``, val_unseen and test together: nothing is
trained or chosen here, so the report buildings may be read) it picks the start's
neighbour with the largest score and counts how often that is the reference's first hop (ties
share the credit, as a random tie-break would on average). Scores:

* ``random`` — every neighbour alike (1 / degree);
* ``visible_in_view`` — viewpoints visible in the neighbour's 30° view (geometry feature 7, which
  every geometry-only follower has);
* ``seen_beyond`` — the size of the neighbour's seen-beyond set (:mod:`langnav.env.seen_beyond`,
  what the agent sees from its start);
* ``graph_beyond`` — the size of its beyond set in the navigation graph
  (:mod:`langnav.env.known_graph`: the pre-explored setting).

Printed: each score's first-hop accuracy with a 95 % bootstrap CI over paths (10,000 resamples,
seeded), and the number of paths.

    python scripts/r2r_first_hop_prior.py --connectivity ../shared/data/connectivity \\
        --data ../shared/data/r2r/R2R_train.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import bootstrap

from langnav.env.known_graph import PairTable
from langnav.env.seen_beyond import SeenPairTable
from langnav.features.geometry import GeometryFeatures
from langnav.tasks.kit.episodes import episode_indices, load_r2r
from langnav.tasks.kit.route_data import heldout_scans
from langnav.world.connectivity import load_world
from langnav.world.geometry import view_index

SCORES = ("random", "visible_in_view", "seen_beyond", "graph_beyond")


def first_hop_scores(world, starts: np.ndarray) -> dict[str, np.ndarray]:
    """(P, K) score of every neighbour slot of each start under each of :data:`SCORES` (-inf in
    empty slots)."""
    nb, mask = world.neighbours[starts], world.nbr_mask[starts]
    here = np.broadcast_to(starts[:, None], nb.shape)
    safe = np.where(mask, nb, here)
    view = view_index(world.nbr_heading[starts], world.nbr_elevation[starts])
    feats = GeometryFeatures().table(world)
    out = {
        "random": np.zeros(nb.shape),
        "visible_in_view": np.take_along_axis(feats[starts][:, :, 7], view, axis=1).astype(np.float64),
        "seen_beyond": SeenPairTable(world)(here.ravel(), safe.ravel())[:, 0].reshape(nb.shape).astype(np.float64),
        "graph_beyond": PairTable(world)(here.ravel(), safe.ravel())[:, 0].reshape(nb.shape).astype(np.float64),
    }
    return {k: np.where(mask, v, -np.inf) for k, v in out.items()}


def argmax_credit(score: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Per row, the chance that a random pick among the top-scoring slots is slot ``right``."""
    top = score >= score.max(axis=1, keepdims=True) - 1e-9
    return top[np.arange(len(right)), right] / top.sum(axis=1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--connectivity", type=Path, required=True)
    ap.add_argument("--data", type=Path, required=True, help="an R2R file (e.g. R2R_train.json)")
    ap.add_argument("--all-buildings", action="store_true", help="every path of --data, not only the held-out buildings")
    ap.add_argument("--heldout-count", type=int, default=11, help="as world.heldout_count of the follower task")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    from langnav.errors import LangnavError
    from langnav.io import check_distinct

    try:
        check_distinct({"--data": args.data, "--connectivity": sorted(args.connectivity.glob("*.json")) if args.connectivity.is_dir() else None}, {"--json": args.json})
    except LangnavError as err:
        raise SystemExit(str(err)) from None

    world = load_world(args.connectivity)
    data = load_r2r(args.data, world)
    episodes = data.episodes
    if not args.all_buildings:
        held = set(heldout_scans([e.scan for e in episodes], args.heldout_count))
        episodes = [e for e in episodes if e.scan in held]
    unique = list({e.path_id: e for e in episodes}.values())  # one episode per path (its instructions share it)
    _, _, paths = episode_indices(world, unique)
    keep = [i for i, p in enumerate(paths) if len(p) > 1]
    starts = np.array([paths[i][0] for i in keep])
    right = world.candidate_slot(starts, np.array([paths[i][1] for i in keep]))
    scores = first_hop_scores(world, starts)
    out = {"paths": len(keep)}
    print(f"{len(keep)} paths ({'all buildings' if args.all_buildings else 'held-out buildings'} of {args.data.name})")
    for k in SCORES:
        credit = argmax_credit(scores[k], right)
        ci = bootstrap((credit,), np.mean, n_resamples=10_000, random_state=0).confidence_interval
        out[k] = {"accuracy": 100 * float(credit.mean()), "ci": [100 * float(ci.low), 100 * float(ci.high)]}
        print(f"  {k:16s} first hop right {out[k]['accuracy']:5.1f} % [{out[k]['ci'][0]:.1f}, {out[k]['ci'][1]:.1f}]")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
