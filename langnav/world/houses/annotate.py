"""A synthetic annotator for the procedural houses: route instructions, room commands, referring expressions.

Route instructions are built from what lies along a route: the room left at the start, the rooms
entered, turns from heading changes between consecutive moves (heading from the +y axis, growing
turning right), stairs, objects passed within :data:`LANDMARK_RANGE_M` of a route viewpoint in the
same room, and where to stop. Every clause has several phrasings; a per-instruction ``quality``
in [0, 1] controls how many clauses are dropped, how often a turn names the wrong side and how
often a clause is replaced by a vague one, so the instructions vary as human ones do. Everything
is drawn from the ``rng`` passed in, so the same seed gives the same text.

World-side code: nothing here imports tasks, models or training.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from langnav.world.geometry import heading_of, wrap_angle
from langnav.world.houses.house import House

LANDMARK_RANGE_M = 2.0
"""Objects passed on the way are at most this far (horizontally) from a route viewpoint."""
STOP_RANGE_M = 2.5
"""A stop landmark lies in the goal's room at most this far from the goal viewpoint."""
MIN_LANDMARK_EXTENT_M = 0.3
"""Objects smaller than this are too small to be named as route landmarks."""
STAIR_RISE_M = 0.5
"""A move rising or falling more than this is a move on the stairs."""
TURN_MERGE_DEG = 15.0
"""Heading changes above this, to the same side at the two ends of a short move, add up into one turn."""
TURN_MERGE_M = 1.6
"""A move at most this long between two turns to the same side joins them into one."""
SLIGHT_DEG = 30.0
"""A heading change from here up to :data:`TURN_DEG` is a slight turn; below it, straight on."""
TURN_DEG = 60.0
"""A heading change from here up to :data:`AROUND_DEG` is a turn."""
AROUND_DEG = 145.0
"""A heading change beyond this is turning around."""

STAIR_WORDS = ("stairs", "stair", "steps", "staircase", "stairway", "upstairs", "downstairs")
"""Words that name the stairs (used only for routes that change floor)."""


@dataclass
class Instruction:
    """A generated instruction with the objects and rooms it mentions."""

    text: str
    landmarks: list[int] = field(default_factory=list)
    """Indices into ``house.objects`` of every object the text names."""
    rooms: list[int] = field(default_factory=list)
    """Indices into ``house.rooms`` of every room the text names (in order, no repeats)."""
    goal_room: int = -1
    """The room the stop clause refers to (for a doorway goal, the room whose door it is)."""
    quality: float = 1.0
    """The quality the instruction was generated with."""


# ----- vocabulary --------------------------------------------------------------------------------
_ROOM_SYNONYMS: dict[str, tuple[str, ...]] = {
    "hallway": ("hallway", "hall", "corridor"),
    "stairs": ("landing",),
    "toilet": ("toilet", "restroom", "half bath"),
    "living room": ("living room", "lounge"),
    "family room": ("family room", "den"),
    "entryway": ("entryway", "foyer", "entrance hall"),
    "dining room": ("dining room", "dining area"),
    "laundry room": ("laundry room", "laundry"),
    "library": ("library", "reading room"),
    "office": ("office", "study"),
}

