"""What built an HZG: the file does not depend on the order of the exploration log (nor on the
thread count), it records its settings, the world and detector it was built for and the code that
built it, and a policy given a file built otherwise stops with a message naming both sides;
``langnav data hzg --reuse`` keeps a file only when all of it matches."""

from __future__ import annotations

import json

import numpy as np
import pytest

import langnav.provenance
from langnav.errors import LangnavError
from langnav.tasks.objectnav.scene_graph import hzg as hzg_module
from langnav.tasks.objectnav.scene_graph.hzg import HZG_CODE, HZGConfig, build_hzg, check_hzg, save_hzg, stale
from langnav.tasks.objectnav.search.task import ObjectNavTask
from tests.helpers.tiny import OBJECTNAV, objectnav_config, objectnav_task, sets

from .conftest import assert_clear_error, run_cli

FAULT = "scene-graph HZG"
TINY = HZGConfig(k=2, walks_per_house=4, walk_steps=10)
CLI_TINY = ["--k", "2", "--walks", "4", "--steps", "10", *sets(*OBJECTNAV)]


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task()


@pytest.fixture(scope="module")
def hzg(task):
    return build_hzg(task, TINY)


def _consumer(path, *extra: str) -> ObjectNavTask:
    t = ObjectNavTask(objectnav_config("model.graph_dim=16", "model.layers=1-1-4", "model.graph=rtnet", f"model.hzg={path}", *extra))
    t.setup(None)
    return t


@pytest.mark.fault(FAULT, expect="result")
def test_the_graph_is_a_function_of_the_set_of_walks(task, hzg):
    """Walks in another order (and, inside k-means, observation rows in another order) give the
    same file, byte for byte; the zones are numbered largest first."""
    from langnav.tasks.objectnav.scene_graph.hzg import random_walk_poses

    rng = np.random.default_rng(5)
    starts = rng.choice(len(task.world.positions), 12)
    vps, heads = random_walk_poses(task.world, starts, 8, rng)
    walks = [(vps[:, b], heads[:, b]) for b in range(vps.shape[1])]
    a = build_hzg(task, TINY, walks=walks)
    b = build_hzg(task, TINY, walks=[walks[i] for i in rng.permutation(len(walks))])
    assert json.dumps(a) == json.dumps(b)
    assert json.dumps(build_hzg(task, TINY, walks=walks, shuffle=True)) == json.dumps(a)
    for zones in a["zones"].values():
        counts = [z["count"] for z in zones]
        assert counts == sorted(counts, reverse=True)
    # zone centroids are exact means: never a negative zero or a value outside [0, 1]
    values = np.array([x for zones in a["zones"].values() for z in zones for x in z["centroid"]])
    assert values.min() >= 0 and values.max() <= 1 and not np.signbit(values).any()


@pytest.mark.fault(FAULT, expect="result")
def test_zones_do_not_depend_on_row_order():
    """The clustering itself: rows permuted give the same labels (up to nothing: numbered by size)."""
    rng = np.random.default_rng(0)
    X = (rng.random((400, 9)) < rng.random(9)).astype(np.float32)
    labels, centroids = hzg_module._zones(X, 4, 0)
    perm = rng.permutation(len(X))
    labels2, centroids2 = hzg_module._zones(X[perm], 4, 0)
    assert np.array_equal(labels2, labels[perm]) and np.array_equal(centroids2, centroids)
    assert np.allclose(centroids[labels[0]], X[labels == labels[0]].mean(0))


@pytest.mark.fault(FAULT, expect="result")
def test_the_file_records_what_built_it(task, hzg):
    assert hzg["version"] == 2
    assert hzg["code"] == langnav.provenance.code_digest(*HZG_CODE)
    assert hzg["built_for"]["world"]["houses"] == 6 and hzg["built_for"]["world"]["seed"] == 3
    assert hzg["built_for"]["detector"] == task.config.task.detector
    assert hzg["settings"]["k"] == 2
    assert stale(hzg, task.config) is None


@pytest.mark.fault(FAULT, expect="error")
def test_a_policy_refuses_an_hzg_built_for_another_detector(hzg, tmp_path):
    path = tmp_path / "hzg.json"
    save_hzg(hzg, path)
    with pytest.raises(LangnavError, match=r"hzg.json: it was built for other settings \(detector: 'noisy' there, 'gt' here\); rebuild it with `langnav data hzg"):
        _consumer(path, "task.detector=gt").build_model()


@pytest.mark.fault(FAULT, expect="error")
def test_a_policy_refuses_an_hzg_built_for_other_world_settings(hzg, tmp_path):
    other = json.loads(json.dumps(hzg))
    other["built_for"]["world"]["unseen_fraction"] = 0.5
    path = tmp_path / "hzg.json"
    save_hzg(other, path)
    with pytest.raises(LangnavError, match=r"other settings \(world.unseen_fraction: 0.5 there, [0-9.]+ here\)"):
        _consumer(path).build_model()


