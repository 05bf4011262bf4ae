"""The scene-graph HZG on bad input: an HZG of another house set or category list, more zones than
observations, a scene-graph policy without an HZG, files that are not HZGs, impossible layer
settings, THDA with a scene graph and bad ``langnav data hzg`` flags each give one clear error
naming the culprit; legitimate edge cases give a correct result."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch

from langnav.config import ConfigError
from langnav.errors import DataError, LangnavError
from langnav.tasks.objectnav.scene_graph.hzg import HZGConfig, build_hzg, check_hzg, graph_arrays, load_hzg, save_hzg
from langnav.tasks.objectnav.search.task import ObjectNavTask
from tests.helpers.tiny import OBJECTNAV, objectnav_config, objectnav_task, sets

from .conftest import assert_clear_error, run_cli

FAULT = "scene-graph HZG"
GRAPH = ["model.graph_dim=16", "model.layers=1-1-4"]
SETS = sets(*OBJECTNAV)
OTHER_HOUSES = ["p9999h00000", "p9999h00001"]


def _graph_task(hzg: str = "", *extra: str, graph: str = "rtnet") -> ObjectNavTask:
    t = ObjectNavTask(objectnav_config(*GRAPH, f"model.graph={graph}", f"model.hzg={hzg}", *extra))
    t.setup(None)
    return t


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task()


@pytest.fixture(scope="module")
def hzg(task):
    return build_hzg(task, HZGConfig(k=2, walks_per_house=4, walk_steps=10))


def _write(tmp_path, graph, name="hzg.json"):
    path = tmp_path / name
    save_hzg(graph, path)
    return path


# ----- another house set or category list ----------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
def test_hzg_of_another_house_set_names_both_sets(task, hzg, tmp_path, capsys):
    path = _write(tmp_path, dict(hzg, houses=OTHER_HOUSES))
    ours = ", ".join(task.data.split_houses["train"])
    with pytest.raises(LangnavError, match=rf"{re.escape(str(path))}: the HZG was built from houses {', '.join(OTHER_HOUSES)} but this task trains in {re.escape(ours)}: another house set"):
        _graph_task(str(path)).build_model()
    # the same through the CLI: one line, nothing written
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "objectnav", "--out", run, *SETS, "--set", "model.graph=gcn", "--set", f"model.hzg={path}"], capsys)
    assert_clear_error(code, err, str(path), OTHER_HOUSES[0], ours, "langnav data hzg")
    assert not (run / "checkpoints").exists()


@pytest.mark.fault(FAULT, expect="error")
def test_hzg_missing_a_category_names_both_counts_and_the_category(task, hzg, tmp_path):
    cats = list(hzg["categories"])
    gone = cats[-1]  # a consistent HZG of a house set without the last category
    zones = {r: [dict(z, centroid=z["centroid"][:-1]) for z in zs] for r, zs in hzg["zones"].items()}
    keep = lambda edges: [e for e in edges if gone not in e[:2]]  # noqa: E731
    path = _write(tmp_path, dict(hzg, categories=cats[:-1], zones=zones, object_edges=keep(hzg["object_edges"]), cooccurrence=keep(hzg["cooccurrence"]),
                                 adjacency={r: keep(e) for r, e in hzg["adjacency"].items()}))
    n = len(cats)
    with pytest.raises(LangnavError, match=rf"{re.escape(str(path))}: the HZG was built for {n - 1} categories and this task has {n} \(differing: {re.escape(cats[-1])}\)"):
        _graph_task(str(path), graph="gcn").build_model()


@pytest.mark.fault(FAULT, expect="error")
def test_hzg_with_a_renamed_or_reordered_category(task, hzg):
    cats = list(task.categories)
    renamed = [*cats[:-1], "dragon"]
    differing = ", ".join(sorted([cats[-1], "dragon"]))
    with pytest.raises(LangnavError, match=rf"hzg.json: the HZG was built for {len(cats)} categories and this task has {len(cats)} \(differing: {re.escape(differing)}\); rebuild it with `langnav data hzg`"):
        check_hzg(dict(hzg, categories=renamed), cats, list(hzg["houses"]), "hzg.json")
    swapped = [cats[1], cats[0], *cats[2:]]
    with pytest.raises(LangnavError, match=r"hzg.json: .*\(same names in another order\)"):
        check_hzg(dict(hzg, categories=swapped), cats, list(hzg["houses"]), "hzg.json")


@pytest.mark.fault(FAULT, expect="error")
def test_checkpoint_carrying_an_hzg_of_another_house_set(hzg, tmp_path):
    """The HZG a checkpoint carries is checked too, and the error names the checkpoint."""
    from langnav.checkpoints import save_checkpoint
    from langnav.config import to_dict

    path = _write(tmp_path, hzg)
    t = _graph_task(str(path), graph="gcn")
    extra = t.checkpoint_extra()
    extra["hzg"] = dict(extra["hzg"], houses=OTHER_HOUSES)
    ckpt = tmp_path / "gcn.pt"
    save_checkpoint(ckpt, {"task": "objectnav", "model": t.build_model().state_dict(), "optim": {}, "state": {}, "config": to_dict(t.config), "extra": extra})
    with pytest.raises(LangnavError, match=rf"{re.escape(str(ckpt))} \(its HZG\): the HZG was built from houses {OTHER_HOUSES[0]}"):
        ObjectNavTask.from_checkpoint(ckpt)


# ----- building ------------------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
def test_more_zones_than_observations_names_the_room_type(task):
    with pytest.raises(LangnavError, match=r"k=500 zones per room type, but room type '[a-z ]+' has only \d+ distinct observations .* lower --k"):
        build_hzg(task, HZGConfig(k=500, walks_per_house=2, walk_steps=5))
    r = int(np.bincount(task.viewpoint_room[task.viewpoint_room >= 0]).argmax())
    vp = np.flatnonzero(task.viewpoint_room == r)
    vp = vp[np.isin(task.world.scan_of[vp], [task.world.scan_index(h) for h in task.data.split_houses["train"]])][:2]
    with pytest.raises(LangnavError, match=rf"room type {task.room_types[r]!r} has only \d+ distinct observations \(24 in all\)"):
        build_hzg(task, HZGConfig(k=25), (vp[:, None], np.zeros((2, 1))))


@pytest.mark.fault(FAULT, expect="error")
def test_cli_more_zones_than_observations(tmp_path, capsys):
    out = tmp_path / "hzg.json"
    code, _, err = run_cli(["data", "hzg", "--out", out, "--k", "500", "--walks", "2", "--steps", "5", *SETS], capsys)
    assert_clear_error(code, err, "k=500", "room type", "lower --k")
    assert not out.exists() and not out.with_suffix(".png").exists()


@pytest.mark.fault(FAULT, expect="error")
def test_cli_picture_of_an_unobserved_room_type(tmp_path, capsys):
    out = tmp_path / "hzg.json"
    code, _, err = run_cli(["data", "hzg", "--out", out, "--k", "1", "--walks", "2", "--steps", "5", "--room", "throne room", *SETS], capsys)
    assert_clear_error(code, err, "--room 'throne room'", "observed:")
    assert not out.exists()


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("flag", "value"), [("--k", "0"), ("--walks", "0"), ("--steps", "-3"), ("--min-count", "x"), ("--seed", "-1")])
def test_cli_out_of_range_flag_is_a_usage_error(flag, value, tmp_path, capsys):
    out = tmp_path / "hzg.json"
    code, _, err = run_cli(["data", "hzg", "--out", out, flag, value], capsys)
    assert code == 2
    assert_clear_error(code, err, f"argument {flag}", value)
    assert not out.exists()


@pytest.mark.fault(FAULT, expect="error")
def test_cli_without_out_is_a_usage_error(capsys):
    code, _, err = run_cli(["data", "hzg", "--k", "2"], capsys)
    assert code == 2 and "--out" in err


# ----- no HZG, or a file that is not one ------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
def test_scene_graph_policy_without_an_hzg_says_how_to_build_one(tmp_path, capsys):
    with pytest.raises(LangnavError, match=r"model.graph 'rtnet' needs an HZG: build one with `langnav data hzg --out hzg.json` and give --set model.hzg=hzg.json"):
        _graph_task().build_model()
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "objectnav", "--out", run, *SETS, "--set", "model.graph=gcn"], capsys)
    assert_clear_error(code, err, "model.graph 'gcn'", "langnav data hzg")
    assert not (run / "checkpoints").exists()


def _not_json(path):
    path.write_text("{not json")


def _binary(path):
    path.write_bytes(b"\xff\xfe\x00\x81garbage")


def _empty(path):
    path.write_text("")


def _a_list(path):
    path.write_text("[1, 2, 3]")


def _no_format(path):
    path.write_text(json.dumps({"categories": [], "houses": []}))


def _folder(path):
    path.mkdir()


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(
    ("make", "fault"),
    [
        (_not_json, "not an HZG JSON file"), (_binary, "not an HZG JSON file"), (_empty, "not an HZG JSON file"), (_folder, "not an HZG JSON file"),
        (_a_list, "not an HZG file"), (_no_format, "not an HZG file"), (None, "no such HZG file"),
    ],
)  # fmt: skip
def test_file_that_is_not_an_hzg_names_the_file(make, fault, tmp_path):
    path = tmp_path / "hzg.json"
    if make is not None:
        make(path)
    with pytest.raises(DataError, match=fault) as err:
        load_hzg(path)
    assert str(path) in str(err.value)


@pytest.mark.fault(FAULT, expect="error")
def test_hzg_lacking_keys_names_them(hzg, tmp_path):
    partial = {k: v for k, v in hzg.items() if k not in ("zones", "adjacency")}
    path = _write(tmp_path, partial)
    with pytest.raises(DataError, match=r"HZG file lacks zones, adjacency") as err:
        load_hzg(path)
    assert str(path) in str(err.value)


@pytest.mark.fault(FAULT, expect="error")
def test_not_an_hzg_through_the_cli(tmp_path, capsys):
    path = tmp_path / "hzg.json"
    path.write_text("{not json")
    code, _, err = run_cli(["train", "objectnav", "--out", tmp_path / "run", *SETS, "--set", "model.graph=rtnet", "--set", f"model.hzg={path}"], capsys)
    assert_clear_error(code, err, str(path), "not an HZG JSON file")


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("edit", ["unknown category", "unknown relation", "short edge"])
def test_hzg_with_malformed_edges_names_the_file(hzg, task, edit, tmp_path):
    bad = json.loads(json.dumps(hzg))
    cats = bad["categories"]
    if edit == "unknown category":
        bad["object_edges"].append(["dragon", cats[0], "near", 1.0])
    elif edit == "unknown relation":
        bad["object_edges"].append([cats[1], cats[0], "inside", 1.0])
    else:
        bad["cooccurrence"].append([cats[1]])
    path = _write(tmp_path, bad)
    with pytest.raises(DataError, match=str(path)):
        graph = load_hzg(path)
        for source in ("hzg", "cooccurrence"):
            graph_arrays(graph, task.vocabulary, task.room_types, source=source)


# ----- settings ------------------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("layers", ["1-x-4", "0-1-4", "1-1", "1-1-0", "six"])
def test_bad_layer_counts_name_the_key(layers):
    with pytest.raises(ConfigError, match=rf"'model.layers' must be 'E-D-H' with positive integers .*{layers!r}"):
        ObjectNavTask(objectnav_config(f"model.layers={layers}"))


@pytest.mark.fault(FAULT, expect="error")
def test_graph_width_not_divisible_by_heads_names_the_key():
    with pytest.raises(ConfigError, match=r"'model.graph_dim' must be divisible by the 3 heads of layers '1-1-3', got 16"):
        ObjectNavTask(objectnav_config("model.layers=1-1-3", "model.graph_dim=16"))


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("key", "value"), [("model.graph", "gat"), ("model.graph_source", "wordnet"), ("model.hzg_fraction", "0"), ("model.hzg_fraction", "1.5"), ("model.pair_nodes", "0"), ("model.graph_dropout", "1.5")])
def test_out_of_range_graph_setting_names_the_key(key, value):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        ObjectNavTask(objectnav_config(f"{key}={value}"))


@pytest.mark.fault(FAULT, expect="error")
def test_scene_graph_with_thda_is_refused_at_setup(hzg, tmp_path):
    path = _write(tmp_path, hzg)
    stage = "train.stages=[{name: thda, loop: on_policy, data: thda, iterations: 0, env_steps: 64, ppo: {num_envs: 4, rollout_steps: 8}}]"
    t = ObjectNavTask(objectnav_config(*GRAPH, "model.graph=rtnet", f"model.hzg={path}", stage, "thda.layouts_per_house=2", "thda.episodes=10"))
    with pytest.raises(LangnavError, match=r"model.graph 'rtnet' with THDA: inserted objects have no detection nodes; train the scene-graph policy without --thda"):
        t.setup(None)


# ----- legitimate edge cases ------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="result")
def test_as_many_zones_as_distinct_observations(task):
    """k equal to a room type's distinct observations: one zone per distinct bag, each of its count."""
    r = int(np.bincount(task.viewpoint_room[task.viewpoint_room >= 0]).argmax())
    train = [task.world.scan_index(h) for h in task.data.split_houses["train"]]
    vp = np.flatnonzero((task.viewpoint_room == r) & np.isin(task.world.scan_of, train))[:1]
    poses = (vp[:, None], np.zeros((1, 1)))
    nodes = task.nodes
    bags = {tuple(sorted({int(c) for c, v in zip(nodes.category[vp[0]], nodes.view[vp[0]]) if c >= 0 and v % 12 == s})) for s in range(12)}
    g = build_hzg(task, HZGConfig(k=len(bags)), poses)
    zones = g["zones"][task.room_types[r]]
    assert len(zones) == len(bags) and sum(z["count"] for z in zones) == 12
    assert {tuple(i for i, x in enumerate(z["centroid"]) if x > 0) for z in zones} == bags
    assert all(set(z["centroid"]) <= {0.0, 1.0} for z in zones)  # each zone is one bag exactly


