"""Simulated perception of the procedural houses: depth rays, visible objects, view features, masks.

Everything is computed from the floor plan and the objects, vectorised with numpy (loops run over
floors only). The camera model follows the Matterport3D Simulator's 36 views
(:mod:`langnav.world.geometry`): a 640×480 pinhole image with a 60° vertical field of view, focal
length ``f = 240 / tan 30°``, a point at heading ``rel_h`` and elevation ``rel_e`` relative to the
view centre projecting to ``x = 320 + f tan(rel_h)``, ``y = 240 - f tan(rel_e)``. The horizontal
field of view used for rays and for deciding which objects a view sees is 60°, so neighbouring
views (30° apart) overlap by half.

Rays
    Each viewpoint casts ``6 * RAYS_PER_VIEW`` horizontal rays at headings ``(i + 0.5) * 60° / R``
    (R = :data:`RAYS_PER_VIEW`); view heading k uses the R of them within ±30° of ``k * 30°``
    (:data:`VIEW_RAYS`). A ray stops at the first wall of its floor (depth capped at
    :data:`MAX_DEPTH_M`) and records the door gaps it passes. The *near room* of a ray is the room
    it starts in, the *far room* the room it is in when it meets the wall (the region it sees).
    Rooms are :data:`CEILING_M` high and door openings :data:`DOOR_HEIGHT_M` high.

Objects
    An object is visible in a view when it is on the camera's floor, no wall crosses the segment
    from the camera to its centre, its bearing lies within ±30° of the view heading and its
    elevation (camera to centre) within ±30° of the view elevation (and, with a table whose styles
    set ``min_angle_deg``, when it spans at least that angle: small objects are seen from nearby only). Its box spans its horizontal
    extent across and ``min(extent / 2, centre height)`` above and below its centre, projected
    with the camera model and clipped to the image.

View features (``perception_features``)
    A raw, readable vector per view (layout below, for the shipped priors: 16 room types, 56
    object categories, ``RAW`` = 87), multiplied by a fixed random projection (seed
    :data:`PROJECTION_SEED`, identical for every house) to :data:`PERCEPTION_DIM` = 96 values,
    plus Gaussian noise of standard deviation :data:`NOISE_STD` drawn from a generator seeded by
    (:data:`NOISE_SEED`, house seed, viewpoint). So the features are deterministic, but a model
    has to learn to read them. The raw layout (``T`` room types, ``C`` categories, priors order):

    ===============  ===========================================================================
    0 .. T-1         image fraction showing each room type: near-room floor and ceiling go to the
                     near room, the wall and the floor / ceiling beyond the first door to the far
                     room (mean over the view's rays of the vertical coverage)
    T .. T+3         image fraction of ceiling, wall, floor, and door openings (overlapping the rest)
    T+4              fraction of the view's rays that pass through a door gap
    T+5 .. T+12      depth histogram of the rays (edges :data:`DEPTH_BINS_M`), fractions
    T+13, T+14       mean and minimum ray depth, divided by :data:`MAX_DEPTH_M`
    T+15 .. T+14+C   per object category: square root of the summed clipped box area / image area
    ===============  ===========================================================================

    A table with ``styles`` (:mod:`langnav.world.houses.styles`) appends what the view shows of
    the house's look (``Mf`` floor and ``Mw`` wall materials, ``E`` = ``styles.objects.dim``;
    ``A`` = T+15+C):

    ===============  ===========================================================================
    A .. A+Mf-1      image fraction of the floor of each material (near room, then the room
                     beyond the first door)
    A+Mf ..          image fraction of the wall of each material (the wall the ray meets)
    +Mw .. +2        mean wall colour (r, g, b in 0..1, times the wall fraction), times the light
    +3 .. +5         mean floor colour, likewise
    +6               the house's light level
    +7 .. +6+E       the walls' decor: each room's own vector, weighted by its wall fraction,
                     times the light level
    +7+E .. +6+2E    the objects' looks: sum over the visible objects of the square root of the
                     box's image share times the object's look, times the light level
    ===============  ===========================================================================

    With styles the camera vector (``perception_features``) leaves out the C category channels
    (a camera sees what objects look like, not what they are; the detector and GoalSeg still read
    them) and, unless asked, the T room-type channels.

Semantic masks (``semantic_mask``)
    Rendered on demand per (viewpoint, view), one ray per column: label 0 nothing / ceiling,
    1 floor, 2 wall, 3 door opening, ``10 + c`` an object of category index c (priors order);
    walls are vertical bands whose height follows the depth, objects their boxes, nearer on top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from langnav.errors import DataError
from langnav.world.geometry import NUM_ELEVATIONS, NUM_HEADINGS, NUM_VIEWS, heading_of, wrap_angle
from langnav.world.houses.house import House, priors_of
from langnav.world.houses.plan import FLOOR_HEIGHT_M, segments_blocked
from langnav.world.houses.priors import Priors, load_priors
from langnav.world.houses.styles import appearance_dim, object_looks

IMAGE_W = 640
"""Image width (pixels) of a view."""
IMAGE_H = 480
"""Image height (pixels) of a view."""
VFOV = math.radians(60.0)
"""Vertical field of view of the camera."""
HFOV = math.radians(60.0)
"""Horizontal field of view used for rays and object visibility."""
FOCAL = (IMAGE_H / 2) / math.tan(VFOV / 2)
"""Focal length in pixels (240 / tan 30°)."""
RAYS_PER_VIEW = 8
"""Horizontal rays per view (even, so that views share rays)."""
RAYS_PER_VIEWPOINT = 6 * RAYS_PER_VIEW
"""Distinct rays cast from a viewpoint (12 views × R rays, each ray shared by two views)."""
RAY_ANGLES = (np.arange(RAYS_PER_VIEWPOINT) + 0.5) * (HFOV / RAYS_PER_VIEW)
"""Heading (radians) of each distinct ray of a viewpoint."""
VIEW_RAYS = np.mod(
    np.arange(NUM_HEADINGS)[:, None] * (RAYS_PER_VIEW // 2) - RAYS_PER_VIEW // 2 + np.arange(RAYS_PER_VIEW)[None, :],
    RAYS_PER_VIEWPOINT,
)
"""(12, R): indices into :data:`RAY_ANGLES` of the rays of each view heading, left to right."""
MAX_DEPTH_M = 15.0
"""Depth of a ray that meets no wall."""
CEILING_M = FLOOR_HEIGHT_M
"""Ceiling height above a floor."""
DOOR_HEIGHT_M = 2.1
"""Height of a door opening."""
DEPTH_BINS_M = np.array([0.0, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 11.0, np.inf])
"""Edges of the depth histogram (8 bins)."""
PERCEPTION_DIM = 96
"""Size D of one view's perception feature vector."""
PROJECTION_SEED = 20240611
"""Seed of the fixed random projection shared by all houses."""
NOISE_SEED = 7177
"""First entry of the per-viewpoint noise seed (then house seed, viewpoint index)."""
NOISE_STD = 0.02
"""Standard deviation of the Gaussian noise added to every feature."""
MASK_NOTHING, MASK_FLOOR, MASK_WALL, MASK_DOOR = 0, 1, 2, 3
"""Semantic mask labels of the surfaces."""
MASK_OBJECT_BASE = 10
"""Mask label of object category index c is ``MASK_OBJECT_BASE + c``."""

