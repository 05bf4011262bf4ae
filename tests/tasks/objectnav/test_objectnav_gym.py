"""``langnav/ObjectNav-v0``: the Gymnasium contract (check_env, seeding, pickling, spaces), the
task's rewards and success through the env, the reset options and the step limit."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import langnav  # noqa: F401  (registers the environments)
from langnav.config import apply_overrides, parse_set
from langnav.env import LowLevelAction
from langnav.errors import InvalidActionError
from langnav.registration import ENV_IDS, OBJECTNAV_ENV_IDS
from langnav.tasks.objectnav.search.gym_env import CUSTOM_EPISODE_ID, ObjectNavEnv
from langnav.tasks.objectnav.search.config import ObjectNavTaskConfig
from langnav.tasks.objectnav.search.task import ObjectNavTask
from langnav.world.geometry import wrap_angle
from tests.helpers.tiny import OBJECTNAV_WORLD, objectnav_config, objectnav_task

ENV_ID = "langnav/ObjectNav-v0"
SPACES = ("panoramic", "low_level")


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task(base=OBJECTNAV_WORLD)


def make(task: ObjectNavTask, **kwargs) -> gym.Env:
    return gym.make(ENV_ID, task=task, **kwargs)


def rollout(env: gym.Env, seed: int, steps: int):
    """(obs, reward, terminated, truncated, viewpoint) of a rollout of mask-sampled actions."""
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info["viewpoint"])]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample(mask=obs["action_mask"]))
        out.append((obs, r, term, trunc, info["viewpoint"]))
        if term or trunc:
            obs, info = env.reset()
    return out


def assert_same(a, b) -> None:
    assert len(a) == len(b)
    for (o1, *rest1), (o2, *rest2) in zip(a, b):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k], err_msg=k)
        assert rest1 == rest2


def non_stop(obs) -> int:
    valid = np.flatnonzero(obs["action_mask"])
    return int(valid[valid > 0][0])


# ----- registration and the Gymnasium contract ------------------------------------------------------
def test_registered_with_the_task_step_limit() -> None:
    assert ENV_ID in gym.registry and ENV_ID in OBJECTNAV_ENV_IDS and set(OBJECTNAV_ENV_IDS) <= set(ENV_IDS)
    spec = gym.spec(ENV_ID)
    assert isinstance(spec.entry_point, str) and spec.entry_point.endswith(":ObjectNavEnv")
    assert spec.max_episode_steps == ObjectNavTaskConfig().max_steps


def test_default_make_passes_check_env() -> None:
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 40 and env.unwrapped.split == "train"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["scan"] in env.unwrapped.task.data.split_houses["train"]


@pytest.mark.parametrize("space", SPACES)
def test_check_env_both_action_spaces(space: str) -> None:
    env = gym.make(ENV_ID, config=objectnav_config(base=OBJECTNAV_WORLD), action_space=space)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.n == (env.unwrapped.world.max_degree + 1 if space == "panoramic" else len(LowLevelAction))
    assert env.observation_space["cand"].shape[0] == env.unwrapped.world.max_degree


@pytest.mark.parametrize("space", SPACES)
def test_observations_stay_in_observation_space(task: ObjectNavTask, space: str) -> None:
    env = make(task, action_space=space)
    outside = [(k, float(np.min(v)), float(np.max(v))) for obs, *_ in rollout(env, 1, 400) for k, v in obs.items() if not env.observation_space[k].contains(v)]
    assert not outside, f"{len(outside)} observations outside observation_space, e.g. {outside[0]}"


def test_observation_is_the_task_inputs(task: ObjectNavTask) -> None:
    """cand / goal / masks are task.inputs of the same state; the panorama repeats the candidates' view features."""
    env = make(task).unwrapped
    obs, _ = env.reset(seed=2)
    for _ in range(3):
        obs, *_ = env.step(non_stop(obs))
    x = task.inputs(env._env.observe(), env._live)
    for k in ("cand", "goal"):
        np.testing.assert_array_equal(obs[k], x[k][0].numpy(), err_msg=k)
    np.testing.assert_array_equal(obs["cand_mask"], x["cand_mask"][0].numpy())
    views = env._env.observe()["cand_view"][0]
    live = obs["cand_mask"].astype(bool)
    np.testing.assert_array_equal(obs["cand"][live, 7:], obs["panorama"][views[live]])


def test_seeded_determinism(task: ObjectNavTask) -> None:
    a = rollout(make(task), seed=123, steps=100)
    b = rollout(gym.make(ENV_ID, config=objectnav_config(base=OBJECTNAV_WORLD)), seed=123, steps=100)  # a task built afresh: the same
    assert_same(a, b)
    c = rollout(make(task), seed=124, steps=100)
    assert [x[4] for x in a] != [x[4] for x in c], "another seed should give other episodes"
    env = make(task)
    rollout(env, seed=5, steps=10)
    assert_same(rollout(env, seed=123, steps=100), a)


