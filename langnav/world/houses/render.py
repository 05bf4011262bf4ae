"""Top-down map PNGs of a house: rooms, walls, doors, graph, objects, and optionally a trajectory."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from langnav.errors import LangnavError
from langnav.io import write_bytes
from langnav.world.houses.house import House

PX_PER_M = 40
"""Map scale."""
_ROOM_COLOURS = [
    (230, 216, 173), (180, 229, 255), (193, 182, 255), (152, 251, 152), (230, 230, 250), (204, 235, 255),
    (255, 228, 196), (221, 160, 221), (176, 224, 230), (240, 230, 140), (250, 235, 215), (211, 211, 211),
]


TITLE_PX = 30
"""Height of the title band above the floors."""


def _frame(house: House) -> tuple[float, float, int, int]:
    """(x_min, y_max) of the drawn area (m) and the width and height (px) of one floor's panel."""
    xs = np.array([[b[0], b[2]] for r in house.plan.rooms for b in r.parts])
    ys = np.array([[b[1], b[3]] for r in house.plan.rooms for b in r.parts])
    x_min, x_max, y_min, y_max = xs.min() - 1, xs.max() + 1, ys.min() - 1, ys.max() + 1
    return float(x_min), float(y_max), int((x_max - x_min) * PX_PER_M), int((y_max - y_min) * PX_PER_M)


def pixel_of(house: House) -> Callable[[float, float, int], tuple[int, int]]:
    """The pixel ``(column, row)`` of a point ``(x, y)`` (m) of floor ``f`` on :func:`render_house`'s
    map of ``house`` (floors side by side, below the title band)."""
    x_min, y_max, fw, _ = _frame(house)

    def px(x: float, y: float, f: int) -> tuple[int, int]:
        return int((x - x_min) * PX_PER_M) + f * fw, int((y_max - y) * PX_PER_M) + TITLE_PX

    return px