_EXIT = (
    "exit the {r}",
    "walk out of the {r}",
    "leave the {r}",
    "go out of the {r}",
    "step out of the {r}",
    "head out of the {r}",
)
_EXIT_INTO = (
    "exit the {r} into the {s}",
    "walk out of the {r} into the {s}",
    "leave the {r} and step into the {s}",
    "go out of the {r} to the {s}",
)
_WITHIN = (
    "walk across the {r}",
    "go through the {r}",
    "walk forward through the {r}",
    "cross the {r}",
    "move through the {r}",
)
_LEAVE_LANDING = ("walk away from the landing", "leave the landing", "step off the landing", "move away from the landing")
_ENTER = (
    "enter the {r}",
    "go into the {r}",
    "walk into the {r}",
    "head into the {r}",
    "step into the {r}",
)
_ENTER_DOOR = (
    "go through the door into the {r}",
    "walk through the doorway into the {r}",
    "pass through the door to the {r}",
    "go through the opening into the {r}",
)
_ENTER_STRAIGHT = (
    "walk straight into the {r}",
    "continue straight into the {r}",
    "go straight ahead into the {r}",
    "keep going straight into the {r}",
)
_ENTER_LANDING = ("walk to the landing", "go over to the landing", "head towards the landing", "step onto the landing")
_TURN = ("turn {d}", "take a {d}", "make a {d}", "hang a {d}", "go {d}", "turn to your {d}")
_SLIGHT = ("turn slightly {d}", "bear {d}", "veer {d}", "make a slight {d}", "curve to the {d}")
_AROUND = ("turn around", "turn all the way around", "spin around", "do a u-turn")
_STRAIGHT = ("go straight", "walk straight ahead", "head straight", "continue straight", "walk forward")
_TURN_INTO = (
    "turn {d} into the {r}",
    "take a {d} into the {r}",
    "make a {d} and enter the {r}",
    "go {d} into the {r}",
    "enter the {r} on your {d}",
    "turn {d} and walk into the {r}",
)
_SLIGHT_INTO = (
    "bear {d} into the {r}",
    "veer {d} into the {r}",
    "go slightly {d} into the {r}",
    "enter the {r} slightly to your {d}",
)
_ALONG = (
    "walk down the {r}",
    "go along the {r}",
    "continue down the {r}",
    "follow the {r}",
    "walk along the {r}",
    "keep going down the {r}",
)
_UP = ("walk up the stairs", "go up the steps", "climb the stairs", "take the stairs up", "head upstairs", "go up the staircase")
_DOWN = (
    "walk down the stairs",
    "go down the steps",
    "descend the stairs",
    "take the stairs down",
    "head downstairs",
    "go down the staircase",
)
_AFTER_STAIRS = ("at the top", "at the bottom")  # picked by direction, see _render_turn
_PASS = (
    "walk past the {o}",
    "go past the {o}",
    "pass the {o}",
    "continue past the {o}",
    "walk by the {o}",
    "go by the {o}",
)
_PASS_SIDE = (
    "keep the {o} on your {side}",
    "walk past the {o} on your {side}",
    "pass the {o} on the {side}",
    "go by the {o} to your {side}",
)
_STOP_AT = (
    "stop next to the {o}",
    "wait by the {o}",
    "stop in front of the {o}",
    "stand near the {o}",
    "stop when you reach the {o}",
    "wait beside the {o}",
    "stop close to the {o}",
)
_STOP_AT_ROOM = (
    "stop in the {r} next to the {o}",
    "wait in the {r} by the {o}",
    "stop inside the {r} near the {o}",
    "stand in the {r} beside the {o}",
)
_STOP_ROOM = (
    "stop in the {r}",
    "wait in the middle of the {r}",
    "stop once you are inside the {r}",
    "stand in the {r}",
    "wait inside the {r}",
)
_STOP_INSIDE = ("stop just inside", "wait once you are inside", "stop as soon as you are in", "stop a little way in")
_STOP_VAGUE = ("stop there", "wait there", "stop", "wait here", "stop at that point")
_STOP_DOOR = (
    "wait at the {r} door",
    "stop in the doorway of the {r}",
    "stop at the entrance to the {r}",
    "wait in the {r} doorway",
    "stop at the door to the {r}",
)
_STOP_TOP = ("stop at the top of the stairs", "wait at the top of the steps", "stop once you reach the top of the stairs", "wait at the top of the staircase")
_STOP_BOTTOM = ("stop at the bottom of the stairs", "wait at the foot of the steps", "stop once you reach the bottom of the stairs", "wait at the bottom of the staircase")
_STOP_MID = ("stop halfway on the stairs", "wait on the steps", "stop partway along the staircase", "wait in the middle of the stairs")
_STOP_LANDING = ("stop on the landing", "wait on the landing", "stop at the landing", "stand on the landing")
_VAGUE = ("keep going", "continue on a bit", "go a little further", "keep walking", "walk ahead a bit", "carry on")
_HERE = ("Stay where you are.", "Do not move.", "Stay here.", "Stay put.")

_ROOM_COMMANDS = (
    "go to the {r}",
    "find the {r}",
    "head to the {r}",
    "can you go into the {r}?",
    "take me to the {r} please",
    "walk to the {r}",
    "navigate to the {r}",
    "please go to the {r}",
    "I need you to find the {r}",
    "get to the {r}",
    "where is the {r}? Go there",
    "go into the {r}",
    "could you head over to the {r}?",
    "make your way to the {r}",
)

_PLURALS = {"knife": "knives", "shelf": "shelves", "mouse": "mice", "scissors": "pairs of scissors"}


# ----- public API --------------------------------------------------------------------------------
def viewpoint_rooms(house: House, viewpoint: int) -> tuple[int, ...]:
    """Rooms a local viewpoint belongs to: its room, or both rooms of a doorway viewpoint."""
    v = int(viewpoint)
    if str(house.vp_kind[v]) != "door":
        return (int(house.vp_room[v]),)
    x, y = house.scan.positions[v, 0], house.scan.positions[v, 1]
    f = int(house.vp_floor[v])
    for d in house.plan.doors:
        if d.floor == f and abs(d.x - x) < 1e-6 and abs(d.y - y) < 1e-6:
            return (int(d.rooms[0]), int(d.rooms[1]))
    return (int(house.vp_room[v]),)


def route_rooms(house: House, route: Sequence[int] | np.ndarray) -> set[int]:
    """Every room a route's viewpoints belong to (doorways count for both their rooms)."""
    return {r for v in np.asarray(route).ravel() for r in viewpoint_rooms(house, int(v))}


def route_changes_floor(house: House, route: Sequence[int] | np.ndarray) -> bool:
    """Whether a route rises or falls on the stairs (some move changes height)."""
    z = house.scan.positions[np.asarray(route, dtype=np.int64), 2]
    return bool(len(z) > 1 and np.any(np.abs(np.diff(z)) > STAIR_RISE_M))


def turn_angles(house: House, route: Sequence[int] | np.ndarray) -> np.ndarray:
    """Signed heading change (radians, positive = right) at each interior viewpoint of a route."""
    pos = house.scan.positions[np.asarray(route, dtype=np.int64)]
    if len(pos) < 3:
        return np.zeros(0)
    h = heading_of(pos[1:] - pos[:-1])
    return np.asarray(wrap_angle(h[1:] - h[:-1]), dtype=np.float64)