@pytest.mark.fault(FAULT, expect="result")
def test_a_tiny_edge_fraction_and_the_cooccurrence_graph_still_act(hzg, tmp_path):
    path = _write(tmp_path, hzg)
    t = _graph_task(str(path), "model.hzg_fraction=0.01", "model.graph_source=cooccurrence")
    model = t.build_model().eval()
    assert model.zones.shape[0] == 0 and not model.relations.any()
    live = t._new_live(model, 3)
    starts, goals, heads = t.episode_arrays(t.splits["train"][:3])
    obs = live["env"].reset(starts, heads)
    t.begin_episodes(live, np.arange(3), starts, goals, heads)
    x = t.inputs(obs, live)
    with torch.no_grad():
        out = model(model.initial_state(3), model.initial_prev(3), **x)
    assert torch.isfinite(out.logits[x["action_mask"]]).all() and torch.isfinite(out.value).all()
    vp = obs["viewpoint"]
    target, known = (torch.from_numpy(a) for a in t.relation_targets(model, vp, x["goal_cat"].numpy()))
    loss = model.relation_loss(**{k: x[k] for k in ("node_cat", "node_feat", "node_cand", "goal_cat")}, relation_target=target, relation_known=known)
    assert torch.isfinite(loss)  # no relations: every soft label of an unseen goal is 0, still a finite loss


