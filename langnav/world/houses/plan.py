"""Floor plans: rooms on both sides of a hallway, stairs at one end, doors between rooms.

Each floor is a row of rooms above and below a 2 m hallway. Room types come from the floor's
programme in the priors and are ordered to maximise the adjacency preferences (kitchen beside the
dining room, bathrooms beside bedrooms, ...). Every room gets a door to the hallway (or, for
private rooms such as closets, to their owner room), and adjacent rooms get connecting doors with
the probabilities of the ``connect`` table. Walls are the room outlines with the door gaps cut out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from langnav.world.houses.layout import NOOK_MIN_M, OPEN_END_M
from langnav.world.houses.priors import Priors

HALL_WIDTH_M = 2.0
"""Width of the central hallway."""
STAIRS_LENGTH_M = 3.0
"""Length of the stairwell at the hallway's end."""
DOOR_WIDTH_M = 1.0
"""Width of an ordinary door."""
MIN_SHARED_WALL_M = 1.4
"""Two rooms can have a door only if they share at least this much wall."""
FLOOR_HEIGHT_M = 3.0
"""Height from one floor to the next."""


Box = tuple[float, float, float, float]
"""An axis-aligned rectangle (x0, y0, x1, y1)."""


@dataclass
class Room:
    """A room on one floor: an axis-aligned rectangle (x0, y0, x1, y1), its main part, and for a
    room that is not a rectangle the further rectangles it reaches into (:attr:`extra`)."""

    index: int
    type: str
    floor: int
    x0: float
    y0: float
    x1: float
    y1: float
    extra: tuple[Box, ...] = ()
    """Rectangles beside the main part that belong to the room too (an L-shaped room's nook)."""

    @property
    def parts(self) -> tuple[Box, ...]:
        """Every rectangle of the room, the main part first."""
        return ((self.x0, self.y0, self.x1, self.y1), *self.extra)

    @property
    def centre(self) -> tuple[float, float]:
        """Centre (x, y) of the main part."""
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    def contains(self, x: np.ndarray, y: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points lie inside one of the room's parts (each shrunk by ``margin``)."""
        inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
        for x0, y0, x1, y1 in self.parts:
            inside |= (x > x0 + margin) & (x < x1 - margin) & (y > y0 + margin) & (y < y1 - margin)
        return inside

    def part_at(self, x: float, y: float) -> Box:
        """The part that holds (x, y), the main part if none does."""
        return next((b for b in self.parts if b[0] <= x <= b[2] and b[1] <= y <= b[3]), self.parts[0])


@dataclass
class Door:
    """A door between two rooms: centre on the shared wall, wall direction and width."""

    rooms: tuple[int, int]
    floor: int
    x: float
    y: float
    along_x: bool
    width: float


@dataclass
class FloorPlan:
    """Rooms, doors and walls of a whole house (all floors)."""

    rooms: list[Room]
    doors: list[Door]
    walls: np.ndarray
    """Wall segments (W, 5): x0, y0, x1, y1, floor."""
    floors: int


def make_plan(priors: Priors, rng: np.random.Generator, floors: int) -> FloorPlan:
    """A random floor plan of ``floors`` floors following the priors."""
    rooms: list[Room] = []
    doors: list[Door] = []
    for f in range(floors):
        programme = _programme(priors, rng, "ground" if f == 0 else "upper")
        _layout_floor(priors, rng, f, programme, rooms, floors > 1)
    for f in range(floors):
        _add_doors(priors, rng, [r for r in rooms if r.floor == f], doors)
    walls = _walls(rooms, doors)
    return FloorPlan(rooms=rooms, doors=doors, walls=walls, floors=floors)


def _programme(priors: Priors, rng: np.random.Generator, kind: str) -> list[str]:
    required, optional = priors.floors[kind]
    rooms = list(required)
    for name, p in optional.items():
        if rng.random() < p:
            rooms.append(name)
    return rooms


def _layout_floor(priors: Priors, rng: np.random.Generator, f: int, programme: list[str], rooms: list[Room], stairs: bool) -> None:
    widths = {i: rng.uniform(*priors.room_sizes[t]) for i, t in enumerate(programme)}
    # Best of a few random orders by adjacency preference of side-by-side rooms.
    best, best_score = None, -np.inf
    for _ in range(60):
        order = rng.permutation(len(programme))
        split = _balanced_split(order, widths)
        score = sum(
            priors.pair(priors.adjacency, programme[a], programme[b])
            for band in split
            for a, b in zip(band[:-1], band[1:])
        )
        if score > best_score:
            best, best_score = split, score
    assert best is not None
    depth_top = rng.uniform(3.2, 5.0)
    depth_bottom = rng.uniform(3.2, 5.0)
    layout = priors.layout
    hall = rng.uniform(*layout.hall_width) if layout else HALL_WIDTH_M
    lengths = [sum(widths[i] for i in band) for band in best]
    length = max(max(lengths), STAIRS_LENGTH_M + 3.0)
    for side, band in enumerate(best):
        scale = length / max(lengths[side], 1e-6)
        x = 0.0
        for i in band:
            w = widths[i] * scale
            depth = rng.uniform(*layout.depth) if layout else (depth_top if side == 0 else depth_bottom)
            if side == 0:
                y0, y1 = hall, hall + depth
            else:
                y0, y1 = -depth, 0.0
            rooms.append(Room(len(rooms), programme[i], f, x, y0, x + w, y1))
            x += w
        if layout and layout.nook_p > 0:
            _nooks(rooms[len(rooms) - len(band) :], side, layout.nook_p, layout.nook_width, rng)
    hall_start = STAIRS_LENGTH_M if stairs else 0.0
    if stairs:
        rooms.append(Room(len(rooms), "stairs", f, 0.0, 0.0, STAIRS_LENGTH_M, hall))
    rooms.append(Room(len(rooms), "hallway", f, hall_start, 0.0, length, hall))


def _nooks(band: list[Room], side: int, p: float, share: tuple[float, float], rng: np.random.Generator) -> None:
    """Make some rooms of a band L-shaped: with probability ``p`` a room deeper than its neighbour
    (by at least :data:`NOOK_MIN_M`) reaches behind it over ``share`` of its width. A room takes at
    most one nook and gives up at most one."""
    changed: set[int] = set()
    for a, b in zip(band[:-1], band[1:]):  # a left of b
        if a.index in changed or b.index in changed:
            continue
        depth_a, depth_b = a.y1 - a.y0, b.y1 - b.y0
        if abs(depth_a - depth_b) < NOOK_MIN_M or rng.random() >= p:
            continue
        deep, shallow = (a, b) if depth_a > depth_b else (b, a)
        width = rng.uniform(*share) * (shallow.x1 - shallow.x0)
        if width < NOOK_MIN_M:
            continue
        x0, x1 = (shallow.x0, shallow.x0 + width) if deep is a else (shallow.x1 - width, shallow.x1)
        y0, y1 = (shallow.y1, deep.y1) if side == 0 else (deep.y0, shallow.y0)
        deep.extra = ((float(x0), float(y0), float(x1), float(y1)),)
        changed.update((a.index, b.index))


def _balanced_split(order: np.ndarray, widths: dict[int, float]) -> list[list[int]]:
    """Cut an ordering into two bands of similar total width (both non-empty when possible)."""
    total = sum(widths[i] for i in order)
    acc, cut = 0.0, 1
    for k, i in enumerate(order):
        acc += widths[i]
        if acc >= total / 2:
            cut = k + 1
            break
    cut = min(max(cut, 1), max(len(order) - 1, 1))
    return [list(order[:cut]), list(order[cut:])] if len(order) > 1 else [list(order), []]


def shared_wall(a: Room, b: Room) -> tuple[bool, float, float, float] | None:
    """The longest wall two rooms share as (along_x, fixed coordinate, lo, hi), or None."""
    walls = [w for pa in a.parts for pb in b.parts if (w := _shared_edge(pa, pb)) is not None]
    return max(walls, key=lambda w: w[3] - w[2], default=None)


def _shared_edge(a: Box, b: Box) -> tuple[bool, float, float, float] | None:
    """The edge two rectangles share as (along_x, fixed coordinate, lo, hi), or None."""
    eps = 1e-6
    ax0, ay0, ax1, ay1 = a
    bx0, by0, bx1, by1 = b
    for fixed_a, fixed_b in ((ay1, by0), (ay0, by1)):
        if abs(fixed_a - fixed_b) < eps:
            lo, hi = max(ax0, bx0), min(ax1, bx1)
            if hi - lo > eps:
                return (True, fixed_a, lo, hi)
    for fixed_a, fixed_b in ((ax1, bx0), (ax0, bx1)):
        if abs(fixed_a - fixed_b) < eps:
            lo, hi = max(ay0, by0), min(ay1, by1)
            if hi - lo > eps:
                return (False, fixed_a, lo, hi)
    return None


def _add_doors(priors: Priors, rng: np.random.Generator, rooms: list[Room], doors: list[Door]) -> None:
    hall = next(r for r in rooms if r.type == "hallway")
    stairs = next((r for r in rooms if r.type == "stairs"), None)
    made: set[frozenset] = set()

    def door(a: Room, b: Room, width: float = DOOR_WIDTH_M) -> bool:
        wall = shared_wall(a, b)
        if wall is None or wall[3] - wall[2] < MIN_SHARED_WALL_M or frozenset((a.index, b.index)) in made:
            return False
        along_x, fixed, lo, hi = wall
        half = min(width, hi - lo - 0.2) / 2
        c = rng.uniform(lo + half + 0.1, hi - half - 0.1) if hi - lo > 2 * half + 0.2 else (lo + hi) / 2
        x, y = (c, fixed) if along_x else (fixed, c)
        doors.append(Door((a.index, b.index), a.floor, float(x), float(y), along_x, 2 * half))
        made.add(frozenset((a.index, b.index)))
        return True

    if stairs is not None:
        door(stairs, hall, width=1.8)
    band_rooms = [r for r in rooms if r.type not in ("hallway", "stairs")]
    for r in band_rooms:
        owner_type = priors.private.get(r.type)
        if owner_type:
            owners = [o for o in band_rooms if o.type == owner_type and shared_wall(r, o)]
            if any(door(r, o) for o in owners):
                continue
        if not door(r, hall) and not (stairs is not None and door(r, stairs)):
            # A room with too little hallway wall opens onto its widest neighbour instead.
            neighbours = sorted(
                (o for o in band_rooms if o is not r and shared_wall(r, o)),
                key=lambda o: -(shared_wall(r, o)[3] - shared_wall(r, o)[2]),  # type: ignore[index]
            )
            if not any(door(r, o) for o in neighbours):
                raise RuntimeError(f"room {r.index} ({r.type}) has no possible door")
    opened = priors.layout.open if priors.layout else {}
    for i, a in enumerate(band_rooms):
        for b in band_rooms[i + 1 :]:
            wall = shared_wall(a, b)
            if opened and wall is not None and rng.random() < opened.get(frozenset((a.type, b.type)), 0.0):
                # open plan: the shared wall goes but for its ends (in place of any door between them)
                doors[:] = [d for d in doors if frozenset(d.rooms) != frozenset((a.index, b.index))]
                made.discard(frozenset((a.index, b.index)))
                door(a, b, width=wall[3] - wall[2] - 2 * OPEN_END_M)
            elif rng.random() < priors.pair(priors.connect, a.type, b.type):
                door(a, b)


def _walls(rooms: list[Room], doors: list[Door]) -> np.ndarray:
    """Room outlines as segments, with the door gaps removed (and, in a room of several parts,
    the edges its parts share)."""
    segs: list[tuple[float, float, float, float, int]] = []
    for r in rooms:
        for k, (x0, y0, x1, y1) in enumerate(r.parts):
            _outline_segments(r, k, (x0, y0, x1, y1), doors, segs)
    return np.array(segs, dtype=np.float64).reshape(-1, 5)


def door_gaps(doors: list[Door], r: Room, along_x: bool, fixed: float, clearance: float = 0.0) -> list[tuple[float, float]]:
    """The stretches (lo, hi) along the wall line ``fixed`` (a y when ``along_x``, else an x) of room
    ``r`` that its doors and open-plan gaps take, ``clearance`` wider either side."""
    return [
        ((c := d.x if along_x else d.y) - d.width / 2 - clearance, c + d.width / 2 + clearance)
        for d in doors
        if d.floor == r.floor and r.index in d.rooms and d.along_x == along_x and abs((d.y if along_x else d.x) - fixed) < 1e-6
    ]


def _outline_segments(r: Room, k: int, part: Box, doors: list[Door], segs: list) -> None:
    """Append the wall segments of part ``k`` of room ``r``: its edges less the door gaps and the
    edges it shares with the room's other parts."""
    x0, y0, x1, y1 = part
    inner = [w for j, other in enumerate(r.parts) if j != k and (w := _shared_edge(part, other)) is not None]
    for along_x, fixed, lo, hi in ((True, y0, x0, x1), (True, y1, x0, x1), (False, x0, y0, y1), (False, x1, y0, y1)):
        openings = door_gaps(doors, r, along_x, fixed)
        openings += [(w[2], w[3]) for w in inner if w[0] == along_x and abs(w[1] - fixed) < 1e-6]
        # a door on the same line as another part's edge lies outside this edge: clip to it
        gaps = sorted((max(g0, lo), min(g1, hi)) for g0, g1 in openings if min(g1, hi) > max(g0, lo))
        start = lo
        for g0, g1 in gaps + [(hi, hi)]:
            if g0 - start > 1e-6:
                segs.append((start, fixed, g0, fixed, r.floor) if along_x else (fixed, start, fixed, g0, r.floor))
            start = max(start, g1)


def segments_blocked(p: np.ndarray, q: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """For segments p[i]→q[i] (N, 2), whether any wall segment (W, 4) crosses or touches them."""
    if len(walls) == 0 or len(p) == 0:
        return np.zeros(len(p), dtype=bool)
    a, b = p[:, None, :], q[:, None, :]
    c, d = walls[None, :, 0:2], walls[None, :, 2:4]

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    eps = 1e-9
    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    cross = (o1 * o2 <= eps) & (o3 * o4 <= eps)
    # Bounding boxes must overlap too, which settles the collinear cases exactly.
    box = (
        (np.minimum(a[..., 0], b[..., 0]) <= np.maximum(c[..., 0], d[..., 0]) + 1e-9)
        & (np.minimum(c[..., 0], d[..., 0]) <= np.maximum(a[..., 0], b[..., 0]) + 1e-9)
        & (np.minimum(a[..., 1], b[..., 1]) <= np.maximum(c[..., 1], d[..., 1]) + 1e-9)
        & (np.minimum(c[..., 1], d[..., 1]) <= np.maximum(a[..., 1], b[..., 1]) + 1e-9)
    )
    return (cross & box).any(axis=1)