def turn_word(angle: float, *, wrap: bool = True) -> str | None:
    """"left", "right", "slight left", "slight right", "around" or None (straight) for a heading change.

    With ``wrap=False`` the angle is a total turned (possibly beyond ±180°), not a direction change.
    """
    deg = math.degrees(float(wrap_angle(angle) if wrap else angle))
    mag = abs(deg)
    side = "right" if deg > 0 else "left"
    if mag < SLIGHT_DEG:
        return None
    if mag < TURN_DEG:
        return f"slight {side}"
    if mag < AROUND_DEG:
        return side
    return "around"


def annotate_route(
    house: House,
    route: Sequence[int] | np.ndarray,
    rng: np.random.Generator,
    *,
    quality: float | None = None,
    heading: float | None = None,
) -> Instruction:
    """An R2R-style instruction for a route of local viewpoint indices, with what it mentions.

    ``quality`` in [0, 1] (None: drawn per instruction) sets how many clauses are dropped and how
    often a turn is named on the wrong side or a clause is vague; at 1.0 there is no such noise.
    ``heading`` is the agent's starting heading, if known: the text may then open with a turn.
    """
    route = _check_route(house, route)
    if quality is None:
        q = float(rng.beta(4.0, 2.0))
    else:
        q = float(quality)
        if not 0.0 <= q <= 1.0 or math.isnan(q):
            raise ValueError(f"quality must be in [0, 1], got {quality}")
    if len(route) == 1:
        goal_room = int(house.vp_room[route[0]])
        return Instruction(_HERE[int(rng.integers(len(_HERE)))], [], [], goal_room, q)
    ctx = _Route(house, route)
    events = _events(ctx, rng, q, heading)
    return _render(ctx, events, rng, q)


def describe_route(house: House, route: Sequence[int] | np.ndarray, rng: np.random.Generator, **options: Any) -> str:
    """The text of :func:`annotate_route` (``options``: its ``quality`` and ``heading``): an
    R2R-style instruction for a route."""
    return annotate_route(house, route, rng, **options).text


def room_command(room_type: str, rng: np.random.Generator) -> str:
    """A "go to the <room>" command in one of many paraphrases."""
    template = _ROOM_COMMANDS[int(rng.integers(len(_ROOM_COMMANDS)))]
    text = template.format(r=room_type)
    text = text[0].upper() + text[1:]
    if text.endswith("?"):
        if rng.random() < 0.3:
            text = text[:-1]
    elif rng.random() < 0.6:
        text += "."
    return text


def refer_to_object(
    house: House,
    object_index: int,
    visible_indices: Sequence[int] | np.ndarray,
    rng: np.random.Generator,
    positions: Mapping[int, Sequence[float]] | np.ndarray | None = None,
    *,
    camera: Sequence[float] | None = None,
    heading: float | None = None,
) -> str:
    """A referring expression singling out one object among the objects visible with it.

    ``positions`` optionally overrides object centres (an array indexed by object index, or a
    mapping from object index to (x, y, z)). With ``camera`` (x, y, z) and ``heading`` the
    expression may use left / right, from the bearing relative to that view (left = smaller
    bearing, i.e. counter-clockwise); without a heading the camera looks at the target.
    """
    objects = house.objects
    t = int(object_index)
    if not 0 <= t < len(objects):
        raise ValueError(f"object index {t} out of range (house has {len(objects)} objects)")
    vis: list[int] = []
    for i in list(np.asarray(visible_indices, dtype=np.int64).ravel()) + [t]:
        i = int(i)
        if not 0 <= i < len(objects):
            raise ValueError(f"visible object index {i} out of range (house has {len(objects)} objects)")
        if i not in vis:
            vis.append(i)

    def pos(i: int) -> np.ndarray:
        if positions is None:
            o = objects[i]
            return np.array([o.x, o.y, o.z], dtype=np.float64)
        return np.asarray(positions[i], dtype=np.float64)[:3]

    target = objects[t]
    cat = target.category
    distractors = [i for i in vis if i != t and objects[i].category == cat]
    cam = None if camera is None else np.asarray(camera, dtype=np.float64)[:3]
    if cam is not None and heading is None:
        heading = float(heading_of(pos(t) - cam))

    def bearing(i: int) -> float:
        assert cam is not None and heading is not None
        return float(wrap_angle(heading_of(pos(i) - cam) - heading))

    colour = size = None
    relation = ""
    remaining = list(distractors)
    # Incremental selection: colour, then size, then where it is, each kept only if it rules out a distractor.
    if remaining and any(objects[i].colour != target.colour for i in remaining):
        colour = target.colour
        remaining = [i for i in remaining if objects[i].colour == target.colour]
    if remaining and any(objects[i].size != target.size for i in remaining):
        size = _size_word(target, [objects[i] for i in remaining], total=len(distractors), rng=rng)
        remaining = [i for i in remaining if objects[i].size == target.size]
    if remaining:
        relation = _relation(t, remaining, vis, objects, pos, bearing if cam is not None else None, cam, rng)
    # Some over-specification, as people do.
    if not relation and _anchor_parent(t, vis, objects) is not None and rng.random() < ANCHOR_OVERSPECIFY:
        relation = _anchor_phrase(t, objects, rng)
    if colour is None and rng.random() < (0.35 if distractors else 0.25):
        colour = target.colour
    if size is None and not distractors and rng.random() < 0.1 and target.size != "medium":
        size = target.size

    if size and size.startswith("the "):  # "the larger of the two vases"
        noun = _plural(cat)
        words = size + (f" {colour}" if colour else "") + f" {noun}"
        text = words + (f" {relation}" if relation else "")
    else:
        adjectives = " ".join(a for a in (size, colour) if a)
        noun = f"{adjectives} {cat}" if adjectives else cat
        if relation:
            form = int(rng.integers(3))
            if form == 0:
                text = f"the {noun} {relation}"
            elif form == 1:
                text = f"the {noun} that is {relation}" if not relation.startswith("that ") else f"the {noun} {relation}"
            else:
                text = f"the {noun}, the one {relation}"
        else:
            text = f"the {noun}"
    return " ".join(text.split())


