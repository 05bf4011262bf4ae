"""Anchored placement as data: where an object stands relative to the furniture it belongs to.

A prior table's optional ``anchors`` section says, per object category, the parents it may be
placed by and how (the remote on the coffee table, the mug beside the coffee maker, chairs around
the dining table)::

    anchors:
      jitter: 0.05      # m, standard deviation of every anchored placement's deviation
      mirror: 0.2       # probability that a room's arrangement is mirrored (left and right swap)
      place:
        cup:
          - {parent: coffee maker, relation: beside, offset: [0.3, 0.05], p: 0.5}
          - {parent: dining table, relation: "on", offset: [0, 0], spread: [0.5, 0.3], p: 0.2}

**The parent's frame.** Every object faces somewhere (its front: furniture against a wall faces
into the room). An offset ``[right, front]`` (or ``[right, front, up]``) is in metres in the frame
of a person looking at the parent's front: ``right`` to that person's right, ``front`` out of the
parent's front towards the person, ``up`` added to the child's height (its category's centre
height otherwise). ``spread`` widens the offset by a uniform draw of ± that much on each axis.

**Relations** (the annotator's words; YAML reads an unquoted ``on`` as true, so write ``"on"``): ``on``, ``beside``, ``in front of``, ``above``, ``below``,
``in`` (inside a cluster: fruit in the bowl), ``facing`` (the TV across from the couch, turned to
face it) and ``around`` (the instances that chose it stand evenly around the parent at
distance ``|offset|``, each facing it). A child faces as its parent does, turned by ``turn``
degrees (``facing``: 180 unless given).

**Choosing.** Each instance of a category (the room's ``objects`` table decides how many) tries
the options in order: one whose parent the room holds is taken with its probability ``p``, else
the next; an instance that takes none is placed freely, as without anchors. So a mug can stand
beside the coffee maker in a kitchen and on the coffee table in a living room. Parents are placed before their children
(:func:`placement_order`); a cycle of parents, a parent or child that is not a category, or an
offset that reaches farther than any room is long are errors naming the entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from langnav.errors import DataError

RELATIONS = ("on", "beside", "in front of", "above", "below", "in", "facing", "around")
"""The words an anchor's relation may use."""
MAX_JITTER_M = 1.0
"""Largest ``anchors.jitter`` (m): a deviation is small by definition."""


@dataclass(frozen=True)
class Anchor:
    """One way a category stands by a parent (see the module docstring)."""

    parent: str
    relation: str
    right: float
    front: float
    up: float
    p: float
    turn: float
    """Radians added to the parent's facing to give the child's."""
    spread_right: float = 0.0
    spread_front: float = 0.0

    @property
    def reach(self) -> float:
        """Farthest horizontal distance (m) of the child from its parent."""
        return math.hypot(abs(self.right) + self.spread_right, abs(self.front) + self.spread_front)


@dataclass(frozen=True)
class Anchors:
    """The parsed ``anchors`` section: options per child category, jitter and mirror probability."""

    place: dict[str, tuple[Anchor, ...]]
    jitter: float = 0.05
    mirror: float = 0.0

    def __bool__(self) -> bool:
        return bool(self.place)


NO_ANCHORS = Anchors(place={})
"""A table without an ``anchors`` section: every object is placed freely."""


def _numbers(value, where: str, name: str, sizes: tuple[int, ...]) -> list[float]:
    if not isinstance(value, list) or len(value) not in sizes or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        raise DataError(f"{name} must be a list of {' or '.join(map(str, sizes))} numbers (m), not {value!r:.60}", record=where)
    out = [float(x) for x in value]
    if not all(math.isfinite(x) for x in out):
        raise DataError(f"{name} {value!r:.60} must be finite", record=where)
    return out


