"""Procedural houses: a floor plan, viewpoints, a navigation graph and objects, from one seed.

Viewpoints stand about 2.25 m apart inside every room and one at every doorway; stairs are a
chain of viewpoints rising from one floor's stairwell to the next. Two viewpoints on a floor are
joined when they are at most :data:`EDGE_RANGE_M` apart with a clear line of sight (no wall
between them); each doorway viewpoint is also joined to the nearest viewpoint on either side, so
every room is reachable. Objects are placed by the room-conditional priors, each with a colour,
a size class and a position (:mod:`langnav.world.houses.placement`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from langnav.world.houses.lattice import NEIGHBOUR, lattice_viewpoints
from langnav.world.houses.viewpoints import place_viewpoints
from langnav.world.houses.placement import CAMERA_HEIGHT_M, HouseObject, place_objects
from langnav.world.houses.plan import FloorPlan, Room, make_plan, segments_blocked
from langnav.world.houses.priors import Priors, load_priors
from langnav.world.houses.styles import HouseStyle, draw_style
from langnav.world.scan import Scan

SPACING_M = 2.25
"""Target distance between neighbouring viewpoints in a room."""
WALL_MARGIN_M = 0.7
"""Viewpoints keep at least this distance from the walls."""
EDGE_RANGE_M = 3.6
"""Longest navigable edge between viewpoints with a clear line of sight."""
SHADOW_M = 0.6
"""An edge passing closer than this to a third viewpoint is dropped: one walks via that viewpoint."""
VISIBLE_RANGE_M = 12.0
"""Longest distance at which one viewpoint counts as visible from another."""


@dataclass
class House:
    """A generated house: its plan, viewpoints with their rooms, objects and navigation graph."""

    name: str
    seed: int
    plan: FloorPlan
    vp_room: np.ndarray
    """Room index of each viewpoint (doorways: the first room of the door)."""
    vp_kind: np.ndarray
    """``"room"``, ``"door"`` or ``"stair"`` per viewpoint."""
    vp_floor: np.ndarray
    """Floor of each viewpoint (stair viewpoints: the floor they leave from)."""
    objects: list[HouseObject]
    scan: Scan
    anchored: bool = False
    """Whether the objects were placed by anchors (their facing, parent and relation are recorded)."""
    style: HouseStyle | None = None
    """What its surfaces look like (None: a table without styles)."""
    priors: Priors | None = field(default=None, repr=False, compare=False)
    """The prior table it was drawn from (perception reads its categories and styles; None: the shipped one)."""

    @property
    def rooms(self) -> list[Room]:
        """The plan's rooms."""
        return self.plan.rooms

    def room_type(self, viewpoint: int) -> str:
        """Room type at a local viewpoint index."""
        return self.plan.rooms[int(self.vp_room[viewpoint])].type

    def annotations(self) -> dict:
        """JSON-ready per-viewpoint room labels, rooms, doors and objects."""
        rooms = self.plan.rooms
        return {
            "scan": self.name,
            "seed": self.seed,
            "floors": self.plan.floors,
            "rooms": [
                {"index": r.index, "type": r.type, "floor": r.floor, "box": [r.x0, r.y0, r.x1, r.y1]}
                | ({"parts": [list(b) for b in r.parts]} if r.extra else {})
                for r in rooms
            ],
            "doors": [{"rooms": list(d.rooms), "floor": d.floor, "x": d.x, "y": d.y, "width": d.width} for d in self.plan.doors],
            "viewpoints": [
                {
                    "image_id": str(self.scan.viewpoints[i]),
                    "room": int(self.vp_room[i]),
                    "room_type": rooms[int(self.vp_room[i])].type,
                    "kind": str(self.vp_kind[i]),
                    "floor": int(self.vp_floor[i]),
                }
                for i in range(self.scan.num_viewpoints)
            ],
            "objects": [
                {
                    "index": o.index,
                    "category": o.category,
                    "colour": o.colour,
                    "size": o.size,
                    "position": [o.x, o.y, o.z],
                    "extent": o.extent,
                    "room": o.room,
                    **({"facing": o.facing, "parent": o.parent, "relation": o.relation} if self.anchored else {}),
                }
                for o in self.objects
            ],
            **({"style": self.style.as_dict()} if self.style is not None else {}),
        }


def priors_of(house: House) -> Priors:
    """The prior table a house was drawn from (the shipped one for a house that does not say)."""
    return house.priors if house.priors is not None else load_priors()


def shared_priors(houses: Iterable[House]) -> Priors:
    """The one prior table ``houses`` were drawn from (the shipped one when none says); houses of
    several tables are a ValueError (pass the table to read them with)."""
    tables: list[Priors] = []
    for h in houses:
        if h.priors is not None and all(h.priors is not t and h.priors != t for t in tables):
            tables.append(h.priors)
    if len(tables) > 1:
        raise ValueError("the houses were drawn from different prior tables; pass the one to read them with")
    return tables[0] if tables else load_priors()