# ----- route analysis ----------------------------------------------------------------------------
class _Route:
    """Geometry and rooms of one route, computed once."""

    def __init__(self, house: House, route: np.ndarray) -> None:
        self.house = house
        self.route = route
        self.n = len(route)
        self.pos = house.scan.positions[route]
        self.kind = [str(house.vp_kind[v]) for v in route]
        self.rooms = [viewpoint_rooms(house, int(v)) for v in route]
        self.eff = [None if k == "door" else int(house.vp_room[v]) for k, v in zip(self.kind, route)]
        delta = self.pos[1:] - self.pos[:-1]
        self.move_heading = heading_of(delta)
        self.dz = delta[:, 2]
        self.stair_move = np.abs(self.dz) > STAIR_RISE_M
        self.changes_floor = bool(self.stair_move.any())
        # Segments: maximal runs of non-door viewpoints in one room.
        self.segments: list[list[int]] = []  # [room, first, last]
        for i, r in enumerate(self.eff):
            if r is None:
                continue
            if self.segments and self.segments[-1][0] == r and self.segments[-1][2] >= i - 2:
                self.segments[-1][2] = i
            else:
                self.segments.append([r, i, i])
        self.goal_room = self._goal_room()
        self.entered: int | None = None
        """While rendering: the room the previous clause entered, if any."""
        self.names: dict[int, str] = {}
        """The word used for each room in this instruction (one per room, for consistency)."""

    def room_type(self, r: int) -> str:
        return self.house.rooms[r].type

    def prev_room(self, i: int) -> int | None:
        """Room of the last non-door viewpoint before index i."""
        for j in range(i - 1, -1, -1):
            if self.eff[j] is not None:
                return self.eff[j]
        return None

    def _goal_room(self) -> int:
        g = self.n - 1
        if self.eff[g] is not None:
            return int(self.eff[g])
        prev = self.prev_room(g)
        options = [r for r in self.rooms[g] if r != prev]
        return options[0] if options else self.rooms[g][0]

    def turns(self) -> list[tuple[int, float]]:
        """Merged turns as (vertex, total signed angle), skipping vertices on the stairs."""
        out: list[tuple[int, float]] = []
        group: list[tuple[int, float]] = []
        merge = math.radians(TURN_MERGE_DEG)

        def flush() -> None:
            if group:
                total = sum(a for _, a in group)
                at = max(group, key=lambda p: abs(p[1]))[0]
                out.append((at, total))
                group.clear()

        for i in range(1, self.n - 1):
            if self.stair_move[i - 1] or self.stair_move[i]:
                flush()
                continue
            a = float(wrap_angle(self.move_heading[i] - self.move_heading[i - 1]))
            if abs(a) < merge:
                flush()
                continue
            short = np.linalg.norm(self.pos[i, :2] - self.pos[i - 1, :2]) <= TURN_MERGE_M
            if group and (group[-1][0] != i - 1 or np.sign(group[-1][1]) != np.sign(a) or not short):
                flush()
            group.append((i, a))
        flush()
        return [(i, a) for i, a in out if turn_word(a, wrap=False) is not None]


@dataclass
class _Event:
    kind: str  # open-exit, open-within, open-landing, enter, turn, along, stairs, pass, straight, stop
    at: int
    room: int | None = None
    word: str | None = None
    obj: int | None = None
    side: str | None = None
    via_door: bool = False
    extra: str | None = None


def _check_route(house: House, route: Sequence[int] | np.ndarray) -> np.ndarray:
    arr = np.asarray(route)
    if arr.ndim != 1 or len(arr) == 0:
        raise ValueError("a route is a non-empty 1-D sequence of local viewpoint indices")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"route indices must be integers, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    n = house.scan.num_viewpoints
    bad = (arr < 0) | (arr >= n)
    if bad.any():
        raise ValueError(f"route viewpoint {int(arr[np.argmax(bad)])} out of range for {house.name} ({n} viewpoints)")
    nb = house.scan.neighbours
    for k, (a, b) in enumerate(zip(arr[:-1], arr[1:])):
        if b not in nb[a]:
            raise ValueError(f"route step {k} of {house.name}: viewpoints {int(a)} and {int(b)} are not adjacent")
    return arr


def _side(rel: float) -> str | None:
    deg = math.degrees(rel)
    if 25.0 < abs(deg) < 155.0:
        return "right" if deg > 0 else "left"
    return None


