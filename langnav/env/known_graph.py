"""What lies beyond a candidate, for agents that know the building's navigation graph.

In R2R's *pre-explored* setting the agent may know the building before it is given the
instruction. Knowing the navigation graph alone (no images) already says a lot about where a
route goes: a doorway leads to the rest of the house, a corner of the room leads nowhere. For a
viewpoint ``s`` and a candidate ``c`` (a neighbour, or any map node) the *beyond set* is every
viewpoint ``j`` other than ``c`` that a shortest path from ``s`` can reach through ``c``:

    d(s, c) + d(c, j) <= d(s, j) + 1 mm,   d(s, j) finite.

Its features, in order (:data:`BEYOND_DIM`):

====  ===========================================================================
0     log(1 + size of the beyond set)
1     size of the beyond set / viewpoints of the scan (the share of the building)
2     largest d(s, j) over the set, / 10 (m; 0 when empty)
3     log(1 + viewpoints of the set within :data:`NEAR_M` of ``s``)
4     mean d(s, j) over the set, / 10 (m; 0 when empty)
====  ===========================================================================

These use knowledge the agent has not walked for, so an agent that reads them is reported in the
pre-explored setting, never as a single run of an agent that knows only what it has seen.
"""

from __future__ import annotations

import numpy as np

from langnav.world import World

BEYOND_DIM = 5
"""Size of one candidate's beyond features."""
NEAR_M = 6.0
"""Radius (m) of feature 3: how much of the beyond set is close by."""
_TOL = 1e-3  # metres: float32 distances summed along the same path agree far better than this
_CHUNK = 4096  # pairs per block: a block gathers two (chunk, largest scan) distance tables


def beyond_features(world: World, here: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """Beyond features (see the module docstring) of candidate ``cand[i]`` seen from ``here[i]``,
    global viewpoints of one scan per pair; (N, :data:`BEYOND_DIM`) float32."""
    here = np.asarray(here, dtype=np.int64).ravel()
    cand = np.asarray(cand, dtype=np.int64).ravel()
    if here.shape != cand.shape:
        raise ValueError(f"beyond_features: {here.size} viewpoints but {cand.size} candidates")
    if np.any(world.scan_of[here] != world.scan_of[cand]):
        raise ValueError("beyond_features: a viewpoint and its candidate must be in the same scan")
    out = np.zeros((here.size, BEYOND_DIM), dtype=np.float32)
    for lo in range(0, here.size, _CHUNK):
        h, c = here[lo : lo + _CHUNK], cand[lo : lo + _CHUNK]
        ds, dc = world.distance_rows(h), world.distance_rows(c)
        to_c = np.take_along_axis(ds, world.local_of[c][:, None], axis=1)  # d(s, c)
        beyond = np.isfinite(ds) & (to_c + dc <= ds + _TOL)
        beyond[np.arange(len(c)), world.local_of[c]] = False
        n = beyond.sum(axis=1)
        d = np.where(beyond, ds, 0.0)
        f = out[lo : lo + _CHUNK]
        f[:, 0] = np.log1p(n)
        f[:, 1] = n / world.sizes[world.scan_of[c]]
        f[:, 2] = d.max(axis=1) / 10.0
        f[:, 3] = np.log1p((beyond & (ds <= NEAR_M)).sum(axis=1))
        f[:, 4] = d.sum(axis=1) / np.maximum(n, 1) / 10.0
    return out


def neighbour_beyond_table(world: World) -> np.ndarray:
    """Beyond features of every (viewpoint, neighbour slot) of ``world``, (V, K, :data:`BEYOND_DIM`)
    float32 with K = ``world.max_degree``; empty slots are zeros."""
    table = np.zeros((*world.neighbours.shape, BEYOND_DIM), dtype=np.float32)
    vp, slot = np.nonzero(world.nbr_mask)
    table[vp, slot] = beyond_features(world, vp, world.neighbours[vp, slot])
    return table
