"""Data of point-goal navigation: the training start/goal pairs and the evaluation episodes.

Training pairs (:func:`training_pairs`) are every (start, goal) viewpoint pair of a training house
``data.min_hops``..``data.max_hops`` edges and at least ``data.min_distance_m`` apart (the rule of
the R2R routes). Evaluation episodes are the houses' own val_seen / val_unseen routes: their start,
goal (the route's last viewpoint) and heading (:func:`goal_episodes`), and the routes themselves as
:class:`~langnav.tasks.kit.episodes.R2REpisode` for the R2R metrics of the trajectories
(:func:`route_episodes`). Episode ids are ``"<path_id>_0"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.pointnav.config import PointNavDataConfig
from langnav.world import World

if TYPE_CHECKING:
    from langnav.tasks.kit.episodes import R2REpisode


@dataclass
class GoalEpisodes:
    """Fixed evaluation episodes: global starts, goals, headings and ids."""

    ids: list[str]
    starts: np.ndarray
    goals: np.ndarray
    headings: np.ndarray


def goal_episodes(world: World, items: list[dict]) -> GoalEpisodes:
    """The evaluation episodes of a split's routes: start, last viewpoint as the goal, heading."""
    return GoalEpisodes(
        [f"{it['path_id']}_0" for it in items],
        np.array([world.global_index(it["scan"], it["path"][0]) for it in items], dtype=np.int64),
        np.array([world.global_index(it["scan"], it["path"][-1]) for it in items], dtype=np.int64),
        np.array([it["heading"] for it in items], dtype=np.float64),
    )


def training_pairs(world: World, data: PointNavDataConfig, scans: list[str]) -> np.ndarray:
    """(P, 2) global (start, goal) pairs of the training houses under the route rule."""
    out = []
    for name in scans:
        k = world.scan_index(name)
        scan = world.scans[k]
        ok = (scan.hops >= data.min_hops) & (scan.hops <= data.max_hops) & (scan.distances >= data.min_distance_m)
        a, b = np.nonzero(ok)
        out.append(np.stack([a, b], 1) + int(world.offsets[k]))
    pairs = np.concatenate(out)
    if not len(pairs):
        raise LangnavError(f"no start/goal pairs of {data.min_hops}-{data.max_hops} edges and at least {data.min_distance_m:g} m in the training houses; "
                           "relax data.min_hops / data.max_hops / data.min_distance_m")
    return pairs


def route_episodes(items: list[dict]) -> list[R2REpisode]:
    """A split's routes as R2R episodes (one per route, id ``"<path_id>_0"``), for the R2R metrics."""
    from langnav.tasks.kit.episodes import R2REpisode

    return [R2REpisode(f"{it['path_id']}_0", it["scan"], str(it["path_id"]), tuple(it["path"]), float(it["heading"]), "", it.get("distance")) for it in items]