def viewpoint_id(name: str, index: int) -> str:
    """A Matterport-style 32-hex viewpoint id, stable for (scan name, index)."""
    return hashlib.md5(f"{name}/{index}".encode()).hexdigest()


GRAPHS = ("sparse", "lattice")
"""The navigation graphs a house can have: R2R's (viewpoints about 2.25 m apart) or a lattice of
the free space (:mod:`langnav.world.houses.lattice`)."""


def generate_house(
    name: str, seed: int, *, floors: int | None = None, priors: Priors | None = None, graph: str = "sparse", lattice_m: float = 1.0
) -> House:
    """One procedural house, fully determined by ``seed`` (and the priors); ``graph`` says which
    navigation graph it has (:data:`GRAPHS`; the plan and the objects are the same on both)."""
    if graph not in GRAPHS:
        raise ValueError(f"graph must be one of {', '.join(GRAPHS)}, not {graph!r}")
    priors = priors or load_priors()
    rng = np.random.default_rng(seed)
    if floors is None:
        floors = int(rng.choice([1, 2, 3], p=[0.35, 0.45, 0.2]))
    plan = make_plan(priors, rng, floors)
    pos, room, kind, floor, stair_edges = _viewpoints(plan, rng)
    if graph == "sparse":
        edges = _edges(plan, pos, room, kind, floor, stair_edges)
        visible = _visible(plan, pos, kind, floor, edges)
    objects = place_objects(plan, priors, rng, pos)
    if graph == "lattice":
        pos, room, kind, floor, stair_edges = lattice_viewpoints(plan, objects, lattice_m, CAMERA_HEIGHT_M)
        edges = _edges(plan, pos, room, kind, floor, stair_edges, max_range=lattice_m * NEIGHBOUR, shadow=False)
        visible = _visible(plan, pos, kind, floor, edges)
    n = len(pos)
    scan = Scan(
        name=name,
        viewpoints=np.array([viewpoint_id(name, i) for i in range(n)]),
        positions=pos,
        heights=np.full(n, CAMERA_HEIGHT_M),
        edges=edges,
        visible=visible,
    )
    return House(name=name, seed=seed, plan=plan, vp_room=room, vp_kind=kind, vp_floor=floor, objects=objects, scan=scan, anchored=bool(priors.anchors), priors=priors,
                 style=draw_style(priors.styles, [r.type for r in plan.rooms], seed) if priors.styles else None)


def _grid(lo: float, hi: float) -> np.ndarray:
    span = hi - lo - 2 * WALL_MARGIN_M
    count = max(1, int(round(span / SPACING_M)) + 1) if span > 0 else 1
    if count == 1:
        return np.array([(lo + hi) / 2])
    return np.linspace(lo + WALL_MARGIN_M, hi - WALL_MARGIN_M, count)


def _viewpoints(plan: FloorPlan, rng: np.random.Generator):
    def grid(r: Room):
        for x0, y0, x1, y1 in r.parts:
            for x in _grid(x0, x1):
                for y in _grid(y0, y1):
                    jx, jy = rng.uniform(-0.15, 0.15, size=2)
                    yield x + jx, y + jy

    *arrays, stair_edges, _, _ = place_viewpoints(plan, grid, CAMERA_HEIGHT_M)
    return (*arrays, stair_edges)