def test_pickle_mid_episode(task: ObjectNavTask) -> None:
    env = make(task)
    obs, _ = env.reset(seed=9)
    for _ in range(2):
        obs, *_ = env.step(non_stop(obs))
    clone = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        s1, s2 = env.step(a), clone.step(a)
        for k in s1[0]:
            np.testing.assert_array_equal(s1[0][k], s2[0][k], err_msg=k)
        assert s1[1:] == s2[1:]
        obs = s1[0]
        if s1[2] or s1[3]:
            obs, i1 = env.reset()
            _, i2 = clone.reset()
            assert i1 == i2  # the rng state was pickled too
    assert env.unwrapped.trajectory() == clone.unwrapped.trajectory()


def test_make_vec_sync() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", config=objectnav_config(base=OBJECTNAV_WORLD))
    obs, _ = venv.reset(seed=0)
    assert obs["cand"].shape[0] == 2 and obs["panorama"].shape[:2] == (2, 36)
    for _ in range(45):  # past the step limit: the vector env resets its sub-envs
        acts = np.array([non_stop({"action_mask": m}) for m in obs["action_mask"]])
        obs, r, term, trunc, _ = venv.step(acts)
        assert r.shape == (2,) and np.isfinite(r).all()
    venv.close()


# ----- rewards, success and metrics -----------------------------------------------------------------
@pytest.mark.parametrize("space", SPACES)
def test_oracle_succeeds_with_the_success_reward(task: ObjectNavTask, space: str) -> None:
    env = make(task, action_space=space, max_episode_steps=40 if space == "panoramic" else 150)  # turning costs steps
    u = env.unwrapped
    weights = task.config.task.weights
    for i in range(0, len(u.episodes), 12):
        ep = u.episodes[i]
        obs, info = env.reset(seed=0, options={"episode": i})
        assert info["episode_id"] == ep.episode_id and info["category"] == ep.category
        assert info["viewpoint"] == task.world.viewpoint_id(ep.start)
        assert info["distance_to_success"] == pytest.approx(ep.start_dts_m)
        assert obs["pose"][0] == pytest.approx(float(wrap_angle(ep.heading)), abs=1e-6)
        total = 0.0
        while True:
            a = u.oracle_action()
            assert obs["action_mask"][a]
            obs, r, term, trunc, info = env.step(a)
            total += r
            assert r == pytest.approx(sum(weights[k] * v for k, v in info["reward_terms"].items()))
            if term or trunc:
                break
        assert term and not trunc and a == 0, f"episode {ep.episode_id}: the oracle did not reach a success viewpoint"
        assert info["success"] and info["reward_terms"]["success"] == 1.0 and info["distance_to_success"] == 0.0
        assert r >= weights["success"] + weights.get("slack", 0.0) - 1e-9
        assert info["metrics"]["SR"] == 1.0 and info["metrics"]["DTS"] == 0.0
        if space == "panoramic":
            assert info["metrics"]["SPL"] == pytest.approx(1.0)
        assert total > weights["success"] - 1.0


def test_stop_away_from_the_goal_fails_and_ends_the_episode(task: ObjectNavTask) -> None:
    env = make(task)
    obs, info = env.reset(seed=0, options={"episode": 0})
    assert info["distance_to_success"] > 0
    obs, r, term, trunc, info = env.step(0)
    weights = task.config.task.weights
    assert term and not trunc and not info["success"] and info["reward_terms"]["success"] == 0.0
    assert r == pytest.approx(sum(weights[k] * v for k, v in info["reward_terms"].items()))
    assert info["metrics"]["SR"] == 0.0 and info["metrics"]["DTS"] == pytest.approx(task.splits["train"][0].start_dts_m)
    with pytest.raises(InvalidActionError, match="after the episode ended"):
        env.step(0)


def test_step_limit_truncates_with_final_metrics(task: ObjectNavTask) -> None:
    env = make(task)
    limit = env.spec.max_episode_steps
    obs, _ = env.reset(seed=0)
    for t in range(limit):
        obs, r, term, trunc, info = env.step(non_stop(obs))
        assert not term and trunc == (t == limit - 1)
    assert info["metrics"]["SR"] == 0.0 and info["metrics"]["DTS"] == pytest.approx(info["distance_to_success"])
    assert len(env.unwrapped.trajectory()) == limit + 1


