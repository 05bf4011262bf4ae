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
        fill_beyond(out[lo : lo + _CHUNK], beyond, ds, world.sizes[world.scan_of[c]])
    return out


class PairTable:
    """Beyond features of every ordered pair of viewpoints of each scan, computed once, so that an
    observation only gathers rows: (sum over scans of n², :data:`BEYOND_DIM`) float32, one
    row-major n × n block per scan (about 35 MB for the 90 Matterport3D scans)."""

    dim = BEYOND_DIM
    """Features per pair."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.table = np.zeros((int((world.sizes**2).sum()), BEYOND_DIM), dtype=np.float32)
        chunk = 16
        for k, scan in enumerate(world.scans):
            n = scan.num_viewpoints
            dist = scan.distances.astype(np.float32)
            block = self.table[world.block_starts[k] : world.block_starts[k] + n * n].reshape(n, n, BEYOND_DIM)
            for lo in range(0, n, chunk):
                ds = dist[lo : lo + chunk]  # (c, n): d(s, j) for the chunk's s
                beyond = np.isfinite(ds)[:, None, :] & (ds[:, :, None] + dist[None, :, :] <= ds[:, None, :] + _TOL)  # (s, cand, j)
                beyond[:, np.arange(n), np.arange(n)] = False  # j = cand
                fill_beyond(block[lo : lo + chunk], beyond, ds[:, None, :], n)

    def __call__(self, here: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """Rows of the pairs (``here[i]``, ``cand[i]``), global viewpoints of one scan each."""
        w = self.world
        here, cand = np.asarray(here, dtype=np.int64), np.asarray(cand, dtype=np.int64)
        s = w.scan_of[here]
        return self.table[w.block_starts[s] + w.local_of[here] * w.sizes[s] + w.local_of[cand]]


def fill_beyond(out: np.ndarray, beyond: np.ndarray, ds: np.ndarray, n_scan: np.ndarray | int) -> None:
    """Write the features of beyond sets ``beyond`` (..., j) with distances ``ds`` (..., j) from
    the standpoint into ``out`` (..., BEYOND_DIM); feature 1 divides the set's size by ``n_scan``."""
    n = beyond.sum(axis=-1)
    d = np.where(beyond, ds, 0.0)
    out[..., 0] = np.log1p(n)
    out[..., 1] = n / n_scan
    out[..., 2] = d.max(axis=-1) / 10.0
    out[..., 3] = np.log1p((beyond & (ds <= NEAR_M)).sum(axis=-1))
    out[..., 4] = d.sum(axis=-1) / np.maximum(n, 1) / 10.0


class ConcatPairs:
    """Several pair tables read as one: their features side by side, in the order given."""

    def __init__(self, tables: list[PairTable]) -> None:
        self.tables = tables
        self.dim = sum(t.dim for t in tables)

    def __call__(self, here: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """Rows of the pairs (``here[i]``, ``cand[i]``) of every table, concatenated."""
        return np.concatenate([t(here, cand) for t in self.tables], axis=-1)


def neighbour_beyond_table(world: World, pairs: PairTable | ConcatPairs | None = None) -> np.ndarray:
    """Beyond features of every (viewpoint, neighbour slot) of ``world``, (V, K, D) float32 with
    K = ``world.max_degree`` and D = ``pairs.dim`` (:data:`BEYOND_DIM` without ``pairs``); empty
    slots are zeros. Gathered from ``pairs`` when given, else computed from the graph."""
    dim = pairs.dim if pairs is not None else BEYOND_DIM
    table = np.zeros((*world.neighbours.shape, dim), dtype=np.float32)
    vp, slot = np.nonzero(world.nbr_mask)
    cand = world.neighbours[vp, slot]
    table[vp, slot] = pairs(vp, cand) if pairs is not None else beyond_features(world, vp, cand)
    return table
