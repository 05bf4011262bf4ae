"""R2R episodes from sampled routes, for generated worlds that have no human instructions yet."""

from __future__ import annotations

import math

import numpy as np

from langnav.tasks.kit.episodes import R2REpisode
from langnav.world import World


def routes_to_episodes(world: World, routes: list[np.ndarray], rng: np.random.Generator) -> list[R2REpisode]:
    """One episode per route (path_id = route number, instr_id ``"<k>_0"``, random start heading)."""
    episodes = []
    for k, route in enumerate(routes):
        dist = float(world.distance(route[:1], route[-1:])[0])
        episodes.append(
            R2REpisode(
                instr_id=f"{k}_0",
                scan=world.scan_name_of(int(route[0])),
                path_id=str(k),
                path=tuple(world.viewpoint_ids(route)),
                heading=float(rng.uniform(0, 2 * math.pi)),
                instruction="",
                distance=round(dist, 2),
            )
        )
    return episodes
