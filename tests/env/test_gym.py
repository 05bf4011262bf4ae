"""Tests for the Gymnasium environments registered by langnav."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import langnav  # noqa: F401  (registers the environments)
from langnav.env import LowLevelAction
from langnav.errors import InvalidActionError
from langnav.registration import ENV_IDS, POINTNAV_ENV_IDS, register_envs
from langnav.world.generated import random_world

SPACES = ("panoramic", "low_level")


def rollout(env: gym.Env, seed: int, steps: int, *, reset_seed_each_episode: bool = False):
    """Observations, rewards and flags of a rollout of mask-sampled valid actions."""
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info["viewpoint"])]
    for _ in range(steps):
        a = env.action_space.sample(mask=obs["action_mask"].astype(np.int8))
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info["viewpoint"]))
        if term or trunc:
            obs, info = env.reset()
    return out


def assert_same(a, b) -> None:
    assert len(a) == len(b)
    for (o1, r1, t1, u1, v1), (o2, r2, t2, u2, v2) in zip(a, b):
        assert o1.keys() == o2.keys()
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k], err_msg=k)
        assert (r1, t1, u1, v1) == (r2, t2, u2, v2)


def test_ids_registered() -> None:
    assert set(POINTNAV_ENV_IDS) < set(ENV_IDS)
    register_envs()  # idempotent
    register_envs()
    for env_id in ENV_IDS:
        assert env_id in gym.registry
        assert env_id.split("-v")[-1].isdigit(), "ids carry a version"


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_check_env(env_id: str, space: str) -> None:
    env = gym.make(env_id, action_space=space)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings
        check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.action_space, gym.spaces.Discrete)
    if space == "low_level":
        assert env.action_space.n == len(LowLevelAction)
    env.close()


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_observations_stay_in_observation_space(env_id: str, space: str) -> None:
    """Every observation of a long rollout lies inside observation_space (float32 rounding included)."""
    env = gym.make(env_id, action_space=space)
    outside = []
    for obs, *_ in rollout(env, seed=1, steps=1500):
        for key, value in obs.items():
            if not env.observation_space[key].contains(value):
                outside.append((key, float(np.min(value)), float(np.max(value))))
    assert not outside, (
        f"{len(outside)} observations outside observation_space, e.g. {outside[0]} "
        f"vs {env.observation_space[outside[0][0]]}"
    )


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_seeded_determinism(env_id: str, space: str) -> None:
    a = rollout(gym.make(env_id, action_space=space), seed=123, steps=120)
    b = rollout(gym.make(env_id, action_space=space), seed=123, steps=120)
    assert_same(a, b)
    c = rollout(gym.make(env_id, action_space=space), seed=124, steps=120)
    assert [x[4] for x in a] != [x[4] for x in c], "another seed should give other episodes"
    # reset(seed=...) on the same env object restarts the same sequence
    env = gym.make(env_id, action_space=space)
    rollout(env, seed=5, steps=10)
    assert_same(rollout(env, seed=123, steps=120), a)


@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_pickle_mid_episode(env_id: str, space: str) -> None:
    env = gym.make(env_id, action_space=space)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=9)
    for _ in range(3):
        obs, _, term, trunc, _ = env.step(_valid_non_stop(obs))
        assert not (term or trunc)
    clone = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(0)
    obs2 = obs
    for _ in range(40):
        valid = np.flatnonzero(obs["action_mask"])
        a = int(rng.choice(valid))
        s1 = env.step(a)
        s2 = clone.step(a)
        for k in s1[0]:
            np.testing.assert_array_equal(s1[0][k], s2[0][k], err_msg=k)
        assert s1[1:4] == s2[1:4]
        assert s1[4] == s2[4]
        obs, obs2 = s1[0], s2[0]
        if s1[2] or s1[3]:
            obs, _ = env.reset()
            obs2, _ = clone.reset()
            np.testing.assert_array_equal(obs["goal"], obs2["goal"])  # rng state was pickled too
    assert env.unwrapped.trajectory() == clone.unwrapped.trajectory()


def _valid_non_stop(obs) -> int:
    valid = np.flatnonzero(obs["action_mask"])
    return int(valid[valid > 0][0])


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_make_vec_sync(env_id: str) -> None:
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync")
    obs, info = venv.reset(seed=0)
    assert obs["action_mask"].shape[0] == 2 and obs["panorama"].shape[0] == 2
    total = np.zeros(2)
    for _ in range(40):
        acts = np.array([_valid_non_stop({"action_mask": m}) if m[1:].any() else 0 for m in obs["action_mask"]])
        obs, r, term, trunc, info = venv.step(acts)
        assert r.shape == (2,) and term.shape == (2,) and trunc.shape == (2,)
        total += r
    assert np.isfinite(total).all()
    venv.close()


# ----- reward --------------------------------------------------------------------------------
def _teacher_panoramic(env) -> int:
    u = env.unwrapped
    vp = int(u._env.viewpoint[0])
    goal = u._goal
    if vp == goal:
        return 0
    nxt = u.world.next_hop(np.array([vp]), np.array([goal]))
    return int(u.world.candidate_slot(np.array([vp]), nxt)[0]) + 1


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_teacher_gets_success_reward(env_id: str) -> None:
    env = gym.make(env_id)
    world = env.unwrapped.world
    rng = np.random.default_rng(0)
    for _ in range(10):
        s = int(rng.integers(len(world.scans)))
        lo = int(world.offsets[s])
        start, goal = lo + rng.choice(int(world.sizes[s]), size=2, replace=False)
        obs, info = env.reset(seed=1, options={"start": int(start), "goal": int(goal), "heading": 0.5})
        d0 = float(world.distance(np.array([start]), np.array([goal]))[0])
        assert info["distance_to_goal"] == pytest.approx(d0)
        assert obs["goal"][0] == pytest.approx(d0, rel=1e-5)
        assert info["viewpoint"] == world.viewpoint_id(int(start))
        total, steps = 0.0, 0
        while True:
            a = _teacher_panoramic(env)
            obs, r, term, trunc, info = env.step(a)
            total += r
            steps += 1
            assert not info["invalid_action"]
            if a != 0:
                assert r > 0, "each teacher move lowers the distance to the goal"
            if term or trunc:
                break
        assert term and not trunc and a == 0
        assert info["viewpoint"] == world.viewpoint_id(int(goal))
        assert r == pytest.approx(env.unwrapped.success_reward)
        assert total == pytest.approx(d0 + env.unwrapped.success_reward, rel=1e-5)
        assert steps == int(world.hops(np.array([start]), np.array([goal]))[0]) + 1


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_low_level_teacher_gets_success_reward(env_id: str) -> None:
    env = gym.make(env_id, action_space="low_level")
    obs, info = env.reset(seed=4)
    u = env.unwrapped
    total = 0.0
    for _ in range(200):
        a = int(u._env.shortest_path_actions(np.array([u._goal]))[0])
        assert obs["action_mask"][a]
        obs, r, term, trunc, info = env.step(a)
        total += r
        if term or trunc:
            break
    assert term and info["distance_to_goal"] == 0.0
    assert r == pytest.approx(u.success_reward)


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_stop_far_from_goal_no_bonus(env_id: str) -> None:
    env = gym.make(env_id, min_hops=5, max_hops=7)
    obs, info = env.reset(seed=3)
    assert info["distance_to_goal"] > env.unwrapped.success_radius
    obs, r, term, trunc, info = env.step(0)
    assert term and r == 0.0


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_invalid_action_noop_and_raise(env_id: str) -> None:
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    invalid = np.flatnonzero(obs["action_mask"] == 0)
    # search a start with an invalid slot (a viewpoint of less than the maximum degree)
    seed = 0
    while not len(invalid):
        seed += 1
        obs, info = env.reset(seed=seed)
        invalid = np.flatnonzero(obs["action_mask"] == 0)
    a = int(invalid[0])
    before = {k: v.copy() for k, v in obs.items()}
    obs2, r, term, trunc, info2 = env.step(a)
    assert info2["invalid_action"] and not term and not trunc
    assert r == pytest.approx(env.unwrapped.invalid_penalty)
    assert info2["viewpoint"] == info["viewpoint"]
    for k in before:
        np.testing.assert_array_equal(obs2[k], before[k], err_msg=k)
    assert env.unwrapped.trajectory() == [env.unwrapped.trajectory()[0]]  # nothing recorded

    strict = gym.make(env_id, invalid_action="raise")
    obs, _ = strict.reset(seed=seed)
    with pytest.raises(InvalidActionError, match=f"action {a} is not valid"):
        strict.step(a)
    with pytest.raises(InvalidActionError, match="action 99"):
        strict.step(99)
    with pytest.raises(ValueError):
        gym.make(env_id, invalid_action="explode")


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_step_limit_truncates(env_id: str) -> None:
    env = gym.make(env_id)
    limit = env.spec.max_episode_steps
    assert limit == 30
    obs, _ = env.reset(seed=0)
    for t in range(limit):
        obs, r, term, trunc, info = env.step(_valid_non_stop(obs))
        assert not term
        assert trunc == (t == limit - 1)


def test_custom_world() -> None:
    world = random_world(2, seed=5, cells=20)
    env = gym.make(POINTNAV_ENV_IDS[0], world=world, min_hops=2, max_hops=3)
    obs, info = env.reset(seed=0)
    assert info["scan"] in world.scan_names
    assert obs["cand_mask"].shape == (world.max_degree,)
    assert env.action_space.n == world.max_degree + 1


@pytest.mark.parametrize("env_id", POINTNAV_ENV_IDS)
def test_invalid_noop_returns_fresh_observation(env_id: str) -> None:
    """Gymnasium's contract: every step returns new observation data (users keep old ones)."""
    env = gym.make(env_id).unwrapped
    seed = 0
    obs, _ = env.reset(seed=seed)
    while obs["action_mask"].all():
        seed += 1
        obs, _ = env.reset(seed=seed)
    keep = {k: v.copy() for k, v in obs.items()}
    obs2, *_ = env.step(int(np.flatnonzero(obs["action_mask"] == 0)[0]))
    for k in obs2:
        assert not np.shares_memory(obs2[k], obs[k]), f"{k}: the no-op step returned the previous observation's array"
        obs2[k][...] = 0
    for k in keep:
        np.testing.assert_array_equal(obs[k], keep[k], err_msg=k)
