"""Where the objects of a house stand: drawn per room from the room-conditional priors.

Without an ``anchors`` section in the table every object is placed on its own, by its category's
placement: at the room's centre, against a wall or anywhere, kept off the viewpoints. With one,
an instance may stand by a parent already placed in its room, as the anchors say
(:mod:`langnav.world.houses.anchors`): parents first, then their children, each at the parent's
position plus the anchor's offset in the parent's frame, with a small random deviation, and facing
as the parent does (turned by the anchor's ``turn``). A room's arrangement is mirrored (left and
right swapped) with the table's ``mirror`` probability. Furniture against a wall faces into the
room; anything else placed freely faces a random way. In an L-shaped room (a main part and a
nook, :attr:`~langnav.world.houses.plan.Room.extra`) centre and wall placements use the main part,
placements anywhere a part drawn by its area, and an anchored object stays inside the part it
stands in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from langnav.world.houses.anchors import Anchor, placement_order
from langnav.world.houses.plan import FLOOR_HEIGHT_M, FloorPlan, Room, door_gaps
from langnav.world.houses.priors import Priors

CAMERA_HEIGHT_M = 1.5
"""Camera height above the floor (the viewpoints' height, as in :mod:`langnav.world.houses.house`)."""
WALL_FACING = (0.0, math.pi, math.pi / 2, -math.pi / 2)
"""Facing (heading, radians from +y, clockwise) of an object against the y0, y1, x0 and x1 wall."""
ANCHORED_INSET_M = 0.1
"""An anchored object keeps at least this far (plus half its size, up to 0.3 m) inside its room's walls."""
DOOR_CLEARANCE_M = 0.15
"""Furniture placed against a wall keeps this far from the edges of its doors and open-plan gaps."""


@dataclass
class HouseObject:
    """An object instance: category, colour, size class, centre (m), extent (m) and room; with
    anchored placement also the way it faces, its parent (an object index, -1: none) and the
    relation to it."""

    index: int
    category: str
    colour: str
    size: str
    x: float
    y: float
    z: float
    extent: float
    room: int
    facing: float = 0.0
    """Heading (radians from +y, clockwise) its front looks to."""
    parent: int = -1
    relation: str = ""


def place_objects(plan: FloorPlan, priors: Priors, rng: np.random.Generator, pos: np.ndarray) -> list[HouseObject]:
    """Every object of the house, room by room (``pos``: the viewpoints' positions)."""
    if priors.anchors:
        return _anchored_objects(plan, priors, rng, pos)
    objects: list[HouseObject] = []
    colours = list(priors.colours)
    sizes = list(priors.sizes)
    for r in plan.rooms:
        table = priors.objects.get(r.type, {})
        base = r.floor * FLOOR_HEIGHT_M
        vps = _room_viewpoints(pos, base)
        for cat, (p, most) in table.items():
            if rng.random() >= p:
                continue
            c = priors.categories[cat]
            for _ in range(int(rng.integers(1, most + 1))):
                size = sizes[int(rng.integers(len(sizes)))]
                extent = c.size * priors.sizes[size]
                x, y, _ = _place(r, c.placement, extent, rng, vps)
                objects.append(
                    HouseObject(
                        index=len(objects),
                        category=cat,
                        colour=colours[int(rng.integers(len(colours)))],
                        size=size,
                        x=x,
                        y=y,
                        z=base + c.height,
                        extent=float(extent),
                        room=r.index,
                    )
                )
    return objects


def _room_viewpoints(pos: np.ndarray, base: float) -> np.ndarray:
    return pos[np.abs(pos[:, 2] - (base + CAMERA_HEIGHT_M)) < 0.1, :2]


def _place(r: Room, placement: str, extent: float, rng: np.random.Generator, vps: np.ndarray) -> tuple[float, float, int]:
    """A spot in the room for an object, kept off the viewpoints, and the wall it stands
    against (0..3 as :data:`WALL_FACING`, -1: none)."""
    inset = min(0.35 + extent / 4, (r.x1 - r.x0) / 2 - 0.05, (r.y1 - r.y0) / 2 - 0.05)
    best = (r.centre[0], r.centre[1], -1)
    for _ in range(12):
        side = -1
        if placement == "center":
            x, y = r.centre[0] + rng.uniform(-0.4, 0.4), r.centre[1] + rng.uniform(-0.4, 0.4)
        elif placement == "wall":
            side = int(rng.integers(4))
            lo, hi = _wall_span(r, side)
            along = rng.uniform(lo + inset, max(lo + inset, hi - inset))
            if side < 2:
                x, y = along, (r.y0 + inset if side == 0 else r.y1 - inset)
            else:
                x, y = (r.x0 + inset if side == 2 else r.x1 - inset), along
        elif r.extra:  # a room of several parts: anywhere in one of them, drawn by area
            area = np.array([(b[2] - b[0]) * (b[3] - b[1]) for b in r.parts])
            x0, y0, x1, y1 = r.parts[int(rng.choice(len(area), p=area / area.sum()))]
            pad = min(0.35 + extent / 4, (x1 - x0) / 2 - 0.05, (y1 - y0) / 2 - 0.05)
            x, y = rng.uniform(x0 + pad, x1 - pad), rng.uniform(y0 + pad, y1 - pad)
        else:
            x, y = rng.uniform(r.x0 + inset, r.x1 - inset), rng.uniform(r.y0 + inset, r.y1 - inset)
        best = (float(x), float(y), side)
        if len(vps) == 0 or np.min(np.hypot(vps[:, 0] - x, vps[:, 1] - y)) > 0.45:
            break
    return best


def _wall_span(r: Room, side: int) -> tuple[float, float]:
    """The stretch (lo, hi) of wall ``side`` (:data:`WALL_FACING` order) of the room's main part that
    is wall: the whole side, less the end that opens into the room's nook."""
    lo, hi = (r.x0, r.x1) if side < 2 else (r.y0, r.y1)
    fixed = (r.y0, r.y1, r.x0, r.x1)[side]
    for x0, y0, x1, y1 in r.extra:
        if side < 2 and abs((y1 if side == 0 else y0) - fixed) < 1e-9:
            a, b = x0, x1
        elif side >= 2 and abs((x1 if side == 2 else x0) - fixed) < 1e-9:
            a, b = y0, y1
        else:
            continue
        a, b = max(a, lo), min(b, hi)
        if b > a:  # a nook sits at one end of the side
            lo, hi = (b, hi) if a - lo < hi - b else (lo, a)
    return lo, hi


def _wall_stretches(plan: FloorPlan, r: Room) -> list[list[tuple[float, float]]]:
    """Per wall of the room's main part (:data:`WALL_FACING` order), the stretches (lo, hi) that are
    wall: its :func:`_wall_span` less every door and open-plan gap in it (and
    :data:`DOOR_CLEARANCE_M` either side), so that nothing stands in a doorway or against an
    opening, where it would be seen from behind."""
    fixed = (r.y0, r.y1, r.x0, r.x1)
    out: list[list[tuple[float, float]]] = []
    for side in range(4):
        along_x = side < 2
        gaps = sorted(door_gaps(plan.doors, r, along_x, fixed[side], DOOR_CLEARANCE_M))
        lo, hi = _wall_span(r, side)
        stretches = []
        for g0, g1 in gaps + [(hi, hi)]:
            if min(g0, hi) - lo > 1e-6:
                stretches.append((lo, min(g0, hi)))
            lo = max(lo, g1)
        out.append(stretches)
    return out


def _against_wall(r: Room, stretches: list[list[tuple[float, float]]], extent: float, rng: np.random.Generator, vps: np.ndarray) -> tuple[float, float, int]:
    """A spot against a wall for an object ``extent`` long (a stretch of wall drawn by its length
    among those it fits, the whole object along it, its back :data:`ANCHORED_INSET_M` off it), kept
    off the viewpoints; and the wall (``stretches``: :func:`_wall_stretches`)."""
    flat = [(side, lo, hi) for side, s in enumerate(stretches) for lo, hi in s]
    if not flat:  # every wall is an opening: the main part's own spans
        flat = [(side, *_wall_span(r, side)) for side in range(4)]
    lengths = np.array([hi - lo for _, lo, hi in flat])
    fits = lengths >= extent + 2 * ANCHORED_INSET_M
    weights = lengths * fits if fits.any() else lengths
    depth = ANCHORED_INSET_M + min(extent, 0.6) / 2
    best = (r.centre[0], r.centre[1], -1)
    for _ in range(12):
        side, lo, hi = flat[int(rng.choice(len(flat), p=weights / weights.sum()))]
        half = min(extent / 2 + ANCHORED_INSET_M, (hi - lo) / 2)
        along = rng.uniform(lo + half, max(lo + half, hi - half))
        out = min(depth, (r.y1 - r.y0 if side < 2 else r.x1 - r.x0) / 2)
        if side < 2:
            x, y = along, (r.y0 + out if side == 0 else r.y1 - out)
        else:
            x, y = (r.x0 + out if side == 2 else r.x1 - out), along
        best = (float(x), float(y), side)
        if len(vps) == 0 or np.min(np.hypot(vps[:, 0] - x, vps[:, 1] - y)) > 0.45:
            break
    return best


def _anchored_objects(plan: FloorPlan, priors: Priors, rng: np.random.Generator, pos: np.ndarray) -> list[HouseObject]:
    objects: list[HouseObject] = []
    colours = list(priors.colours)
    sizes = list(priors.sizes)
    anchors = priors.anchors
    for r in plan.rooms:
        table = priors.objects.get(r.type, {})
        base = r.floor * FLOOR_HEIGHT_M
        vps = _room_viewpoints(pos, base)
        stretches = _wall_stretches(plan, r)
        counts = {cat: int(rng.integers(1, most + 1)) for cat, (p, most) in table.items() if rng.random() < p}
        sign = -1.0 if rng.random() < anchors.mirror else 1.0
        here: dict[str, list[int]] = {}
        for cat in placement_order(anchors, list(counts)):
            c = priors.categories[cat]
            around: dict[int, list[int]] = {}
            for _ in range(counts[cat]):
                size = sizes[int(rng.integers(len(sizes)))]
                extent = float(c.size * priors.sizes[size])
                colour = colours[int(rng.integers(len(colours)))]
                anchor, parent = _draw_anchor(anchors.place.get(cat, ()), here, objects, rng)
                z = base + c.height + (anchor.up if anchor else 0.0)
                if anchor is None:
                    if c.placement == "wall":
                        x, y, side = _against_wall(r, stretches, extent, rng, vps)
                    else:
                        x, y, side = _place(r, c.placement, extent, rng, vps)
                    facing = WALL_FACING[side] if side >= 0 else float(rng.uniform(-math.pi, math.pi))
                    obj = HouseObject(len(objects), cat, colour, size, x, y, z, extent, r.index, facing)
                else:
                    obj = HouseObject(len(objects), cat, colour, size, 0.0, 0.0, z, extent, r.index, 0.0, parent.index, anchor.relation)
                    if anchor.relation == "around":
                        around.setdefault(parent.index, []).append(len(objects))
                    else:
                        _stand_by(obj, parent, anchor, sign, anchors.jitter, r, rng)
                objects.append(obj)
                here.setdefault(cat, []).append(obj.index)
            for parent_index, members in around.items():
                for k, i in enumerate(members):
                    _stand_around(objects[i], objects[parent_index], priors.anchors.place[cat], k, len(members), anchors.jitter, r, rng)
    return objects


def _draw_anchor(options: tuple[Anchor, ...], here: dict[str, list[int]], objects: list[HouseObject], rng: np.random.Generator) -> tuple[Anchor | None, HouseObject | None]:
    """The anchor an instance takes and the parent instance it stands by (None, None: placed
    freely): in order, an option whose parent the room holds is taken with its probability."""
    for a in options:
        parents = here.get(a.parent)
        if parents and rng.random() < a.p:
            return a, objects[parents[int(rng.integers(len(parents)))]]
    return None, None


def _frame(facing: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (x, y) of "right" (as seen by a person facing the object's front) and "front"."""
    front = np.array([math.sin(facing), math.cos(facing)])
    right = np.array([-front[1], front[0]])  # the viewer looks along -front; their right is front turned 90° anticlockwise
    return right, front


def footprint_half(obj: HouseObject) -> tuple[float, float]:
    """Half extents (x, y) of the axis-aligned box around an object's footprint: a rectangle as
    long as its size across its front and at most 0.6 m deep, turned to its facing."""
    half_w, half_d = obj.extent / 2, min(obj.extent, 0.6) / 2
    sx, sy = abs(math.cos(obj.facing)), abs(math.sin(obj.facing))  # |side| = (cos, sin), |front| = (sin, cos)
    return sx * half_w + sy * half_d, sy * half_w + sx * half_d


def _clamp(obj: HouseObject, r: Room) -> None:
    """Keep the whole footprint :data:`ANCHORED_INSET_M` inside the room part it stands in (or
    centred, if it cannot fit)."""
    hx, hy = footprint_half(obj)
    x0, y0, x1, y1 = r.part_at(obj.x, obj.y)
    for axis, lo, hi, h in (("x", x0, x1, hx), ("y", y0, y1, hy)):
        inset = min(h + ANCHORED_INSET_M, (hi - lo) / 2)
        setattr(obj, axis, float(np.clip(getattr(obj, axis), lo + inset, hi - inset)))


def _stand_by(obj: HouseObject, parent: HouseObject, a: Anchor, sign: float, jitter: float, r: Room, rng: np.random.Generator) -> None:
    right, front = _frame(parent.facing)
    dr = sign * (a.right + rng.uniform(-a.spread_right, a.spread_right)) + rng.normal(0.0, jitter)
    df = a.front + rng.uniform(-a.spread_front, a.spread_front) + rng.normal(0.0, jitter)
    obj.x, obj.y = (float(v) for v in np.array([parent.x, parent.y]) + dr * right + df * front)
    obj.facing = float(parent.facing + a.turn)
    _clamp(obj, r)


def _stand_around(obj: HouseObject, parent: HouseObject, options: tuple[Anchor, ...], k: int, n: int, jitter: float, r: Room, rng: np.random.Generator) -> None:
    a = next(o for o in options if o.relation == "around" and o.parent == parent.category)
    radius = max(math.hypot(a.right, a.front), 0.05)
    angle = parent.facing + 2 * math.pi * k / n + rng.normal(0.0, jitter / radius)
    obj.x = float(parent.x + radius * math.sin(angle) + rng.normal(0.0, jitter))
    obj.y = float(parent.y + radius * math.cos(angle) + rng.normal(0.0, jitter))
    obj.facing = float(angle + math.pi)  # it faces the parent
    _clamp(obj, r)