def test_metrics_match_the_task_metrics(task: ObjectNavTask) -> None:
    """The env's last-step metrics equal the task's scoring of the same walk."""
    from langnav.tasks.objectnav.search.metrics import episode_metrics

    env = make(task)
    rng = np.random.default_rng(1)
    for i in range(4):
        obs, _ = env.reset(seed=i, options={"episode": i})
        for _ in range(5):
            obs, r, term, trunc, info = env.step(int(rng.choice(np.flatnonzero(obs["action_mask"][1:]) + 1)))
        obs, r, term, trunc, info = env.step(0)
        traj = env.unwrapped._env.trajectory_indices()[0]
        per = episode_metrics(task.data, [task.splits["train"][i]], [traj], np.array([True]))
        assert info["metrics"] == pytest.approx({k: float(v[0]) for k, v in per.items()})


# ----- invalid actions ------------------------------------------------------------------------------
def test_invalid_action_noop_and_raise(task: ObjectNavTask) -> None:
    env = make(task)
    seed = 0
    obs, info = env.reset(seed=seed)
    while obs["action_mask"].all():
        seed += 1
        obs, info = env.reset(seed=seed)
    a = int(np.flatnonzero(obs["action_mask"] == 0)[0])
    before = {k: v.copy() for k, v in obs.items()}
    obs2, r, term, trunc, info2 = env.step(a)
    assert info2["invalid_action"] and not term and not trunc and r == pytest.approx(env.unwrapped.invalid_penalty)
    assert info2["viewpoint"] == info["viewpoint"] and info2["reward_terms"] == {}
    for k in before:
        np.testing.assert_array_equal(obs2[k], before[k], err_msg=k)
        assert not np.shares_memory(obs2[k], obs[k]), k
    assert len(env.unwrapped.trajectory()) == 1
    assert not env.unwrapped.action_masks()[a]

    strict = make(task, invalid_action="raise")
    strict.reset(seed=seed)
    with pytest.raises(InvalidActionError, match=f"action {a} is not valid"):
        strict.step(a)
    with pytest.raises(InvalidActionError, match="outside the action space"):
        strict.step(99)


# ----- reset options and splits ---------------------------------------------------------------------
def test_reset_options_make_episodes(task: ObjectNavTask) -> None:
    env = make(task).unwrapped
    houses = task.data.split_houses["train"]
    start = next(v for v in range(task.world.num_viewpoints) if task.world.scan_name_of(v) in houses and task.world.degree[v] > 0)
    # start alone: a goal found from there
    _, info = env.reset(seed=0, options={"start": start, "heading": 1.0})
    assert info["episode_id"] == CUSTOM_EPISODE_ID and np.isfinite(info["distance_to_success"])
    assert env.episode.start == start and env.episode.heading == 1.0
    # start and category
    category = info["category"]
    _, info = env.reset(seed=1, options={"start": start, "category": category})
    assert info["category"] == category and env.episode.start_dts_m == pytest.approx(info["distance_to_success"])
    # category alone: an episode of the split with that goal
    wanted = task.splits["train"][5].category
    for seed in range(3):
        _, info = env.reset(seed=seed, options={"category": wanted})
        assert info["category"] == wanted and info["episode_id"] in {e.episode_id for e in task.splits["train"]}
    # a start at a success viewpoint: STOP succeeds at once
    g = task.cat_index[category]
    at_goal = int(task.nearest_success(np.array([start]), np.array([g]))[0])
    env.reset(seed=0, options={"start": at_goal, "category": category})
    _, r, term, _, info = env.step(0)
    assert term and info["success"] and info["metrics"]["SPL"] == 1.0


@pytest.mark.parametrize("split", ["val_seen", "val_unseen", "test"])
def test_splits_draw_their_own_episodes(task: ObjectNavTask, split: str) -> None:
    env = make(task, split=split)
    ids = {e.episode_id for e in task.splits[split]}
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert info["episode_id"] in ids and info["scan"] in task.data.split_houses[split]


def test_episode_draws_cover_the_split(task: ObjectNavTask) -> None:
    env = make(task)
    env.reset(seed=0)
    seen = {env.reset()[1]["episode_id"] for _ in range(300)}
    assert len(seen) > 0.9 * len(task.splits["train"])


def test_config_changes_reach_the_env() -> None:
    cfg = apply_overrides(objectnav_config(base=OBJECTNAV_WORLD), parse_set(["task.reward=sparse", "task.inputs=full"]))
    env = gym.make(ENV_ID, config=cfg).unwrapped
    assert env.observation_space["cand"].shape[1] == 7 + 15 + 1 + len(env.task.categories)
    obs, info = env.reset(seed=0)
    assert set(info["reward_terms"]) == {"success"}
    _, r, *_ = env.step(non_stop(obs))
    assert r == 0.0