def _edges(plan: FloorPlan, pos, room, kind, floor, stair_edges, *, max_range: float = EDGE_RANGE_M, shadow: bool = True) -> np.ndarray:
    n = len(pos)
    pairs: set[tuple[int, int]] = set(stair_edges)
    flat = kind != "stair"
    for f in range(plan.floors):
        idx = np.flatnonzero(flat & (floor == f))
        a, b = _clear_pairs(plan, pos, idx, f, max_range)
        ok = ~_shadowed(pos[idx, :2], pos[a, :2], pos[b, :2]) if shadow else np.ones(len(a), bool)
        pairs.update(zip(a[ok].tolist(), b[ok].tolist()))
        # Doorways: always reach the nearest viewpoint of both rooms (a room is convex).
        for door_vp in np.flatnonzero((kind == "door") & (floor == f)):
            door = next(dd for dd in plan.doors if dd.floor == f and abs(dd.x - pos[door_vp, 0]) < 1e-9 and abs(dd.y - pos[door_vp, 1]) < 1e-9)
            for r in door.rooms:
                members = np.flatnonzero((room == r) & (kind == "room"))
                if len(members):
                    near_vp = members[np.argmin(np.linalg.norm(pos[members, :2] - pos[door_vp, :2], axis=1))]
                    pairs.add((int(door_vp), int(near_vp)))
    e = np.array(sorted({(min(u, v), max(u, v)) for u, v in pairs}), dtype=np.int32).reshape(-1, 2)
    adj = csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    count, label = connected_components(adj, directed=False)
    for _ in range(n):  # a viewpoint whose every edge a third viewpoint shadowed: join by its shortest clear edge
        if count == 1:
            break
        joined = _join_components(plan, pos, kind, floor, e, label)
        if len(joined) == len(e):
            break
        e = joined
        count, label = connected_components(csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    if count != 1:
        raise RuntimeError(f"generated house graph has {count} components")
    return e


def _join_components(plan: FloorPlan, pos, kind, floor, e: np.ndarray, label: np.ndarray) -> np.ndarray:
    """``e`` plus, for every component but the largest, its shortest wall-free edge (within twice
    :data:`EDGE_RANGE_M`: two grid rows of a deep, narrow room can stand farther apart than one
    edge) to a viewpoint outside it on the same floor."""
    main = np.bincount(label).argmax()
    extra = []
    for comp in np.unique(label):
        if comp == main:
            continue
        inside = np.flatnonzero(label == comp)
        best = None
        for f in np.unique(floor[inside]):
            a_ = inside[(floor[inside] == f) & (kind[inside] != "stair")]
            b_ = np.flatnonzero((label != comp) & (floor == f) & (kind != "stair"))
            if not len(a_) or not len(b_):
                continue
            a, b = np.repeat(a_, len(b_)), np.tile(b_, len(a_))
            d = np.linalg.norm(pos[a, :2] - pos[b, :2], axis=1)
            walls = plan.walls[plan.walls[:, 4] == f, :4]
            ok = (d <= 2 * EDGE_RANGE_M) & ~segments_blocked(pos[a, :2], pos[b, :2], walls)
            if ok.any():
                k = np.flatnonzero(ok)[np.argmin(d[ok])]
                if best is None or d[k] < best[0]:
                    best = (d[k], int(a[k]), int(b[k]))
        if best is not None:
            extra.append((min(best[1], best[2]), max(best[1], best[2])))
    if not extra:
        return e
    return np.unique(np.concatenate([e, np.array(extra, dtype=np.int32)]), axis=0)


def _clear_pairs(plan: FloorPlan, pos: np.ndarray, idx: np.ndarray, f: int, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (a, b), a < b, of viewpoints ``idx`` on floor f within ``max_range`` with no wall between."""
    walls = plan.walls[plan.walls[:, 4] == f, :4]
    i, j = np.triu_indices(len(idx), 1)
    a, b = idx[i], idx[j]
    near = np.linalg.norm(pos[a, :2] - pos[b, :2], axis=1) <= max_range
    a, b = a[near], b[near]
    ok = ~segments_blocked(pos[a, :2], pos[b, :2], walls)
    return a[ok], b[ok]


def _shadowed(points: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whether some point other than the endpoints lies within :data:`SHADOW_M` of segment p→q."""
    d = q - p
    length2 = np.maximum((d**2).sum(1), 1e-12)
    t = ((points[None, :, :] - p[:, None, :]) * d[:, None, :]).sum(-1) / length2[:, None]
    inner = (t > 0.05) & (t < 0.95)
    closest = p[:, None, :] + np.clip(t, 0, 1)[..., None] * d[:, None, :]
    near = np.linalg.norm(points[None, :, :] - closest, axis=-1) < SHADOW_M
    return (inner & near).any(axis=1)


def _visible(plan: FloorPlan, pos, kind, floor, edges) -> np.ndarray:
    pairs = [edges, edges[:, ::-1]]
    flat = kind != "stair"
    for f in range(plan.floors):
        a, b = _clear_pairs(plan, pos, np.flatnonzero(flat & (floor == f)), f, VISIBLE_RANGE_M)
        pairs += [np.stack([a, b], 1), np.stack([b, a], 1)]
    v = np.unique(np.concatenate(pairs).astype(np.int32), axis=0)
    return v[v[:, 0] != v[:, 1]]


NO_ROOM = -1
"""Room (and room type) of a viewpoint inside no room: a doorway or a stair flight."""


def inside_room(house: House) -> np.ndarray:
    """Local room index of each viewpoint of a house, or :data:`NO_ROOM` for doorways, stair
    flights and any viewpoint whose position is not in exactly its own room's outline."""
    pos = house.scan.positions
    rooms = house.rooms
    floors = np.array([r.floor for r in rooms], dtype=np.int64)
    within = np.stack([r.contains(pos[:, 0], pos[:, 1]) for r in rooms], axis=1).reshape(len(pos), len(rooms))
    within &= floors[None, :] == np.asarray(house.vp_floor)[:, None]
    own = within[np.arange(len(pos)), np.asarray(house.vp_room)]
    ok = (np.asarray(house.vp_kind) == "room") & own & (within.sum(axis=1) == 1)
    return np.where(ok, np.asarray(house.vp_room, dtype=np.int64), NO_ROOM)
