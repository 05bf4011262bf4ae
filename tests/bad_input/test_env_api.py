"""The Python API of the batched env and the Gymnasium envs: bad actions, angles and indices.

Each case raises one :class:`~langnav.errors.LangnavError` (``InvalidActionError`` for actions,
``InvalidArgumentError`` otherwise; both are ``ValueError``) whose message names the argument, the
value and the valid range, and leaves the env as it was.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import langnav  # noqa: F401  (registers the environments)
from langnav.env import BatchNavEnv, EnvConfig, LowLevelAction
from langnav.errors import InvalidActionError, InvalidArgumentError, LangnavError
from langnav.registration import POINTNAV_ENV_IDS
from langnav.world.generated import random_world

NAN, INF = math.nan, math.inf


@pytest.fixture(scope="module")
def world():
    return random_world(2, seed=3, cells=20)


def started(world, space: str = "panoramic", batch: int = 3) -> BatchNavEnv:
    env = BatchNavEnv(world, None, EnvConfig(action_space=space))
    env.reset(np.flatnonzero(world.degree > 0)[:batch])
    return env


def snapshot(env: BatchNavEnv) -> tuple:
    return env.viewpoint.tolist(), env.heading.tolist(), env.elevation.tolist(), env.steps.tolist(), [len(t) for t in env.trajectory_indices()]


def one_line(err: BaseException, *parts: str) -> str:
    text = str(err)
    assert "\n" not in text and isinstance(err, LangnavError) and isinstance(err, ValueError), repr(err)
    for part in parts:
        assert part in text, f"{part!r} not in {text!r}"
    return text


# ----- actions -----------------------------------------------------------------------------------
BAD_ACTIONS = [
    ("fraction", [0.7, 1.0, 0.0], "actions[0] = 0.7 is not an integer"),
    ("fraction later", [1.0, 2.5, 0.0], "actions[1] = 2.5"),
    ("nan", [1.0, NAN, 0.0], "actions[1] = nan"),
    ("inf", [INF, 1.0, 0.0], "actions[0] = inf"),
    ("huge float", [1e30, 1.0, 0.0], "actions[0]"),
    ("strings", ["1", "0", "0"], "must be integers, not strings"),
    ("booleans", [True, False, True], "must be integers, not booleans"),
    ("objects", [None, 1, 0], "must be integers, not Python objects"),
    ("complex", [1j, 0, 0], "complex"),
    ("too few", [1, 0], "expected 3 actions"),
    ("too many", [1, 0, 0, 0], "expected 3 actions"),
    ("2-d", [[1, 0, 0]], "got shape (1, 3)"),
    ("scalar", 0, "got shape ()"),
    ("empty", [], "got shape (0,)"),
    ("out of range", [99, 0, 0], "agent 0"),
    ("negative", [0, -5, 0], "agent 1"),
]


@pytest.mark.fault("env actions")
@pytest.mark.parametrize("space", ["panoramic", "low_level"])
@pytest.mark.parametrize("name, actions, message", BAD_ACTIONS, ids=[c[0] for c in BAD_ACTIONS])
def test_bad_actions(world, space: str, name: str, actions, message: str) -> None:
    env = started(world, space)
    before = snapshot(env)
    with pytest.raises(InvalidActionError) as info:
        env.step(np.asarray(actions) if name not in ("strings", "objects") else actions)
    one_line(info.value, message)
    assert snapshot(env) == before, "a rejected step changed the env"


@pytest.mark.fault("env actions", expect="result")
@pytest.mark.parametrize("actions", [[1.0, 0.0, 0.0], [1, 0, 0], (1, 0, 0), np.array([1, 0, 0], dtype=np.int32), np.array([1, 0, 0], dtype=np.uint8)], ids=["integral floats", "list", "tuple", "int32", "uint8"])
def test_integral_actions_are_accepted(world, actions) -> None:
    env, ref = started(world), started(world)
    env.step(actions)
    ref.step(np.array([1, 0, 0], dtype=np.int64))
    assert snapshot(env) == snapshot(ref)


@pytest.mark.fault("env actions")
def test_step_before_reset(world) -> None:
    env = BatchNavEnv(world)
    for call in (lambda: env.step(np.array([0])), lambda: env.observe(), lambda: env.trajectories(), lambda: env.shortest_path_actions(np.array([0]))):
        with pytest.raises(LangnavError) as info:
            call()
        one_line(info.value, "call reset")


@pytest.mark.fault("env actions")
def test_low_level_names_the_action(world) -> None:
    env = started(world, "low_level")
    with pytest.raises(InvalidActionError) as info:
        env.step(np.array([LowLevelAction.DOWN, LowLevelAction.DOWN, 7]))
    one_line(info.value, "agent 2", "low-level action 7")


# ----- headings and elevations -------------------------------------------------------------------
BAD_ANGLES = [
    ("nan heading", [0.0, NAN, 0.0], None, "agent 1: heading nan"),
    ("inf heading", [INF, 0.0, 0.0], None, "agent 0: heading inf"),
    ("-inf heading", [0.0, 0.0, -INF], None, "agent 2: heading -inf"),
    ("nan elevation", None, [0.0, 0.0, NAN], "agent 2: elevation nan"),
    ("inf elevation", None, [INF, 0.0, 0.0], "agent 0: elevation inf"),
    ("elevation past straight up", None, [0.0, 2.0, 0.0], "agent 1: elevation 2.0 is not within -pi/2..pi/2"),
    ("string headings", ["north", "0", "0"], None, "headings must be numbers"),
    ("boolean elevations", None, [True, False, False], "elevations must be numbers"),
    ("heading count", [0.0, 1.0], None, "one value per agent (3)"),
]


@pytest.mark.fault("env headings")
@pytest.mark.parametrize("name, headings, elevations, message", BAD_ANGLES, ids=[c[0] for c in BAD_ANGLES])
def test_bad_reset_angles(world, name: str, headings, elevations, message: str) -> None:
    env = started(world)
    before = snapshot(env)
    starts = np.flatnonzero(world.degree > 0)[:3]
    with pytest.raises(InvalidArgumentError) as info:
        env.reset(starts, headings, elevations)
    one_line(info.value, "reset:", message)
    assert snapshot(env) == before
    with pytest.raises(InvalidArgumentError) as info:
        env.reset_agents(np.arange(3), starts, headings, elevations)
    one_line(info.value, "reset_agents:", message)
    assert snapshot(env) == before


@pytest.mark.fault("env headings", expect="result")
def test_finite_angles_stay_finite_in_observations_and_trajectories(world) -> None:
    env = started(world)
    starts = np.flatnonzero(world.degree > 0)[:3]
    obs = env.reset(starts, np.array([-7.0, 1e6, 2 * math.pi]), np.array([-math.pi / 2, 0.0, math.pi / 2]))
    assert ((obs["heading"] >= 0) & (obs["heading"] < 2 * math.pi)).all()
    assert all(np.isfinite(v).all() for v in obs.values() if v.dtype.kind == "f")
    import json

    json.dumps(env.trajectories(), allow_nan=False)  # strict JSON


# ----- indices -----------------------------------------------------------------------------------
@pytest.mark.fault("env indices")
@pytest.mark.parametrize(
    "viewpoints, message",
    [
        ([-1], "viewpoint index -1 is not in 0.."),
        (["last+1"], "is not in 0.."),
        ([2.5], "viewpoints[0] = 2.5 is not an integer"),
        ([NAN], "viewpoints[0] = nan"),
        (["a"], "viewpoints must be integers, not strings"),
        ([], "viewpoints is empty"),
    ],
    ids=["negative", "past the end", "fraction", "nan", "string", "empty"],
)
def test_bad_start_viewpoints(world, viewpoints, message: str) -> None:
    env = BatchNavEnv(world)
    vps = [world.num_viewpoints if v == "last+1" else v for v in viewpoints]
    with pytest.raises(InvalidArgumentError) as info:
        env.reset(np.asarray(vps) if vps else np.array([]))
    one_line(info.value, "reset", message)
    if viewpoints == ["last+1"]:
        assert f"0..{world.num_viewpoints - 1}" in str(info.value)


@pytest.mark.fault("env indices")
@pytest.mark.parametrize(
    "goals, message",
    [
        ("past the end", "agent 1: goal index {n} is not in 0..{last}"),
        ("negative", "agent 1: goal index -1 is not in 0..{last}"),
        ("other scan", "agent 1 at"),
        ("fraction", "goals[1] = 0.5 is not an integer"),
        ("count", "expected 3 goals"),
    ],
    ids=["past the end", "negative", "other scan", "fraction", "count"],
)
def test_bad_goals(world, goals: str, message: str) -> None:
    env = started(world)
    here = env.viewpoint.copy()
    other = int(world.offsets[1]) if world.scan_of[here[1]] == 0 else 0
    g = {
        "past the end": np.array([here[0], world.num_viewpoints, here[2]]),
        "negative": np.array([here[0], -1, here[2]]),
        "other scan": np.array([here[0], other, here[2]]),
        "fraction": np.array([float(here[0]), 0.5, float(here[2])]),
        "count": here[:2],
    }[goals]
    with pytest.raises(InvalidArgumentError) as info:
        env.shortest_path_actions(g)
    one_line(info.value, "shortest_path_actions", message.format(n=world.num_viewpoints, last=world.num_viewpoints - 1))
    if goals == "other scan":
        assert "another scan" in str(info.value)


@pytest.mark.fault("env indices")
@pytest.mark.parametrize("agents, message", [([3], "agent 3 is not in the batch (agents 0..2)"), ([0.5], "integer indices"), ([1, 1], "more than once")], ids=["past the end", "fraction", "twice"])
def test_bad_agent_indices(world, agents, message: str) -> None:
    env = started(world)
    with pytest.raises(InvalidArgumentError) as info:
        env.reset_agents(np.array(agents), np.zeros(len(agents), dtype=np.int64))
    one_line(info.value, message)


# ----- Gymnasium envs ------------------------------------------------------------------------------
@pytest.fixture(params=POINTNAV_ENV_IDS)
def gym_env(request):
    env = gym.make(request.param, world=random_world(2, seed=5, cells=20), min_hops=1, max_hops=3)
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


@pytest.mark.fault("gym env actions")
@pytest.mark.parametrize(
    "action, message",
    [
        (0.7, "action = 0.7 is not an integer"),
        (np.float64(1.5), "action = 1.5"),
        (NAN, "action = nan"),
        (INF, "action = inf"),
        (np.array([0, 1]), "an array of shape (2,)"),
        (np.array([[0]]), "an array of shape (1, 1)"),
        ("1", "not str"),
        (None, "not NoneType"),
        (True, "not the boolean True"),
        (-1, "action -1 is outside the action space Discrete"),
        (10**6, "action 1000000 is outside the action space"),
    ],
    ids=["0.7", "1.5", "nan", "inf", "vector", "matrix", "string", "None", "bool", "negative", "past the end"],
)
@pytest.mark.parametrize("mode", ["noop", "raise"])
def test_gym_bad_actions(gym_env, action, message: str, mode: str) -> None:
    gym_env.invalid_action = mode
    before = gym_env.trajectory()
    with pytest.raises(InvalidActionError) as info:
        gym_env.step(action)
    text = one_line(info.value, message)
    if "outside" in message or "integer" in message:
        assert f"0..{gym_env.action_space.n - 1}" in text
    assert gym_env.trajectory() == before


@pytest.mark.fault("gym env actions", expect="result")
@pytest.mark.parametrize("kind", [float, np.int32, np.float32, lambda a: np.array(a)], ids=["float", "int32", "float32", "0-d array"])
def test_gym_integral_actions_are_accepted(gym_env, kind) -> None:
    obs, _ = gym_env.reset(seed=1)
    a = int(np.flatnonzero(obs["action_mask"])[-1])
    ref = gym.make(gym_env.spec.id, world=gym_env.world, min_hops=1, max_hops=3).unwrapped
    ref.reset(seed=1)
    out, expect = gym_env.step(kind(a)), ref.step(a)
    assert out[1:4] == expect[1:4] and gym_env.trajectory() == ref.trajectory()


@pytest.mark.fault("gym env actions")
def test_gym_step_before_reset() -> None:
    env = gym.make(POINTNAV_ENV_IDS[0], world=random_world(2, seed=5, cells=20), min_hops=1, max_hops=3).unwrapped
    with pytest.raises(InvalidActionError) as info:
        env.step(0)
    one_line(info.value, "call reset")


@pytest.mark.fault("gym env reset options")
@pytest.mark.parametrize(
    "options, message",
    [
        ({"start": -1, "goal": 0}, "option 'start': viewpoint index -1 is not in 0.."),
        ({"start": 0, "goal": 10**9}, "option 'goal': viewpoint index 1000000000 is not in 0.."),
        ({"start": 0.5, "goal": 1}, "option 'start' = 0.5 is not an integer"),
        ({"start": "0", "goal": 1}, "must be integers, not strings"),
        ({"start": [0, 1], "goal": 1}, "must be one viewpoint index"),
        ({"start": 0, "goal": "other scan"}, "is in scan"),
        ({"goal": 3}, "option 'goal' needs a 'start' too"),
        ({"start": 0, "goal": 1, "heading": NAN}, "option 'heading' must be a finite number"),
        ({"start": 0, "goal": 1, "heading": INF}, "option 'heading' must be a finite number"),
        ({"start": 0, "goal": 1, "heading": "north"}, "option 'heading' must be a finite number"),
        ({"strat": 0}, "unknown option 'strat'; options: goal, heading, start"),
    ],
    ids=["start negative", "goal past the end", "start fraction", "start string", "start list", "goal other scan", "goal alone", "heading nan", "heading inf", "heading string", "typo"],
)
def test_gym_bad_reset_options(gym_env, options: dict, message: str) -> None:
    w = gym_env.world
    if options.get("goal") == "other scan":
        options = {**options, "goal": int(w.offsets[1])}
    with pytest.raises(InvalidArgumentError) as info:
        gym_env.reset(seed=0, options=options)
    one_line(info.value, "reset:", message)


@pytest.mark.fault("gym env reset options", expect="result")
def test_gym_start_alone_samples_a_goal_in_range(gym_env) -> None:
    for start in np.flatnonzero(gym_env.world.degree > 0)[:5]:
        obs, info = gym_env.reset(seed=0, options={"start": int(start)})
        assert info["viewpoint"] == gym_env.world.viewpoint_id(int(start))
        hops = int(gym_env.world.hops(np.array([start]), np.array([gym_env._goal]))[0])
        assert gym_env.min_hops <= hops <= gym_env.max_hops


@pytest.mark.fault("gym env reset options")
def test_gym_unreachable_goal() -> None:
    from langnav.world import World
    from langnav.world.scan import Scan

    pos = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    scan = Scan(name="two_parts", viewpoints=np.array(["a", "b", "c", "d"]), positions=pos, heights=np.zeros(4), edges=np.array([[0, 1], [2, 3]]), visible=np.zeros((0, 2), dtype=np.int32))
    env = gym.make(POINTNAV_ENV_IDS[0], world=World([scan]), min_hops=1, max_hops=1).unwrapped
    with pytest.raises(InvalidArgumentError) as info:
        env.reset(seed=0, options={"start": 0, "goal": 3})
    one_line(info.value, "viewpoint index 3 cannot be reached from the start 0")