def _pick_landmarks(ctx: _Route, rng: np.random.Generator, budget: int) -> list[_Event]:
    """Up to ``budget`` salient objects beside interior route viewpoints, as pass events."""
    if budget <= 0:
        return []
    house = ctx.house
    best: dict[int, tuple[int, float]] = {}
    for i in range(1, ctx.n - 1):
        if ctx.kind[i] == "stair":
            continue
        x, y = ctx.pos[i, 0], ctx.pos[i, 1]
        floor = int(house.vp_floor[ctx.route[i]])
        for o in house.objects:
            if o.room not in ctx.rooms[i] or o.extent < MIN_LANDMARK_EXTENT_M:
                continue
            if house.rooms[o.room].floor != floor:
                continue
            d = math.hypot(o.x - x, o.y - y)
            if d <= LANDMARK_RANGE_M and (o.index not in best or d < best[o.index][1]):
                best[o.index] = (i, d)
    if not best:
        return []
    idx = sorted(best)
    weight = np.array([house.objects[k].extent ** 2 for k in idx])
    chosen: list[int] = []
    used_vertices: set[int] = set()
    for _ in range(budget):
        w = weight.copy()
        for j, k in enumerate(idx):
            if k in chosen or best[k][0] in used_vertices:
                w[j] = 0.0
        if w.sum() <= 0:
            break
        k = idx[int(rng.choice(len(idx), p=w / w.sum()))]
        chosen.append(k)
        used_vertices.add(best[k][0])
    events = []
    for k in chosen:
        i = best[k][0]
        o = house.objects[k]
        h = ctx.move_heading[min(i, ctx.n - 2)]
        rel = float(wrap_angle(heading_of(np.array([o.x, o.y]) - ctx.pos[i, :2]) - h))
        # Beside a doorway, an object of the room ahead is passed on entering it.
        at = i + 1 if ctx.kind[i] == "door" and o.room != ctx.prev_room(i) else i
        events.append(_Event("pass", at, room=o.room, obj=k, side=_side(rel)))
    return events


def _pick_stop_landmark(ctx: _Route, rng: np.random.Generator) -> int | None:
    house = ctx.house
    g = ctx.n - 1
    if ctx.kind[g] != "room":
        return None
    x, y = ctx.pos[g, 0], ctx.pos[g, 1]
    cand, weight = [], []
    for o in house.objects:
        if o.room != ctx.goal_room or o.extent < 0.25:
            continue
        d = math.hypot(o.x - x, o.y - y)
        if d <= STOP_RANGE_M:
            cand.append(o.index)
            weight.append(o.extent / (0.3 + d))
    if not cand:
        return None
    w = np.array(weight)
    return cand[int(rng.choice(len(cand), p=w / w.sum()))]


def _events(ctx: _Route, rng: np.random.Generator, q: float, heading: float | None) -> list[_Event]:
    events: list[_Event] = []
    if heading is not None:
        a = float(wrap_angle(ctx.move_heading[0] - heading))
        word = turn_word(a)
        events.append(_Event("straight" if word is None else "turn", 0, word=word))

    start = ctx.eff[0]
    rooms_visited = [s[0] for s in ctx.segments]
    leaves = start is not None and any(r != start for r in rooms_visited)
    first_seg_moves = (ctx.segments[0][2] - ctx.segments[0][1]) if ctx.segments else 0
    if start is not None:
        stype = ctx.room_type(start)
        if stype == "stairs":
            if not ctx.changes_floor and leaves:
                events.append(_Event("open-landing", 0, room=start))
        elif leaves:
            if stype == "hallway":
                if first_seg_moves >= 1:
                    events.append(_Event("along", 0, room=start))
            else:
                events.append(_Event("open-exit", 0, room=start))
        elif first_seg_moves >= 1 and stype != "hallway":
            events.append(_Event("open-within", 0, room=start))
        elif first_seg_moves >= 1:
            events.append(_Event("along", 0, room=start))

    turns = dict(ctx.turns())
    seg_starts = {s[1]: s for s in ctx.segments}
    prev_room = start
    i = 1
    while i < ctx.n:
        if ctx.stair_move[i - 1]:
            j = i
            while j < ctx.n - 1 and ctx.stair_move[j]:
                j += 1
            events.append(_Event("stairs", i, word="up" if ctx.dz[i - 1] > 0 else "down"))
            # Skip the stairwell rooms at both ends: the stairs clause covers them.
            prev_room = ctx.eff[j] if ctx.eff[j] is not None else prev_room
            i = j + 1
            if j in turns and j < ctx.n - 1:
                events.append(_Event("turn", j, word=turn_word(turns[j], wrap=False), extra="after-stairs"))
            continue
        seg = seg_starts.get(i)
        if seg is not None and seg[0] != prev_room:
            rtype = ctx.room_type(seg[0])
            skip = rtype == "stairs" and ctx.changes_floor
            if not skip:
                via = ctx.kind[i - 1] == "door"
                events.append(_Event("enter", i, room=seg[0], via_door=via))
            prev_room = seg[0]
            if i in turns and i < ctx.n - 1:
                events.append(_Event("turn", i, word=turn_word(turns[i], wrap=False)))
            if rtype == "hallway" and seg[2] - seg[1] >= 1 and seg[2] < ctx.n - 1:
                events.append(_Event("along", i, room=seg[0]))
        elif i in turns and i < ctx.n - 1:
            events.append(_Event("turn", i, word=turn_word(turns[i], wrap=False)))
        i += 1

    # Long straight stretches (three moves or more without a turn) are sometimes called out.
    turn_at = sorted(turns)
    bounds = [0] + turn_at + [ctx.n - 1]
    for a, b in zip(bounds[:-1], bounds[1:]):
        moves = range(a, b)
        if b - a >= 3 and not any(ctx.stair_move[m] for m in moves) and rng.random() < 0.5:
            if not any(e.kind in ("along", "straight") and a <= e.at < b for e in events):
                events.append(_Event("straight", a + 1))

    budget = int(rng.binomial(2, 0.4 + 0.3 * q)) if ctx.n >= 3 else 0
    passes = _pick_landmarks(ctx, rng, budget)
    order = {"straight": 0, "open-exit": 1, "open-within": 1, "open-landing": 1, "stairs": 2, "enter": 3, "turn": 4, "along": 5, "pass": 6}
    events = sorted(events + passes, key=lambda e: (e.at, order[e.kind]))

    stop = _Event("stop", ctx.n - 1, room=ctx.goal_room)
    if rng.random() < 0.55 + 0.4 * q:
        obj = _pick_stop_landmark(ctx, rng)
        if obj is not None and all(e.obj != obj for e in events):
            stop.obj = obj
    events.append(stop)
    return events


