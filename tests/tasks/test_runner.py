"""The one episodic rollout runner and its choosers, on generated graphs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from langnav.env import BatchNavEnv, EnvConfig
from langnav.models.outputs import StepOutput
from langnav.tasks import runner
from langnav.world.generated import random_world
from langnav.world.routes import sample_routes


@pytest.fixture(scope="module")
def world():
    return random_world(4, seed=3)


class Uniform:
    """An agent with equal logits on every valid action; counts its advance calls."""

    def __init__(self) -> None:
        self.advanced = 0

    def act(self, obs, active=None):
        mask = torch.from_numpy(obs["action_mask"])
        return StepOutput(torch.zeros(mask.shape).masked_fill(~mask, float("-inf")), None)

    def advance(self, out, actions):
        self.advanced += 1


def test_teacher_reaches_every_goal_by_the_shortest_path(world):
    routes = sample_routes(world, 20, np.random.default_rng(0))
    starts = np.array([r[0] for r in routes])
    goals = np.array([r[-1] for r in routes])
    env = BatchNavEnv(world, None, EnvConfig(panorama=False))
    choose = runner.Teacher(goals)
    env = runner.run_episodes(env, None, choose, starts, np.zeros(len(starts)))
    np.testing.assert_array_equal(env.viewpoint, goals)
    assert [len(t) - 1 for t in env.trajectory_indices()] == [int(h) for h in world.hops(starts, goals)]
    assert choose.target is not None and set(choose.target.tolist()) <= {-1, 0}  # the last step: ended or STOP


def test_follow_walks_the_given_routes(world):
    routes = sample_routes(world, 12, np.random.default_rng(1))
    grid = np.full((len(routes), max(len(r) for r in routes)), -1)
    for i, r in enumerate(routes):
        grid[i, : len(r)] = r
    env = runner.run_episodes(BatchNavEnv(world, None, EnvConfig(panorama=False)), None, runner.follow(grid), grid[:, 0])
    for walked, r in zip(env.trajectory_indices(), routes):
        np.testing.assert_array_equal(walked, r)


def test_follow_names_a_route_that_jumps(world):
    n = int(world.sizes[0])  # scan 0 holds global viewpoints 0..n-1
    far = np.flatnonzero(world.hops(np.zeros(n, dtype=np.int64), np.arange(n)) >= 2)[0]
    grid = np.array([[0, far]])
    with pytest.raises(ValueError, match="route 0: step 0 moves between non-adjacent viewpoints"):
        runner.run_episodes(BatchNavEnv(world, None, EnvConfig(panorama=False)), None, runner.follow(grid), grid[:, 0])


def test_greedy_and_samples_groups_and_on_step_sees_every_decision(world):
    k, b = 3, 4
    starts = np.repeat(np.flatnonzero(world.degree > 1)[:b], k)
    agent = Uniform()
    seen = []
    env = BatchNavEnv(world, None, EnvConfig(panorama=False, max_steps=5))
    choose = runner.greedy_and_samples(k, generator=torch.Generator().manual_seed(0))
    runner.run_episodes(env, agent, choose, starts, on_step=lambda out, act, obs, e: seen.append((act.copy(), (~e.done).copy())))
    assert agent.advanced == len(seen) >= 1
    first = seen[0][0]
    # argmax of equal logits is STOP (action 0) for the greedy member of each group
    assert (first[::k] == 0).all()
    for act, live in seen:
        assert (act[~live] == -1).all()  # ended agents are given IGNORE


def test_mix_follows_the_teacher_with_its_probability(world):
    routes = sample_routes(world, 64, np.random.default_rng(2))
    starts, goals = np.array([r[0] for r in routes]), np.array([r[-1] for r in routes])
    env = BatchNavEnv(world, None, EnvConfig(panorama=False))
    env.reset(starts)
    out = Uniform().act(env.observe())
    always = runner.Mix(goals, 1.0, np.random.default_rng(0))
    np.testing.assert_array_equal(always(out, env), env.shortest_path_actions(goals))
    never = runner.Mix(goals, 0.0, np.random.default_rng(0))
    acts = never(out, env)
    assert never.target is not None and (acts != never.target).any()
    with pytest.raises(Exception, match="temperature"):
        runner.sample(temperature=0.0)
