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
from langnav.world.houses.viewpoints import place_viewpoints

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
    blockers = [
        (o.x, o.y, min(FOOTPRINT_SCALE * o.extent, MAX_FOOTPRINT_M), plan.rooms[o.room].floor)
        for o in objects
        if o.extent >= FURNITURE_EXTENT_M and o.z - plan.rooms[o.room].floor * FLOOR_HEIGHT_M <= FURNITURE_HEIGHT_M
    ]

    def free_points(r):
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
        return zip(xs[free], ys[free])

    pos, room, kind, floor, stair_edges, landing, top = place_viewpoints(plan, free_points, camera_height)
    stair_edges += [(top[f], landing[f]) for f in top if f in landing]  # across the stairwell's floor
    return pos, room, kind, floor, stair_edges
