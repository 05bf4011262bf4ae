"""Are the objects an instruction names really on or beside its route? (procedural houses only)

An object category named in the text (with its colour when a colour word comes right before it)
counts as grounded when an object of that category (and colour) lies within
:data:`~langnav.world.houses.annotate.LANDMARK_RANGE_M` of a route viewpoint, in a room of that
viewpoint, or within :data:`~langnav.world.houses.annotate.STOP_RANGE_M` of the goal — the same
rule the procedural annotator follows when it picks landmarks.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from langnav.world.houses.annotate import LANDMARK_RANGE_M, STOP_RANGE_M, viewpoint_rooms
from langnav.world.houses.house import House


@dataclass
class LandmarkCheck:
    """Counts of named objects and how many of them are on or beside the route."""

    mentioned: int = 0
    grounded: int = 0

    @property
    def share(self) -> float:
        """Grounded share of the mentioned objects (1.0 when none were mentioned)."""
        return self.grounded / self.mentioned if self.mentioned else 1.0


def mentions(text: str, categories: Sequence[str], colours: Sequence[str]) -> list[tuple[str, str | None]]:
    """(category, colour or None) of every object named in ``text``, longest category names first."""
    names = sorted(categories, key=len, reverse=True)
    pattern = re.compile(r"\b(?:(" + "|".join(map(re.escape, colours)) + r")\s+)?(" + "|".join(map(re.escape, names)) + r")s?\b")
    return [(m.group(2), m.group(1)) for m in pattern.finditer(text.lower())]


def grounded(house: House, route: np.ndarray, category: str, colour: str | None) -> bool:
    """Whether an object of ``category`` (and ``colour``) is on or beside ``route`` (local indices)."""
    pos = house.scan.positions[route]
    rooms = [set(viewpoint_rooms(house, int(v))) for v in route]
    goal_rooms = rooms[-1]
    for o in house.objects:
        if o.category != category or (colour is not None and o.colour != colour):
            continue
        d = np.hypot(pos[:, 0] - o.x, pos[:, 1] - o.y)
        if any(d[j] <= LANDMARK_RANGE_M and o.room in rooms[j] for j in range(len(route))):
            return True
        if o.room in goal_rooms and math.hypot(pos[-1, 0] - o.x, pos[-1, 1] - o.y) <= STOP_RANGE_M:
            return True
    return False


def check_landmarks(houses: dict[str, House], items: Sequence[tuple[str, np.ndarray, str]], categories: Sequence[str], colours: Sequence[str], *, with_colour: bool = True) -> LandmarkCheck:
    """Check (scan, local route, instruction) triples; see the module docstring.

    ``with_colour=False`` checks the category only (the procedural perception features carry no
    colour, so a speaker can only guess colours)."""
    out = LandmarkCheck()
    for scan, route, text in items:
        for category, colour in mentions(text, categories, colours):
            out.mentioned += 1
            out.grounded += grounded(houses[scan], np.asarray(route), category, colour if with_colour else None)
    return out


def landmark_labels(house: House, categories: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per local viewpoint, which categories the check above would accept there: (n, C) bool
    within :data:`LANDMARK_RANGE_M` (any route step) and within :data:`STOP_RANGE_M` (the goal),
    both in a room of the viewpoint. Training targets for the speaker's landmark head."""
    index = {c: k for k, c in enumerate(categories)}
    n = house.scan.num_viewpoints
    near = np.zeros((n, len(categories)), dtype=bool)
    stop = np.zeros_like(near)
    objs = [o for o in house.objects if o.category in index]
    if not objs:
        return near, stop
    xy = np.array([(o.x, o.y) for o in objs])
    cat = np.array([index[o.category] for o in objs])
    room = np.array([o.room for o in objs])
    pos = house.scan.positions[:, :2]
    dist = np.hypot(pos[:, None, 0] - xy[None, :, 0], pos[:, None, 1] - xy[None, :, 1])  # (n, O)
    same = np.zeros_like(dist, dtype=bool)
    for v in range(n):
        same[v] = np.isin(room, viewpoint_rooms(house, v))
    for ok, rng in ((near, LANDMARK_RANGE_M), (stop, STOP_RANGE_M)):
        v, o = np.nonzero(same & (dist <= rng))
        ok[v, cat[o]] = True
    return near, stop


def landmark_words(vocab: Sequence[str], categories: Sequence[str], exclude: Sequence[str]) -> list[tuple[int, int]]:
    """(token id, category index) of the word that starts each category's mention in text.

    That is the first word of the category name that is in ``vocab`` and is neither in ``exclude``
    (colour and room names, e.g. "orange", "dining", "toilet") nor part of another category's name,
    e.g. "teddy" for "teddy bear" ("bear" is also a verb), "table" for "dining table". Categories
    without such a word are left out."""
    ids = {w: i for i, w in enumerate(vocab)}
    banned = {w for e in exclude for w in e.split()}
    count: dict[str, int] = {}
    for c in categories:
        for w in set(c.split()):
            count[w] = count.get(w, 0) + 1
    out = []
    for k, c in enumerate(categories):
        for w in c.split():
            if w in ids and w not in banned and count[w] == 1:
                out.append((ids[w], k))
                break
    return out