# ----- rendering ---------------------------------------------------------------------------------
def _choice(rng: np.random.Generator, options: Sequence[str]) -> str:
    return options[int(rng.integers(len(options)))]


def _room_name(ctx: _Route, r: int, rng: np.random.Generator) -> str:
    if r in ctx.names:
        return ctx.names[r]
    ctx.names[r] = name = _pick_room_name(ctx, r, rng)
    return name


def _pick_room_name(ctx: _Route, r: int, rng: np.random.Generator) -> str:
    t = ctx.room_type(r)
    syn = _ROOM_SYNONYMS.get(t)
    if syn is None or rng.random() < 0.6:
        return t if t != "stairs" else "landing"
    return _choice(rng, syn)


def _object_phrase(house: House, k: int, rng: np.random.Generator, *, colour_p: float = 0.35) -> str:
    o = house.objects[k]
    twins = any(p.index != k and p.category == o.category and p.room == o.room for p in house.objects)
    words = []
    if o.size == "large" and rng.random() < 0.12:
        words.append("large")
    if twins or rng.random() < colour_p:
        words.append(o.colour)
    words.append(o.category)
    return " ".join(words)


def _flip(word: str) -> str:
    return word.replace("left", "\0").replace("right", "left").replace("\0", "right")


def _turn_text(word: str, rng: np.random.Generator) -> str:
    if word == "around":
        return _choice(rng, _AROUND)
    if word.startswith("slight "):
        return _choice(rng, _SLIGHT).format(d=word.split()[1])
    return _choice(rng, _TURN).format(d=word)


