"""How much of a house the agent has seen: the exploration measure of the object-search rewards.

The floor of a house is represented by its viewpoints: viewpoint u is **seen** from viewpoint v
when both are on the same floor, no wall crosses the segment between them and they are at most
:data:`~langnav.world.houses.perception.MAX_DEPTH_M` apart (what the depth rays reach). The share of
the house's floor seen after a walk is the share of its viewpoints seen from any viewpoint the agent
stood at (the start included) — a graph stand-in for the reference's top-down coverage map.
:func:`visibility` computes the (n, n) table of one house once; :class:`Coverage` keeps, per agent,
the seen set and returns its growth per step.
"""

from __future__ import annotations

import numpy as np

from langnav.world.houses.house import House
from langnav.world.houses.perception import MAX_DEPTH_M
from langnav.world.houses.plan import segments_blocked


def visibility(house: House) -> np.ndarray:
    """(n, n) bool: viewpoint j is seen from viewpoint i (symmetric; the diagonal is True)."""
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


class Coverage:
    """Seen viewpoints of B agents in a world, from a global (V,) house id and per-house tables.

    Args:
        tables: per scan index, the :func:`visibility` table of its house (scans without one: None).
        offsets: ``world.offsets``; scan_of: ``world.scan_of``.
    """

    def __init__(self, tables: list[np.ndarray | None], offsets: np.ndarray, scan_of: np.ndarray) -> None:
        self.tables, self.offsets, self.scan_of = tables, offsets, scan_of
        self.seen: list[np.ndarray] = []

    def reset(self, agents: np.ndarray, viewpoints: np.ndarray, batch: int | None = None) -> None:
        """Start the seen sets of ``agents`` at ``viewpoints`` (grows the batch to ``batch`` first)."""
        if batch is not None and len(self.seen) < batch:
            self.seen += [np.zeros(0, dtype=bool)] * (batch - len(self.seen))
        for a, v in zip(np.asarray(agents).tolist(), np.asarray(viewpoints).tolist()):
            s = int(self.scan_of[v])
            self.seen[a] = self.tables[s][v - int(self.offsets[s])].copy()

    def step(self, viewpoints: np.ndarray) -> np.ndarray:
        """Add what each agent sees from ``viewpoints`` (B,); returns the growth of its seen share (B,)."""
        gain = np.zeros(len(viewpoints))
        for a, v in enumerate(np.asarray(viewpoints).tolist()):
            s = int(self.scan_of[v])
            row = self.tables[s][v - int(self.offsets[s])]
            new = row & ~self.seen[a]
            if new.any():
                gain[a] = new.sum() / len(row)
                self.seen[a] |= new
        return gain

    def share(self) -> np.ndarray:
        """(B,) share of each agent's house seen so far."""
        return np.array([s.mean() if len(s) else 0.0 for s in self.seen])
