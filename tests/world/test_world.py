"""Tests for the navigation-graph world: connectivity JSON, precomputed arrays, cache, geometry."""

from __future__ import annotations

import json
import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from langnav.errors import DataError
from langnav.world import World, connectivity, load_scan, load_world, parse_connectivity, write_connectivity
from langnav.world.generated import random_scan, random_world
from langnav.world.geometry import (
    NUM_VIEWS,
    VIEW_ELEVATIONS,
    VIEW_HEADINGS,
    elevation_index,
    elevation_of,
    heading_index,
    heading_of,
    view_index,
    wrap_angle,
)
from langnav.world.routes import sample_routes, shortest_path
from langnav.world.scan import Scan

SUFFIX = "_connectivity.json"


# ----- helpers ---------------------------------------------------------------------------------
def item(image_id: str, xyz, unobstructed, *, included: bool = True, visible=None, height: float = 1.5) -> dict:
    x, y, z = xyz
    return {
        "image_id": image_id,
        "pose": [1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1],
        "included": included,
        "unobstructed": list(unobstructed),
        "visible": list(visible if visible is not None else unobstructed),
        "height": height,
    }


def write_items(directory: Path, name: str, items) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}{SUFFIX}"
    path.write_text(items if isinstance(items, str) else json.dumps(items))
    return path


def triangle_items() -> list[dict]:
    """a(0,0) - b(1,0) - c(0,1), all joined, d excluded and marked joined to everyone."""
    return [
        item("a", (0, 0, 1.5), [False, True, True, True]),
        item("b", (1, 0, 1.5), [True, False, True, True]),
        item("c", (0, 1, 1.5), [True, True, False, True]),
        item("d", (5, 5, 1.5), [True, True, True, False], included=False),
    ]


def edge_set(scan: Scan) -> set[frozenset[str]]:
    return {frozenset((str(scan.viewpoints[u]), str(scan.viewpoints[v]))) for u, v in scan.edges}


@pytest.fixture(scope="module")
def gen_world() -> World:
    return random_world(4, seed=3, cells=40, floors=2)


# ----- connectivity JSON -----------------------------------------------------------------------
def test_round_trip_generated_scans(tmp_path: Path) -> None:
    world = random_world(3, seed=1, cells=30, floors=2)
    write_connectivity(world.scans, tmp_path)
    assert (tmp_path / "scans.txt").read_text().split() == world.scan_names
    loaded = load_world(tmp_path, cache=False)
    assert loaded.scan_names == world.scan_names
    for a, b in zip(world.scans, loaded.scans):
        assert list(map(str, a.viewpoints)) == list(map(str, b.viewpoints))
        np.testing.assert_allclose(b.positions, a.positions)
        np.testing.assert_allclose(b.heights, a.heights)
        assert edge_set(a) == edge_set(b)
        assert {tuple(p) for p in a.visible.tolist()} == {tuple(p) for p in b.visible.tolist()}
        np.testing.assert_allclose(b.distances, a.distances, rtol=1e-6)
        np.testing.assert_array_equal(b.hops, a.hops)
        np.testing.assert_array_equal(b.degree, a.degree)
    np.testing.assert_allclose(loaded._distances, world._distances, rtol=1e-6)


def test_load_world_subset_of_scans(tmp_path: Path) -> None:
    world = random_world(3, seed=2, cells=20)
    write_connectivity(world.scans, tmp_path)
    sub = load_world(tmp_path, [world.scan_names[2]], cache=False)
    assert sub.scan_names == [world.scan_names[2]]
    assert sub.num_viewpoints == world.scans[2].num_viewpoints


def test_scan_names_without_listing(tmp_path: Path) -> None:
    write_items(tmp_path, "zz", triangle_items())
    write_items(tmp_path, "aa", triangle_items())
    assert connectivity.scan_names(tmp_path) == ["aa", "zz"]
    with pytest.raises(DataError, match="does not exist"):
        connectivity.scan_names(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="no \\*_connectivity.json"):
        connectivity.scan_names(empty)


def test_excluded_viewpoints_dropped_with_their_edges(tmp_path: Path) -> None:
    scan = load_scan(write_items(tmp_path, "tri", triangle_items()), cache=False)
    assert list(scan.viewpoints) == ["a", "b", "c"]
    assert scan.num_viewpoints == 3
    assert edge_set(scan) == {frozenset("ab"), frozenset("ac"), frozenset("bc")}
    assert scan.degree.tolist() == [2, 2, 2]
    assert "d" not in scan.index
    # visible pairs never mention the dropped viewpoint either
    assert scan.visible.max() < 3
    np.testing.assert_allclose(scan.positions[1], [1, 0, 1.5])