_HALF_H = HFOV / 2
_HALF_V = VFOV / 2
_TAN_LIMIT = math.radians(85.0)
_VIEW_HEADINGS = np.arange(NUM_HEADINGS) * (2 * math.pi / NUM_HEADINGS)
_ELEVATIONS = (np.arange(NUM_ELEVATIONS) - 1) * math.radians(30.0)


# ----- rays ------------------------------------------------------------------------------------
@dataclass
class HouseRays:
    """Per-viewpoint rays (n, 6R) at :data:`RAY_ANGLES`; see :meth:`per_view` for (n, 12, R)."""

    depth: np.ndarray
    """Distance (m) to the first wall, capped at :data:`MAX_DEPTH_M`."""
    first_door: np.ndarray
    """Distance (m) to the first door gap crossed before the wall (inf if none)."""
    last_door: np.ndarray
    """Distance (m) to the last door gap crossed before the wall (0 if none)."""
    doors: np.ndarray
    """Number of door gaps crossed before the wall."""
    near_room: np.ndarray
    """Room index where the ray starts (-1 if outside every room)."""
    far_room: np.ndarray
    """Room index of the region the ray sees, just before its wall (-1 if outside every room)."""
    camera_height: np.ndarray
    """(n,) camera height above its floor (m), clipped inside the room's height."""

    def per_view(self, values: np.ndarray) -> np.ndarray:
        """Regroup a (n, 6R) ray array as (n, 12, R): the rays of each view heading."""
        return values[:, VIEW_RAYS]


def ray_room_types(house: House, rooms: np.ndarray) -> np.ndarray:
    """Room type names (str array, "" for -1) of an array of room indices such as ``far_room``."""
    names = np.array([r.type for r in house.plan.rooms] + [""], dtype=object)
    return names[np.where(np.asarray(rooms) < 0, len(names) - 1, rooms)]


