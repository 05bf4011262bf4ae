"""Top-down maps of object search: a house with a path, the goal's instances and its success viewpoints.

:func:`goal_map` draws on :func:`~langnav.world.houses.render.render_house` (rooms, walls, graph,
objects; the path red from a green start to a red end) and adds

* the goal category's instances as magenta dots, numbered among the instances of their category
  in the house's object order (:func:`instance_numbers`, the numbering the REPL's step log uses);
* its success viewpoints (those that see an instance within the success distance) as cyan rings;
* optional marks: yellow squares on viewpoints with a short label (the failure report marks where
  a failure happened, e.g. the STOP on a false detection);

and a legend band below the floors: the caller's lines first (what the map shows), then the
colour key. Used by ``langnav repl --task objectnav``'s ``:map`` and by the failure report
(:mod:`~langnav.tasks.objectnav.failures`).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from langnav.world.houses.house import House
from langnav.world.houses.render import pixel_of, render_house

INSTANCE_BGR = (200, 0, 200)
"""Colour of the goal's instances (magenta)."""
SUCCESS_BGR = (200, 160, 0)
"""Colour of the success-viewpoint rings (cyan)."""
MARK_BGR = (0, 200, 255)
"""Colour of marked viewpoints (yellow)."""
TEXT_BGR = (0, 0, 0)
"""Colour of the legend text."""
SUCCESS_RING_PX, INSTANCE_DOT_PX, MARK_HALF_PX = 9, 6, 13
"""Radius of a success ring, radius of an instance dot, half the side of a mark (pixels; outside the ring)."""
LEGEND_LINE_PX = 18
"""Height of one legend line."""
_FONT, _LEGEND_SCALE = cv2.FONT_HERSHEY_SIMPLEX, 0.4
_IRREGULAR = {"mouse": "mice", "knife": "knives", "shelf": "shelves", "person": "people"}


def plural(name: str) -> str:
    """The plural of an object name ("cup" → "cups", "wine glass" → "wine glasses", "knife" → "knives")."""
    head, _, last = name.rpartition(" ")
    if last in _IRREGULAR:
        out = _IRREGULAR[last]
    elif last.endswith(("s", "sh", "ch", "x", "z")):
        out = last + "es"
    elif last.endswith("y") and last[-2:-1] not in ("a", "e", "i", "o", "u", ""):
        out = last[:-1] + "ies"
    else:
        out = last + "s"
    return f"{head} {out}" if head else out


def map_pixel(house: House, x: float, y: float, floor: int) -> tuple[int, int]:
    """The pixel of a point (m) of a floor on the house's map."""
    return pixel_of(house)(x, y, floor)


def instance_numbers(house: House) -> dict[int, int]:
    """Object index → its number among the instances of its category (1, 2, ... in object order)."""
    out: dict[int, int] = {}
    count: dict[str, int] = {}
    for o in house.objects:
        count[o.category] = count.get(o.category, 0) + 1
        out[o.index] = count[o.category]
    return out


def legend_band(text: str, width: int) -> np.ndarray:
    """A white BGR band holding ``text`` (paragraphs split at newlines) wrapped to ``width`` pixels."""
    lines: list[str] = []
    for paragraph in text.split("\n"):
        line = ""
        for word in paragraph.split():
            trial = f"{line} {word}".strip()
            if line and cv2.getTextSize(trial, _FONT, _LEGEND_SCALE, 1)[0][0] > width - 10:
                lines.append(line)
                trial = word
            line = trial
        lines.append(line)
    band = np.full((LEGEND_LINE_PX * len(lines) + 6, width, 3), 255, np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(band, line, (5, 16 + LEGEND_LINE_PX * i), _FONT, _LEGEND_SCALE, TEXT_BGR, 1, cv2.LINE_AA)
    return band


def goal_map(
    house: House,
    trajectory: Sequence[int] | None = None,
    *,
    category: str | None = None,
    success: Sequence[int] = (),
    marks: Sequence[tuple[int, str]] = (),
    caption: str = "",
    path_name: str = "the search",
) -> np.ndarray:
    """BGR map of ``house`` with a path (local viewpoints), the instances of ``category`` (numbered)
    and its success viewpoints ``success`` (local) ringed, ``marks`` ((local viewpoint, label))
    boxed, and a legend band: ``caption``, then the colour key (``path_name`` names the path)."""
    img = render_house(house, trajectory=trajectory)
    px = pixel_of(house)
    pos = house.scan.positions
    key = []
    if category is not None:
        for v in success:
            cv2.circle(img, px(pos[v, 0], pos[v, 1], int(house.vp_floor[v])), SUCCESS_RING_PX, SUCCESS_BGR, 2, cv2.LINE_AA)
        numbers = instance_numbers(house)
        instances = [o for o in house.objects if o.category == category]
        for o in instances:
            p = px(o.x, o.y, house.plan.rooms[o.room].floor)
            cv2.circle(img, p, INSTANCE_DOT_PX, INSTANCE_BGR, -1, cv2.LINE_AA)
            cv2.putText(img, str(numbers[o.index]), (p[0] + 7, p[1] - 5), _FONT, 0.45, INSTANCE_BGR, 1, cv2.LINE_AA)
        key.append(f"magenta: the {len(instances)} {plural(category) if len(instances) != 1 else category} (numbered); cyan rings: the {len(success)} viewpoints that see one")
    for v, label in marks:
        cx, cy = px(pos[v, 0], pos[v, 1], int(house.vp_floor[v]))
        cv2.rectangle(img, (cx - MARK_HALF_PX, cy - MARK_HALF_PX), (cx + MARK_HALF_PX, cy + MARK_HALF_PX), MARK_BGR, 2, cv2.LINE_AA)
        if label:
            cv2.putText(img, label, (cx + MARK_HALF_PX + 2, cy + MARK_HALF_PX + 10), _FONT, 0.4, TEXT_BGR, 1, cv2.LINE_AA)
    if marks:
        labels = "; ".join(dict.fromkeys(label for _, label in marks if label))
        key.append(f"yellow squares: {labels or 'marked viewpoints'}")
    key.append(f"red: {path_name} (green: its start)")
    legend = "; ".join(key)
    text = f"{caption}\n{legend}" if caption else legend
    return np.ascontiguousarray(np.concatenate([img, legend_band(text, img.shape[1])], axis=0))