@pytest.mark.fault(FAULT, expect="result")
def test_room_types_never_observed_have_no_zones_and_zero_channels(task, hzg):
    arrays = graph_arrays(hzg, task.vocabulary, task.room_types, source="hzg")
    unseen = [r for r, name in enumerate(task.room_types) if name not in hzg["zones"]]
    assert unseen and not np.isin(arrays.zone_room, unseen).any()
    assert not arrays.adjacency[unseen].any()


# ----- numbers inside the file: finite, in range, pointing at what exists -----------------------------
def _first_zone(graph) -> tuple[str, dict]:
    room = next(r for r, zs in graph["zones"].items() if zs)
    return room, graph["zones"][room][0]


def _nan_centroid(g):
    _first_zone(g)[1]["centroid"][0] = float("nan")


def _inf_centroid(g):
    _first_zone(g)[1]["centroid"][1] = float("inf")


def _centroid_above_one(g):
    _first_zone(g)[1]["centroid"][0] = 1.5


def _centroid_text(g):
    _first_zone(g)[1]["centroid"][0] = "0.5"


def _negative_count(g):
    _first_zone(g)[1]["count"] = -3


def _zone_edge_index_out_of_range(g):
    room = _first_zone(g)[0]
    g["zone_edges"].append([room, 0, room, len(g["zones"][room]), "near", 0.5])


