"""The finer navigation graph for object search and RoomNav: viewpoints on a lattice of the free
space (``world.graph: lattice``), a step of ``world.lattice_m`` apart.

Each room (not the stairwell) gets a square lattice of points at least :data:`WALL_MARGIN_M`
inside its walls, centred in the room; a point inside the footprint of a piece of floor furniture
(an object whose centre is at most :data:`FURNITURE_HEIGHT_M` above the floor and that is at least
:data:`FURNITURE_EXTENT_M` large: beds, couches, tables, counters, cabinets) is dropped, since one
cannot stand in a bed. Doorways keep their viewpoint and the stairs their chain, as in the sparse
graph. Two viewpoints of a floor are joined when they are lattice neighbours (at most
:data:`NEIGHBOUR` steps apart: the eight around a point) with no wall between them; each doorway
is joined to the nearest viewpoint of both its rooms. The objects are those of the same house on
the sparse graph (placed first, as there), so a house is the same house on either graph.
"""

from __future__ import annotations

import math

import numpy as np

from langnav.world.houses.plan import FLOOR_HEIGHT_M, FloorPlan

WALL_MARGIN_M = 0.35
"""Lattice points keep at least this distance from the walls."""
FURNITURE_HEIGHT_M = 0.95
"""An object whose centre is at most this high above its floor stands on it (floor furniture)."""
FURNITURE_EXTENT_M = 0.7
"""Floor furniture at least this large blocks the lattice points inside its footprint."""
FOOTPRINT_SCALE = 0.45
"""A footprint is a disc of this fraction of the object's extent (at most :data:`MAX_FOOTPRINT_M`)."""
MAX_FOOTPRINT_M = 0.9
"""Largest footprint radius (m)."""
NEIGHBOUR = math.sqrt(2) * 1.01
"""Longest lattice edge, in lattice steps (the diagonal neighbour)."""


def _axis(lo: float, hi: float, step: float) -> np.ndarray:
    span = hi - lo - 2 * WALL_MARGIN_M
    if span <= 0:
        return np.array([(lo + hi) / 2])
    count = int(math.floor(span / step + 1e-9)) + 1
    start = (lo + hi) / 2 - (count - 1) * step / 2
    return start + step * np.arange(count)


def lattice_viewpoints(plan: FloorPlan, objects, step: float, camera_height: float):
    """(positions, room, kind, floor, stair edges) of the lattice graph's viewpoints (see the
    module docstring); ``objects`` are the house's, for the furniture footprints."""
    pos: list[tuple[float, float, float]] = []
    room: list[int] = []
    kind: list[str] = []
    floor: list[int] = []
    stair_edges: list[tuple[int, int]] = []
    landing: dict[int, int] = {}
    top: dict[int, int] = {}

    def add(x: float, y: float, z: float, r: int, k: str, f: int) -> int:
        pos.append((x, y, z))
        room.append(r)
        kind.append(k)
        floor.append(f)
        return len(pos) - 1

    blockers = [
        (o.x, o.y, min(FOOTPRINT_SCALE * o.extent, MAX_FOOTPRINT_M), plan.rooms[o.room].floor)
        for o in objects
        if o.extent >= FURNITURE_EXTENT_M and o.z - plan.rooms[o.room].floor * FLOOR_HEIGHT_M <= FURNITURE_HEIGHT_M
    ]
    for r in plan.rooms:
        z = r.floor * FLOOR_HEIGHT_M + camera_height
        if r.type == "stairs":
            cy = (r.y0 + r.y1) / 2
            landing[r.floor] = add(r.x1 - 0.6, cy, z, r.index, "room", r.floor)
            if r.floor > 0:
                top[r.floor] = add(r.x0 + 0.5, cy, z, r.index, "room", r.floor)
            continue
        xs, ys = np.meshgrid(_axis(r.x0, r.x1, step), _axis(r.y0, r.y1, step), indexing="ij")
        xs, ys = xs.ravel(), ys.ravel()
        free = np.ones(len(xs), bool)
        for bx, by, radius, f in blockers:
            if f == r.floor:
                free &= np.hypot(xs - bx, ys - by) > radius
        if not free.any():  # a room full of furniture keeps its point farthest from it
            far = np.full(len(xs), np.inf)
            for bx, by, radius, f in blockers:
                if f == r.floor:
                    far = np.minimum(far, np.hypot(xs - bx, ys - by) - radius)
            free[int(np.argmax(far))] = True
        for x, y in zip(xs[free], ys[free]):
            add(float(x), float(y), z, r.index, "room", r.floor)
    for d in plan.doors:
        add(d.x, d.y, d.floor * FLOOR_HEIGHT_M + camera_height, d.rooms[0], "door", d.floor)
    for f in range(plan.floors - 1):
        stairs = next(r for r in plan.rooms if r.type == "stairs" and r.floor == f)
        a = landing[f]
        x0, y0, z0 = pos[a]
        chain = [a]
        for frac in (1 / 3, 2 / 3):
            x = x0 + (stairs.x0 + 0.5 - x0) * frac
            chain.append(add(x, y0, z0 + FLOOR_HEIGHT_M * frac, stairs.index, "stair", f))
        chain.append(top[f + 1])
        stair_edges += list(zip(chain[:-1], chain[1:]))
    stair_edges += [(top[f], landing[f]) for f in top if f in landing]  # across the stairwell's floor
    return (
        np.array(pos, dtype=np.float64),
        np.array(room, dtype=np.int64),
        np.array(kind),
        np.array(floor, dtype=np.int64),
        stair_edges,
    )