def test_edges_symmetric_when_only_one_side_marks_them(tmp_path: Path) -> None:
    items = [
        item("a", (0, 0, 0), [False, True, False]),  # a -> b only
        item("b", (2, 0, 0), [False, False, False]),
        item("c", (0, 3, 0), [False, False, False]),
    ]
    items[2]["unobstructed"] = [False, True, False]  # c -> b only
    scan = load_scan(write_items(tmp_path, "one", items), cache=False)
    assert edge_set(scan) == {frozenset("ab"), frozenset("bc")}
    world = World([scan])
    a, b, c = (scan.index[v] for v in "abc")
    assert world.adjacent(np.array([a, b, b, c]), np.array([b, a, c, b])).all()
    assert not world.adjacent(np.array([a]), np.array([c]))[0]
    assert scan.distances[a, c] == pytest.approx(2 + math.hypot(2, 3))
    assert scan.distances[c, a] == pytest.approx(scan.distances[a, c])


def test_self_loops_ignored(tmp_path: Path) -> None:
    items = [item("a", (0, 0, 0), [True, True]), item("b", (1, 0, 0), [True, True])]
    scan = load_scan(write_items(tmp_path, "loop", items), cache=False)
    assert edge_set(scan) == {frozenset("ab")}
    assert scan.degree.tolist() == [1, 1]


def test_disconnected_viewpoints_unreachable(tmp_path: Path) -> None:
    items = [
        item("a", (0, 0, 0), [False, True, False]),
        item("b", (1, 0, 0), [True, False, False]),
        item("c", (9, 0, 0), [False, False, False]),
    ]
    scan = load_scan(write_items(tmp_path, "split", items), cache=False)
    assert np.isinf(scan.distances[0, 2])
    assert scan.hops[0, 2] == -1
    assert scan.next_hop[0, 2] == -1
    assert scan.next_hop[2, 2] == 2
    assert scan.hops[1, 1] == 0


# ----- precomputed arrays vs networkx -----------------------------------------------------------
@pytest.mark.parametrize("seed,floors", [(0, 1), (5, 2), (11, 3)])
def test_arrays_agree_with_networkx(seed: int, floors: int) -> None:
    scan = random_scan(f"nx{seed}", np.random.default_rng(seed), cells=35, floors=floors)
    g = scan.graph()
    ids = [str(v) for v in scan.viewpoints]
    n = scan.num_viewpoints
    assert g.number_of_nodes() == n and g.number_of_edges() == len(scan.edges)
    lengths = dict(nx.all_pairs_dijkstra_path_length(g, weight="weight"))
    paths = dict(nx.all_pairs_dijkstra_path(g, weight="weight"))
    for i in range(n):
        for j in range(n):
            si, sj = ids[i], ids[j]
            if sj not in lengths[si]:
                assert np.isinf(scan.distances[i, j])
                assert scan.hops[i, j] == -1 and scan.next_hop[i, j] == -1
                continue
            assert scan.distances[i, j] == pytest.approx(lengths[si][sj], rel=1e-5, abs=1e-5)
            if i == j:
                assert scan.next_hop[i, j] == i and scan.hops[i, j] == 0
                continue
            nh = int(scan.next_hop[i, j])
            assert g.has_edge(si, ids[nh]), "next hop must be a neighbour"
            w = g.edges[si, ids[nh]]["weight"]
            assert w + lengths[ids[nh]][sj] == pytest.approx(lengths[si][sj], rel=1e-5, abs=1e-5)
            # jittered positions make shortest paths unique, so hop counts match networkx's path
            assert scan.hops[i, j] == len(paths[si][sj]) - 1
    # spot-check with nx.shortest_path_length as well
    rng = np.random.default_rng(seed)
    for i, j in rng.integers(n, size=(20, 2)):
        d = nx.shortest_path_length(g, ids[i], ids[j], weight="weight")
        assert scan.distances[i, j] == pytest.approx(d, rel=1e-5, abs=1e-5)
    np.testing.assert_allclose(scan.distances, scan.distances.T, rtol=1e-6)
    np.testing.assert_array_equal(scan.hops, scan.hops.T)