def parse_anchors(raw, categories: set[str], longest_side_m: float) -> Anchors:
    """The ``anchors`` section (None: :data:`NO_ANCHORS`), checked against the table's categories
    and its longest room side; a fault is a :class:`DataError` naming the entry (the caller adds
    the file)."""
    if raw is None:
        return NO_ANCHORS
    if not isinstance(raw, dict) or set(raw) - {"jitter", "mirror", "place"}:
        raise DataError("must be a mapping with 'place' and optionally 'jitter' and 'mirror'", record="anchors")
    jitter = float(raw.get("jitter", 0.05))
    mirror = float(raw.get("mirror", 0.0))
    if not 0.0 <= jitter <= MAX_JITTER_M:
        raise DataError(f"jitter {jitter:g} must be in 0..{MAX_JITTER_M:g} m", record="anchors.jitter")
    if not 0.0 <= mirror <= 1.0:
        raise DataError(f"probability {mirror:g} is not in [0, 1]", record="anchors.mirror")
    place: dict[str, tuple[Anchor, ...]] = {}
    for child, options in (raw.get("place") or {}).items():
        where = f"anchors.place.{child}"
        if child not in categories:
            raise DataError(f"unknown object category {child!r}", record=where)
        if not isinstance(options, list) or not options:
            raise DataError("must be a non-empty list of {parent, relation, offset, p}", record=where)
        place[child] = tuple(_anchor(o, f"{where}[{i}]", child, categories, longest_side_m) for i, o in enumerate(options))
    anchors = Anchors(place=place, jitter=jitter, mirror=mirror)
    placement_order(anchors, sorted(categories))  # a cycle is an error here, not at generation
    return anchors


def _anchor(o, where: str, child: str, categories: set[str], longest: float) -> Anchor:
    if not isinstance(o, dict):
        raise DataError(f"expected a mapping {{parent, relation, offset, p}}, got {o!r:.60}", record=where)
    unknown = set(o) - {"parent", "relation", "offset", "p", "turn", "spread"}
    missing = {"parent", "relation", "offset", "p"} - set(o)
    if unknown or missing:
        raise DataError(f"unknown keys {sorted(unknown)} / missing keys {sorted(missing)}", record=where)
    if isinstance(o["relation"], bool):  # YAML 1.1 reads an unquoted on / off / yes / no as a boolean
        raise DataError(f"relation {o['relation']!r}: YAML reads an unquoted on as true; write relation: \"on\"", record=where)
    parent, relation = str(o["parent"]), str(o["relation"])
    if parent not in categories:
        raise DataError(f"parent {parent!r} is not an object category", record=where)
    if parent == child:
        raise DataError(f"{child!r} cannot be its own parent", record=where)
    if relation not in RELATIONS:
        raise DataError(f"relation {relation!r} is not one of {', '.join(RELATIONS)}", record=where)
    offset = _numbers(o["offset"], where, "offset", (2, 3))
    spread = _numbers(o.get("spread", [0.0, 0.0]), where, "spread", (2,))
    if min(spread) < 0:
        raise DataError(f"spread {spread} must not be negative", record=where)
    p = o["p"]
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= float(p) <= 1.0:
        raise DataError(f"probability {p!r:.40} is not in [0, 1]", record=where)
    turn = o.get("turn", 180.0 if relation == "facing" else 0.0)
    if isinstance(turn, bool) or not isinstance(turn, (int, float)) or not math.isfinite(float(turn)):
        raise DataError(f"turn {turn!r:.40} must be a finite number of degrees", record=where)
    a = Anchor(parent, relation, offset[0], offset[1], offset[2] if len(offset) == 3 else 0.0, float(p), math.radians(float(turn)), spread[0], spread[1])
    if a.reach > longest:
        raise DataError(f"offset {offset} with spread {spread} reaches {a.reach:.3g} m from the parent, farther than the longest room side ({longest:g} m)", record=where)
    if abs(a.up) > longest:
        raise DataError(f"offset up {a.up:g} m is more than the longest room side ({longest:g} m)", record=where)
    return a


def placement_order(anchors: Anchors, categories: list[str]) -> list[str]:
    """``categories`` with every parent before its children (otherwise in the given order); a
    cycle of parents is a :class:`DataError` naming it."""
    order: list[str] = []
    state: dict[str, int] = {}  # 1: on the current path, 2: placed

    def visit(c: str, path: list[str]) -> None:
        if state.get(c) == 2:
            return
        if state.get(c) == 1:
            cycle = path[path.index(c):] + [c]
            raise DataError(f"a cycle of parents: {' → '.join(cycle)}", record=f"anchors.place.{cycle[0]}")
        state[c] = 1
        for a in anchors.place.get(c, ()):
            visit(a.parent, path + [c])
        state[c] = 2
        order.append(c)

    for c in categories:
        visit(c, [])
    wanted = set(categories)
    return [c for c in order if c in wanted]
