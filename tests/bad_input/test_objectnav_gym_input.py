"""``langnav/ObjectNav-v0`` on bad input: reset options, actions and constructor arguments that
cannot be honoured each give one clear error (``InvalidActionError`` for actions,
``InvalidArgumentError`` otherwise; both ``ValueError``) naming the argument, the value and what is
valid, and leave the episode in progress as it was; legitimate edge cases give a correct result."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import langnav  # noqa: F401  (registers the environments)
from langnav.config import ConfigError
from langnav.errors import InvalidActionError, InvalidArgumentError, LangnavError
from langnav.tasks.objectnav.search.config import ObjectNavConfig
from langnav.tasks.objectnav.search.data import SPLITS
from langnav.tasks.objectnav.search.task import ObjectNavTask
from tests.helpers.tiny import OBJECTNAV_WORLD, objectnav_config, objectnav_task

ENV_ID = "langnav/ObjectNav-v0"
ACTIONS = "objectnav gym actions"
OPTIONS = "objectnav gym reset options"
ARGUMENTS = "objectnav gym arguments"
NAN, INF = math.nan, math.inf


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task(base=OBJECTNAV_WORLD)


@pytest.fixture
def env(task):
    e = gym.make(ENV_ID, task=task).unwrapped
    e.reset(seed=0)
    return e


def one_line(err: BaseException, *parts: str) -> str:
    text = str(err)
    assert "\n" not in text and isinstance(err, LangnavError) and isinstance(err, ValueError), repr(err)
    for part in parts:
        assert part in text, f"{part!r} not in {text!r}"
    return text


def snapshot(env) -> tuple:
    return env.trajectory(), env.episode, {k: v.copy() for k, v in env._last_obs.items()}


def assert_unchanged(env, before: tuple) -> None:
    traj, episode, obs = before
    assert env.trajectory() == traj and env.episode == episode
    for k, v in obs.items():
        np.testing.assert_array_equal(env._last_obs[k], v, err_msg=k)


def train_start(task, split: str = "train") -> int:
    houses = task.data.split_houses[split]
    return next(v for v in range(task.world.num_viewpoints) if task.world.scan_name_of(v) in houses and task.world.degree[v] > 0)


# ----- actions -------------------------------------------------------------------------------------
@pytest.mark.fault(ACTIONS)
@pytest.mark.parametrize(
    "action, message",
    [
        (0.7, "action = 0.7 is not an integer"),
        (np.float64(1.5), "action = 1.5"),
        (NAN, "action = nan"),
        (INF, "action = inf"),
        (np.array([0, 1]), "an array of shape (2,)"),
        ("1", "not str"),
        (None, "not NoneType"),
        (True, "not the boolean True"),
        (-1, "action -1 is outside the action space Discrete"),
        (10**6, "action 1000000 is outside the action space"),
    ],
    ids=["0.7", "1.5", "nan", "inf", "vector", "string", "None", "bool", "negative", "past the end"],
)
@pytest.mark.parametrize("mode", ["noop", "raise"])
def test_bad_actions(env, action, message: str, mode: str) -> None:
    env.invalid_action = mode
    before = snapshot(env)
    with pytest.raises(InvalidActionError) as info:
        env.step(action)
    text = one_line(info.value, message)
    if "outside" in message or "integer" in message:
        assert f"0..{env.action_space.n - 1}" in text
    assert_unchanged(env, before)


@pytest.mark.fault(ACTIONS)
def test_masked_action_raises_when_asked(task) -> None:
    env = gym.make(ENV_ID, task=task, invalid_action="raise").unwrapped
    seed = 0
    obs, _ = env.reset(seed=seed)
    while obs["action_mask"].all():
        seed += 1
        obs, _ = env.reset(seed=seed)
    a = int(np.flatnonzero(obs["action_mask"] == 0)[0])
    before = snapshot(env)
    with pytest.raises(InvalidActionError) as info:
        env.step(a)
    one_line(info.value, f"action {a} is not valid here", "valid: [0")
    assert_unchanged(env, before)


@pytest.mark.fault(ACTIONS)
def test_calls_before_reset(task) -> None:
    env = gym.make(ENV_ID, task=task).unwrapped
    for call in (lambda: env.step(0), env.action_masks, env.oracle_action):
        with pytest.raises(InvalidActionError) as info:
            call()
        one_line(info.value, "before reset", "call reset()")


@pytest.mark.fault(ACTIONS)
def test_step_after_stop(env) -> None:
    env.step(0)
    before = snapshot(env)
    for call in (lambda: env.step(0), lambda: env.step(1), env.oracle_action):
        with pytest.raises(InvalidActionError) as info:
            call()
        one_line(info.value, "after the episode ended with STOP", "call reset()")
    assert_unchanged(env, before)


@pytest.mark.fault(ACTIONS, expect="result")
@pytest.mark.parametrize("kind", [float, np.int32, np.float32, lambda a: np.array(a)], ids=["float", "int32", "float32", "0-d array"])
def test_integral_actions_are_accepted(task, kind) -> None:
    env, ref = (gym.make(ENV_ID, task=task).unwrapped for _ in range(2))
    obs, _ = env.reset(seed=1)
    ref.reset(seed=1)
    a = int(np.flatnonzero(obs["action_mask"])[-1])
    out, expect = env.step(kind(a)), ref.step(a)
    assert out[1:] == expect[1:] and env.trajectory() == ref.trajectory()


# ----- reset options -------------------------------------------------------------------------------
BAD_OPTIONS = [
    ("typo", {"strat": 0}, "unknown option 'strat'; options: category, episode, heading, start"),
    ("episode past the end", {"episode": 60}, "option 'episode': index 60 is not in 0..59 (60 train episodes)"),
    ("episode negative", {"episode": -1}, "option 'episode': index -1 is not in 0..59"),
    ("episode fraction", {"episode": 0.5}, "option 'episode' = 0.5 is not an integer"),
    ("episode string", {"episode": "0_0"}, "must be integers, not strings"),
    ("episode bool", {"episode": True}, "option 'episode' must be one index"),
    ("episode and start", {"episode": 0, "start": 3}, "option 'episode' sets the whole episode: it cannot be combined with 'start'"),
    ("episode and heading", {"episode": 0, "heading": 1.0}, "cannot be combined with 'heading'"),
    ("start past the end", {"start": 10**9}, "option 'start': index 1000000000 is not in 0.."),
    ("start list", {"start": [0, 1]}, "option 'start' must be one index"),
    ("start in another split", {"start": "val_unseen"}, "not a train house ("),
    ("category unknown", {"category": "Toilet"}, "option 'category': unknown category 'Toilet'; categories: bench, hat"),
    ("category not a string", {"category": 3}, "unknown category 3; categories:"),
    ("category not found from start", {"start": "train", "category": "absent"}, "is found from viewpoint index"),
    ("category in no episode", {"category": "no episode"}, "no train episode searches for"),
    ("heading nan", {"heading": NAN}, "option 'heading' must be a finite number of radians, not nan"),
    ("heading inf", {"start": "train", "heading": INF}, "option 'heading' must be a finite number"),
    ("heading string", {"heading": "north"}, "not 'north'"),
    ("heading bool", {"heading": False}, "not False"),
]


@pytest.mark.fault(OPTIONS)
@pytest.mark.parametrize("name, options, message", BAD_OPTIONS, ids=[c[0] for c in BAD_OPTIONS])
def test_bad_reset_options(task, env, name: str, options: dict, message: str) -> None:
    options = dict(options)
    if options.get("start") in ("train", "val_unseen"):
        options["start"] = train_start(task, options["start"])
    if options.get("category") == "absent":
        found = np.isfinite(task.dts(np.full(len(task.categories), options["start"]), np.arange(len(task.categories))))
        options["category"] = task.categories[int(np.flatnonzero(~found)[0])]
    if options.get("category") == "no episode":
        used = {e.category for e in task.splits["train"]}
        options["category"] = next(c for c in task.categories if c not in used)
    before = snapshot(env)
    with pytest.raises(InvalidArgumentError) as info:
        env.reset(seed=0, options=options)
    one_line(info.value, "reset:", message)
    assert_unchanged(env, before)


@pytest.mark.fault(OPTIONS)
def test_unknown_category_lists_every_category(task, env) -> None:
    with pytest.raises(InvalidArgumentError) as info:
        env.reset(options={"category": "unicorn"})
    text = one_line(info.value, "'unicorn'")
    assert all(c in text for c in task.categories)


@pytest.mark.fault(OPTIONS, expect="result")
def test_integral_option_values_are_accepted(task, env) -> None:
    _, a = env.reset(seed=0, options={"episode": 3})
    _, b = env.reset(seed=0, options={"episode": np.int32(3)})
    _, c = env.reset(seed=0, options={"episode": 3.0})
    assert a == b == c and a["episode_id"] == task.splits["train"][3].episode_id
    _, d = env.reset(seed=0, options={"start": float(train_start(task)), "heading": np.float32(7.0)})
    assert d["viewpoint"] == task.world.viewpoint_id(train_start(task))


@pytest.mark.fault(OPTIONS, expect="result")
def test_empty_and_none_options_draw_an_episode(env) -> None:
    _, a = env.reset(seed=4, options=None)
    _, b = env.reset(seed=4, options={})
    assert a == b


# ----- constructor arguments -----------------------------------------------------------------------
BAD_ARGS = [
    ("invalid_action", {"invalid_action": "explode"}, "invalid_action must be 'noop' or 'raise', not 'explode'"),
    ("penalty nan", {"invalid_penalty": NAN}, "invalid_penalty must be a finite number, not nan"),
    ("penalty string", {"invalid_penalty": "-1"}, "invalid_penalty must be a finite number"),
    ("action space", {"action_space": "teleport"}, "action_space must be 'panoramic' or 'low_level', not 'teleport'"),
    ("split", {"split": "validation"}, f"unknown split 'validation'; splits: {', '.join(SPLITS)}"),
    ("split thda", {"split": "thda"}, "unknown split 'thda'"),
    ("config and task", {"config": ObjectNavConfig()}, "give a config or a set-up task, not both"),
]


@pytest.mark.fault(ARGUMENTS)
@pytest.mark.parametrize("name, kwargs, message", BAD_ARGS, ids=[c[0] for c in BAD_ARGS])
def test_bad_constructor_arguments(task, name: str, kwargs: dict, message: str) -> None:
    with pytest.raises(InvalidArgumentError) as info:
        gym.make(ENV_ID, task=task, **kwargs)
    one_line(info.value, "ObjectNavEnv:", message)


@pytest.mark.fault(ARGUMENTS)
def test_task_not_set_up() -> None:
    with pytest.raises(InvalidArgumentError) as info:
        gym.make(ENV_ID, task=ObjectNavTask(ObjectNavConfig()))
    one_line(info.value, "after task.setup(None)")
    with pytest.raises(InvalidArgumentError) as info:
        gym.make(ENV_ID, task="objectnav")
    one_line(info.value, "task must be an ObjectNavTask", "'objectnav'")


@pytest.mark.fault(ARGUMENTS)
def test_bad_config_value_names_the_key() -> None:
    cfg = objectnav_config(base=OBJECTNAV_WORLD)
    cfg.task.seen_share = 1.5
    with pytest.raises(ConfigError) as info:
        gym.make(ENV_ID, config=cfg)
    one_line(info.value, "seen_share", "1.5")