def test_world_lookups_match_scans(gen_world: World) -> None:
    w = gen_world
    assert w.num_viewpoints == sum(s.num_viewpoints for s in w.scans)
    for s, scan in enumerate(w.scans):
        off = int(w.offsets[s])
        i = np.arange(scan.num_viewpoints)
        a = np.repeat(i, scan.num_viewpoints)
        b = np.tile(i, scan.num_viewpoints)
        np.testing.assert_array_equal(w.distance(off + a, off + b), scan.distances.ravel())
        np.testing.assert_array_equal(w.hops(off + a, off + b), scan.hops.ravel())
        np.testing.assert_array_equal(w.next_hop(off + a, off + b), scan.next_hop.ravel() + off)
        for k in (0, scan.num_viewpoints - 1):
            g = w.global_index(scan.name, str(scan.viewpoints[k]))
            assert g == off + k
            assert w.viewpoint_id(g) == str(scan.viewpoints[k])
            assert w.scan_name_of(g) == scan.name
    with pytest.raises(ValueError, match="same scan"):
        w.distance(np.array([0]), np.array([w.num_viewpoints - 1]))


def test_shortest_paths_follow_edges(gen_world: World) -> None:
    routes = sample_routes(gen_world, 40, np.random.default_rng(0), min_hops=3, max_hops=6)
    for r in routes:
        assert 3 <= len(r) - 1 <= 6
        assert gen_world.adjacent(r[:-1], r[1:]).all()
        steps = np.linalg.norm(np.diff(gen_world.positions[r], axis=0), axis=1).sum()
        assert steps == pytest.approx(float(gen_world.distance(r[:1], r[-1:])[0]), rel=1e-5)
    one = shortest_path(gen_world, int(routes[0][0]), int(routes[0][0]))
    assert one.tolist() == [int(routes[0][0])]


# ----- neighbour tables and heading convention -------------------------------------------------
def test_neighbour_headings_follow_convention() -> None:
    # centre (0,0); +x (east), +y (north), -x (west), -y (south), and one up a stair to the NE
    pos = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [-2, 0, 0], [0, -2, 0], [1, 1, 1.0]], dtype=float)
    edges = np.array([[0, k] for k in range(1, 6)], dtype=np.int32)
    scan = Scan("star", np.array(list("oENWSU")), pos, np.zeros(6), edges, np.zeros((0, 2), np.int32))
    nb = scan.neighbours[0]
    head = scan.arrays["nbr_heading"][0]
    elev = scan.arrays["nbr_elevation"][0]
    assert [scan.viewpoints[k] for k in nb] == ["N", "U", "E", "S", "W"]  # sorted by heading
    np.testing.assert_allclose(head, [0, math.pi / 4, math.pi / 2, math.pi, 3 * math.pi / 2], atol=1e-6)
    assert elev[1] == pytest.approx(math.atan2(1, math.sqrt(2)), abs=1e-6)
    np.testing.assert_allclose(np.delete(elev, 1), 0, atol=1e-7)
    np.testing.assert_allclose(scan.arrays["nbr_distance"][0], [2, math.sqrt(3), 2, 2, 2], rtol=1e-6)
    # leaves have one neighbour, padded with -1
    assert scan.neighbours.shape == (6, 5)
    assert scan.neighbours[1].tolist() == [0, -1, -1, -1, -1]
    assert scan.arrays["nbr_heading"][1, 0] == pytest.approx(3 * math.pi / 2)  # E looks west to o
    assert scan.degree.tolist() == [5, 1, 1, 1, 1, 1]


def test_neighbours_sorted_by_heading_on_generated(gen_world: World) -> None:
    w = gen_world
    for g in range(w.num_viewpoints):
        d = int(w.degree[g])
        assert (w.neighbours[g, :d] >= 0).all() and (w.neighbours[g, d:] == -1).all()
        h = w.nbr_heading[g, :d]
        assert (np.diff(h) >= 0).all()
        assert ((h >= 0) & (h < 2 * math.pi + 1e-6)).all()
        delta = w.positions[w.neighbours[g, :d]] - w.positions[g]
        np.testing.assert_allclose(h, np.mod(np.arctan2(delta[:, 0], delta[:, 1]), 2 * math.pi), atol=1e-5)
        np.testing.assert_allclose(w.nbr_distance[g, :d], np.linalg.norm(delta, axis=1), rtol=1e-5)
        # candidate_slot inverts the table
        np.testing.assert_array_equal(w.candidate_slot(np.full(d, g), w.neighbours[g, :d]), np.arange(d))


