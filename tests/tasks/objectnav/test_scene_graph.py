"""Scene-graph object search: detection nodes, the heterogeneous zone graph (HZG), the GCN and
RTNet policies, RTNet's reward and relation loss, and a checkpoint that carries its HZG."""

from __future__ import annotations

import json
import math
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.errors import LangnavError
from langnav.models.scene_graph import NODE_FEATURES, SceneGraphPolicy
from langnav.tasks.objectnav.scene_graph.detections import MAX_NODES, NodeTable, house_nodes, stack_tables
from langnav.tasks.objectnav.scene_graph.hzg import (
    OBJECT_RELATIONS,
    HZGConfig,
    build_hzg,
    graph_arrays,
    load_hzg,
    normalise,
    object_relation_counts,
    save_hzg,
)
from langnav.tasks.objectnav.search.task import ObjectNavTask
from langnav.world.geometry import NUM_HEADINGS
from langnav.world.houses.perception import IMAGE_H, IMAGE_W, view_boxes
from langnav.world.houses.priors import load_priors
from tests.helpers.tiny import OBJECTNAV, objectnav_config, objectnav_task, sets

GRAPH = ["model.graph_dim=16", "model.layers=1-1-4"]
TINY_HZG = HZGConfig(k=2, walks_per_house=4, walk_steps=10)
SCALE = np.array([IMAGE_W, IMAGE_H, IMAGE_W, IMAGE_H], np.float32)


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task()


@pytest.fixture(scope="module")
def hzg(task):
    return build_hzg(task, TINY_HZG)


@pytest.fixture(scope="module")
def hzg_path(hzg, tmp_path_factory):
    path = tmp_path_factory.mktemp("hzg") / "hzg.json"
    save_hzg(hzg, path)
    return path


@pytest.fixture(scope="module")
def graph_tasks(hzg_path):
    """Set-up tasks by graph kind (built on first use)."""
    cache: dict[str, ObjectNavTask] = {}

    def get(kind: str) -> ObjectNavTask:
        if kind not in cache:
            extra = {"gcn": ["model.graph=gcn"], "rtnet": ["model.graph=rtnet", "task.reward=rtnet"], "rtnet_mlp": ["model.graph=rtnet", "model.attention=false"]}[kind]
            t = ObjectNavTask(objectnav_config(*GRAPH, *extra, f"model.hzg={hzg_path}"))
            t.setup(None)
            cache[kind] = t
        return cache[kind]

    return get


@pytest.fixture(scope="module")
def train_house(task):
    """(house, its view boxes, its global viewpoint rows) of the first training house."""
    name = task.data.split_houses["train"][0]
    house = {h.name: h for h in task.build_houses().houses}[name]
    s = task.world.scan_index(name)
    lo = int(task.world.offsets[s])
    return house, view_boxes(house, load_priors(task.config.world.priors)), slice(lo, lo + house.scan.num_viewpoints)


def _union(house, boxes, categories, vp: int, view: int, cat: int) -> np.ndarray | None:
    """Normalised union box of category ``cat``'s instances in one view (None: none visible)."""
    objs, b, _ = boxes.view(vp, view)
    sel = np.array([categories.get(house.objects[o].category, -1) == cat for o in objs], bool)
    if not sel.any():
        return None
    b = b[sel]
    return np.array([b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()], np.float32) / SCALE


