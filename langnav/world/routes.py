"""Route sampling on a world: shortest paths between viewpoints a given number of edges apart."""

from __future__ import annotations

import numpy as np

from langnav.world.world import World


def shortest_path(world: World, start: int, goal: int) -> np.ndarray:
    """Global viewpoints on a shortest path from ``start`` to ``goal`` (both included)."""
    return shortest_paths(world, np.array([start]), np.array([goal]))[0]


def shortest_paths(world: World, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray]:
    """Shortest paths for many (start, goal) pairs, following next hops for all pairs at once."""
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    if np.any(world.hops(starts, goals) < 0):
        i = int(np.argmax(world.hops(starts, goals) < 0))
        raise ValueError(f"no path from {world.viewpoint_id(int(starts[i]))} to {world.viewpoint_id(int(goals[i]))}")
    steps = [starts]
    cur = starts
    while np.any(cur != goals):
        cur = world.next_hop(cur, goals)
        steps.append(cur)
    table = np.stack(steps, axis=1)
    lengths = world.hops(starts, goals) + 1
    return [table[i, : lengths[i]] for i in range(len(starts))]


def sample_routes(
    world: World, num: int, rng: np.random.Generator, *, min_hops: int = 4, max_hops: int = 7, scans: np.ndarray | None = None
) -> list[np.ndarray]:
    """``num`` random shortest-path routes with ``min_hops``..``max_hops`` edges (R2R uses 4–6).

    ``scans`` (indices into ``world.scans``) restricts the routes to those buildings."""
    pool = np.arange(len(world.scans)) if scans is None else np.asarray(scans, dtype=np.int64)
    if len(pool) == 0:
        raise ValueError("no scans to sample routes in")
    starts: list[int] = []
    goals: list[int] = []
    attempts = 0
    while len(starts) < num:
        attempts += 1
        if attempts > 50 * num + 1000:
            raise ValueError(f"could not sample {num} routes of {min_hops}-{max_hops} hops in this world")
        s = int(pool[rng.integers(len(pool))])
        lo = int(world.offsets[s])
        n = int(world.sizes[s])
        a = lo + int(rng.integers(n))
        row = world.hops(np.full(n, a), lo + np.arange(n))
        ok = np.flatnonzero((row >= min_hops) & (row <= max_hops))
        if len(ok) == 0:
            continue
        starts.append(a)
        goals.append(lo + int(rng.choice(ok)))
    return shortest_paths(world, np.array(starts), np.array(goals))