@pytest.mark.fault(FAULT, expect="error")
def test_a_policy_refuses_an_hzg_built_by_other_code(hzg, tmp_path, monkeypatch):
    path = tmp_path / "hzg.json"
    save_hzg(hzg, path)
    _consumer(path).build_model()  # today's code: accepted
    monkeypatch.setattr(hzg_module, "code_digest", lambda *modules: "0123456789abcdef0123")
    with pytest.raises(LangnavError, match=rf"built by other code \(code digest {hzg['code']}; today's code is 0123456789abcdef0123\); rebuild it"):
        _consumer(path).build_model()


@pytest.mark.fault(FAULT, expect="error")
def test_a_policy_refuses_a_version_1_hzg_file_through_the_cli(hzg, tmp_path, capsys):
    old = {k: v for k, v in hzg.items() if k not in ("built_for", "code")}
    old["version"] = 1
    path = tmp_path / "hzg.json"
    save_hzg(old, path)
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "objectnav", "--out", run, *sets(*OBJECTNAV), "--set", "model.graph=gcn", "--set", f"model.hzg={path}"], capsys)
    assert_clear_error(code, err, str(path), "format version 1", "order of the exploration log", "langnav data hzg")
    assert not (run / "checkpoints").exists()


@pytest.mark.fault(FAULT, expect="result")
def test_a_checkpoints_own_copy_is_not_rejudged(task, hzg):
    """A checkpoint's HZG is what its model was trained with: only the houses and categories are checked."""
    old = {k: v for k, v in hzg.items() if k not in ("built_for", "code")}
    check_hzg(old, list(task.categories), list(task.data.split_houses["train"]), "ckpt (its HZG)", task.room_types)
    with pytest.raises(LangnavError, match="format version 1"):
        check_hzg(old, list(task.categories), list(task.data.split_houses["train"]), "hzg.json", task.room_types, config=task.config)


@pytest.mark.fault(FAULT, expect="result")
def test_cli_twice_once_shuffled_writes_identical_files_and_reuse_keeps_only_a_match(tmp_path, capsys, monkeypatch):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run_cli(["data", "hzg", "--out", a, *CLI_TINY], capsys)[0] == 0
    assert run_cli(["data", "hzg", "--out", b, "--shuffle-log", *CLI_TINY], capsys)[0] == 0
    assert a.read_bytes() == b.read_bytes()
    code, out, _ = run_cli(["data", "hzg", "--out", a, "--reuse", *CLI_TINY], capsys)
    assert code == 0 and "kept" in out
    code, out, _ = run_cli(["data", "hzg", "--out", a, "--reuse", *CLI_TINY[:1], "3", *CLI_TINY[2:]], capsys)
    assert code == 0 and "building" in out and "other settings" in out
    assert json.loads(a.read_text())["settings"]["k"] == 3
    monkeypatch.setattr(hzg_module, "code_digest", lambda *modules: "0123456789abcdef0123")
    code, out, _ = run_cli(["data", "hzg", "--out", b, "--reuse", *CLI_TINY], capsys)
    assert code == 0 and "built by other code" in out and json.loads(b.read_text())["code"] == "0123456789abcdef0123"


@pytest.mark.fault(FAULT, expect="error")
def test_cli_reuse_with_an_agent_is_refused(tmp_path, capsys):
    code, _, err = run_cli(["data", "hzg", "--out", tmp_path / "h.json", "--reuse", "--agent", tmp_path / "best.pt"], capsys)
    assert_clear_error(code, err, "--reuse", "--agent")


@pytest.mark.fault(FAULT, expect="result")
def test_relation_transfer_measures_whether_training_relations_hold_in_unseen_houses(task):
    """RTNet's precondition: per frequent ordered pair, does the dominant left / right (above /
    below) relation of the training houses hold in the unseen ones; seeded, so the same twice."""
    from langnav.tasks.objectnav.scene_graph.hzg import relation_transfer

    a = relation_transfer(task, TINY, split="test", min_count=2)
    assert a == relation_transfer(task, TINY, split="test", min_count=2)
    for axis in ("left_right", "above_below"):
        assert a[f"{axis}_pairs"] > 0 and 0.0 <= a[f"{axis}_agreement"] <= 1.0
    # heights are fixed per category, so above / below transfers at least as well as left / right
    assert a["above_below_agreement"] >= a["left_right_agreement"] - 0.05
    none = relation_transfer(task, TINY, split="test", min_count=10**6)
    assert none["left_right_pairs"] == 0 and np.isnan(none["left_right_agreement"])