# ----- detection nodes -----------------------------------------------------------------------------
def test_hand_built_detections_give_union_boxes_square_false_positives_and_one_node_per_sector(task, train_house):
    house, boxes, _ = train_house
    cats, C = task.cat_index, len(task.categories)
    nv = house.scan.num_viewpoints
    # the (viewpoint, view, category) with the most visible instances
    objcat = np.array([cats.get(o.category, -1) for o in house.objects])[boxes.objects]
    keys = boxes.owners() * C + objcat
    keys = keys[objcat >= 0]
    uniq, count = np.unique(keys, return_counts=True)
    key = int(uniq[count.argmax()])
    owner, true_cat = divmod(key, C)
    vp, view = divmod(owner, 36)
    visible_here = lambda v, c: _union(house, boxes, cats, vp, v, c) is not None  # noqa: E731
    fp_view = (view % NUM_HEADINGS + 4) % NUM_HEADINGS + 12 * (view // NUM_HEADINGS)
    fp_cat = next(c for c in range(C) if not visible_here(fp_view, c))
    dup_sector = (view % NUM_HEADINGS + 8) % NUM_HEADINGS
    dup_cat = (true_cat + 1) % C
    det = np.zeros((nv, 36, C), np.float32)
    det[vp, view, true_cat] = 0.7
    det[vp, fp_view, fp_cat] = 0.2
    det[vp, dup_sector, dup_cat] = 0.3  # two elevations of one heading sector: one node, the larger
    det[vp, dup_sector + 12, dup_cat] = 0.5
    prox = np.random.default_rng(0).random((nv, 36, C)).astype(np.float32)
    t = house_nodes(house, boxes, det, prox, cats, seed=4)
    assert t.category.shape == (nv, MAX_NODES) and t.box.shape == (nv, MAX_NODES, 4)
    assert list(t.category[vp, :3]) == [true_cat, dup_cat, fp_cat]
    assert list(t.view[vp, :3]) == [view, dup_sector + 12, fp_view]
    np.testing.assert_allclose(t.share[vp, :3], [0.7, 0.5, 0.2], rtol=1e-6)
    np.testing.assert_allclose(t.proximity[vp, :3], [prox[vp, view, true_cat], prox[vp, dup_sector + 12, dup_cat], prox[vp, fp_view, fp_cat]])
    np.testing.assert_allclose(t.box[vp, 0], _union(house, boxes, cats, vp, view, true_cat), atol=1e-6)
    x0, y0, x1, y1 = t.box[vp, 2]
    assert 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1
    assert (x1 - x0) * (y1 - y0) == pytest.approx(0.2**2, rel=1e-4)  # the reported share of the image
    assert (x1 - x0) * IMAGE_W == pytest.approx((y1 - y0) * IMAGE_H, rel=1e-4)  # a square in pixels
    # padding: the rest of the row and every other viewpoint
    assert (t.category[vp, 3:] == -1).all() and (t.share[vp, 3:] == 0).all()
    others = np.arange(nv) != vp
    assert (t.category[others] == -1).all() and not t.mask[others].any()
    # the false positive's placement is seeded: the same again, another seed elsewhere
    again = house_nodes(house, boxes, det, prox, cats, seed=4)
    assert np.array_equal(again.box, t.box)
    moved = house_nodes(house, boxes, det, prox, cats, seed=5)
    assert not np.allclose(moved.box[vp, 2], t.box[vp, 2]) and np.allclose(moved.box[vp, 0], t.box[vp, 0])


def test_task_nodes_keep_the_largest_view_per_sector_and_category_sorted_by_share(task, train_house):
    house, boxes, rows = train_house
    det, cats = task.detections[rows], task.cat_index
    n = task.nodes
    cat, view, share, box, mask = n.category[rows], n.view[rows], n.share[rows], n.box[rows], n.mask[rows]
    checked_true = checked_fp = 0
    for i in range(len(cat)):
        k = int(mask[i].sum())
        assert mask[i, :k].all() and not mask[i, k:].any(), "padding must follow the nodes"
        assert (cat[i, k:] == -1).all()
        assert (np.diff(share[i, :k]) <= 0).all(), "nodes sorted by share, largest first"
        pairs = {(int(v) % NUM_HEADINGS, int(c)) for v, c in zip(view[i, :k], cat[i, :k])}
        assert len(pairs) == k, "at most one node per (heading sector, category)"
        sector_max = det[i].reshape(3, NUM_HEADINGS, -1).max(0)  # (12, C) largest share per sector
        assert k == min(MAX_NODES, int((sector_max > 0).sum()))
        for j in range(k):
            v, c = int(view[i, j]), int(cat[i, j])
            assert share[i, j] == pytest.approx(sector_max[v % NUM_HEADINGS, c]) and share[i, j] == pytest.approx(det[i, v, c])
            union = _union(house, boxes, cats, i, v, c)
            if union is not None:
                np.testing.assert_allclose(box[i, j], union, atol=1e-5)
                checked_true += 1
            else:
                x0, y0, x1, y1 = box[i, j]
                assert (x1 - x0) * (y1 - y0) == pytest.approx(float(share[i, j]) ** 2, rel=1e-3)
                checked_fp += 1
    assert checked_true > 50 and checked_fp > 0  # the noisy detector's false positives are among them
    # viewpoints of houses the task does not use have no nodes
    assert not n.mask[task.viewpoint_room < 0].any()


def test_stack_tables_places_house_tables_at_their_rows():
    a, b = NodeTable.empty(2, 3), NodeTable.empty(1, 3)
    a.category[1, 0], b.category[0, :2] = 4, [1, 2]
    b.box[0, 1] = [0.1, 0.2, 0.3, 0.4]
    out = stack_tables([(0, a), (3, b)], 5, 3)
    assert out.category.tolist() == [[-1, -1, -1], [4, -1, -1], [-1, -1, -1], [1, 2, -1], [-1, -1, -1]]
    np.testing.assert_allclose(out.box[3, 1], [0.1, 0.2, 0.3, 0.4])


# ----- HZG building blocks -------------------------------------------------------------------------
def test_normalise_drops_rare_counts_and_scales_each_channel_to_its_max():
    counts = np.zeros((3, 3, 2), np.int64)
    counts[0, 1, 0], counts[1, 2, 0], counts[2, 0, 0] = 2, 4, 8
    counts[0, 1, 1], counts[1, 0, 1] = 30, 10
    out = normalise(counts, 3)
    assert out.dtype == np.float32 and out.shape == counts.shape
    assert out[0, 1, 0] == 0  # below min_count
    assert out[1, 2, 0] == pytest.approx(0.5) and out[2, 0, 0] == pytest.approx(1.0)
    assert out[0, 1, 1] == pytest.approx(1.0) and out[1, 0, 1] == pytest.approx(1 / 3)  # its own max
    assert out.max() == 1.0 and (out[counts < 3] == 0).all()
    assert not normalise(np.full((2, 2, 1), 2), 3).any()  # nothing kept: all zero, no division by zero


def test_normalise_weighs_kept_counts_by_the_max_when_a_channel_has_no_zero():
    """The module docstring: every count seen at least min_count times is kept and weighs count / max."""
    out = normalise(np.array([[3], [6]]), 1)[:, 0]
    np.testing.assert_allclose(out, [0.5, 1.0])


def _table(rows: list[tuple[int, int, float, float, float]]) -> NodeTable:
    """One viewpoint's nodes from (category, view, box centre x, box centre y, depth m)."""
    t = NodeTable.empty(1, len(rows))
    for j, (c, v, cx, cy, depth) in enumerate(rows):
        t.category[0, j], t.view[0, j], t.share[0, j] = c, v, 0.2
        t.proximity[0, j] = 1.0 / (1.0 + depth)
        t.box[0, j] = (cx - 0.05, cy - 0.05, cx + 0.05, cy + 0.05)
    return t


def test_object_relations_of_hand_placed_detections():
    """View 12 looks along heading 0 at elevation 0: a box centre further right is further right,
    deeper is behind, higher in the image is above; view 18 looks the other way."""
    rel = {r: k for k, r in enumerate(OBJECT_RELATIONS)}
    nodes = _table([
        (0, 12, 0.3, 0.5, 2.0),  # a
        (1, 12, 0.7, 0.5, 2.0),  # b: right of a, same depth
        (0, 12, 0.1, 0.5, 2.0),  # another a, further left
        (2, 18, 0.5, 0.5, 4.0),  # c: behind the camera, far from everything
        (3, 12, 0.5, 0.5, 4.0),  # d: between the a's and b, 2 m deeper
        (4, 12, 0.7, 0.1, 2.0),  # e: above b
    ])  # fmt: skip
    world = SimpleNamespace(positions=np.array([[3.0, -1.0, 0.0]]))
    counts = object_relation_counts(nodes, world, np.array([0]), 5, near_m=1.5)
    assert counts.shape == (5, 5, len(OBJECT_RELATIONS))
    assert counts[0, 1, rel["right"]] == 2 and counts[1, 0, rel["left"]] == 2  # both a's
    assert counts[0, 1, rel["left"]] == 0 and counts[1, 0, rel["right"]] == 0
    assert counts[0, 1, rel["near"]] == 2 and counts[1, 0, rel["near"]] == 2
    for r in ("front", "behind", "above", "below"):
        assert counts[0, 1, rel[r]] == 0, r  # same depth and height
    assert counts[0, 3, rel["behind"]] == 2 and counts[3, 0, rel["front"]] == 2
    assert counts[0, 3, rel["near"]] == 0  # over 2 m apart
    assert counts[1, 4, rel["above"]] == 1 and counts[4, 1, rel["below"]] == 1
    assert counts[0, 0].sum() == 0  # nothing between nodes of the same category
    assert counts[2].sum() == 0 and counts[:, 2].sum() == 0  # another view, far away
    # the same pose counted twice counts twice; padding counts nothing
    assert np.array_equal(object_relation_counts(nodes, world, np.array([0, 0]), 5, 1.5), 2 * counts)
    assert not object_relation_counts(NodeTable.empty(1, 4), world, np.array([0]), 5, 1.5).any()


def test_hzg_zones_and_file_contents(task, hzg, hzg_path):
    assert hzg["format"] == "langnav-hzg" and hzg["categories"] == list(task.categories)
    assert hzg["houses"] == list(task.data.split_houses["train"]) and hzg["room_types"] == task.room_types
    assert hzg["settings"]["k"] == 2 and hzg["poses"] == 2 * 4 * 11 and hzg["observations"] == 12 * hzg["poses"]
    assert hzg["zones"] and set(hzg["zones"]) <= set(task.room_types)
    for room, zones in hzg["zones"].items():
        assert len(zones) == TINY_HZG.k, room
        for z in zones:
            assert len(z["centroid"]) == len(task.categories)
            assert all(0.0 <= x <= 1.0 for x in z["centroid"]) and z["count"] > 0
    assert set(hzg["adjacency"]) == set(hzg["zones"])  # the observed room types
    for edges in [hzg["cooccurrence"], *hzg["adjacency"].values()]:
        for a, b, v in edges:
            assert a != b and a in task.cat_index and b in task.cat_index and 0 < v <= 1
    assert hzg["object_edges"] and {e[2] for e in hzg["object_edges"]} <= set(OBJECT_RELATIONS)
    assert max(e[3] for e in hzg["object_edges"]) == 1.0
    co = {(a, b): v for a, b, v in hzg["cooccurrence"]}
    assert all(co.get((b, a)) == v for (a, b), v in co.items())  # co-occurrence is symmetric
    assert load_hzg(hzg_path) == json.loads(json.dumps(hzg))  # round trip
    assert build_hzg(task, TINY_HZG) == hzg  # seeded


def test_hzg_from_given_poses_observes_only_their_room_types(task):
    """A log of poses instead of random walks: every pose gives 12 observations; k larger than a
    room type's distinct observations names it."""
    train = task.data.split_houses["train"][0]
    s = task.world.scan_index(train)
    vps = np.arange(int(task.world.offsets[s]), int(task.world.offsets[s] + task.world.sizes[s]))
    room = task.viewpoint_room[vps]
    r = int(np.bincount(room).argmax())
    mine = vps[room == r][:6]
    poses = (mine[:, None], np.zeros((len(mine), 1)))  # one walk of six poses
    g = build_hzg(task, HZGConfig(k=1), poses)
    assert set(g["zones"]) == {task.room_types[r]} and g["observations"] == 12 * len(mine)
    assert g["zones"][task.room_types[r]][0]["count"] == 12 * len(mine)
    with pytest.raises(LangnavError, match=rf"room type {task.room_types[r]!r} has only \d+ distinct observations"):
        build_hzg(task, HZGConfig(k=12 * len(mine) + 1), poses)


# ----- dense arrays --------------------------------------------------------------------------------
def test_graph_arrays_shapes_self_channel_and_sources(task, hzg):
    V, R = len(task.vocabulary), len(task.room_types)
    a = graph_arrays(hzg, task.vocabulary, task.room_types, source="cooccurrence")
    h = graph_arrays(hzg, task.vocabulary, task.room_types, source="hzg")
    for arr in (a, h):
        assert arr.adjacency.shape == (R + 1, V, V) and arr.relations.shape == (V, V, len(OBJECT_RELATIONS))
        assert np.array_equal(arr.adjacency[R], np.eye(V))
    # hzg: one channel per observed room type, zones and relations
    Z = sum(len(z) for z in hzg["zones"].values())
    assert h.zones.shape == (Z, V) and h.zone_room.shape == (Z,)
    assert {task.room_types[r] for r in h.zone_room} == set(hzg["zones"])
    assert (h.zones[:, len(task.categories) :] == 0).all()  # inserted categories have no edges
    assert h.relations.any() and h.adjacency[:R].any()
    for room, edges in hzg["adjacency"].items():
        r = task.room_types.index(room)
        assert np.count_nonzero(h.adjacency[r]) == len(edges)
        for ca, cb, v in edges:
            assert h.adjacency[r, task.vocabulary.index(ca), task.vocabulary.index(cb)] == pytest.approx(v)
    unobserved = [r for r, name in enumerate(task.room_types) if name not in hzg["adjacency"]]
    assert unobserved and not h.adjacency[unobserved].any()
    # co-occurrence: no zones, no relations, the same room-blind channel everywhere
    assert a.zones.shape == (0, V) and a.zone_room.shape == (0,) and not a.relations.any()
    assert a.adjacency[0].any() and all(np.array_equal(a.adjacency[r], a.adjacency[0]) for r in range(R))
    assert np.count_nonzero(a.adjacency[0]) == len(hzg["cooccurrence"])


def test_a_smaller_edge_fraction_keeps_a_subset_of_a_larger_one(task, hzg):
    def edges(fraction):
        g = graph_arrays(hzg, task.vocabulary, task.room_types, source="hzg", fraction=fraction)
        R = len(task.room_types)
        return np.concatenate([g.adjacency[:R].ravel(), g.relations.ravel()])

    full, three, half = edges(1.0), edges(0.75), edges(0.5)
    assert np.array_equal(edges(0.5), half)  # seeded
    for small, large in ((half, three), (three, full)):
        kept = small != 0
        assert np.array_equal(small[kept], large[kept])  # nested, same weights
        assert (large != 0).sum() > kept.sum()
    total = np.count_nonzero(full)
    assert total > 200 and 0.4 < np.count_nonzero(half) / total < 0.6
    assert 0.65 < np.count_nonzero(three) / total < 0.85
    co = graph_arrays(hzg, task.vocabulary, task.room_types, source="cooccurrence", fraction=0.5)
    assert 0.3 < np.count_nonzero(co.adjacency[0]) / len(hzg["cooccurrence"]) < 0.7


# ----- the policies --------------------------------------------------------------------------------
def _wake(model: SceneGraphPolicy, seed: int = 0) -> SceneGraphPolicy:
    """Open the fusion gates (they start at zero) with random fusion weights, so the graph reaches the outputs."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        model.gates.fill_(1.0)
        for layer in (model.to_cand, model.to_goal, model.to_value):
            layer.weight.copy_(0.3 * torch.randn(layer.weight.shape, generator=g))
    return model


def _live_inputs(task: ObjectNavTask, model, n: int = 4):
    live = task._new_live(model, n)
    starts, goals, heads = task.episode_arrays(task.splits["train"][:n])
    obs = live["env"].reset(starts, heads)
    task.begin_episodes(live, np.arange(n), starts, goals, heads)
    return live, obs


def test_build_model_holds_the_hzg_arrays_and_inputs_fit_them(task, graph_tasks, hzg):
    assert type(task.build_model()).__name__ == "CandidatePolicy"  # graph none: the plain actor-critic
    t = graph_tasks("rtnet")
    model = t.build_model()
    assert isinstance(model, SceneGraphPolicy) and model.kind == "rtnet"
    arrays = graph_arrays(hzg, t.vocabulary, t.room_types, source="hzg")
    assert np.array_equal(model.adjacency.numpy(), arrays.adjacency) and np.array_equal(model.relations.numpy(), arrays.relations)
    assert model.glove.shape == (len(t.vocabulary), 50)
    live, obs = _live_inputs(t, model)
    x = t.inputs(obs, live)
    B, K = x["cand_mask"].shape
    assert x["node_cat"].shape == (B, MAX_NODES) and x["node_feat"].shape == (B, MAX_NODES, NODE_FEATURES) and x["node_cand"].shape == (B, K, MAX_NODES)
    assert torch.equal(x["node_cat"], torch.from_numpy(t.nodes.category[obs["viewpoint"]]))
    cand_sector = np.maximum(obs["cand_view"], 0) % NUM_HEADINGS
    node_sector = t.nodes.view[obs["viewpoint"]] % NUM_HEADINGS
    w = x["node_cand"].numpy()
    for b in range(B):
        for k in range(K):
            on = w[b, k] > 0
            assert np.allclose(w[b, k].sum(), 1.0 if on.any() else 0.0)
            assert (node_sector[b, on] == cand_sector[b, k]).all() and (t.nodes.category[obs["viewpoint"][b], on] >= 0).all()
            if not x["cand_mask"][b, k]:
                assert not on.any()
    assert (x["node_feat"][x["node_cat"] < 0] == 0).all()
    np.testing.assert_allclose(x["node_feat"][..., 6] ** 2 + x["node_feat"][..., 7] ** 2, (x["node_cat"] >= 0).float(), atol=1e-5)


@pytest.mark.parametrize("kind", ["gcn", "rtnet"])
def test_a_fresh_graph_policy_acts_as_the_plain_actor_critic(task, graph_tasks, kind):
    """The fusion layers start at zero: same seed, same outputs as graph none."""
    t = graph_tasks(kind)
    torch.manual_seed(3)
    plain = task.build_model().eval()
    torch.manual_seed(3)
    graph = t.build_model().eval()
    live, obs = _live_inputs(t, graph, 4)
    x = t.inputs(obs, live)
    base = {k: x[k] for k in ("cand", "cand_mask", "goal", "action_mask")}
    with torch.no_grad():
        a = plain(plain.initial_state(4), plain.initial_prev(4), **base)
        b = graph(graph.initial_state(4), graph.initial_prev(4), **x)
    assert torch.equal(a.logits, b.logits) and torch.equal(a.value, b.value)


@pytest.mark.parametrize("kind", ["gcn", "rtnet", "rtnet_mlp"])
def test_graph_policy_is_finite_in_train_and_eval_mode_and_without_detections(graph_tasks, kind):
    t = graph_tasks(kind)
    torch.manual_seed(0)
    model = _wake(t.build_model())
    live, obs = _live_inputs(t, model, 6)
    x = t.inputs(obs, live)
    assert (x["node_cat"] < 0).any() and (x["node_cat"] >= 0).any()
    empty = dict(x, node_cat=torch.full_like(x["node_cat"], -1), node_feat=torch.zeros_like(x["node_feat"]), node_cand=torch.zeros_like(x["node_cand"]))
    mixed = {k: v.clone() for k, v in x.items()}
    for key in ("node_cat", "node_feat", "node_cand"):
        mixed[key][::2] = empty[key][::2]  # every other panorama without detections
    n = x["goal"].shape[0]
    for mode in ("train", "eval"):
        getattr(model, mode)()
        for inputs in (x, empty, mixed):
            with torch.no_grad():
                out = model(model.initial_state(n), model.initial_prev(n), **inputs)
            assert torch.isfinite(out.logits[inputs["action_mask"]]).all(), (mode, kind)
            assert torch.isinf(out.logits[~inputs["action_mask"]]).all()
            assert torch.isfinite(out.value).all() and torch.isfinite(out.hidden).all()
    model.eval()
    with torch.no_grad():
        a = model(model.initial_state(n), model.initial_prev(n), **x)
        b = model(model.initial_state(n), model.initial_prev(n), **empty)
    assert not torch.allclose(a.value, b.value)  # the detections reach the critic
    assert not torch.allclose(a.logits[x["action_mask"]], b.logits[x["action_mask"]])  # and the actor


@pytest.mark.parametrize("kind", ["gcn", "rtnet"])
def test_graph_policy_sequence_path_matches_step_by_step(graph_tasks, kind):
    t = graph_tasks(kind)
    torch.manual_seed(1)
    model = _wake(t.build_model()).eval()
    T, n = 5, 3
    live, obs = _live_inputs(t, model, n)
    env, rng = live["env"], np.random.default_rng(0)
    steps, actions = [], torch.zeros(T, n, dtype=torch.long)
    for s in range(T):
        steps.append(t.inputs(obs, live))
        mask = obs["action_mask"].copy()
        mask[:, 0] = False  # no STOP: every agent walks all T steps
        a = np.array([rng.choice(np.flatnonzero(m)) for m in mask])
        actions[s] = torch.from_numpy(a)
        obs, _, _ = env.step(a)
    K = max(x["cand_mask"].shape[1] for x in steps)

    def pad(v: torch.Tensor, key: str) -> torch.Tensor:  # candidates counts differ between steps
        if key in ("cand", "cand_mask", "action_mask", "node_cand"):
            extra = K + (1 if key == "action_mask" else 0) - v.shape[1]
            return torch.cat([v, torch.zeros(v.shape[0], extra, *v.shape[2:], dtype=v.dtype)], 1)
        return v

    steps = [{k: pad(v, k) for k, v in x.items()} for x in steps]
    seq = {k: torch.stack([x[k] for x in steps]) for k in steps[0]}
    starts = torch.zeros(T, n, dtype=torch.bool)
    starts[0] = True
    starts[3, 1] = True  # an episode restart inside the sequence
    rows = torch.arange(n)
    hidden, prev = model.initial_state(n), model.initial_prev(n)
    logits, values = [], []
    with torch.no_grad():
        for s in range(T):
            hidden = torch.where(starts[s, :, None], model.initial_state(n), hidden)
            prev = torch.where(starts[s, :, None], model.initial_prev(n), prev)
            out = model(hidden, prev, **steps[s])
            logits.append(out.logits)
            values.append(out.value)
            hidden, prev = out.hidden, out.extras["options"][rows, actions[s]]
        seq_logits, seq_values = model.forward_sequence(model.initial_state(n), model.initial_prev(n), actions, starts, **seq)
    expected = torch.stack(logits)
    finite = torch.isfinite(expected)
    assert torch.equal(finite, torch.isfinite(seq_logits))
    torch.testing.assert_close(seq_logits[finite], expected[finite], rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(seq_values, torch.stack(values), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("kind", ["rtnet", "rtnet_mlp"])
def test_relation_loss_is_finite_and_learns_the_hzg_relations(graph_tasks, kind):
    t = graph_tasks(kind)
    torch.manual_seed(2)
    model = t.build_model()
    rng = np.random.default_rng(0)
    train = [t.world.scan_index(h) for h in t.data.split_houses["train"]]
    vp = np.concatenate([t.world.offsets[s] + rng.integers(t.world.sizes[s], size=8) for s in train])
    _, goals, _ = t.episode_arrays([t.splits["train"][i] for i in rng.integers(len(t.splits["train"]), size=len(vp))])
    x = t.graph_inputs(vp, rng.uniform(0, 2 * math.pi, len(vp)), goals, np.zeros((len(vp), 1), np.int64), np.zeros((len(vp), 1), bool))
    target, known = (torch.from_numpy(a) for a in t.relation_targets(model, vp, x["goal_cat"].numpy()))
    labels = {"relation_target": target, "relation_known": known}
    optim = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(15):
        loss = model.relation_loss(**x, **labels)
        assert torch.isfinite(loss) and loss > 0
        optim.zero_grad()
        loss.backward()
        optim.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.8 * losses[0], losses
    none = dict(x, node_cat=torch.full_like(x["node_cat"], -1))
    assert float(model.relation_loss(**none, **labels).detach()) == 0.0  # no decoded edge, no loss (and no NaN)
    gcn = graph_tasks("gcn").build_model()
    with pytest.raises(ValueError, match="needs graph: rtnet"):
        gcn.relation_loss(**x, **labels)


def test_relation_labels_are_the_observed_instances_and_the_zone_graph_for_an_unseen_goal(graph_tasks):
    """Between two detected objects the relation head learns their own relation (as the HZG
    counts it from their 3-D positions); towards a goal the panorama does not show, the zone
    graph's strength between the categories; towards a detected goal, its instance's relation."""
    from langnav.models.scene_graph import pair_edges
    from langnav.tasks.objectnav.scene_graph.hzg import OBJECT_RELATIONS, node_points, pair_relations
    from langnav.world.geometry import VIEW_HEADINGS

    t = graph_tasks("rtnet")
    model = t.build_model()
    n = t.nodes
    many = np.flatnonzero((n.category >= 0).sum(1) >= 4)
    vp = many[:40]
    cat = n.category[vp]
    present = cat >= 0
    # goals: half a category the panorama shows (its second node's), half one it does not
    shown = cat[:, 1]
    absent = np.array([next(c for c in range(len(t.vocabulary)) if c not in set(row)) for row in cat])
    goal = np.where(np.arange(len(vp)) % 2 == 0, shown, absent)
    target, known = t.relation_targets(model, vp, goal)
    N = cat.shape[1]
    ia, ib = pair_edges(N, t.config.model.pair_nodes)
    assert target.shape == known.shape == (len(vp), N + len(ia), len(OBJECT_RELATIONS))
    pts = node_points(n, t.world, vp)
    near = OBJECT_RELATIONS.index("near")
    for i in range(len(vp)):
        v = n.view[vp[i]]
        for e, (a, b) in enumerate(zip(ia, ib)):  # pairs: the instances' own relation, directions only within a view
            holds, ok = pair_relations(pts[i, b] - pts[i, a], v[a] == v[b], VIEW_HEADINGS[v[a]], 1.5)
            assert (known[i, N + e] == ok).all() and (target[i, N + e][ok] == holds[ok]).all()
            assert known[i, N + e, near]
        if i % 2:  # an unseen goal: the zone graph's strengths, all seven known, for every node
            prior = model.relations[torch.from_numpy(np.maximum(cat[i], 0)), int(goal[i])].numpy()
            np.testing.assert_allclose(target[i, :N][present[i]], prior[present[i]])
            assert known[i, :N][present[i]].all() and not known[i, :N][~present[i]].any()
        else:  # a shown goal: each other node's relation to its largest detection; none for the goal's own nodes
            g = int(np.argmax(cat[i] == goal[i]))
            for k in np.flatnonzero(present[i] & (cat[i] != goal[i])):
                holds, ok = pair_relations(pts[i, g] - pts[i, k], v[k] == v[g], VIEW_HEADINGS[v[k]], 1.5)
                assert (known[i, k] == ok).all() and (target[i, k][ok] == holds[ok]).all()
            assert not known[i, :N][cat[i] == goal[i]].any()


def test_task_losses_name_the_relation_term(task, graph_tasks):
    rng = np.random.default_rng(0)
    stage = task.config.train.stages[0]
    for t in (task, graph_tasks("gcn")):
        terms, _ = t.losses(t.build_model(), stage, rng)
        assert t.loss_names(stage) == ["relation"] and float(terms["relation"]) == 0.0
    r = graph_tasks("rtnet")
    terms, _ = r.losses(r.build_model(), stage, rng)
    assert set(terms) == {"relation"} and torch.isfinite(terms["relation"]) and float(terms["relation"].detach()) > 0
    assert terms["relation"].requires_grad


def test_room_belief_bag_has_every_detected_category(graph_tasks):
    """The bag compared with the zone centroids marks every category detected in the panorama,
    category 0 too when padding follows the nodes."""
    t = graph_tasks("rtnet")
    model = t.build_model()
    seen = {}
    real = model.room_graph

    def spy(bag):
        seen["bag"] = bag.clone()
        return real(bag)

    model.room_graph = spy
    cat = torch.tensor([[0, 5, -1, -1], [3, 0, 2, -1], [-1, -1, -1, -1]])
    feat = torch.zeros(3, 4, NODE_FEATURES)
    feat[..., 6] = 1.0
    model.graph_features(cat, feat, torch.zeros(3, 2, 4), torch.tensor([1, 1, 1]))
    expected = torch.zeros(3, len(t.vocabulary))
    expected[0, [0, 5]] = 1
    expected[1, [0, 2, 3]] = 1
    assert torch.equal(seen["bag"], expected)


# ----- RTNet's reward ------------------------------------------------------------------------------
def test_rtnet_reward_pays_the_goal_box_only_when_it_beats_the_episode_best(graph_tasks):
    t = graph_tasks("rtnet")
    assert t.reward_names() == ["success", "largest_goal_box", "idle"]
    ep = next(e for e in t.splits["train"] if t.goal_shares(np.array([e.start]), t.episode_arrays([e])[1]).max() == 0)
    starts, goals, heads = t.episode_arrays([ep])
    s = t.world.scan_index(ep.scan)
    vps = np.arange(int(t.world.offsets[s]), int(t.world.offsets[s] + t.world.sizes[s]))
    box = t.goal_shares(vps, np.full(len(vps), goals[0])).max(1)
    seen = np.flatnonzero(box > 0)
    seen = seen[np.argsort(box[seen])]
    small, large = int(vps[seen[0]]), int(vps[seen[-1]])
    b_small, b_large = float(box[seen[0]]), float(box[seen[-1]])
    assert 0 < b_small < b_large
    live = t.episode_state(1)
    t.begin_episodes(live, np.arange(1), starts, goals, heads)
    assert live["best_box"][0] == 0

    def step(vp: int):
        r, terms = t.step_rewards(live, starts, np.array([vp]), np.array([False]))
        return r[0], terms["largest_goal_box"][0], terms["idle"][0]

    assert step(int(starts[0])) == pytest.approx((-0.01, 0.0, 1.0))  # nothing seen: idle
    assert step(small) == pytest.approx((b_small, b_small, 0.0))  # a first box: paid
    assert step(small) == pytest.approx((-0.01, 0.0, 1.0))  # the same box again: idle
    assert step(large) == pytest.approx((b_large, b_large, 0.0))  # larger than the best so far: paid
    assert step(small) == pytest.approx((-0.01, 0.0, 1.0))  # smaller than the best: idle
    assert live["best_box"][0] == pytest.approx(b_large)
    # a successful STOP is never idle and pays 5
    succ = t.nearest_success(starts, goals)
    live = t.episode_state(1)
    t.begin_episodes(live, np.arange(1), succ, goals, heads)
    r, terms = t.step_rewards(live, succ, succ, np.array([True]))
    assert (terms["success"][0], terms["largest_goal_box"][0], terms["idle"][0]) == (1.0, 0.0, 0.0) and r[0] == pytest.approx(5.0)


# ----- the command line and checkpoints ------------------------------------------------------------
def test_cli_builds_an_hzg_trains_rtnet_and_the_checkpoint_carries_it(tmp_path, capsys):
    """``langnav data hzg`` then a tiny mixed PPO + relation run; best.pt evaluates after the HZG
    file is gone (it travels in the checkpoint)."""
    out = tmp_path / "hzg" / "hzg.json"
    code = main(["data", "hzg", "--out", str(out), "--k", "2", "--walks", "4", "--steps", "10", "--room", "office", *sets(*OBJECTNAV)])
    assert code == 0, capsys.readouterr().err
    assert out.with_suffix(".png").stat().st_size > 0
    graph = load_hzg(out)
    assert graph["settings"]["k"] == 2 and graph["settings"]["walks_per_house"] == 4 and all(len(z) == 2 for z in graph["zones"].values())
    mine = tmp_path / "mine.json"
    shutil.copy(out, mine)
    run = tmp_path / "run"
    stage = "train.stages=[{name: ppo, loop: mixed, iterations: 1, loss_weights: {relation: 0.1}, ppo: {num_envs: 4, rollout_steps: 8, epochs: 1, minibatches: 1}}]"
    code = main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV), *sets(*GRAPH), "--set", stage, "--set", "train.batch_size=4",
                 "--set", "model.graph=rtnet", "--set", f"model.hzg={mine}", "--reward", "rtnet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    import csv

    row = next(csv.DictReader((run / "log.csv").open()))
    assert math.isfinite(float(row["relation_loss"])) and float(row["relation_loss"]) > 0
    assert "reward/largest_goal_box" in row and "reward/idle" in row
    mine.unlink()
    task2, model = ObjectNavTask.from_checkpoint(run / "checkpoints" / "best.pt")
    assert isinstance(model, SceneGraphPolicy) and not model.training
    assert task2.scene_graph() == graph and "best.pt" in task2._hzg_source
    arrays = graph_arrays(graph, task2.vocabulary, task2.room_types, source="hzg")
    assert np.array_equal(model.adjacency.numpy(), arrays.adjacency) and np.array_equal(model.zones.numpy(), arrays.zones)
    capsys.readouterr()
    metrics = tmp_path / "m.json"
    code = main(["eval", "objectnav", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_seen", "--metrics", str(metrics)])
    assert code == 0, capsys.readouterr().err
    assert json.loads(metrics.read_text())["val_seen"]["n"] == 20
    # learned exploration: the trained agent's greedy episodes are the log, in its own houses
    learned = tmp_path / "learned.json"
    code = main(["data", "hzg", "--out", str(learned), "--k", "1", "--walks", "3", "--agent", str(run / "checkpoints" / "best.pt")])
    assert code == 0, capsys.readouterr().err
    g2 = load_hzg(learned)
    assert g2["exploration"] == "agent episodes" and g2["houses"] == graph["houses"] and g2["categories"] == graph["categories"]
    assert 3 * len(g2["houses"]) <= g2["poses"] <= 3 * len(g2["houses"]) * 41 and g2["observations"] == 12 * g2["poses"]
    assert main(["data", "hzg", "--out", str(tmp_path / "x.json"), "--agent", str(run / "checkpoints" / "best.pt"), "--set", "task.detector=gt"]) == 2
    assert "give either --agent or --preset" in capsys.readouterr().err


def test_trajectory_poses_are_the_episodes_viewpoints_and_headings(task):
    from langnav.env import STOP, BatchNavEnv, EnvConfig

    env = BatchNavEnv(task.world, None, EnvConfig(action_space="panoramic", max_steps=5, panorama=False))
    starts = np.array([e.start for e in task.splits["train"][:3]])
    obs = env.reset(starts, np.zeros(3))
    heads = [env.heading.copy()]
    for _ in range(3):
        mask = obs["action_mask"].copy()
        mask[:, STOP] = False
        obs, _, _ = env.step(np.where(mask.any(1), mask.argmax(1), STOP))
        heads.append(env.heading.copy())
    poses = env.trajectory_poses()
    for b, (vps, hs) in enumerate(poses):
        assert np.array_equal(vps, env.trajectory_indices()[b]) and vps[0] == starts[b] and len(hs) == len(vps)
        assert hs[-1] == pytest.approx(heads[-1][b])


def test_checkpoint_extra_carries_the_hzg_and_check_checkpoint_takes_it(graph_tasks, task, tmp_path):
    """A gcn checkpoint written the way the trainer writes one, its config naming an HZG file that
    does not exist: from_checkpoint builds the same model from the HZG the checkpoint carries."""
    from langnav.checkpoints import save_checkpoint
    from langnav.config import to_dict

    assert "hzg" not in task.checkpoint_extra()
    src = graph_tasks("gcn")
    extra = src.checkpoint_extra()
    assert extra["hzg"] == src.scene_graph() and extra["categories"] == list(src.categories) and extra["inputs"] == "goalseg"
    model = src.build_model()
    config = to_dict(src.config)
    gone = tmp_path / "gone.json"
    config["model"]["hzg"] = str(gone)
    ckpt = tmp_path / "gcn.pt"
    save_checkpoint(ckpt, {"task": "objectnav", "model": model.state_dict(), "optim": {}, "state": {}, "config": config, "extra": extra})
    assert not gone.exists()
    again, loaded = ObjectNavTask.from_checkpoint(ckpt)
    assert again.config.model.hzg == str(gone) and loaded.kind == "gcn"
    state = loaded.state_dict()
    assert set(state) == set(model.state_dict())
    for k, v in model.state_dict().items():
        assert torch.equal(v, state[k]), k


def test_zone_guidance_says_which_way_the_goals_zone_lies():
    """The zone relations as the reference uses them: a sector showing a sofa lies in the sofa
    zone, and the zone in front of the sofa zone holds the TV and the remote, so a remote is ahead
    of that candidate; a sector showing the TV is in the remote's own zone; an empty one says nothing."""
    from langnav.models.scene_graph import ZONE_GUIDANCE, ObjectNavModelConfig, SceneGraphPolicy
    from langnav.tasks.objectnav.scene_graph.hzg import ZONE_RELATIONS

    V = 3  # sofa, tv, remote
    zones = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.8]], np.float32)
    rel = np.zeros((len(ZONE_RELATIONS), 2, 2), np.float32)
    rel[ZONE_RELATIONS.index("front"), 0, 1] = 1.0
    model = SceneGraphPolicy(ObjectNavModelConfig(graph="gcn", hidden=8, graph_dim=8), 4, 3, adjacency=np.zeros((2, V, V), np.float32), relations=np.zeros((V, V, 7), np.float32),
                             zones=zones, zone_room=np.zeros(2, np.int64), glove=np.random.default_rng(0).normal(size=(V, 50)).astype(np.float32), zone_relations=rel)
    with torch.no_grad():
        model.zone_temperature.fill_(math.log(0.05))
        onehot = torch.eye(V)[torch.tensor([[0, 1]])]  # nodes: a sofa, a tv
        inside = torch.tensor([[[True, False], [False, True], [False, False]]])  # candidates: the sofa's sector, the tv's, an empty one
        guide = model.zone_guidance(inside, onehot, torch.tensor([2]))[0]
    at = {name: i for i, name in enumerate(ZONE_GUIDANCE)}
    assert guide.shape == (3, len(ZONE_GUIDANCE))
    assert guide[0, at["here"]] < 0.01 and guide[0, at["front"]] == pytest.approx(0.8, abs=0.01)
    assert guide[1, at["here"]] == pytest.approx(0.8, abs=0.01) and guide[1, at["front"]] < 0.01
    assert (guide[2] == 0).all()
    assert not model.zone_relations.numel() or "zone_relations" not in model.state_dict()  # rebuilt from the HZG, not saved