def _render(ctx: _Route, events: list[_Event], rng: np.random.Generator, q: float) -> Instruction:
    house = ctx.house
    p_omit = 0.45 * (1.0 - q)
    p_flip = 0.3 * (1.0 - q)
    p_vague = 0.2 * (1.0 - q)
    clauses: list[str] = []
    landmarks: list[int] = []
    rooms: list[int] = []

    def mention_room(r: int) -> None:
        if r not in rooms:
            rooms.append(r)

    def turn_dir(word: str) -> str:
        return _flip(word) if rng.random() < p_flip else word

    k = 0
    while k < len(events):
        just_entered = ctx.entered
        ctx.entered = None
        e = events[k]
        nxt = events[k + 1] if k + 1 < len(events) else None
        essential = e.kind in ("stairs", "stop")
        if not essential and rng.random() < p_omit:
            k += 1
            continue
        if not essential and e.kind != "turn" and rng.random() < p_vague:
            clauses.append(_choice(rng, _VAGUE))
            k += 1
            continue
        if e.kind == "open-exit":
            assert e.room is not None
            if nxt is not None and nxt.kind == "enter" and nxt.room is not None and ctx.room_type(nxt.room) == "hallway" and rng.random() < 0.4:
                clauses.append(_choice(rng, _EXIT_INTO).format(r=_room_name(ctx, e.room, rng), s=_room_name(ctx, nxt.room, rng)))
                mention_room(e.room)
                mention_room(nxt.room)
                k += 2
                continue
            clauses.append(_choice(rng, _EXIT).format(r=_room_name(ctx, e.room, rng)))
            mention_room(e.room)
        elif e.kind == "open-within":
            assert e.room is not None
            clauses.append(_choice(rng, _WITHIN).format(r=_room_name(ctx, e.room, rng)))
            mention_room(e.room)
        elif e.kind == "open-landing":
            assert e.room is not None
            clauses.append(_choice(rng, _LEAVE_LANDING))
            mention_room(e.room)
        elif e.kind == "straight":
            clauses.append(_choice(rng, _STRAIGHT))
        elif e.kind == "turn":
            assert e.word is not None
            word = turn_dir(e.word)
            if (
                nxt is not None
                and nxt.kind == "enter"
                and nxt.at <= e.at + 2
                and nxt.room is not None
                and word != "around"
                and ctx.room_type(nxt.room) != "stairs"
            ):
                name = _room_name(ctx, nxt.room, rng)
                if word.startswith("slight "):
                    clauses.append(_choice(rng, _SLIGHT_INTO).format(d=word.split()[1], r=name))
                else:
                    clauses.append(_choice(rng, _TURN_INTO).format(d=word, r=name))
                mention_room(nxt.room)
                ctx.entered = nxt.room
                k += 2
                continue
            text = _turn_text(word, rng)
            if e.extra == "after-stairs" and rng.random() < 0.6:
                going_up = any(ev.kind == "stairs" and ev.word == "up" for ev in events[:k])
                where = _AFTER_STAIRS[0] if going_up else _AFTER_STAIRS[1]
                text = f"{where}, {text}" if rng.random() < 0.5 else f"{text} {where}"
            clauses.append(text)
        elif e.kind == "enter":
            assert e.room is not None
            if ctx.room_type(e.room) == "stairs":
                clauses.append(_choice(rng, _ENTER_LANDING))
            else:
                name = _room_name(ctx, e.room, rng)
                u = rng.random()
                if e.via_door and u < 0.35:
                    clauses.append(_choice(rng, _ENTER_DOOR).format(r=name))
                elif u > 0.8:
                    clauses.append(_choice(rng, _ENTER_STRAIGHT).format(r=name))
                else:
                    clauses.append(_choice(rng, _ENTER).format(r=name))
            mention_room(e.room)
            ctx.entered = e.room
        elif e.kind == "along":
            assert e.room is not None
            name = _room_name(ctx, e.room, rng)
            text = _choice(rng, _ALONG).format(r=name)
            if nxt is not None and nxt.kind == "pass" and rng.random() < 0.5 and rng.random() >= p_omit:
                assert nxt.obj is not None
                text += " past the " + _object_phrase(house, nxt.obj, rng)
                landmarks.append(nxt.obj)
                k += 1
            clauses.append(text)
            mention_room(e.room)
        elif e.kind == "stairs":
            clauses.append(_choice(rng, _UP if e.word == "up" else _DOWN))
        elif e.kind == "pass":
            assert e.obj is not None
            phrase = _object_phrase(house, e.obj, rng)
            if e.side is not None and rng.random() < 0.5:
                clauses.append(_choice(rng, _PASS_SIDE).format(o=phrase, side=e.side))
            else:
                clauses.append(_choice(rng, _PASS).format(o=phrase))
            landmarks.append(e.obj)
        elif e.kind == "stop":
            clauses.append(_stop_text(ctx, e, rng, q, clauses, landmarks, mention_room, just_entered))
        k += 1

    text = _sentences(clauses, rng)
    return Instruction(text=text, landmarks=landmarks, rooms=rooms, goal_room=ctx.goal_room, quality=q)


def _stop_text(ctx: _Route, e: _Event, rng: np.random.Generator, q: float, clauses, landmarks, mention_room, just_entered) -> str:
    house = ctx.house
    g = ctx.n - 1
    if ctx.kind[g] == "stair" or (ctx.changes_floor and ctx.room_type(ctx.goal_room) == "stairs"):
        if ctx.kind[g] == "stair":
            return _choice(rng, _STOP_MID)
        last_stair = int(np.flatnonzero(ctx.stair_move)[-1])
        return _choice(rng, _STOP_TOP if ctx.dz[last_stair] > 0 else _STOP_BOTTOM)
    if ctx.room_type(ctx.goal_room) == "stairs":
        if just_entered == ctx.goal_room:
            return _choice(rng, _STOP_VAGUE)
        mention_room(ctx.goal_room)
        return _choice(rng, _STOP_LANDING)
    if ctx.kind[g] == "door":
        mention_room(ctx.goal_room)
        return _choice(rng, _STOP_DOOR).format(r=_room_name(ctx, ctx.goal_room, rng))
    if e.obj is not None:
        phrase = _object_phrase(house, e.obj, rng, colour_p=0.4)
        landmarks.append(e.obj)
        if rng.random() < 0.3 and just_entered != ctx.goal_room:
            mention_room(ctx.goal_room)
            return _choice(rng, _STOP_AT_ROOM).format(r=_room_name(ctx, ctx.goal_room, rng), o=phrase)
        return _choice(rng, _STOP_AT).format(o=phrase)
    if just_entered == ctx.goal_room and rng.random() < 0.7:
        return _choice(rng, _STOP_INSIDE)
    if rng.random() < 0.25 + 0.3 * (1 - q) and clauses:
        return _choice(rng, _STOP_VAGUE)
    mention_room(ctx.goal_room)
    return _choice(rng, _STOP_ROOM).format(r=_room_name(ctx, ctx.goal_room, rng))


def _sentences(clauses: list[str], rng: np.random.Generator) -> str:
    """Group clauses into sentences of one to three clauses with varied connectives."""
    sentences: list[str] = []
    k = 0
    while k < len(clauses):
        size = int(rng.choice([1, 2, 2, 3]))
        if len(clauses) - k - size == 1 and rng.random() < 0.5:
            size += 1  # no lone stop clause too often
        part = clauses[k : k + size]
        k += size
        if len(part) == 1:
            s = part[0]
        elif len(part) == 2:
            s = part[0] + _choice(rng, (" and ", ", then ", ", ", " and then ")) + part[1]
        else:
            s = ", ".join(part[:-1]) + _choice(rng, (" and ", ", and ", ", then ")) + part[-1]
        sentences.append(s[0].upper() + s[1:] + ".")
    return " ".join(sentences)


