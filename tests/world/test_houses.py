"""Procedural houses: determinism, walls, reachability, stairs, priors from config, rendering."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from langnav.world.houses import generate_house, load_priors
from langnav.world.houses.plan import segments_blocked
from langnav.world.houses.priors import DEFAULT_PRIORS
from langnav.world.houses.render import render_house

SEEDS = range(12)


@pytest.fixture(scope="module")
def houses():
    return [generate_house(f"h{s}", s) for s in SEEDS]


def test_same_seed_same_house():
    a, b = generate_house("x", 7), generate_house("x", 7)
    np.testing.assert_array_equal(a.scan.positions, b.scan.positions)
    np.testing.assert_array_equal(a.scan.edges, b.scan.edges)
    assert [o.category for o in a.objects] == [o.category for o in b.objects]
    assert a.annotations() == b.annotations()
    c = generate_house("x", 8)
    assert c.scan.num_viewpoints != a.scan.num_viewpoints or not np.allclose(c.scan.positions, a.scan.positions)


def test_no_edge_crosses_a_wall(houses):
    for h in houses:
        pos = h.scan.positions
        e = h.scan.edges
        same = h.vp_floor[e[:, 0]] == h.vp_floor[e[:, 1]]
        flat = (h.vp_kind[e[:, 0]] != "stair") & (h.vp_kind[e[:, 1]] != "stair")
        for f in range(h.plan.floors):
            sel = same & flat & (h.vp_floor[e[:, 0]] == f)
            walls = h.plan.walls[h.plan.walls[:, 4] == f, :4]
            blocked = segments_blocked(pos[e[sel, 0], :2], pos[e[sel, 1], :2], walls)
            assert not blocked.any(), f"{h.name}: edge through a wall on floor {f}"


def test_edges_through_walls_are_detected():
    walls = np.array([[0.0, -1.0, 0.0, 1.0]])
    assert segments_blocked(np.array([[-1.0, 0.0]]), np.array([[1.0, 0.0]]), walls)[0]
    assert not segments_blocked(np.array([[-1.0, 2.0]]), np.array([[1.0, 2.0]]), walls)[0]


def _components(n, edges):
    adj = csr_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(adj, directed=False)


def test_each_floor_connected_and_floors_joined_by_stairs(houses):
    for h in houses:
        n = h.scan.num_viewpoints
        assert _components(n, h.scan.edges)[0] == 1
        for f in range(h.plan.floors):
            idx = np.flatnonzero((h.vp_floor == f) & (h.vp_kind != "stair"))
            local = -np.ones(n, dtype=int)
            local[idx] = np.arange(len(idx))
            e = h.scan.edges
            keep = (local[e[:, 0]] >= 0) & (local[e[:, 1]] >= 0)
            assert _components(len(idx), local[e[keep]])[0] == 1, f"{h.name} floor {f} split"
        z = h.scan.positions[:, 2]
        dz = np.abs(z[h.scan.edges[:, 0]] - z[h.scan.edges[:, 1]])
        crossing = dz > 0.1
        assert crossing.any() == (h.plan.floors > 1)
        # Stair edges rise gradually (never a whole floor in one edge).
        assert np.all(dz < 1.5)


def test_rooms_types_and_objects(houses):
    priors = load_priors()
    for h in houses:
        types = {r.type for r in h.rooms}
        assert {"kitchen", "hallway", "entryway"} <= types
        assert all(t in priors.room_types for t in types)
        cats = [o.category for o in h.objects]
        assert len(cats) > len(set(cats)), "several instances of some category"
        for o in h.objects:
            r = h.rooms[o.room]
            assert r.x0 <= o.x <= r.x1 and r.y0 <= o.y <= r.y1
            assert o.category in priors.objects[r.type]


def test_kitchen_usually_beside_dining_room(houses):
    from langnav.world.houses.plan import shared_wall

    beside = 0
    for h in houses:
        k = next(r for r in h.rooms if r.type == "kitchen")
        d = next(r for r in h.rooms if r.type == "dining room")
        beside += shared_wall(k, d) is not None
    assert beside >= 0.75 * len(houses)


def test_viewpoint_spacing_like_matterport(houses):
    lengths = np.concatenate(
        [np.linalg.norm(h.scan.positions[h.scan.edges[:, 0]] - h.scan.positions[h.scan.edges[:, 1]], axis=1) for h in houses]
    )
    assert 1.6 < np.median(lengths) < 3.0
    deg = np.concatenate([h.scan.degree for h in houses])
    assert 3.0 < deg.mean() < 6.0


def test_priors_are_read_from_config(tmp_path):
    raw = yaml.safe_load(DEFAULT_PRIORS.read_text())
    raw["floors"]["ground"]["required"] = ["kitchen", "kitchen", "garage"]
    raw["floors"]["ground"]["optional"] = {}
    raw["objects"]["kitchen"] = {"teddy bear": [1.0, 3]}
    path = tmp_path / "priors.yaml"
    path.write_text(yaml.safe_dump(raw))
    h = generate_house("x", 3, floors=1, priors=load_priors(path))
    band = [r.type for r in h.rooms if r.type not in ("hallway", "stairs")]
    assert sorted(band) == ["garage", "kitchen", "kitchen"]
    kitchen_objects = {o.category for o in h.objects if h.rooms[o.room].type == "kitchen"}
    assert kitchen_objects == {"teddy bear"}


def test_bad_priors_named(tmp_path):
    from langnav.errors import DataError

    raw = yaml.safe_load(DEFAULT_PRIORS.read_text())
    raw["objects"]["kitchen"]["flying saucer"] = [1.0, 1]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(DataError, match="flying saucer"):
        load_priors(path)


def test_render_png(tmp_path, houses):
    h = houses[0]
    img = render_house(h, tmp_path / "map.png", trajectory=[0, int(h.scan.neighbours[0, 0])])
    assert (tmp_path / "map.png").stat().st_size > 1000
    assert img.shape[2] == 3 and img.shape[1] > img.shape[0]
