"""Hand-made navigation graphs for the env tests."""

from __future__ import annotations

import numpy as np

from langnav.world import World
from langnav.world.scan import Scan


def make_world(positions, edges, name: str = "hand") -> World:
    """One scan with viewpoints at ``positions`` (x, y, z metres) and navigable ``edges`` (index pairs), no visibility."""
    pos = np.asarray(positions, dtype=np.float64)
    n = len(pos)
    e = np.array(sorted((min(u, v), max(u, v)) for u, v in edges), dtype=np.int32).reshape(-1, 2)
    scan = Scan(name, np.array([f"{name}_{i}" for i in range(n)]), pos, np.full(n, 1.5), e, np.zeros((0, 2), np.int32))
    return World([scan])
