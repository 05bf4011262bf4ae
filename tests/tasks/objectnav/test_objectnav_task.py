"""The object-search task plug-in: baselines, reward terms, a tiny PPO run through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from langnav.cli.main import main
from langnav.config import apply_overrides
from langnav.tasks.objectnav.search.config import RECIPES, SEARCH_TERMS, ObjectNavConfig
from langnav.tasks.objectnav.search.task import ObjectNavTask
from tests.helpers.tiny import OBJECTNAV, objectnav_task, sets


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task()


def test_oracle_finds_every_goal_and_random_walk_rarely_does(task: ObjectNavTask) -> None:
    rng = np.random.default_rng(0)
    env, stopped = task.baseline("val_unseen", "oracle", rng)
    oracle = task.score("val_unseen", env, stopped)
    assert oracle["SR"] == 1.0 and oracle["DTS"] == 0.0 and oracle["SPL"] > 0.999
    env, stopped = task.baseline("val_unseen", "random", rng)
    rand = task.score("val_unseen", env, stopped)
    assert set(rand) == {"n", "SR", "SPL", "SoftSPL", "DTS", "SPL_long", "n_long"} and rand["SR"] < 0.6 and rand["DTS"] > 0


def test_distance_table_matches_the_success_viewpoints(task: ObjectNavTask) -> None:
    eps = task.splits["val_seen"]
    starts, goals, _ = task.episode_arrays(eps)
    assert np.allclose(task.dts(starts, goals), [e.start_dts_m for e in eps])
    near = task.nearest_success(starts, goals)
    assert task.success_table[near, goals].all()


def test_explore_till_seen_switches_from_exploring_to_progress(task: ObjectNavTask) -> None:
    """Before the goal is detected only exploration pays; the moment it is, goal_seen fires once;
    after, progress pays and exploration does not."""
    model = task.build_model()
    live = task._new_live(model, 1)
    ep = task.splits["train"][0]
    starts, goals, heads = task.episode_arrays([ep])
    task.begin_episodes(live, np.arange(1), starts, goals, heads)
    path = list(np.flatnonzero(task.success_table[:, goals[0]]))
    target = task.nearest_success(starts, goals)[0]
    from langnav.world.routes import shortest_paths

    route = shortest_paths(task.world, starts, np.array([target]))[0]
    assert path  # the goal has success viewpoints
    seen_at = None
    for k, (a, b) in enumerate(zip(route[:-1], route[1:])):
        was = bool(live["seen"][0])
        _, terms = task.step_rewards(live, np.array([a]), np.array([b]), np.array([False]))
        if not was:
            assert terms["progress_after_seen"][0] == 0.0
        else:
            assert terms["exploration_until_seen"][0] == 0.0
        if live["seen"][0] and seen_at is None:
            seen_at = k
            assert terms["goal_seen"][0] == 1.0
        elif seen_at is not None and k > seen_at:
            assert terms["goal_seen"][0] == 0.0
    assert set(RECIPES["explore_till_seen"]) <= set(SEARCH_TERMS)


def test_tiny_ppo_run_and_eval_through_the_cli(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 2, ppo: {num_envs: 4, rollout_steps: 8}}]"
    code = main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV), "--set", stage, "--set", "train.eval_every=1", "--reward", "dense", "--inputs", "full", "--detector", "gt"])
    assert code == 0
    m = json.loads((run / "metrics" / "val_unseen.json").read_text())
    assert set(m) == {"n", "SR", "SPL", "SoftSPL", "DTS", "SPL_long", "n_long"} and m["n"] == 20
    out = tmp_path / "m.json"
    assert main(["eval", "objectnav", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_unseen", "--metrics", str(out)]) == 0
    assert json.loads(out.read_text())["val_unseen"] == m


def test_low_level_actions_train_and_evaluate(tmp_path) -> None:
    """The low-level action space: the policy has six actions, episodes run to STOP or the limit."""
    run = tmp_path / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 2, ppo: {num_envs: 4, rollout_steps: 8}}]"
    assert main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV, "task.action_space=low_level", "task.max_steps=60"), "--set", stage, "--set", "train.eval_every=1000"]) == 0
    task, model = ObjectNavTask.from_checkpoint(run / "checkpoints" / "best.pt")
    assert task.env_config.action_space == "low_level" and model.low_level is not None and model.low_level.out_features == 6
    env, stopped = task.rollout_split("val_unseen", task.greedy(model, len(task.splits["val_unseen"])))
    assert env.done.all() and not stopped.all()  # every episode ended; an untrained agent does not always STOP
    m = task.score("val_unseen", env, stopped)
    assert m["n"] == 20 and 0.0 <= m["SR"] <= float(stopped.mean())


def test_eval_needs_exactly_one_of_checkpoint_and_agent(capsys) -> None:
    assert main(["eval", "objectnav"]) == 2
    assert "exactly one of --checkpoint" in capsys.readouterr().err


def test_presets_build_and_the_default_preset_is_the_default() -> None:
    """configs/objectnav: every preset is a valid config; ``default`` spells out the code's
    defaults and ``thda`` is what ``--thda`` makes of them."""
    import dataclasses

    from langnav.config import load_yaml_overrides, validate
    from langnav.resources import preset_names, preset_path
    from langnav.tasks.objectnav.search.task import thda_stages

    names = preset_names("objectnav")
    assert {"default", "thda", "ddp", "reference"} <= set(names)
    built = {}
    for name in names:
        cfg = apply_overrides(ObjectNavConfig(), load_yaml_overrides(preset_path("objectnav", name)))
        built[name] = validate(cfg)
    assert dataclasses.asdict(built["default"]) == dataclasses.asdict(ObjectNavConfig())
    split = thda_stages(ObjectNavConfig().train.stages)
    assert [(s.data, s.env_steps, s.ppo) for s in built["thda"].train.stages] == [(s.data, s.env_steps, s.ppo) for s in split]
    ddp = built["ddp"].train.stages[0]
    assert ddp.ppo.num_envs * 2 == ObjectNavConfig().train.stages[0].ppo.num_envs and ddp.ppo.preempt


def test_a_subset_of_goal_categories_keeps_their_detector_channels() -> None:
    """data.categories picks goal categories: the detections of each keep their own channel."""
    from langnav.world.houses.priors import load_priors

    sub = ["toilet", "sink", "bed"]
    t = objectnav_task(f"data.categories=[{', '.join(sub)}]")
    full = objectnav_task()
    assert list(t.categories) == sub and t.detections.shape[2] == 3
    cats = list(load_priors().categories)
    for k, c in enumerate(sub):
        assert np.array_equal(t.detections[..., k], full.detections[..., cats.index(c)])
        assert np.array_equal(t.proximity[..., k], full.proximity[..., cats.index(c)])
    assert {e.category for e in t.splits["train"]} <= set(sub)