def test_graph_arrays_read_the_zone_relations(hzg, task):
    from langnav.tasks.objectnav.scene_graph.hzg import ZONE_RELATIONS, graph_arrays

    arrays = graph_arrays(hzg, task.vocabulary, task.room_types)
    Z = arrays.zones.shape[0]
    assert arrays.zone_relations.shape == (len(ZONE_RELATIONS), Z, Z) and arrays.zone_relations.max() == pytest.approx(1.0)
    order = [(name, k) for name in task.room_types for k in range(len(hzg["zones"].get(name, [])))]
    for ra, za, rb, zb, name, v in hzg["zone_edges"][:50]:
        assert arrays.zone_relations[ZONE_RELATIONS.index(name), order.index((ra, za)), order.index((rb, zb))] == pytest.approx(v)
    assert graph_arrays(hzg, task.vocabulary, task.room_types, source="cooccurrence").zone_relations.size == 0


def test_a_scene_graph_run_saved_before_the_zone_guidance_loads_without_it():
    from langnav.config_moves import upgrade_config
    from langnav.tasks.objectnav.search.config import ObjectNavConfig

    assert upgrade_config({"model": {"graph": "rtnet"}}, ObjectNavConfig.moved_keys)["model"]["zone_relations"] is False
    assert ObjectNavConfig().model.zone_relations is True
