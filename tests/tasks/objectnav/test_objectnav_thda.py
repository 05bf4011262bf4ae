"""THDA: inserted-object layouts, their goal tables and episodes; the detector's distances; the
task's mixed goal slots, the ``thda`` training data and ``--thda``'s stages."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from langnav.errors import LangnavError
from langnav.tasks.objectnav.search.detector import DetectorConfig, detected_distances, true_detections, true_distances
from langnav.tasks.objectnav.search.task import ObjectNavTask, thda_stages
from langnav.tasks.objectnav.search.thda import INSERTED_CATEGORIES, THDAConfig, extended_priors, insert_layout
from langnav.tasks.stages import StageConfig
from langnav.world.houses.perception import view_boxes
from langnav.world.houses.priors import load_priors
from tests.helpers.tiny import OBJECTNAV, objectnav_task

THDA = ("thda.layouts_per_house=4", "thda.episodes=50")
THDA_STAGES = "train.stages=[{name: thda, loop: on_policy, data: thda, iterations: 0, env_steps: 64, ppo: {num_envs: 4, rollout_steps: 8}}, {name: ppo, loop: on_policy, iterations: 0, env_steps: 64, ppo: {num_envs: 4, rollout_steps: 8}}]"


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task(*THDA, THDA_STAGES)


def _house(task: ObjectNavTask, name: str):
    return {h.name: h for h in task.build_houses().houses}[name]


def test_a_layout_inserts_new_categories_beside_free_viewpoints(task):
    house = _house(task, task.data.split_houses["train"][0])
    cfg = THDAConfig()
    pos = house.scan.positions
    free = np.flatnonzero(np.asarray(house.vp_kind) == "room")
    counts = []
    for seed in range(20):
        objs = insert_layout(house, cfg, np.random.default_rng(seed))
        cats = [o.category for o in objs]
        assert set(cats) <= set(INSERTED_CATEGORIES) and not set(cats) & set(load_priors(task.config.world.priors).categories)
        kinds = {c: cats.count(c) for c in cats}
        assert 1 <= len(kinds) <= cfg.max_categories and max(kinds.values()) <= cfg.max_copies
        d = np.hypot(pos[free, 0][None] - np.array([o.x for o in objs])[:, None], pos[free, 1][None] - np.array([o.y for o in objs])[:, None])
        assert (d.min(1) <= cfg.offset_m + 1e-6).all()  # each stands by a free viewpoint
        counts.append(len(kinds))
    assert len(set(counts)) > 2  # the number of categories varies
    again = insert_layout(house, cfg, np.random.default_rng(3))
    assert again == insert_layout(house, cfg, np.random.default_rng(3))


def test_inserted_goal_tables_are_those_of_the_inserted_objects(task):
    """For each inserted goal the success viewpoints are exactly those that see a copy within the
    success distance; DTS and the nearest success viewpoint agree with the graph."""
    ins = task.goals.inserted
    assert len(ins) > 0 and len(task.splits["thda"]) == 50
    w = task.world
    for e in task.splits["thda"][:20]:
        assert e.category in INSERTED_CATEGORIES and e.inserted >= 0 and e.layout >= 0
        assert e.scan in task.data.split_houses["train"]
        slot = np.array([len(task.categories) + e.inserted])
        start = np.array([e.start])
        assert task.dts(start, slot)[0] == pytest.approx(e.start_dts_m)
        assert task.config.data.min_distance_m <= e.start_dts_m <= task.config.data.max_distance_m
        near = task.nearest_success(start, slot)
        assert task.goals.is_success(near, slot)[0]
        s = w.scan_index(e.scan)
        lo, n = int(w.offsets[s]), int(w.sizes[s])
        vps = np.arange(lo, lo + n)
        succ = task.goals.is_success(vps, np.full(n, slot[0]))
        assert np.allclose(task.dts(vps, np.full(n, slot[0]))[succ], 0.0)
        # rebuild the layout and check the success viewpoints against the boxes
        house = _house(task, e.scan)
        rng = np.random.default_rng([task.config.thda.seed, int(house.seed) % (2**63), e.layout])
        objs = insert_layout(house, task.config.thda, rng)
        ext = extended_priors(load_priors(task.config.world.priors), list(INSERTED_CATEGORIES))
        boxes = view_boxes(dataclasses.replace(house, objects=objs), ext)
        cats = np.array([o.category for o in objs])
        hit = (boxes.distance <= task.config.data.success_distance_m) & (cats[boxes.objects] == e.category)
        assert set(np.flatnonzero(succ)) == set(np.unique(boxes.owners()[hit] // 36))
        assert task.goals.category(slot)[0] == task.vocabulary.index(e.category)


def test_a_batch_mixes_house_goals_and_inserted_goals(task):
    real = task.splits["train"][:3]
    thda = task.splits["thda"][:3]
    starts, slots, _ = task.episode_arrays(real + thda)
    both = task.goal_shares(starts, slots)
    alone_r = task.goal_shares(starts[:3], slots[:3])
    alone_t = task.goal_shares(starts[3:], slots[3:])
    assert np.array_equal(both, np.concatenate([alone_r, alone_t]))
    assert np.array_equal(alone_r, task.detections[starts[:3], :, slots[:3]] ** 2)
    assert (slots[3:] >= len(task.categories)).all() and (slots[:3] < len(task.categories)).all()
    model = task.build_model()
    live = task._new_live(model, 6)
    task.begin_episodes(live, np.arange(6), starts, slots, np.zeros(6))
    x = task.inputs(live["env"].reset(starts, np.zeros(6)), live)
    onehot = x["goal"][:, : len(task.vocabulary)].numpy()
    assert (onehot.argmax(1)[3:] >= len(task.categories)).all() and np.allclose(onehot.sum(1), 1)


def test_thda_data_trains_and_unknown_data_is_refused(task):
    model = task.build_model()
    rollout = task.collect(model, 8, np.random.default_rng(0), envs=4, data="thda")
    assert rollout.env_steps == 32 and np.isfinite(rollout.rewards.numpy()).all()
    with pytest.raises(LangnavError, match="no training data 'augmented'; available: train, thda"):
        task.collect(model, 8, np.random.default_rng(0), envs=4, data="augmented")


def test_thda_stages_split_the_first_stage_in_halves():
    first = StageConfig(name="ppo", loop="on_policy", iterations=0, env_steps=1001)
    out = thda_stages([first])
    assert [(s.name, s.data, s.env_steps) for s in out] == [("thda", "thda", 500), ("finetune", "train", 501)]
    later = StageConfig(name="more", loop="on_policy", iterations=0, env_steps=10)
    assert thda_stages([first, later])[2] == later and all(s.ppo == first.ppo for s in out)


def test_detector_distances(task):
    from langnav.features.procedural import ProceduralFeatures

    house = _house(task, task.data.split_houses["train"][0])
    store = ProceduralFeatures([house], keep_raw=True)
    boxes = store.boxes(house.name)
    truth = true_detections(store.raw(house.name), load_priors(task.config.world.priors))
    dist = true_distances(house, boxes, load_priors(task.config.world.priors))
    assert np.array_equal(np.isfinite(dist), truth > 0)  # a distance exactly where a category is seen
    v = 7
    objs, _, d = boxes.view(v // 36, v % 36)
    cats = load_priors(task.config.world.priors).categories
    for o, dd in zip(objs, d):
        c = list(cats).index(house.objects[o].category)
        assert dist[v // 36, v % 36, c] <= dd + 1e-5
    noisy = np.where(np.random.default_rng(0).random(truth.shape) < 0.5, truth, 0.0)
    fp = np.zeros_like(truth)
    fp[0, 0, np.flatnonzero(truth[0, 0] == 0)[0]] = 0.2  # a false positive
    depth = np.full(truth.shape[:2], 3.0)
    out = detected_distances(house, truth, noisy + fp, dist, depth, DetectorConfig())
    assert np.array_equal(np.isfinite(out), (noisy + fp) > 0)
    kept = noisy > 0
    ratio = out[kept] / dist[kept]
    assert ratio.min() >= 0.85 - 1e-5 and ratio.max() <= 1.15 + 1e-5
    assert 3.0 * 0.85 - 1e-5 <= out[fp > 0][0] <= 3.0 * 1.15 + 1e-5


def test_stage_checkpoints_and_zero_shot_model(tmp_path):
    """A two-stage THDA run writes the pre-trained-only checkpoint and evaluates it."""
    from langnav.cli.main import main

    out = tmp_path / "run"
    args = ["train", "objectnav", "--out", str(out)]
    for s in [*OBJECTNAV, *THDA, THDA_STAGES, "train.eval_every=1000"]:
        args += ["--set", s]
    assert main(args) == 0
    assert (out / "checkpoints" / "stage_0_thda.pt").exists() and (out / "checkpoints" / "stage_1_ppo.pt").exists()
    rows = (out / "eval.csv").read_text().splitlines()
    assert [r.split(",")[1] for r in rows[1:]] == ["thda", "ppo"]  # evaluated at the end of each stage
    assert main(["eval", "objectnav", "--checkpoint", str(out / "checkpoints" / "stage_0_thda.pt"), "--split", "val_unseen", "--metrics", str(tmp_path / "m.json")]) == 0



def test_thda_flag_pretrains_then_fine_tunes(tmp_path):
    """``--thda`` splits the first stage: THDA data, then the houses' own objects, same budget."""
    import yaml

    from langnav.cli.main import main

    out = tmp_path / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 128, ppo: {num_envs: 4, rollout_steps: 8}}]"
    args = ["train", "objectnav", "--thda", "--out", str(out)]
    for s in [*OBJECTNAV, *THDA, stage, "train.eval_every=1000"]:
        args += ["--set", s]
    assert main(args) == 0
    stages = yaml.safe_load((out / "config.yaml").read_text())["train"]["stages"]
    assert [(s["name"], s["data"], s["env_steps"]) for s in stages] == [("thda", "thda", 64), ("finetune", "train", 64)]
    assert (out / "checkpoints" / "stage_0_thda.pt").exists()


def test_an_inserted_goal_is_seen_by_the_ground_truth_when_the_reward_asks_for_it(task):
    """``task.goal_seen_from=truth`` with THDA: the reward's "seen" reads the inserted goals'
    noise-free shares (those the ground-truth detector gives), the policy's input stays the detector's."""
    truth = objectnav_task(*THDA, THDA_STAGES, "task.goal_seen_from=truth")
    ins, seen = truth.goals.inserted, truth.seen_goals.inserted
    assert len(seen) == len(ins) > 0
    np.testing.assert_array_equal(seen.success, ins.success)
    np.testing.assert_array_equal(seen.category, ins.category)
    np.testing.assert_allclose(ins.share, task.goals.inserted.share)  # the input: the noisy detector's, as without it
    assert np.abs(seen.share - ins.share).max() > 0
    gt = objectnav_task(*THDA, THDA_STAGES, "task.detector=gt")
    np.testing.assert_allclose(seen.share, gt.goals.inserted.share)
