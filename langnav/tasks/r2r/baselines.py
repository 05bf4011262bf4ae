"""Baseline agents for R2R, run through the batched environment: stop, random, shortest.

* ``stop``: stops at the start.
* ``random``: walks a random number of moves (``random_min_steps``..``random_max_steps``) to
  uniformly chosen neighbours, avoiding the viewpoint it just left when it can, then stops.
* ``shortest``: the oracle, follows the shortest path to the goal and stops on it.

Each runs through the shared episodic runner (:func:`langnav.tasks.runner.run_episodes`).
"""

from __future__ import annotations

import numpy as np

from langnav.env import IGNORE, STOP, BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.models.outputs import StepOutput
from langnav.tasks import runner
from langnav.tasks.kit.route_config import R2RTaskConfig
from langnav.tasks.kit.episodes import R2REpisode
from langnav.tasks.kit.results import Trajectory
from langnav.world import World

AGENTS = ("stop", "random", "shortest")
"""Names accepted by :func:`run_baseline`."""


def run_baseline(
    name: str,
    world: World,
    episodes: list[R2REpisode],
    config: R2RTaskConfig | None = None,
    *,
    seed: int = 0,
    batch_size: int = 1024,
) -> dict[str, Trajectory]:
    """Trajectories of baseline agent ``name`` on every episode, keyed by instr_id."""
    if name not in AGENTS:
        raise LangnavError(f"unknown baseline agent {name!r}; choose one of {', '.join(AGENTS)}")
    config = config or R2RTaskConfig()
    if name == "shortest" and any(not e.has_reference for e in episodes):
        bad = next(e for e in episodes if not e.has_reference)
        raise LangnavError(f"the shortest-path agent needs goals, but episode {bad.instr_id} has only a start viewpoint")
    rng = np.random.default_rng(seed)
    env = BatchNavEnv(world, None, EnvConfig(action_space="panoramic", max_steps=config.max_steps, panorama=False))
    out: dict[str, Trajectory] = {}
    for lo in range(0, len(episodes), batch_size):
        chunk = episodes[lo : lo + batch_size]
        starts = np.array([world.global_index(e.scan, e.path[0]) for e in chunk])
        goals = np.array([world.global_index(e.scan, e.path[-1]) for e in chunk])
        headings = np.array([e.heading for e in chunk])
        if name == "stop":
            runner.run_episodes(env, None, lambda _out, env: np.full(env.batch_size, STOP), starts, headings)
        elif name == "shortest":
            runner.run_episodes(env, None, runner.Teacher(goals), starts, headings)
        else:
            budget = rng.integers(config.random_min_steps, config.random_max_steps + 1, size=len(chunk))
            runner.run_episodes(env, RandomWalk(budget, rng), runner.decided, starts, headings)
        for e, traj in zip(chunk, env.trajectories()):
            out[e.instr_id] = traj
    return out


class RandomWalk(runner.Decider):
    """The random baseline as a runner agent: agent i moves to a random neighbour
    (:func:`_random_actions`) until it has made ``budget[i]`` moves, then stops."""

    def __init__(self, budget: np.ndarray, rng: np.random.Generator) -> None:
        self.budget, self.rng = budget, rng
        self.moves = np.zeros(len(budget), dtype=np.int64)
        self.previous = np.full(len(budget), -1)

    def decide(self, obs: dict[str, np.ndarray], active: np.ndarray | None) -> np.ndarray:  # noqa: D102 (runner.Decider)
        act = np.where(self.moves >= self.budget, STOP, _random_actions(obs, self.previous, self.rng))
        self.previous = obs["viewpoint"].copy()
        return act

    def advance(self, out: StepOutput, actions: np.ndarray) -> None:  # noqa: D102 (runner.Decider)
        self.moves += actions != IGNORE


def _random_actions(obs: dict[str, np.ndarray], previous: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random navigable neighbour per agent, not the one just left when avoidable."""
    mask = obs["cand_mask"]
    back = obs["cand_viewpoint"] == previous[:, None]
    forward = mask & ~back
    choice_mask = np.where(forward.any(axis=1, keepdims=True), forward, mask)
    scores = np.where(choice_mask, rng.random(mask.shape), -1.0)
    act = scores.argmax(axis=1) + 1
    return np.where(choice_mask.any(axis=1), act, STOP)
