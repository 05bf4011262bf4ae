"""``langnav/FindObject-v0``: passes Gymnasium's checker; the oracle finds the described instance
(SR 1, SPL 1) and is rewarded for it; the request's words are its tokens; a masked action is a
penalised no-op; bad arguments and steps out of turn are clear errors."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import langnav  # noqa: F401  (registers the environments)
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.tasks.find.data import FindDataConfig
from langnav.tasks.find.gym_env import FindObjectEnv
from langnav.text.tokenizer import tokenize
from tests.tasks.find.conftest import WORLD

DATA = FindDataConfig(train_episodes=20, val_episodes=10)


@pytest.fixture(scope="module")
def env() -> FindObjectEnv:
    return FindObjectEnv("val_unseen", WORLD, DATA)


def test_the_env_passes_the_checker_and_is_registered(env: FindObjectEnv) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports problems as warnings
        check_env(env, skip_render_check=True)
    made = gym.make("langnav/FindObject-v0", split="test", world=WORLD, data=DATA)
    assert made.spec.max_episode_steps == 60
    obs, info = made.reset(seed=0)
    assert made.observation_space.contains(obs) and info["request"]


def test_the_oracle_finds_the_described_instance(env: FindObjectEnv) -> None:
    for i in range(len(env.episodes)):
        obs, info = env.reset(options={"episode": i})
        said = tokenize(info["request"])[: env.max_words]
        ids = [int(t) for t in obs["request"] if t]
        assert len(ids) == len(said) and all(env.words[t] == w or t == 1 for t, w in zip(ids, said))
        total, done = 0.0, False
        for _ in range(60):
            obs, reward, done, truncated, info = env.step(env.oracle_action())
            total += reward
            assert env.observation_space.contains(obs)
            if done:
                break
        assert done and info["success"] and info["metrics"]["SR"] == 1.0 and info["metrics"]["SPL"] == pytest.approx(1.0, abs=1e-6)
        assert total > 9.0 and info["distance_to_success"] == 0.0


def test_masked_actions_steps_out_of_turn_and_bad_arguments(env: FindObjectEnv) -> None:
    obs, _ = env.reset(options={"episode": 0})
    masked = np.flatnonzero(obs["action_mask"] == 0)
    if len(masked):
        again, reward, done, _, info = env.step(int(masked[0]))
        assert reward == env.invalid_penalty and not done and info["invalid_action"] and np.array_equal(again["request"], obs["request"])
    with pytest.raises(InvalidActionError):
        env.step(0.5)
    env.step(0)
    with pytest.raises(InvalidActionError, match="after the episode ended"):
        env.step(1)
    with pytest.raises(InvalidArgumentError, match="unknown split"):
        FindObjectEnv("nowhere", WORLD, DATA)
    with pytest.raises(InvalidArgumentError, match="option 'episode'"):
        env.reset(options={"episode": 10_000})
    with pytest.raises(InvalidArgumentError, match="unknown option"):
        env.reset(options={"start": 3})