def test_geometry_helpers() -> None:
    deg = math.radians
    assert view_index(0.0, deg(-30)) == 0
    assert view_index(math.pi / 2, 0.0) == 15
    assert view_index(0.0, 0.0) == 12
    assert view_index(deg(330), deg(30)) == 35
    assert view_index(2 * math.pi - 1e-9, 0.0) == 12  # wraps to heading index 0
    assert view_index(-math.pi / 2, 0.0) == 12 + 9
    assert elevation_index(deg(80)) == 2 and elevation_index(deg(-80)) == 0  # clipped
    np.testing.assert_array_equal(heading_index(np.arange(12) * deg(30)), np.arange(12))
    np.testing.assert_array_equal(view_index(VIEW_HEADINGS, VIEW_ELEVATIONS), np.arange(NUM_VIEWS))
    assert VIEW_HEADINGS[15] == pytest.approx(math.pi / 2) and VIEW_ELEVATIONS[0] == pytest.approx(deg(-30))
    assert heading_of(np.array([1.0, 0.0])) == pytest.approx(math.pi / 2)  # +x
    assert heading_of(np.array([0.0, 1.0])) == pytest.approx(0.0)  # +y
    assert heading_of(np.array([-1.0, 0.0])) == pytest.approx(3 * math.pi / 2)
    assert heading_of(np.array([0.0, -1.0])) == pytest.approx(math.pi)
    assert elevation_of(np.array([1.0, 0.0, 1.0])) == pytest.approx(math.pi / 4)
    assert elevation_of(np.array([0.0, 1.0, -1.0])) == pytest.approx(-math.pi / 4)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-0.25) == pytest.approx(-0.25)