def _zone_edge_negative_index(g):
    room = _first_zone(g)[0]
    g["zone_edges"].append([room, -1, room, 0, "near", 0.5])


def _zone_edge_unknown_room(g):
    room = _first_zone(g)[0]
    g["zone_edges"].append(["dungeon", 0, room, 0, "near", 0.5])


def _zone_edge_bad_relation(g):
    room = _first_zone(g)[0]
    g["zone_edges"].append([room, 0, room, 0, "above", 0.5])


def _zone_edge_nan_weight(g):
    room = _first_zone(g)[0]
    g["zone_edges"].append([room, 0, room, 0, "near", float("nan")])


def _zone_edge_short(g):
    g["zone_edges"].append([1, 2])


def _object_edge_nan_weight(g):
    cats = g["categories"]
    g["object_edges"].append([cats[0], cats[1], "near", float("nan")])


def _adjacency_weight_above_one(g):
    room = next(iter(g["adjacency"]))
    cats = g["categories"]
    g["adjacency"][room].append([cats[0], cats[1], 2.0])


def _cooccurrence_negative(g):
    cats = g["categories"]
    g["cooccurrence"].append([cats[0], cats[1], -0.5])


def _edge_category_a_list(g):
    cats = g["categories"]
    g["cooccurrence"].append([[cats[0]], cats[1], 0.5])


def _duplicate_category(g):
    g["categories"][1] = g["categories"][0]


def _house_a_number(g):
    g["houses"][0] = 7


