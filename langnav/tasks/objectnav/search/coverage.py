"""How much of a house the agent has seen: the exploration measure of the object-search rewards.

The floor of a house is represented by its viewpoints: viewpoint u is **seen** from viewpoint v
when both are on the same floor, no wall crosses the segment between them and they are at most
:data:`~langnav.world.houses.perception.MAX_DEPTH_M` apart (what the depth rays reach). The share of
the house's floor seen after a walk is the share of its viewpoints seen from any viewpoint the agent
stood at (the start included) — a graph stand-in for the reference's top-down coverage map.
:func:`visibility` computes the (n, n) table of one house once; :class:`Coverage` keeps, per agent,
the seen set and returns its growth per step.

With ``frustum=True`` (``task.coverage: frustum``) the table is (n, 12, n): what is seen from a
viewpoint facing each of the 12 headings — u lies within half the camera's horizontal field of view
(:data:`~langnav.world.houses.perception.HFOV`, 60°) of that heading — as the reference projects the
agent's viewing frustum; the agent sees what it faces, so turning on the spot uncovers more. The
panoramic default counts everything around the viewpoint, which suits panoramic actions, whose
observation is the whole panorama.
"""

from __future__ import annotations

import numpy as np

from langnav.world.geometry import NUM_HEADINGS, VIEW_HEADINGS, heading_index, heading_of, wrap_angle
from langnav.world.houses.house import House
from langnav.world.houses.perception import HFOV, MAX_DEPTH_M
from langnav.world.houses.plan import segments_blocked


def visibility(house: House, *, frustum: bool = False) -> np.ndarray:
    """(n, n) bool: viewpoint j is seen from viewpoint i (symmetric; the diagonal is True); with
    ``frustum``, (n, 12, n): seen from i facing heading k (see the module docstring)."""
    if frustum:
        return _frustum_visibility(house)
    pos = house.scan.positions
    floor = np.asarray(house.vp_floor)
    n = len(pos)
    out = np.eye(n, dtype=bool)
    for f in np.unique(floor):
        idx = np.flatnonzero(floor == f)
        a, b = np.triu_indices(len(idx), k=1)
        i, j = idx[a], idx[b]
        near = np.linalg.norm(pos[i, :2] - pos[j, :2], axis=1) <= MAX_DEPTH_M
        i, j = i[near], j[near]
        walls = house.plan.walls[house.plan.walls[:, 4] == f, :4]
        clear = ~segments_blocked(pos[i, :2], pos[j, :2], walls)
        out[i[clear], j[clear]] = True
        out[j[clear], i[clear]] = True
    return out


def _frustum_visibility(house: House) -> np.ndarray:
    full = visibility(house)
    pos = house.scan.positions
    n = len(pos)
    i, j = np.nonzero(full & ~np.eye(n, dtype=bool))
    bearing = heading_of(pos[j] - pos[i])
    inside = np.abs(wrap_angle(bearing[:, None] - VIEW_HEADINGS[:NUM_HEADINGS][None, :])) <= HFOV / 2 + 1e-9  # (P, 12)
    out = np.zeros((n, NUM_HEADINGS, n), dtype=bool)
    p, k = np.nonzero(inside)
    out[i[p], k, j[p]] = True
    out[np.arange(n), :, np.arange(n)] = True
    return out


class Coverage:
    """Seen viewpoints of B agents in a world, from a global (V,) house id and per-house tables.

    Args:
        tables: per scan index, the :func:`visibility` table of its house (scans without one: None).
        offsets: ``world.offsets``; scan_of: ``world.scan_of``.
    """

    def __init__(self, tables: list[np.ndarray | None], offsets: np.ndarray, scan_of: np.ndarray) -> None:
        self.tables, self.offsets, self.scan_of = tables, offsets, scan_of
        self.seen: list[np.ndarray] = []

    def _row(self, v: int, heading_k: int) -> np.ndarray:
        s = int(self.scan_of[v])
        table = self.tables[s]
        return table[v - int(self.offsets[s])] if table.ndim == 2 else table[v - int(self.offsets[s]), heading_k]

    def _headings(self, headings: np.ndarray | None, count: int) -> list[int]:
        if headings is None:
            if any(t is not None and t.ndim == 3 for t in self.tables):
                raise ValueError("frustum coverage needs the agents' headings")
            return [0] * count
        return heading_index(np.asarray(headings, dtype=np.float64)).tolist()

    def reset(self, agents: np.ndarray, viewpoints: np.ndarray, batch: int | None = None, headings: np.ndarray | None = None) -> None:
        """Start the seen sets of ``agents`` at ``viewpoints`` (and ``headings``, for frustum
        tables; grows the batch to ``batch`` first)."""
        if batch is not None and len(self.seen) < batch:
            self.seen += [np.zeros(0, dtype=bool)] * (batch - len(self.seen))
        vps = np.asarray(viewpoints).tolist()
        for a, v, k in zip(np.asarray(agents).tolist(), vps, self._headings(headings, len(vps))):
            self.seen[a] = self._row(v, k).copy()

    def step(self, viewpoints: np.ndarray, headings: np.ndarray | None = None) -> np.ndarray:
        """Add what each agent sees from ``viewpoints`` (B,) (facing ``headings``, for frustum
        tables); returns the growth of its seen share (B,)."""
        gain = np.zeros(len(viewpoints))
        vps = np.asarray(viewpoints).tolist()
        for a, (v, k) in enumerate(zip(vps, self._headings(headings, len(vps)))):
            row = self._row(v, k)
            new = row & ~self.seen[a]
            if new.any():
                gain[a] = new.sum() / len(row)
                self.seen[a] |= new
        return gain

    def share(self) -> np.ndarray:
        """(B,) share of each agent's house seen so far."""
        return np.array([s.mean() if len(s) else 0.0 for s in self.seen])