# ----- cache ----------------------------------------------------------------------------------
def test_cache_hit_and_invalidation(tmp_path: Path, fresh_cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_items(tmp_path / "conn", "tri", triangle_items())
    first = load_scan(path)
    files = list((fresh_cache / "graphs").glob("*.npz"))
    assert len(files) == 1, "first load writes one cache entry"

    def boom(*args, **kwargs):
        raise AssertionError("parse_connectivity called although the cache holds this file")

    monkeypatch.setattr(connectivity, "parse_connectivity", boom)
    second = load_scan(path)
    assert list(second.viewpoints) == list(first.viewpoints)
    np.testing.assert_array_equal(second.distances, first.distances)
    np.testing.assert_array_equal(second.neighbours, first.neighbours)
    assert edge_set(second) == edge_set(first)
    assert second.name == "tri"
    with pytest.raises(AssertionError, match="parse_connectivity called"):
        load_scan(path, cache=False)  # cache=False always parses
    monkeypatch.undo()
    monkeypatch.setenv("LANGNAV_CACHE_DIR", str(fresh_cache))

    # change the file: move b to (3, 0) -> new distances
    items = triangle_items()
    items[1]["pose"][3] = 3.0
    path.write_text(json.dumps(items))
    third = load_scan(path)
    b, a = third.index["b"], third.index["a"]
    assert third.distances[a, b] == pytest.approx(3.0)
    assert first.distances[first.index["a"], first.index["b"]] == pytest.approx(1.0)
    assert len(list((fresh_cache / "graphs").glob("*.npz"))) == 2


def test_corrupt_cache_entry_is_recomputed(tmp_path: Path, fresh_cache: Path) -> None:
    path = write_items(tmp_path / "conn", "tri", triangle_items())
    load_scan(path)
    (entry,) = (fresh_cache / "graphs").glob("*.npz")
    entry.write_bytes(b"not an npz file")
    scan = load_scan(path)
    assert scan.distances[0, 1] == pytest.approx(1.0)
    assert entry.stat().st_size > 100  # overwritten with a good entry


def test_cache_world_equals_uncached(tmp_path: Path, fresh_cache: Path) -> None:
    world = random_world(2, seed=4, cells=25)
    write_connectivity(world.scans, tmp_path)
    a = load_world(tmp_path)
    b = load_world(tmp_path)  # from cache
    c = load_world(tmp_path, cache=False)
    for x in (b, c):
        np.testing.assert_array_equal(x._distances, a._distances)
        np.testing.assert_array_equal(x.neighbours, a.neighbours)
        np.testing.assert_array_equal(x._next_hop, a._next_hop)
        assert x.scan_names == a.scan_names


# ----- malformed files ---------------------------------------------------------------------------
def _bad(items_fn):
    items = triangle_items()
    items_fn(items)
    return items


MALFORMED = {
    "not_json": ("{not json", r"not valid JSON", None),
    "not_list": (json.dumps({"a": 1}), r"non-empty JSON list", None),
    "empty_list": ("[]", r"non-empty JSON list", None),
    "item_not_object": (json.dumps([1, 2]), r"expected an object", "item 0"),
    "missing_image_id": (_bad(lambda it: it[1].pop("image_id")), r"image_id", "item 1"),
    "pose_wrong_length": (_bad(lambda it: it[2].__setitem__("pose", [0.0] * 12)), r"'pose' must be a list of 16", "item 2 (image_id c)"),
    "pose_not_numbers": (_bad(lambda it: it[0].__setitem__("pose", ["x"] * 16)), r"'pose' must be a list of 16", "item 0 (image_id a)"),
    "pose_nan": (_bad(lambda it: it[1]["pose"].__setitem__(3, float("nan"))), r"non-finite", "item 1 (image_id b)"),
    "unobstructed_wrong_length": (_bad(lambda it: it[1].__setitem__("unobstructed", [True, False])), r"'unobstructed' must be a list of 4", "item 1 (image_id b)"),
    "visible_missing": (_bad(lambda it: it[3].pop("visible")), r"'visible'", "item 3 (image_id d)"),
    "included_not_bool": (_bad(lambda it: it[0].__setitem__("included", 1)), r"'included'", "item 0 (image_id a)"),
    "height_not_number": (_bad(lambda it: it[0].__setitem__("height", "tall")), r"'height'", "item 0 (image_id a)"),
    "duplicate_image_id": (_bad(lambda it: it[2].__setitem__("image_id", "a")), r"duplicate image_id \(also item 0\)", "item 2 (image_id a)"),
    "no_included": (_bad(lambda it: [x.__setitem__("included", False) for x in it]), r"no viewpoint has included: true", None),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_connectivity(tmp_path: Path, case: str) -> None:
    content, fault, record = MALFORMED[case]
    path = write_items(tmp_path, "bad", content)
    with pytest.raises(DataError, match=fault) as info:
        load_scan(path, cache=False)
    msg = str(info.value)
    assert str(path) in msg, msg
    assert info.value.file == str(path)
    if record is not None:
        assert record in msg, msg
        assert info.value.record == record


def test_malformed_via_load_world_and_parse(tmp_path: Path) -> None:
    write_items(tmp_path, "good", triangle_items())
    bad = write_items(tmp_path, "bad", "[{]")
    with pytest.raises(DataError) as info:
        load_world(tmp_path, cache=False)
    assert str(bad) in str(info.value)
    with pytest.raises(DataError, match="<memory>: not valid JSON"):
        parse_connectivity("nope", name="x")
    with pytest.raises(DataError, match="expected a file named"):
        load_scan(tmp_path / "good.json")
    with pytest.raises(DataError, match="cannot read") as info:
        load_scan(tmp_path / f"missing{SUFFIX}")
    assert "missing" in str(info.value)


def test_unknown_scan_and_viewpoint_messages(gen_world: World) -> None:
    with pytest.raises(DataError) as info:
        gen_world.global_index("noSuchScan", "vp1", file="f.json", record="item 7")
    msg = str(info.value)
    assert "noSuchScan" in msg and "f.json" in msg and "item 7" in msg
    name = gen_world.scan_names[1]
    with pytest.raises(DataError) as info:
        gen_world.global_index(name, "noSuchViewpoint")
    msg = str(info.value)
    assert "noSuchViewpoint" in msg and name in msg
    with pytest.raises(DataError, match="noSuchScan"):
        gen_world.scan("noSuchScan")


def test_world_rejects_empty_and_duplicates() -> None:
    with pytest.raises(ValueError):
        World([])
    s = random_scan("dup", np.random.default_rng(0), cells=10)
    with pytest.raises(ValueError, match="duplicate"):
        World([s, s])


# ----- real data ---------------------------------------------------------------------------------
@pytest.mark.realdata
def test_real_connectivity_loads(real_world: World, connectivity_dir: Path) -> None:
    assert len(real_world.scans) == 90
    assert real_world.num_viewpoints == 10567
    assert real_world.max_degree == 13
    assert (real_world.degree >= 0).all()
    assert set(real_world.scan_names) == {p.name[: -len(SUFFIX)] for p in connectivity_dir.glob(f"*{SUFFIX}")}
    scan = real_world.scan("17DRP5sb8fy")
    assert np.isfinite(scan.positions).all()
    # edges are symmetric and neighbour tables agree with them
    for s in real_world.scans[:10]:
        nb = s.neighbours
        for u, v in s.edges[:50]:
            assert v in nb[u] and u in nb[v]