NUMERIC_FAULTS = {
    "NaN centroid": (_nan_centroid, "centroid value nan"),
    "infinite centroid": (_inf_centroid, "centroid value inf"),
    "centroid above 1": (_centroid_above_one, "centroid value 1.5"),
    "centroid as text": (_centroid_text, "centroid value '0.5'"),
    "negative zone count": (_negative_count, "count -3"),
    "zone index out of range": (_zone_edge_index_out_of_range, "zone_edges edge"),
    "negative zone index": (_zone_edge_negative_index, "zone -1"),
    "zone edge of an unknown room": (_zone_edge_unknown_room, "'dungeon'"),
    "zone edge relation 'above'": (_zone_edge_bad_relation, "relation 'above'"),
    "NaN zone-edge weight": (_zone_edge_nan_weight, "weight nan"),
    "short zone edge": (_zone_edge_short, "zone_edges edge"),
    "NaN object-edge weight": (_object_edge_nan_weight, "weight nan"),
    "adjacency weight above 1": (_adjacency_weight_above_one, "weight 2.0"),
    "negative co-occurrence": (_cooccurrence_negative, "weight -0.5"),
    "edge category a list": (_edge_category_a_list, "not in 'categories'"),
    "category named twice": (_duplicate_category, "twice"),
    "house a number": (_house_a_number, "'houses'"),
}


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("fault", list(NUMERIC_FAULTS))
def test_hzg_number_out_of_range_names_file_record_and_fault(fault, hzg, tmp_path):
    """JSON reads NaN and Infinity; a zone graph holding one (or a weight outside [0, 1], an index
    past the zones) used to pass the loader and break training."""
    edit, culprit = NUMERIC_FAULTS[fault]
    bad = json.loads(json.dumps(hzg))
    edit(bad)
    path = _write(tmp_path, bad)
    with pytest.raises(DataError, match=re.escape(culprit)) as err:
        load_hzg(path)
    assert str(err.value).startswith(f"{path}: not a valid HZG: ")


@pytest.mark.fault(FAULT, expect="error")
def test_nan_centroid_through_the_cli(hzg, tmp_path, capsys):
    bad = json.loads(json.dumps(hzg))
    _nan_centroid(bad)
    path = _write(tmp_path, bad)
    code, _, err = run_cli(["train", "objectnav", "--out", tmp_path / "run", *SETS, "--set", "model.graph=rtnet", "--set", f"model.hzg={path}"], capsys)
    assert_clear_error(code, err, str(path), "centroid value nan")
    assert not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.fault(FAULT, expect="error")
def test_checkpoint_carrying_a_nan_hzg_names_the_checkpoint(task, hzg):
    """The HZG a scene-graph checkpoint carries is validated as a file's is."""
    bad = json.loads(json.dumps(hzg))
    _nan_centroid(bad)
    with pytest.raises(DataError, match=r"gcn\.pt \(its HZG\): not a valid HZG: zone 0 of .* centroid value nan"):
        task.check_checkpoint({"categories": list(task.categories), "hzg": bad}, "gcn.pt")
    with pytest.raises(DataError, match=r"gcn\.pt \(its HZG\): not an HZG file"):
        task.check_checkpoint({"categories": list(task.categories), "hzg": "hzg.json"}, "gcn.pt")


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("how", ["deeply nested", "unreadable", "BOM then JSON"])
def test_hzg_file_that_cannot_be_read_names_the_file(how, hzg, tmp_path, monkeypatch):
    from pathlib import Path

    path = tmp_path / "hzg.json"
    if how == "deeply nested":
        path.write_text("[" * 100_000)  # json.loads: RecursionError
        fault = "nested too deeply"
    elif how == "unreadable":
        save_hzg(hzg, path)
        real = Path.read_text

        def denied(self, *a, **k):
            if self == path:
                raise PermissionError(13, "Permission denied", str(self))
            return real(self, *a, **k)

        monkeypatch.setattr(Path, "read_text", denied)
        fault = "Permission denied"
    else:
        path.write_bytes(b"\xef\xbb\xbf" + json.dumps(hzg).encode())
        fault = "not an HZG JSON file"
    with pytest.raises(DataError, match=fault) as err:
        load_hzg(path)
    assert str(path) in str(err.value)


@pytest.mark.fault(FAULT, expect="result")
def test_built_hzg_passes_its_own_checks(hzg, tmp_path):
    """What `langnav data hzg` writes is valid under every new check (no legitimate graph refused)."""
    path = _write(tmp_path, hzg)
    assert load_hzg(path) == json.loads(json.dumps(hzg))
    assert hzg["zone_edges"], "the fixture HZG has zone edges to check"
