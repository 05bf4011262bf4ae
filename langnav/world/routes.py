"""Route sampling on a world: shortest paths between viewpoints a given number of edges apart."""

from __future__ import annotations

import numpy as np

from langnav.errors import InvalidArgumentError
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


def route_pairs_exist(
    world: World, *, min_hops: int, max_hops: int, min_distance_m: float = 0.0, scans: np.ndarray | None = None
) -> bool:
    """Whether some (start, goal) pair of the given scans has ``min_hops``..``max_hops`` edges
    and is at least ``min_distance_m`` apart (one pass over the scans' hop tables)."""
    pool = range(len(world.scans)) if scans is None else scans
    for k in pool:
        scan = world.scans[int(k)]
        ok = (scan.hops >= min_hops) & (scan.hops <= max_hops)
        if min_distance_m > 0:
            ok &= scan.distances >= min_distance_m
        if ok.any():
            return True
    return False


def check_route_request(
    world: World, *, min_hops: int, max_hops: int, min_distance_m: float = 0.0, scans: np.ndarray | None = None, what: str = "routes"
) -> np.ndarray:
    """The scan pool of a route request, after checking that the request can be met.

    An :class:`~langnav.errors.InvalidArgumentError` names the request when the hop range is
    empty or negative, a scan index is out of range, there are no scans, or no pair of viewpoints
    in those scans satisfies it (with the longest shortest path there, so the user knows what to
    ask instead)."""
    pool = np.arange(len(world.scans)) if scans is None else np.asarray(scans, dtype=np.int64).ravel()
    if len(pool) == 0:
        raise InvalidArgumentError(f"{what}: no scans to sample routes in (the split has no buildings)")
    if pool.min() < 0 or pool.max() >= len(world.scans):
        bad = int(pool[np.argmax((pool < 0) | (pool >= len(world.scans)))])
        raise InvalidArgumentError(f"{what}: scan index {bad} is not in 0..{len(world.scans) - 1}")
    for name, value in (("min_hops", min_hops), ("max_hops", max_hops)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise InvalidArgumentError(f"{what}: {name} must be a whole number of edges >= 0, not {value!r}")
    if min_hops > max_hops:
        raise InvalidArgumentError(f"{what}: min_hops {min_hops} > max_hops {max_hops}: no route length satisfies both")
    if not route_pairs_exist(world, min_hops=min_hops, max_hops=max_hops, min_distance_m=min_distance_m, scans=pool):
        longest = max(int(world.scans[int(k)].hops.max(initial=0)) for k in pool)
        dists = (world.scans[int(k)].distances for k in pool)
        far = max(float(d[np.isfinite(d)].max(initial=0.0)) for d in dists)
        extra = f" and at least {min_distance_m:g} m long" if min_distance_m > 0 else ""
        raise InvalidArgumentError(
            f"{what}: no route of {min_hops}..{max_hops} edges{extra} exists in these {len(pool)} scans "
            f"(their longest shortest path has {longest} edges, the farthest pair is {far:.1f} m apart)"
        )
    return pool


def sample_routes(
    world: World, num: int, rng: np.random.Generator, *, min_hops: int = 4, max_hops: int = 7, scans: np.ndarray | None = None
) -> list[np.ndarray]:
    """``num`` random shortest-path routes with ``min_hops``..``max_hops`` edges (R2R uses 4–6).

    ``scans`` (indices into ``world.scans``) restricts the routes to those buildings. A request no
    route can meet is an :class:`~langnav.errors.InvalidArgumentError` naming it, before any
    sampling (see :func:`check_route_request`)."""
    if isinstance(num, bool) or not isinstance(num, (int, np.integer)) or num < 0:
        raise InvalidArgumentError(f"routes: the number of routes must be a whole number >= 0, not {num!r}")
    pool = check_route_request(world, min_hops=min_hops, max_hops=max_hops, scans=scans)
    starts: list[int] = []
    goals: list[int] = []
    attempts = 0
    while len(starts) < num:
        attempts += 1
        if attempts > 50 * num + 1000:
            raise InvalidArgumentError(
                f"routes: could not sample {num} routes of {min_hops}-{max_hops} hops in {attempts - 1} attempts "
                "(too few viewpoints have a goal that far); widen the hop range"
            )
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
    if not starts:
        return []
    return shortest_paths(world, np.array(starts), np.array(goals))
