"""Tests for the simulated perception of procedural houses: rays, visible objects, features, masks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from langnav.errors import DataError
from langnav.features.procedural import ProceduralFeatures
from langnav.world import World
from langnav.world.geometry import NUM_VIEWS, heading_index, heading_of, wrap_angle
from langnav.world.houses import HouseObject, generate_house, load_priors
from langnav.world.houses import perception as P
from langnav.world.houses.plan import segments_blocked


@pytest.fixture(scope="module")
def houses():
    return [generate_house(f"perc{k}", 1000 + k) for k in range(4)]


def _with_objects(house, objects):
    objs = [dataclasses.replace(o, index=i) for i, o in enumerate(objects)]
    return dataclasses.replace(house, objects=objs)


def _obj(category, x, y, z, extent, room):
    return HouseObject(index=0, category=category, colour="red", size="medium", x=x, y=y, z=z, extent=extent, room=room)


def _room_containing(house, x, y, floor):
    for r in house.rooms:
        if r.floor == floor and r.contains(np.array(x), np.array(y)):
            return r.index
    return None


def _ahead_setup(houses):
    """A room viewpoint with 1.2 m clear straight ahead (+y) and a wall between it and a point 0.8 m past its room."""
    for h in houses:
        pos = h.scan.positions
        for vp in np.flatnonzero(h.vp_kind == "room"):
            room = h.rooms[int(h.vp_room[vp])]
            x, y = pos[vp, 0], pos[vp, 1]
            behind = (x, room.y1 + 0.8)
            if room.y1 - y < 1.6 or room.type == "stairs":
                continue
            other = _room_containing(h, *behind, room.floor)
            walls = h.plan.walls[h.plan.walls[:, 4] == room.floor, :4]
            blocked = segments_blocked(np.array([[x, y]]), np.array([behind]), walls)[0]
            if other is not None and blocked:
                return h, int(vp), room, other
    raise AssertionError("no suitable viewpoint found")


# ----- rays --------------------------------------------------------------------------------------
def test_view_rays_cover_each_view_symmetrically():
    assert P.VIEW_RAYS.shape == (12, P.RAYS_PER_VIEW)
    for k in range(12):
        rel = np.degrees(wrap_angle(P.RAY_ANGLES[P.VIEW_RAYS[k]] - math.radians(30 * k)))
        assert np.allclose(rel, np.linspace(-26.25, 26.25, 8))


def test_ray_depth_matches_room_walls(houses):
    h = houses[0]
    rays = P.cast_rays(h)
    assert rays.depth.shape == (h.scan.num_viewpoints, P.RAYS_PER_VIEWPOINT)
    assert (rays.depth > 0).all() and (rays.depth <= P.MAX_DEPTH_M).all()
    # A ray that crosses no door ends on the walls of its own room: depth = distance to the box edge.
    pos = h.scan.positions
    vps = np.flatnonzero(h.vp_kind == "room")
    for vp in vps[:10]:
        r = h.rooms[int(h.vp_room[vp])]
        u = np.stack([np.sin(P.RAY_ANGLES), np.cos(P.RAY_ANGLES)], 1)
        tx = np.where(u[:, 0] > 0, (r.x1 - pos[vp, 0]) / u[:, 0], (r.x0 - pos[vp, 0]) / u[:, 0])
        ty = np.where(u[:, 1] > 0, (r.y1 - pos[vp, 1]) / u[:, 1], (r.y0 - pos[vp, 1]) / u[:, 1])
        expect = np.minimum(tx, ty)
        closed = rays.doors[vp] == 0
        assert closed.any()
        assert np.allclose(rays.depth[vp, closed], expect[closed])
        assert (rays.near_room[vp] == r.index).all()
        assert (P.ray_room_types(h, rays.near_room[vp]) == r.type).all()
        assert (rays.far_room[vp, closed] == r.index).all()
        # Through a door the ray sees farther than its own room and into another room.
        opened = ~closed
        assert (rays.depth[vp, opened] >= expect[opened] - 1e-9).all()
    assert (rays.doors > 0).any()
    through = rays.doors > 0
    assert (rays.far_room[through] != rays.near_room[through]).mean() > 0.9


# ----- objects -----------------------------------------------------------------------------------
def test_object_straight_ahead_visible_in_view_12_only_forwards(houses):
    h, vp, room, _ = _ahead_setup(houses)
    x, y, z = h.scan.positions[vp]
    house = _with_objects(h, [_obj("vase", x, y + 1.2, z - 0.2, 0.5, room.index)])
    boxes = P.view_boxes(house)
    seen = {v for v in range(NUM_VIEWS) if 0 in boxes.view(vp, v)[0]}
    assert 12 in seen  # heading 0, elevation 0
    assert 0 in seen  # heading 0, looking down: elevation -9.5 deg is 20.5 deg above its centre
    assert 18 not in seen and 6 not in seen and 30 not in seen  # heading 180
    assert 24 not in seen  # looking up: -39.5 deg relative
    assert 14 not in seen and 22 not in seen  # heading 60 / 300
    obj, box, dist = boxes.view(vp, 12)
    # Hand-computed: f = 240 / tan 30 = 415.69; half width 0.25 m at 1.2 m; top 0.05 m above the
    # camera, bottom 0.45 m below it.
    f = 240 / math.tan(math.radians(30))
    assert f == pytest.approx(415.692, abs=1e-3)
    assert box[0] == pytest.approx([233.40, 222.68, 406.60, 395.88], abs=0.05)
    assert dist[0] == pytest.approx(math.hypot(1.2, 0.2), abs=1e-5)


def test_object_behind_wall_or_other_floor_is_hidden(houses):
    h, vp, room, other = _ahead_setup(houses)
    x, y, z = h.scan.positions[vp]
    bx, by = x, room.y1 + 0.8
    objects = [
        _obj("clock", bx, by, z, 0.6, other),  # behind the wall, straight ahead
        _obj("vase", x, y + 1.2, z, 0.5, room.index),  # in the room, straight ahead
    ]
    upper = [r for r in h.rooms if r.floor == room.floor + 1 and r.contains(np.array(x), np.array(y + 1.2))]
    if upper:
        objects.append(_obj("tv", x, y + 1.2, z + 3.0, 0.8, upper[0].index))  # same spot, floor above
    house = _with_objects(h, objects)
    boxes = P.view_boxes(house)
    for v in range(NUM_VIEWS):
        seen = set(boxes.view(vp, v)[0].tolist())
        assert 0 not in seen
        assert 2 not in seen
    assert 1 in boxes.view(vp, 12)[0]
    # The wall is nearer than the hidden object along its bearing.
    rays = P.cast_rays(house)
    centre = rays.per_view(rays.depth)[vp, 0, 3:5]  # the two rays either side of heading 0
    assert (centre < math.hypot(bx - x, by - y)).all()


def test_boxes_inside_image_and_consistent(houses):
    for h in houses:
        boxes = P.view_boxes(h)
        n = h.scan.num_viewpoints
        assert boxes.offsets.shape == (n * NUM_VIEWS + 1,)
        assert boxes.offsets[0] == 0 and boxes.offsets[-1] == len(boxes.objects)
        assert (np.diff(boxes.offsets) >= 0).all()
        assert len(boxes.objects) > n  # rooms are full of things
        b = boxes.boxes
        assert b.dtype == np.float32 and boxes.objects.dtype == np.int32
        assert (b[:, 0] >= 0).all() and (b[:, 2] <= P.IMAGE_W).all()
        assert (b[:, 1] >= 0).all() and (b[:, 3] <= P.IMAGE_H).all()
        assert (b[:, 0] < b[:, 2]).all() and (b[:, 1] < b[:, 3]).all()
        assert (boxes.objects >= 0).all() and (boxes.objects < len(h.objects)).all()
        owner = boxes.owners()
        vp, view = owner // NUM_VIEWS, owner % NUM_VIEWS
        # Nearest first inside every view.
        same = owner[1:] == owner[:-1]
        assert (boxes.distance[1:][same] >= boxes.distance[:-1][same]).all()
        # Bearing within +-30 deg of the view heading, same floor, clear line of sight.
        centre = np.array([[h.objects[i].x, h.objects[i].y, h.objects[i].z] for i in boxes.objects])
        delta = centre - h.scan.positions[vp]
        rel = wrap_angle(heading_of(delta) - (view % 12) * math.radians(30))
        assert (np.abs(rel) <= math.radians(30) + 1e-9).all()
        floors = np.array([h.rooms[h.objects[i].room].floor for i in boxes.objects])
        assert (floors == h.vp_floor[vp]).all()
        for f in range(h.plan.floors):
            on = floors == f
            walls = h.plan.walls[h.plan.walls[:, 4] == f, :4]
            assert not segments_blocked(h.scan.positions[vp[on], :2], centre[on, :2], walls).any()


# ----- features ----------------------------------------------------------------------------------
def test_features_shape_dtype_and_determinism(houses):
    h = houses[0]
    a = P.perception_features(h)
    assert a.shape == (h.scan.num_viewpoints, NUM_VIEWS, P.PERCEPTION_DIM)
    assert a.dtype == np.float32
    assert np.isfinite(a).all()
    again = P.perception_features(generate_house(h.name, h.seed))
    assert np.array_equal(a, again)
    # The noise depends on the house seed: another seed gives other features.
    other = P.perception_features(houses[1])
    assert other.shape[1:] == a.shape[1:]
    assert not np.array_equal(a[:5], other[:5])


def test_raw_layout(houses):
    priors = load_priors()
    T, C = len(priors.room_types), len(priors.categories)
    h = houses[0]
    raw = P.raw_features(h)
    assert raw.shape == (h.scan.num_viewpoints, NUM_VIEWS, P.raw_dim()) and P.raw_dim() == T + 15 + C
    assert P.raw_dim() <= P.PERCEPTION_DIM  # the projection keeps everything
    assert np.allclose(raw[:, :, :T].sum(-1), 1.0, atol=1e-5)  # every pixel belongs to some room
    assert np.allclose(raw[:, :, T : T + 3].sum(-1), 1.0, atol=1e-5)  # ceiling + wall + floor
    assert np.allclose(raw[:, :, T + 5 : T + 13].sum(-1), 1.0, atol=1e-5)  # depth histogram
    # Looking down shows more floor than looking up, and the horizon view more wall than either.
    assert (raw[:, :12, T + 2] >= raw[:, 24:, T + 2]).all() and raw[:, :12, T + 2].mean() > raw[:, 24:, T + 2].mean() + 0.2
    assert (raw[:, 24:, T] >= raw[:, :12, T]).all() and raw[:, 24:, T].mean() > raw[:, :12, T].mean() + 0.2
    assert raw[:, 12:24, T + 1].mean() > max(raw[:, :12, T + 1].mean(), raw[:, 24:, T + 1].mean())
    # A room viewpoint sees mostly its own room type.
    vps = np.flatnonzero(h.vp_kind == "room")
    own = np.array([priors.room_types.index(h.room_type(v)) for v in vps])
    assert raw[vps, :, own].mean() > 0.6
    # Object areas appear exactly where boxes are.
    boxes = P.view_boxes(h)
    has = np.diff(boxes.offsets).reshape(-1, NUM_VIEWS) > 0
    assert np.array_equal(raw[:, :, T + 15 :].sum(-1) > 0, has)


def test_projection_is_fixed_and_features_are_decodable(houses):
    assert np.array_equal(P.projection(P.raw_dim()), P.projection(P.raw_dim()))
    h = houses[2]
    raw = P.raw_features(h).reshape(-1, P.raw_dim()).astype(np.float64)
    feats = P.perception_features(h).reshape(-1, P.PERCEPTION_DIM).astype(np.float64)
    noise = feats - raw @ P.projection(P.raw_dim())
    assert noise.std() == pytest.approx(P.NOISE_STD, rel=0.05)
    # A linear read-out recovers the raw vector up to the noise.
    w, *_ = np.linalg.lstsq(feats, raw, rcond=None)
    assert np.abs(feats @ w - raw).mean() < 0.02


def test_features_differ_between_room_types():
    hs = [generate_house(f"types{k}", 2000 + k) for k in range(6)]
    kitchen, bedroom = [], []
    for h in hs:
        feats = P.perception_features(h)
        for vp in np.flatnonzero(h.vp_kind == "room"):
            t = h.room_type(vp)
            if t == "kitchen":
                kitchen.append(feats[vp])
            elif t == "bedroom":
                bedroom.append(feats[vp])
    kitchen, bedroom = np.array(kitchen), np.array(bedroom)
    assert len(kitchen) > 5 and len(bedroom) > 5
    noise = math.sqrt(2 * P.PERCEPTION_DIM) * P.NOISE_STD  # distance between two noisy copies
    between = np.linalg.norm(kitchen.mean(0) - bedroom.mean(0), axis=-1).mean()
    assert between > 5 * noise
    # The per-view (mean over views) means separate the two types better than chance.
    km, bm = kitchen.mean(1), bedroom.mean(1)
    centre_k, centre_b = km.mean(0), bm.mean(0)
    correct = (np.linalg.norm(km - centre_k, axis=1) < np.linalg.norm(km - centre_b, axis=1)).mean()
    correct_b = (np.linalg.norm(bm - centre_b, axis=1) < np.linalg.norm(bm - centre_k, axis=1)).mean()
    assert (correct + correct_b) / 2 > 0.75


# ----- semantic masks ----------------------------------------------------------------------------
def test_semantic_mask_shows_object_straight_ahead(houses):
    h, vp, room, _ = _ahead_setup(houses)
    x, y, z = h.scan.positions[vp]
    house = _with_objects(h, [_obj("vase", x, y + 1.2, z - 0.2, 0.5, room.index)])
    m = P.semantic_mask(house, vp, 12)
    assert m.shape == (48, 64) and m.dtype == np.uint8
    label = P.MASK_OBJECT_BASE + list(load_priors().categories).index("vase")
    assert P.MASK_LABELS[label] == "vase"
    # Box (233.4, 222.7, 406.6, 395.9) scaled by 0.1: rows 22..39, columns 23..40.
    assert m[31, 32] == label
    assert (m[23:39, 24:40] == label).all()
    assert m[10, 5] != label and m[45, 60] != label
    # Looking the other way the object is absent; with 1.2 m clear ahead, looking down shows floor
    # at the bottom and looking up ceiling at the top (both 0.9 m away at 59 deg).
    assert label not in P.semantic_mask(house, vp, 18)
    assert (P.semantic_mask(house, vp, 0)[-1, 16:48] == P.MASK_FLOOR).all()
    assert (P.semantic_mask(house, vp, 24)[0, 16:48] == P.MASK_NOTHING).all()
    big = P.semantic_mask(house, vp, 12, size=(160, 120))
    assert big.shape == (120, 160) and big[78, 80] == label


def test_semantic_mask_walls_follow_depth_and_doors_show(houses):
    h = _with_objects(houses[0], [])
    pos = h.scan.positions
    # Wall band height at the horizon view: taller for a near wall than for a far one.
    rays = P.cast_rays(h)
    d = rays.per_view(rays.depth).mean(2)  # (n, 12)
    vp = int(np.flatnonzero(h.vp_kind == "room")[0])
    near_k, far_k = int(d[vp].argmin()), int(d[vp].argmax())
    wall_near = (P.semantic_mask(h, vp, 12 + near_k) == P.MASK_WALL).sum()
    wall_far = (P.semantic_mask(h, vp, 12 + far_k) == P.MASK_WALL).sum() + (P.semantic_mask(h, vp, 12 + far_k) == P.MASK_DOOR).sum()
    assert wall_near > wall_far
    labels = set(np.unique(P.semantic_mask(h, vp, 12 + near_k)).tolist())
    assert labels <= {P.MASK_NOTHING, P.MASK_FLOOR, P.MASK_WALL, P.MASK_DOOR}
    # Facing a door from the nearest room viewpoint, the door opening is straight at it.
    door = h.plan.doors[0]
    room_vps = np.flatnonzero((h.vp_kind == "room") & (h.vp_floor == door.floor))
    vp = int(room_vps[np.argmin(np.hypot(pos[room_vps, 0] - door.x, pos[room_vps, 1] - door.y))])
    bearing = float(heading_of(np.array([door.x, door.y]) - pos[vp, :2]))
    k = int(heading_index(bearing))
    rel = wrap_angle(bearing - k * math.radians(30))
    col = int(32 + (P.FOCAL / 10) * math.tan(rel))
    m = P.semantic_mask(h, vp, 12 + k)
    assert m[24, col] == P.MASK_DOOR  # just below the horizon, at the door's bearing
    assert P.MASK_LABELS[:4] == ["nothing", "floor", "wall", "door"]


def test_semantic_mask_rejects_bad_index(houses):
    with pytest.raises(IndexError):
        P.semantic_mask(houses[0], houses[0].scan.num_viewpoints, 0)
    with pytest.raises(IndexError):
        P.semantic_mask(houses[0], 0, 36)


# ----- feature store -----------------------------------------------------------------------------
def test_procedural_features_table_aligned_and_cached(houses, monkeypatch):
    import langnav.features.procedural as proc

    calls = []
    original = proc.perception_features

    def counting(house, *args, **kwargs):
        calls.append(house.name)
        return original(house, *args, **kwargs)

    monkeypatch.setattr(proc, "perception_features", counting)
    store = ProceduralFeatures(houses)
    assert store.dim == P.PERCEPTION_DIM
    order = [houses[2], houses[0], houses[3]]
    world = World([h.scan for h in order])
    table = store.table(world)
    assert table.shape == (world.num_viewpoints, NUM_VIEWS, P.PERCEPTION_DIM) and table.dtype == np.float32
    for s, h in enumerate(order):
        rows = slice(world.offsets[s], world.offsets[s] + h.scan.num_viewpoints)
        assert np.array_equal(table[rows], P.perception_features(h))
    assert sorted(calls) == sorted(h.name for h in order)
    again = store.table(world)
    assert np.array_equal(again, table)
    assert len(calls) == 3  # cached: nothing recomputed
    assert store.boxes(houses[0].name).num_viewpoints == houses[0].scan.num_viewpoints


def test_procedural_features_unknown_scan(houses):
    store = ProceduralFeatures(houses[:2])
    stranger = generate_house("stranger", 77)
    world = World([houses[0].scan, stranger.scan])
    with pytest.raises(DataError, match="stranger"):
        store.table(world)
    with pytest.raises(ValueError, match="perc0"):
        ProceduralFeatures([houses[0], houses[0]])
