"""ObjectNav metrics of trajectories.

With ``S`` the episode's success viewpoints (:mod:`langnav.tasks.objectnav.search.data`), ``d(v)``
the geodesic distance from viewpoint v to the nearest of S, ``v_0`` the start, ``v_T`` the final
viewpoint, ``p`` the length walked (metres, summed over the trajectory's moves):

* **SR** — success: the agent said STOP at a viewpoint of S (``v_T ∈ S``); an episode cut by the
  step limit fails;
* **SPL** — success weighted by path length, ``SR · d(v_0) / max(p, d(v_0))`` (Anderson et al. 2018);
* **SoftSPL** — ``(1 − d(v_T) / d(v_0)) · d(v_0) / max(p, d(v_0))``, progress towards success
  instead of success, clipped to [0, 1] (Datta et al. 2020, as Habitat defines it);
* **DTS** — distance to success, ``d(v_T)`` in metres (0 on success);
* **SPL_long** — SPL over the episodes whose optimal path (the geodesic-shortest path to the nearest
  success viewpoint) has more than :data:`LONG_STEPS` edges, ``n_long`` of them (the scene-graph
  study's "SPL on episodes with optimal length > 5"; 0 when there are none).

:func:`objectnav_metrics` averages them over episodes (keys ``n, SR, SPL, SoftSPL, DTS, SPL_long, n_long``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from langnav.tasks.measures import soft_spl, spl
from langnav.tasks.objectnav.search.data import ObjectNavData, ObjectNavEpisode, goal_distances

LONG_STEPS = 5
"""Episodes whose optimal path has more edges than this count as long (``SPL_long``)."""


def episode_metrics(data: ObjectNavData, episodes: Sequence[ObjectNavEpisode], trajectories: Sequence[np.ndarray], stopped: np.ndarray) -> dict[str, np.ndarray]:
    """Per-episode SR, SPL, SoftSPL, DTS and the optimal path's edges (``optimal_steps``) for
    global-viewpoint trajectories (start first) and whether each ended with STOP."""
    world = data.world
    cat = {c: k for k, c in enumerate(data.categories)}
    n = len(episodes)
    out = {k: np.zeros(n) for k in ("SR", "SPL", "SoftSPL", "DTS", "optimal_steps")}
    start, walked = np.zeros(n), np.zeros(n)
    for i, (ep, traj) in enumerate(zip(episodes, trajectories)):
        traj = np.asarray(traj, dtype=np.int64)
        s = world.scan_index(ep.scan)
        lo = int(world.offsets[s])
        targets = data.success[(s, cat[ep.category])] - lo
        d = goal_distances(world, s, targets)
        d0 = float(d[traj[0] - lo])
        if len(targets):
            scan = world.scans[s]
            out["optimal_steps"][i] = scan.hops[traj[0] - lo, targets[np.argmin(scan.distances[traj[0] - lo, targets])]]
        dT = float(d[traj[-1] - lo])
        start[i], out["DTS"][i] = d0, dT
        walked[i] = float(world.distance(traj[:-1], traj[1:]).sum()) if len(traj) > 1 else 0.0
        out["SR"][i] = bool(stopped[i]) and dT == 0.0
    out["SPL"] = spl(out["SR"], start, walked)
    out["SoftSPL"] = soft_spl(out["SR"], start, walked, out["DTS"])
    return out


def objectnav_metrics(data: ObjectNavData, episodes: Sequence[ObjectNavEpisode], trajectories: Sequence[np.ndarray], stopped: np.ndarray) -> dict[str, float]:
    """``n, SR, SPL, SoftSPL, DTS`` averaged over episodes, ``SPL_long`` over the long ones and ``n_long``."""
    per = episode_metrics(data, episodes, trajectories, stopped)
    long = per.pop("optimal_steps") > LONG_STEPS
    out = {"n": len(episodes), **{k: float(v.mean()) if len(v) else 0.0 for k, v in per.items()}}
    out["SPL_long"] = float(per["SPL"][long].mean()) if long.any() else 0.0
    out["n_long"] = int(long.sum())
    return out