def _floor_geometry(house: House, f: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walls (W, 4), door segments (D, 4), room boxes (B, 4: every part of every room) and the
    room index of each box, of floor f."""
    plan = house.plan
    walls = plan.walls[plan.walls[:, 4] == f, :4]
    doors = [
        (d.x - d.width / 2, d.y, d.x + d.width / 2, d.y) if d.along_x else (d.x, d.y - d.width / 2, d.x, d.y + d.width / 2)
        for d in plan.doors
        if d.floor == f
    ]
    rooms = [r for r in plan.rooms if r.floor == f]
    boxes = np.array([part for r in rooms for part in r.parts], dtype=np.float64).reshape(-1, 4)
    index = np.array([r.index for r in rooms for _ in r.parts], dtype=np.int64)
    return walls, np.array(doors, dtype=np.float64).reshape(-1, 4), boxes, index


def _ray_hits(origin: np.ndarray, direction: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance along each ray (N) to each segment (S): (N, S), inf where the ray misses it."""
    if len(segs) == 0:
        return np.full((len(origin), 0), np.inf)
    ex, ey = (segs[:, 2] - segs[:, 0])[None, :], (segs[:, 3] - segs[:, 1])[None, :]
    wx = segs[None, :, 0] - origin[:, 0:1]
    wy = segs[None, :, 1] - origin[:, 1:2]
    ux, uy = direction[:, 0:1], direction[:, 1:2]
    denom = ux * ey - uy * ex
    ok = np.abs(denom) > 1e-12
    safe = np.where(ok, denom, 1.0)
    t = (wx * ey - wy * ex) / safe
    s = (wx * uy - wy * ux) / safe
    hit = ok & (t > 1e-6) & (s >= -1e-9) & (s <= 1 + 1e-9)
    return np.where(hit, t, np.inf)


def _room_at(points: np.ndarray, boxes: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Room index containing each point (N, 2), -1 when none does."""
    if len(boxes) == 0:
        return np.full(len(points), -1, dtype=np.int64)
    x, y = points[:, 0:1], points[:, 1:2]
    inside = (x > boxes[None, :, 0]) & (x < boxes[None, :, 2]) & (y > boxes[None, :, 1]) & (y < boxes[None, :, 3])
    return np.where(inside.any(axis=1), index[inside.argmax(axis=1)], -1)


def _cast(origin: np.ndarray, heading: np.ndarray, walls: np.ndarray, doors: np.ndarray, boxes: np.ndarray, index: np.ndarray):
    """Cast rays from origins (N, 2) at headings (N,): depth, first / last door, door count, rooms."""
    u = np.stack([np.sin(heading), np.cos(heading)], axis=1)
    depth = np.minimum(_ray_hits(origin, u, walls).min(axis=1, initial=np.inf), MAX_DEPTH_M)
    td = _ray_hits(origin, u, doors)
    before = td < depth[:, None]
    count = before.sum(axis=1)
    first = np.where(before, td, np.inf).min(axis=1, initial=np.inf)
    last = np.where(before, td, 0.0).max(axis=1, initial=0.0)
    near_t = 0.5 * np.minimum(first, depth)
    far_t = 0.5 * (last + depth)
    near = _room_at(origin + near_t[:, None] * u, boxes, index)
    far = _room_at(origin + far_t[:, None] * u, boxes, index)
    return depth, first, last, count, near, far


def _camera_height(house: House) -> np.ndarray:
    """Camera height above its floor, kept inside the room (stair viewpoints rise above it)."""
    z = house.scan.positions[:, 2] - house.vp_floor * FLOOR_HEIGHT_M
    return np.clip(z, 0.2, CEILING_M - 0.2)


def cast_rays(house: House) -> HouseRays:
    """Cast every viewpoint's :data:`RAYS_PER_VIEWPOINT` horizontal rays against its floor's walls."""
    n = house.scan.num_viewpoints
    m = RAYS_PER_VIEWPOINT
    out = {
        "depth": np.zeros((n, m)),
        "first_door": np.full((n, m), np.inf),
        "last_door": np.zeros((n, m)),
        "doors": np.zeros((n, m), dtype=np.int64),
        "near_room": np.full((n, m), -1, dtype=np.int64),
        "far_room": np.full((n, m), -1, dtype=np.int64),
    }
    pos = house.scan.positions
    for f in np.unique(house.vp_floor):
        vps = np.flatnonzero(house.vp_floor == f)
        walls, doors, boxes, index = _floor_geometry(house, int(f))
        origin = np.repeat(pos[vps, :2], m, axis=0)
        heading = np.tile(RAY_ANGLES, len(vps))
        for key, value in zip(out, _cast(origin, heading, walls, doors, boxes, index)):
            out[key][vps] = value.reshape(len(vps), m)
    return HouseRays(**out, camera_height=_camera_height(house))


# ----- objects ---------------------------------------------------------------------------------
@dataclass
class ViewBoxes:
    """Visible objects of every (viewpoint, view), CSR style, nearest first within a view.

    The entries of view ``v`` of viewpoint ``i`` are ``slice(offsets[k], offsets[k + 1])`` with
    ``k = 36 * i + v``.
    """

    offsets: np.ndarray
    """(n * 36 + 1,) int64 start of each (viewpoint, view) in the entry arrays."""
    objects: np.ndarray
    """(M,) int32 index into ``house.objects``."""
    boxes: np.ndarray
    """(M, 4) float32 image box x0, y0, x1, y1 (pixels of the 640×480 view, clipped)."""
    distance: np.ndarray
    """(M,) float32 distance (m) from the camera to the object centre."""

    @property
    def num_viewpoints(self) -> int:
        """Number of viewpoints covered."""
        return (len(self.offsets) - 1) // NUM_VIEWS

    def view(self, viewpoint: int, view: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(objects, boxes, distance) visible in one view of one viewpoint."""
        k = NUM_VIEWS * int(viewpoint) + int(view)
        sl = slice(int(self.offsets[k]), int(self.offsets[k + 1]))
        return self.objects[sl], self.boxes[sl], self.distance[sl]

    def owners(self) -> np.ndarray:
        """(M,) flat (viewpoint * 36 + view) index of every entry."""
        return np.repeat(np.arange(len(self.offsets) - 1), np.diff(self.offsets))


def _object_arrays(house: House, priors: Priors) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (K, 3), extents (K,), floors (K,) and category indices (K,) of the objects."""
    cats = {c: i for i, c in enumerate(priors.categories)}
    objs = house.objects
    try:
        cat = np.array([cats[o.category] for o in objs], dtype=np.int64)
    except KeyError as err:
        raise DataError(f"object category {err.args[0]!r} is not in the priors", record=house.name) from None
    centre = np.array([(o.x, o.y, o.z) for o in objs], dtype=np.float64).reshape(-1, 3)
    extent = np.array([o.extent for o in objs], dtype=np.float64)
    floor = np.array([house.plan.rooms[o.room].floor for o in objs], dtype=np.int64)
    return centre, extent, floor, cat


def _tan(angle: np.ndarray) -> np.ndarray:
    return np.tan(np.clip(angle, -_TAN_LIMIT, _TAN_LIMIT))


def _visible(house: House, vps: np.ndarray, priors: Priors):
    """Visible (viewpoint, view, object, box, distance) entries for the given viewpoints."""
    centre, extent, ofloor, _ = _object_arrays(house, priors)
    pos = house.scan.positions
    parts = []
    for f in np.unique(house.vp_floor[vps]):
        a_vp = vps[house.vp_floor[vps] == f]
        objs = np.flatnonzero(ofloor == f)
        if len(objs) == 0:
            continue
        a, b = np.repeat(a_vp, len(objs)), np.tile(objs, len(a_vp))
        walls = house.plan.walls[house.plan.walls[:, 4] == f, :4]
        clear = ~segments_blocked(pos[a, :2], centre[b, :2], walls)
        parts.append((a[clear], b[clear]))
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros((0, 4)), np.zeros(0)
    a = np.concatenate([p[0] for p in parts])
    b = np.concatenate([p[1] for p in parts])
    if priors.styles is not None and priors.styles.min_angle_deg > 0:  # seen only from near enough
        span = 2 * np.arctan2(extent[b] / 2, np.maximum(np.linalg.norm(centre[b] - pos[a], axis=1), 1e-6))
        near = span >= math.radians(priors.styles.min_angle_deg)
        a, b = a[near], b[near]
    delta = centre[b] - pos[a]
    horiz = np.maximum(np.hypot(delta[:, 0], delta[:, 1]), 0.1)
    bearing = heading_of(delta)
    elev = np.arctan2(delta[:, 2], horiz)
    rel_h = wrap_angle(bearing[:, None] - _VIEW_HEADINGS[None, :])  # (P, 12)
    rel_e = elev[:, None] - _ELEVATIONS[None, :]  # (P, 3)
    inside = (np.abs(rel_h) <= _HALF_H)[:, None, :] & (np.abs(rel_e) <= _HALF_V)[:, :, None]  # (P, 3, 12)
    p, e, k = np.nonzero(inside)
    rh, ev = rel_h[p, k], _ELEVATIONS[e]
    half_w = np.arctan2(extent[b[p]] / 2, horiz[p])
    base = ofloor[b[p]] * FLOOR_HEIGHT_M
    half_z = np.maximum(np.minimum(extent[b[p]] / 2, centre[b[p], 2] - base), 0.03)
    cz = pos[a[p], 2]
    top = np.arctan2(centre[b[p], 2] + half_z - cz, horiz[p]) - ev
    bottom = np.arctan2(centre[b[p], 2] - half_z - cz, horiz[p]) - ev
    boxes = np.stack(
        [
            IMAGE_W / 2 + FOCAL * _tan(rh - half_w),
            IMAGE_H / 2 - FOCAL * _tan(top),
            IMAGE_W / 2 + FOCAL * _tan(rh + half_w),
            IMAGE_H / 2 - FOCAL * _tan(bottom),
        ],
        axis=1,
    )
    boxes = np.clip(boxes, 0.0, [IMAGE_W, IMAGE_H, IMAGE_W, IMAGE_H])
    dist = np.linalg.norm(delta[p], axis=1)
    return a[p], NUM_HEADINGS * e + k, b[p], boxes, dist


def _occluded(flat: np.ndarray, boxes: np.ndarray, share: float) -> np.ndarray:
    """(M,) bool for entries sorted by view, then nearest first: a nearer entry's box of the same
    view covers at least ``share`` of this one's."""
    first = np.searchsorted(flat, flat, side="left")  # where its view starts
    rank = np.arange(len(flat)) - first  # its place in the view, nearest first
    j = np.repeat(np.arange(len(flat)), rank)  # every farther entry, once per nearer one
    i = first[j] + (np.arange(len(j)) - np.repeat(np.cumsum(rank) - rank, rank))
    hidden = np.zeros(len(flat), dtype=bool)
    if not len(j):
        return hidden
    w = np.clip(np.minimum(boxes[i, 2], boxes[j, 2]) - np.maximum(boxes[i, 0], boxes[j, 0]), 0, None)
    h = np.clip(np.minimum(boxes[i, 3], boxes[j, 3]) - np.maximum(boxes[i, 1], boxes[j, 1]), 0, None)
    area = np.maximum((boxes[j, 2] - boxes[j, 0]) * (boxes[j, 3] - boxes[j, 1]), 1e-9)
    np.logical_or.at(hidden, j[w * h / area >= share], True)
    return hidden


def view_boxes(house: House, priors: Priors | None = None) -> ViewBoxes:
    """Boxes and distances of the objects visible in every view of every viewpoint."""
    priors = priors or priors_of(house)
    n = house.scan.num_viewpoints
    vp, view, obj, boxes, dist = _visible(house, np.arange(n), priors)
    flat = vp * NUM_VIEWS + view
    order = np.lexsort((obj, dist, flat))
    if priors.styles is not None and priors.styles.occlusion > 0:
        order = order[~_occluded(flat[order], boxes[order], priors.styles.occlusion)]
    counts = np.bincount(flat[order], minlength=n * NUM_VIEWS)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return ViewBoxes(
        offsets=offsets,
        objects=obj[order].astype(np.int32),
        boxes=boxes[order].astype(np.float32),
        distance=dist[order].astype(np.float32),
    )


# ----- features --------------------------------------------------------------------------------
def _row(angle: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """Image row fraction (0 top, 1 bottom) of an elevation angle seen from a view elevation."""
    return np.clip(0.5 - _tan(angle - elevation) / (2 * math.tan(_HALF_V)), 0.0, 1.0)


def raw_dim(priors: Priors | None = None) -> int:
    """Length of the raw (unprojected) per-view vector for a prior table."""
    priors = priors or load_priors()
    return len(priors.room_types) + 15 + len(priors.categories) + appearance_dim(priors.styles)


def raw_features(house: House, boxes: ViewBoxes | None = None, priors: Priors | None = None) -> np.ndarray:
    """Readable, noise-free per-view vectors (n, 36, raw_dim) float32 (layout: module docstring)."""
    priors = priors or priors_of(house)
    boxes = boxes if boxes is not None else view_boxes(house, priors)
    rays = cast_rays(house)
    n = house.scan.num_viewpoints
    types = {t: i for i, t in enumerate(priors.room_types)}
    try:
        room_type = np.array([types[r.type] for r in house.plan.rooms] + [len(types)], dtype=np.int64)
    except KeyError as err:
        raise DataError(f"room type {err.args[0]!r} is not in the priors", record=house.name) from None
    T, C = len(types), len(priors.categories)

    depth = rays.per_view(rays.depth)[:, None]  # (n, 1, 12, R)
    first = rays.per_view(rays.first_door)[:, None]
    doors = rays.per_view(rays.doors)[:, None]
    near = room_type[rays.per_view(rays.near_room)][:, None]  # -1 -> "none" (last entry)
    far = room_type[rays.per_view(rays.far_room)][:, None]
    h = rays.camera_height[:, None, None, None]
    ev = _ELEVATIONS[None, :, None, None]  # (1, 3, 1, 1)
    split = np.minimum(first, depth)  # where the near room ends along the ray
    wall_top = _row(np.arctan2(CEILING_M - h, depth), ev)
    wall_bot = _row(np.arctan2(-h, depth), ev)
    ceil_near = _row(np.arctan2(CEILING_M - h, split), ev)
    floor_near = 1.0 - _row(np.arctan2(-h, split), ev)
    through = doors > 0
    door_frac = np.where(
        through,
        _row(np.arctan2(-h, np.where(through, first, 1.0)), ev) - _row(np.arctan2(DOOR_HEIGHT_M - h, np.where(through, first, 1.0)), ev),
        0.0,
    )
    near_frac = ceil_near + floor_near  # (n, 3, 12, R)
    far_frac = 1.0 - near_frac
    R = RAYS_PER_VIEW
    shape = (n, NUM_ELEVATIONS, NUM_HEADINGS, R)
    flat_view = np.broadcast_to(np.arange(n * NUM_VIEWS).reshape(n, NUM_ELEVATIONS, NUM_HEADINGS, 1), shape)
    near_b, far_b = np.broadcast_to(near, shape), np.broadcast_to(far, shape)
    area = np.bincount(
        np.concatenate([(flat_view * (T + 1) + near_b).ravel(), (flat_view * (T + 1) + far_b).ravel()]),
        weights=np.concatenate([near_frac.ravel(), far_frac.ravel()]),
        minlength=n * NUM_VIEWS * (T + 1),
    ).reshape(n, NUM_VIEWS, T + 1)[:, :, :T] / R

    out = np.zeros((n, NUM_VIEWS, T + 15 + C + appearance_dim(priors.styles)), dtype=np.float64)
    out[:, :, :T] = area

    def views(x: np.ndarray) -> np.ndarray:  # (n, 3 or 1, 12, R) -> mean over rays, (n, 36)
        return np.broadcast_to(x, shape).mean(axis=3).reshape(n, NUM_VIEWS)

    out[:, :, T] = views(wall_top)
    out[:, :, T + 1] = views(wall_bot - wall_top)
    out[:, :, T + 2] = views(1.0 - wall_bot)
    out[:, :, T + 3] = views(door_frac)
    out[:, :, T + 4] = views(through.astype(np.float64))
    d12 = rays.per_view(rays.depth)  # (n, 12, R)
    bins = np.searchsorted(DEPTH_BINS_M, d12, side="right") - 1
    hist = (bins[..., None] == np.arange(len(DEPTH_BINS_M) - 1)).mean(axis=2)  # (n, 12, 8)
    out[:, :, T + 5 : T + 13] = np.tile(hist, (1, NUM_ELEVATIONS, 1))
    out[:, :, T + 13] = np.tile(d12.mean(axis=2) / MAX_DEPTH_M, (1, NUM_ELEVATIONS))
    out[:, :, T + 14] = np.tile(d12.min(axis=2) / MAX_DEPTH_M, (1, NUM_ELEVATIONS))
    if len(boxes.objects):
        out[:, :, T + 15 : T + 15 + C] = category_shares(boxes, _object_arrays(house, priors)[3], C)
    if priors.styles is not None:
        if house.style is None:
            raise DataError("the prior table has styles but the house has none (generated from another table?)", record=house.name)
        floor_far = np.maximum(1.0 - wall_bot - floor_near, 0.0)
        parts = _appearance(house, priors, rays, floor_near, floor_far, wall_bot - wall_top, shape)
        out[:, :, T + 15 + C : T + 15 + C + parts.shape[-1]] = parts
        if len(boxes.objects):
            looks = object_looks(priors.styles, list(priors.categories), house.objects, house.seed)
            b = boxes.boxes.astype(np.float64)
            share = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) / (IMAGE_W * IMAGE_H)
            seen = np.zeros((n * NUM_VIEWS, priors.styles.look_dim))
            np.add.at(seen, boxes.owners(), np.sqrt(share)[:, None] * looks[boxes.objects])
            out[:, :, T + 15 + C + parts.shape[-1] :] = house.style.lighting * seen.reshape(n, NUM_VIEWS, -1)
    return out.astype(np.float32)


def _appearance(house: House, priors: Priors, rays: HouseRays, floor_near, floor_far, wall, shape) -> np.ndarray:
    """(n, 36, appearance_dim - look_dim) what a view shows of its house's style: the image
    fraction of each floor and wall material, the mean wall and floor colour (each times the light
    level), the light level and the walls' decor (times the light level; :mod:`langnav.world.houses.styles`)."""
    style, styles = house.style, priors.styles
    n = shape[0]
    Mf, Mw = len(styles.floor_materials), len(styles.wall_materials)
    pad = lambda a, v: np.concatenate([a, [v]])  # noqa: E731  (room -1: outside every room)
    near = rays.per_view(rays.near_room)[:, None]
    far = rays.per_view(rays.far_room)[:, None]
    fmat, wmat = pad(style.floor_material, Mf), pad(style.wall_material, Mw)
    fcol = np.concatenate([style.floor_colour, np.zeros((1, 3))])
    wcol = np.concatenate([style.wall_colour, np.zeros((1, 3))])
    near_b, far_b = np.broadcast_to(near, shape), np.broadcast_to(far, shape)
    fn, ff, w = (np.broadcast_to(x, shape) for x in (floor_near, floor_far, wall))
    R = shape[3]
    flat_view = np.broadcast_to(np.arange(n * NUM_VIEWS).reshape(n, NUM_ELEVATIONS, NUM_HEADINGS, 1), shape)

    def shares(material: np.ndarray, pieces: list[tuple[np.ndarray, np.ndarray]], m: int) -> np.ndarray:
        keys = np.concatenate([(flat_view * (m + 1) + material[room]).ravel() for room, _ in pieces])
        weights = np.concatenate([frac.ravel() for _, frac in pieces])
        return np.bincount(keys, weights=weights, minlength=n * NUM_VIEWS * (m + 1)).reshape(n, NUM_VIEWS, m + 1)[:, :, :m] / R

    E = styles.look_dim
    out = np.zeros((n, NUM_VIEWS, Mf + Mw + 7 + E))
    out[:, :, :Mf] = shares(fmat, [(near_b, fn), (far_b, ff)], Mf)
    out[:, :, Mf : Mf + Mw] = shares(wmat, [(far_b, w)], Mw)
    light = style.lighting
    wall_rgb = (w[..., None] * wcol[far_b]).mean(axis=3).reshape(n, NUM_VIEWS, 3)
    floor_rgb = (fn[..., None] * fcol[near_b] + ff[..., None] * fcol[far_b]).mean(axis=3).reshape(n, NUM_VIEWS, 3)
    out[:, :, Mf + Mw : Mf + Mw + 3] = light * wall_rgb
    out[:, :, Mf + Mw + 3 : Mf + Mw + 6] = light * floor_rgb
    out[:, :, Mf + Mw + 6] = light
    decor = np.concatenate([style.decor, np.zeros((1, E))])
    out[:, :, Mf + Mw + 7 :] = light * (w[..., None] * decor[far_b]).mean(axis=3).reshape(n, NUM_VIEWS, E)
    return out


def category_shares(boxes: ViewBoxes, category: np.ndarray, num_categories: int) -> np.ndarray:
    """(n, 36, C) square root of the image share of each category's boxes per view; ``category``
    holds the category index of every object ``boxes.objects`` refers to."""
    n, C = boxes.num_viewpoints, num_categories
    b = boxes.boxes.astype(np.float64)
    box_area = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) / (IMAGE_W * IMAGE_H)
    area = np.bincount(boxes.owners() * C + category[boxes.objects], weights=box_area, minlength=n * NUM_VIEWS * C)
    return np.sqrt(area.reshape(n, NUM_VIEWS, C))


@lru_cache(maxsize=4)
def projection(raw: int, dim: int = PERCEPTION_DIM) -> np.ndarray:
    """The fixed random projection (raw, dim) float64 shared by every house."""
    rng = np.random.default_rng(PROJECTION_SEED)
    m = rng.standard_normal((raw, dim)) * (2.0 / math.sqrt(raw))
    m.setflags(write=False)
    return m


def perception_features(
    house: House,
    boxes: ViewBoxes | None = None,
    priors: Priors | None = None,
    *,
    room_types: bool | None = None,
    raw: np.ndarray | None = None,
) -> np.ndarray:
    """Projected, noisy features of every view (n, 36, PERCEPTION_DIM) float32.

    With ``room_types=False`` the first ``T`` raw entries (the image fraction of each room type)
    are left out before the projection (:func:`projection` of the shorter vector): the camera then
    sees surfaces, depth and objects only, and which room it looks at must be inferred from them,
    as from a real image. ``None`` (the default) is ``True`` for a table without styles (the shipped
    features) and ``False`` for one with them, whose camera sees no labels at all (neither room
    types nor object categories: objects show as their looks, :mod:`langnav.world.houses.styles`). ``raw`` reuses a :func:`raw_features` result of the same house."""
    priors = priors or priors_of(house)
    raw = (raw if raw is not None else raw_features(house, boxes, priors)).astype(np.float64)
    T, C = len(priors.room_types), len(priors.categories)
    if priors.styles is not None:  # the camera sees the objects' looks, not their categories
        raw = np.concatenate([raw[..., : T + 15], raw[..., T + 15 + C :]], axis=-1)
    if room_types is None:
        room_types = priors.styles is None
    if not room_types:
        raw = raw[..., T:]
    feats = raw @ projection(raw.shape[-1])
    seed = int(house.seed) % (2**63)
    for i in range(len(feats)):
        rng = np.random.default_rng([NOISE_SEED, seed, i])
        feats[i] += rng.standard_normal((NUM_VIEWS, PERCEPTION_DIM)) * NOISE_STD
    return feats.astype(np.float32)


# ----- semantic masks --------------------------------------------------------------------------
def mask_labels(priors: Priors | None = None) -> list[str]:
    """Name of every semantic-mask label, indexed by label value ("" for unused values)."""
    priors = priors or load_priors()
    names = ["nothing", "floor", "wall", "door"] + [""] * (MASK_OBJECT_BASE - 4)
    return names + list(priors.categories)


MASK_LABELS: list[str] = mask_labels()
"""Semantic-mask label names for the shipped priors (index = label value)."""


def semantic_mask(
    house: House, viewpoint: int, view: int, size: tuple[int, int] = (64, 48), priors: Priors | None = None
) -> np.ndarray:
    """Semantic label image of one view, shape (height, width) uint8 for ``size = (width, height)``."""
    priors = priors or priors_of(house)
    n = house.scan.num_viewpoints
    if not 0 <= viewpoint < n or not 0 <= view < NUM_VIEWS:
        raise IndexError(f"viewpoint {viewpoint} / view {view} out of range ({n} viewpoints, {NUM_VIEWS} views)")
    if len(priors.categories) + MASK_OBJECT_BASE > 255:
        raise ValueError("too many object categories for uint8 labels")
    width, height = int(size[0]), int(size[1])
    sx, sy = width / IMAGE_W, height / IMAGE_H
    fx, fy = FOCAL * sx, FOCAL * sy
    view_h, view_e = _VIEW_HEADINGS[view % NUM_HEADINGS], _ELEVATIONS[view // NUM_HEADINGS]
    # One ray per column; the mask's horizontal extent follows the image aspect (wider than HFOV).
    col_angle = np.arctan((np.arange(width) + 0.5 - width / 2) / fx)
    row_angle = view_e + np.arctan((height / 2 - (np.arange(height) + 0.5)) / fy)  # (H,)
    f = int(house.vp_floor[viewpoint])
    walls, doors, boxes, index = _floor_geometry(house, f)
    origin = np.repeat(house.scan.positions[viewpoint : viewpoint + 1, :2], width, axis=0)
    depth, first, _, count, _, _ = _cast(origin, view_h + col_angle, walls, doors, boxes, index)
    h = float(_camera_height(house)[viewpoint])
    through = count > 0
    surface = np.where(through, first, depth)  # the door frame is the nearest surface when crossed
    top = np.arctan2(CEILING_M - h, surface)[None, :]
    bottom = np.arctan2(-h, surface)[None, :]
    door_top = np.arctan2(DOOR_HEIGHT_M - h, surface)[None, :]
    a = row_angle[:, None]
    mask = np.full((height, width), MASK_FLOOR, dtype=np.uint8)
    mask[a >= bottom] = MASK_WALL
    mask[(a >= bottom) & (a < door_top) & through[None, :]] = MASK_DOOR
    mask[a > top] = MASK_NOTHING
    _, views, obj, obj_boxes, dist = _visible(house, np.array([viewpoint]), priors)
    keep = views == view
    if keep.any():
        _, _, _, cat = _object_arrays(house, priors)
        obj, b, dist = obj[keep], obj_boxes[keep], dist[keep]
        c0 = np.floor(b[:, 0] * sx).astype(np.int64)
        c1 = np.maximum(np.ceil(b[:, 2] * sx).astype(np.int64), c0 + 1)
        r0 = np.floor(b[:, 1] * sy).astype(np.int64)
        r1 = np.maximum(np.ceil(b[:, 3] * sy).astype(np.int64), r0 + 1)
        cols, rows = np.arange(width), np.arange(height)
        cover = (
            (rows[None, :, None] >= r0[:, None, None])
            & (rows[None, :, None] < r1[:, None, None])
            & (cols[None, None, :] >= c0[:, None, None])
            & (cols[None, None, :] < c1[:, None, None])
        )  # (K, H, W)
        ranked = np.where(cover, dist[:, None, None], np.inf)
        nearest = ranked.argmin(axis=0)
        hit = np.isfinite(ranked.min(axis=0))
        labels = (MASK_OBJECT_BASE + cat[obj]).astype(np.uint8)
        mask[hit] = labels[nearest[hit]]
    return mask
