"""Where a house's viewpoints stand, whichever graph it has: the points of each room (a grid for
the sparse graph, a lattice of the free space for the finer one), one at every doorway, a landing
and a top in each stairwell, and a chain of two stair viewpoints rising from one floor's landing to
the next floor's top."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from langnav.world.houses.plan import FLOOR_HEIGHT_M, FloorPlan, Room


def place_viewpoints(plan: FloorPlan, room_points: Callable[[Room], Iterable[tuple[float, float]]], camera_height: float):
    """(positions, room, kind, floor, stair edges) of a house's viewpoints: ``room_points(room)``
    gives each room's (x, y) points (stairwells excepted), in order."""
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

    for r in plan.rooms:
        z = r.floor * FLOOR_HEIGHT_M + camera_height
        if r.type == "stairs":
            cy = (r.y0 + r.y1) / 2
            landing[r.floor] = add(r.x1 - 0.6, cy, z, r.index, "room", r.floor)
            if r.floor > 0:
                top[r.floor] = add(r.x0 + 0.5, cy, z, r.index, "room", r.floor)
            continue
        for x, y in room_points(r):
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
    arrays = (np.array(pos, dtype=np.float64), np.array(room, dtype=np.int64), np.array(kind), np.array(floor, dtype=np.int64))
    return (*arrays, stair_edges, landing, top)