def _size_word(target, remaining: list, *, total: int, rng: np.random.Generator) -> str:
    """A size qualifier telling the target from same-category distractors."""
    rank = {"small": 0, "medium": 1, "large": 2}
    t = rank.get(target.size, 1)
    others = [rank.get(o.size, 1) for o in remaining]
    if total == 1 and len(others) == 1 and rng.random() < 0.5:
        return "the larger of the two" if t > others[0] else "the smaller of the two"
    if all(t > o for o in others):
        return _choice(rng, ("larger", "bigger") if len(others) == 1 else ("largest", "biggest"))
    if all(t < o for o in others):
        return _choice(rng, ("smaller",) if len(others) == 1 else ("smallest",))
    return {"small": "small", "medium": "medium-sized", "large": "large"}[target.size]


def _anchor_parent(t: int, vis, objects) -> int | None:
    """The parent an anchored object stands by, when it is in view and the only one of its category there."""
    parent = getattr(objects[t], "parent", -1)
    if parent < 0 or parent not in vis:
        return None
    cat = objects[parent].category
    return parent if sum(1 for i in vis if objects[i].category == cat) == 1 else None


def _anchor_phrase(t: int, objects, rng: np.random.Generator) -> str:
    return f"{_choice(rng, ANCHOR_WORDS[objects[t].relation])} the {objects[objects[t].parent].category}"


ANCHOR_OVERSPECIFY = 0.3
"""How often a referring expression names what an anchored object stands by though nothing needs it
(people say "the mug by the coffee maker" of the only mug)."""
ANCHOR_WORDS = {
    "on": ("on",), "beside": ("beside", "next to"), "in front of": ("in front of",), "above": ("above",),
    "below": ("below", "under"), "in": ("in",), "facing": ("across from", "facing"), "around": ("at",),
}
"""How a referring expression says an anchored object's relation to its parent (:mod:`langnav.world.houses.anchors`)."""


def _relation(t, remaining, vis, objects, pos, bearing, cam, rng: np.random.Generator) -> str:
    """A spatial phrase that tells the target from the remaining distractors (best effort)."""
    options: list[str] = []
    group = [t] + list(remaining)
    cat = objects[t].category
    # Reference objects: of another category and the only one of it in view.
    counts: dict[str, int] = {}
    for i in vis:
        counts[objects[i].category] = counts.get(objects[i].category, 0) + 1
    refs = [i for i in vis if objects[i].category != cat and counts[objects[i].category] == 1]
    if _anchor_parent(t, vis, objects) is not None and all(getattr(objects[i], "parent", -1) != objects[t].parent for i in remaining):
        options.append(_anchor_phrase(t, objects, rng))  # what it stands by tells it apart ("the mug beside the coffee maker")
    tp = pos(t)
    refs.sort(key=lambda i: float(np.linalg.norm(pos(i)[:2] - tp[:2])))
    for r in refs[:3]:
        rp = pos(r)
        d = [float(np.linalg.norm(pos(i)[:2] - rp[:2])) for i in group]
        name = objects[r].category
        if d[0] + 0.15 < min(d[1:]):
            options.append(_choice(rng, (f"nearest the {name}", f"closest to the {name}", f"next to the {name}")))
        elif d[0] > max(d[1:]) + 0.15:
            options.append(_choice(rng, (f"farthest from the {name}", f"furthest from the {name}")))
        if bearing is not None:
            br = bearing(r)
            sides = [bearing(i) < br for i in group]
            if all(s != sides[0] for s in sides[1:]):
                options.append(("left of the " if sides[0] else "right of the ") + name)
    if bearing is not None:
        b = [bearing(i) for i in group]
        order = sorted(range(len(group)), key=lambda j: b[j])
        rank = order.index(0)
        gaps_ok = all(abs(b[0] - b[j]) > math.radians(2.0) for j in range(1, len(group)))
        if gaps_ok:
            if rank == 0:
                options.append(_choice(rng, ("on the left", "furthest to the left", "on your left")))
            elif rank == len(group) - 1:
                options.append(_choice(rng, ("on the right", "furthest to the right", "on your right")))
            elif not options:
                nth = ("first", "second", "third", "fourth", "fifth", "sixth")
                options.append(f"{nth[min(rank, 5)]} from the left")
        dist = [float(np.linalg.norm(pos(i) - cam)) for i in group]
        if dist[0] + 0.3 < min(dist[1:]):
            options.append(_choice(rng, ("closest to you", "nearest to you")))
        elif dist[0] > max(dist[1:]) + 0.3:
            options.append(_choice(rng, ("farthest from you", "furthest away")))
    if options:
        return _choice(rng, options)
    if refs:  # best effort: the nearest candidate to some reference
        return f"near the {objects[refs[0]].category}"
    return ""


def _plural(noun: str) -> str:
    if noun in _PLURALS:
        return _PLURALS[noun]
    head, _, last = noun.rpartition(" ")
    if last in _PLURALS:
        return f"{head} {_PLURALS[last]}"
    if last.endswith(("s", "x", "ch", "sh")):
        return noun + "es"
    return noun + "s"