def render_house(
    house: House,
    path: str | Path | None = None,
    *,
    trajectory: Sequence[int] | None = None,
    reference: Sequence[int] | None = None,
    goals: Sequence[int] | None = None,
    labels: bool = True,
    objects: bool = True,
) -> np.ndarray:
    """Draw every floor side by side (BGR image); writes a PNG when ``path`` is given.

    ``reference`` (a reference path) is drawn as a thick light-blue polyline under the trajectory,
    and ``goals`` (the viewpoints where stopping succeeds) as blue rings, both local indices.

    ``trajectory`` is a sequence of local viewpoint indices, drawn as a red polyline from a green
    start to a red end.
    """
    plan = house.plan
    pos = house.scan.positions
    _, _, fw, fh = _frame(house)
    img = np.full((fh + TITLE_PX, fw * plan.floors, 3), 255, dtype=np.uint8)
    px = pixel_of(house)
    types = sorted({r.type for r in plan.rooms})
    for r in plan.rooms:
        colour = _ROOM_COLOURS[types.index(r.type) % len(_ROOM_COLOURS)]
        for x0, y0, x1, y1 in r.parts:
            cv2.rectangle(img, px(x0, y1, r.floor), px(x1, y0, r.floor), colour, -1)
    for x0, y0, x1, y1, f in plan.walls:
        cv2.line(img, px(x0, y0, int(f)), px(x1, y1, int(f)), (40, 40, 40), 3)
    floor = house.vp_floor
    for u, v in house.scan.edges:
        if floor[u] != floor[v]:
            continue  # the stair chain's top step: drawn on its own floor only
        cv2.line(img, px(*pos[u, :2], int(floor[u])), px(*pos[v, :2], int(floor[v])), (150, 150, 150), 1)
    for i, p in enumerate(pos):
        cv2.circle(img, px(p[0], p[1], int(floor[i])), 3, (90, 90, 90), -1)
    if objects and house.anchored:
        _draw_furnished(img, house, px)
    elif objects:
        for o in house.objects:
            f = plan.rooms[o.room].floor
            cv2.circle(img, px(o.x, o.y, f), 2, (0, 120, 255), -1)
    if labels:
        for r in plan.rooms:
            cx, cy = px(r.x0 + 0.15, (r.y0 + r.y1) / 2, r.floor)
            cv2.putText(img, r.type, (cx, cy), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
        for f in range(plan.floors):
            cv2.putText(img, f"{house.name} floor {f}", (f * fw + 5, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    if reference is not None and len(reference):
        r = [int(v) for v in reference]
        for a, b in zip(r[:-1], r[1:]):
            cv2.line(img, px(*pos[a, :2], int(floor[a])), px(*pos[b, :2], int(floor[b])), REFERENCE_COLOUR, 5)
    for g in goals if goals is not None else ():
        cv2.circle(img, px(*pos[int(g), :2], int(floor[int(g)])), 8, GOAL_COLOUR, 2)
    if trajectory is not None and len(trajectory):
        t = [int(v) for v in trajectory]
        for a, b in zip(t[:-1], t[1:]):
            cv2.line(img, px(*pos[a, :2], int(floor[a])), px(*pos[b, :2], int(floor[b])), (0, 0, 220), 2)
        cv2.circle(img, px(*pos[t[0], :2], int(floor[t[0]])), 6, (0, 170, 0), -1)
        cv2.circle(img, px(*pos[t[-1], :2], int(floor[t[-1]])), 6, (0, 0, 220), -1)
    if path is not None:
        write_image(path, img)
    return img


REFERENCE_COLOUR = (235, 190, 120)
"""BGR of a reference path (light blue)."""
GOAL_COLOUR = (200, 90, 0)
"""BGR of a goal viewpoint's ring (blue)."""
FURNITURE_COLOUR = (120, 150, 180)
"""BGR fill of a piece of floor furniture on the map."""
ANCHOR_COLOUR = (0, 150, 255)
"""BGR of an anchored object and of the line to its parent."""


def _draw_furnished(img: np.ndarray, house: House, px) -> None:
    """Floor furniture as its footprint (a rectangle along its facing: as long as its size, at
    most 0.6 m deep), anchored objects as dots joined to their parents, the rest as dots."""
    from langnav.world.houses.lattice import FURNITURE_EXTENT_M, FURNITURE_HEIGHT_M
    from langnav.world.houses.plan import FLOOR_HEIGHT_M

    plan = house.plan
    for o in house.objects:
        f = plan.rooms[o.room].floor
        if o.extent >= FURNITURE_EXTENT_M and o.z - f * FLOOR_HEIGHT_M <= FURNITURE_HEIGHT_M:
            c = np.array([o.x, o.y])
            front = np.array([np.sin(o.facing), np.cos(o.facing)])
            side = np.array([-front[1], front[0]])
            half_w, half_d = o.extent / 2, min(o.extent, 0.6) / 2
            corners = [c + a * half_w * side + b * half_d * front for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            poly = np.array([px(x, y, f) for x, y in corners], dtype=np.int32)
            cv2.fillPoly(img, [poly], FURNITURE_COLOUR)
            cv2.polylines(img, [poly], True, (60, 80, 100), 1)
            tip = c + half_d * front  # its front
            cv2.line(img, px(*c, f), px(*tip, f), (60, 80, 100), 1)
    for o in house.objects:
        f = plan.rooms[o.room].floor
        if o.parent >= 0:
            parent = house.objects[o.parent]
            cv2.line(img, px(o.x, o.y, f), px(parent.x, parent.y, f), ANCHOR_COLOUR, 1)
            cv2.circle(img, px(o.x, o.y, f), 2, ANCHOR_COLOUR, -1)
        else:
            cv2.circle(img, px(o.x, o.y, f), 2, (0, 120, 255), -1)


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
"""File types a map can be written as."""


def write_image(path: str | Path, img: np.ndarray) -> Path:
    """Write a BGR image atomically, in the format its suffix names (one of :data:`IMAGE_SUFFIXES`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise LangnavError(f"{path}: a map is written as {', '.join(IMAGE_SUFFIXES)}, not {suffix or 'a name without a suffix'}")
    ok, buf = cv2.imencode(suffix, img)
    if not ok:
        raise LangnavError(f"{path}: could not encode the map as {suffix}")
    return write_bytes(path, buf.tobytes())
