"""Small random building-like graphs for fixtures, benchmarks and the demo world.

These are *fixture graphs*: viewpoints on a jittered grid about 2.25 m apart, a few cells knocked
out, edges between grid neighbours (and some diagonals), optionally a second floor joined by a
stair edge, every floor connected. They have the size and degree statistics of Matterport scans,
not their semantics; the procedural houses with rooms and objects are in ``langnav.world.houses``.
"""

from __future__ import annotations

import numpy as np

from langnav.world.scan import Scan
from langnav.world.world import World

SPACING_M = 2.25
"""Distance between neighbouring grid viewpoints (metres), as in Matterport scans."""
FLOOR_HEIGHT_M = 3.0
"""Height between floors (metres)."""
CAMERA_HEIGHT_M = 1.5
"""Camera height above the floor (metres)."""
VISIBLE_RANGE_M = 8.0
"""Viewpoints closer than this on the same floor count as mutually visible."""


def random_scan(name: str, rng: np.random.Generator, *, cells: int = 60, floors: int = 1) -> Scan:
    """A connected random building graph with about ``cells`` viewpoints per floor."""
    side = max(2, int(np.ceil(np.sqrt(cells * 1.3))))
    positions: list[np.ndarray] = []
    edges: list[tuple[int, int]] = []
    floor_nodes: list[np.ndarray] = []
    for f in range(floors):
        gx, gy = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
        keep = rng.random((side, side)) < cells / (side * side)
        keep[side // 2, side // 2] = True
        keep = _largest_component(keep)
        coords = np.argwhere(keep)
        base = sum(len(p) for p in floor_nodes)
        idx = -np.ones((side, side), dtype=np.int64)
        idx[coords[:, 0], coords[:, 1]] = base + np.arange(len(coords))
        jitter = rng.uniform(-0.3, 0.3, size=(len(coords), 2))
        xy = coords * SPACING_M + jitter
        z = np.full((len(coords), 1), f * FLOOR_HEIGHT_M + CAMERA_HEIGHT_M)
        positions.append(np.hstack([xy, z]))
        floor_nodes.append(base + np.arange(len(coords)))
        for dx, dy, p in ((1, 0, 1.0), (0, 1, 1.0), (1, 1, 0.3), (1, -1, 0.3)):
            for (x, y), i in zip(coords, idx[coords[:, 0], coords[:, 1]]):
                x2, y2 = x + dx, y + dy
                if 0 <= x2 < side and 0 <= y2 < side and idx[x2, y2] >= 0 and rng.random() < p:
                    edges.append((int(i), int(idx[x2, y2])))
    pos = np.vstack(positions)
    extra: list[np.ndarray] = []
    for f in range(1, floors):
        # A sloping stair: an upper-floor viewpoint 2–4.5 m away horizontally, reached through a
        # mid-flight viewpoint, so no edge is steeper than about 60°.
        a = int(rng.choice(floor_nodes[f - 1]))
        horiz = np.linalg.norm(pos[floor_nodes[f], :2] - pos[a, :2], axis=1)
        ok = np.flatnonzero((horiz >= 2.0) & (horiz <= 4.5))
        above = int(floor_nodes[f][ok[0]] if len(ok) else floor_nodes[f][np.argmax(horiz)])
        mid = len(pos) + len(extra)
        extra.append((pos[a] + pos[above]) / 2)
        edges += [(a, mid), (mid, above)]
    if extra:
        pos = np.vstack([pos, np.array(extra)])
    e = np.array(sorted({(min(u, v), max(u, v)) for u, v in edges}), dtype=np.int32).reshape(-1, 2)
    diff = pos[:, None, :] - pos[None, :, :]
    same_floor = np.abs(diff[..., 2]) < 0.5
    vis = same_floor & (np.linalg.norm(diff, axis=-1) < VISIBLE_RANGE_M)
    np.fill_diagonal(vis, False)
    vi, vj = np.nonzero(vis)
    ids = np.array([f"{name}_{i:04d}" for i in range(len(pos))])
    return Scan(
        name=name,
        viewpoints=ids,
        positions=pos,
        heights=np.full(len(pos), CAMERA_HEIGHT_M),
        edges=e,
        visible=np.stack([vi, vj], axis=1).astype(np.int32),
    )


def random_world(num_scans: int = 4, *, seed: int = 0, cells: int = 60, floors: int = 1) -> World:
    """A world of ``num_scans`` random building graphs, deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    return World([random_scan(f"gen{seed}_{k:03d}", rng, cells=cells, floors=floors) for k in range(num_scans)])


def _largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 4-connected component of a boolean grid."""
    from scipy.ndimage import label

    lab, n = label(mask)
    if n <= 1:
        return mask
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    return lab == int(sizes.argmax())
