"""The finer navigation graph for object search and RoomNav: viewpoints on a lattice of the free
space (``world.graph: lattice``), a step of ``world.lattice_m`` apart.

Each room (not the stairwell) gets a square lattice of points at least :data:`WALL_MARGIN_M`
inside its walls, centred in the room (an L-shaped room's nook continues its main part's lattice);
a point inside the footprint of a piece of floor furniture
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


def _extend(r, xs: np.ndarray, ys: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The main part's lattice continued into the room's other parts: the points of the same
    lattice (same phase) inside a part and :data:`WALL_MARGIN_M` from its outer walls (a part's edge
    shared with the main part is open, so its points may come nearer to it)."""
    x_phase, y_phase = xs.min(), ys.min()
    more_x, more_y = [xs], [ys]
    main = r.parts[0]
    for x0, y0, x1, y1 in r.extra:
        lo = [x0 + WALL_MARGIN_M, y0 + WALL_MARGIN_M]
        hi = [x1 - WALL_MARGIN_M, y1 - WALL_MARGIN_M]
        # the edge the part shares with the main part is no wall: points reach to it
        if abs(y0 - main[3]) < 1e-6:
            lo[1] = y0
        if abs(y1 - main[1]) < 1e-6:
            hi[1] = y1
        if abs(x0 - main[2]) < 1e-6:
            lo[0] = x0
        if abs(x1 - main[0]) < 1e-6:
            hi[0] = x1
        gx = x_phase + step * np.arange(math.ceil((lo[0] - x_phase) / step - 1e-9), math.floor((hi[0] - x_phase) / step + 1e-9) + 1)
        gy = y_phase + step * np.arange(math.ceil((lo[1] - y_phase) / step - 1e-9), math.floor((hi[1] - y_phase) / step + 1e-9) + 1)
        px, py = np.meshgrid(gx, gy, indexing="ij")
        keep = ~((px > main[0]) & (px < main[2]) & (py > main[1]) & (py < main[3])).ravel()
        more_x.append(px.ravel()[keep])
        more_y.append(py.ravel()[keep])
    return np.concatenate(more_x), np.concatenate(more_y)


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
        if r.extra:
            xs, ys = _extend(r, xs, ys, step)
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
