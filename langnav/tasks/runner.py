"""The one episodic rollout runner: drives the batched env for any agent, with a pluggable action choice.

:func:`run_episodes` resets B agents, then until every episode has ended: asks the agent for its
decision (a :class:`~langnav.models.outputs.StepOutput`, or nothing for a scripted walk), lets a
*chooser* pick the actions, calls ``on_step`` (losses, log-probabilities, feature gathering),
feeds the actions back to the agent and steps the env. Ended agents get ``IGNORE``.

Choosers (``choose(out, env) -> actions``; :class:`Teacher` and :class:`Mix` also keep the step's
teacher actions in ``target`` for an imitation loss):

==========================  =======================================================================
:class:`Teacher`            the shortest-path action towards given goals
:func:`argmax`              the policy's most likely action
:func:`sample`              a sample of the policy (temperature, generator)
:class:`Mix`                per agent and step the teacher with probability p, else a sample
:func:`greedy_and_samples`  in each group of k agents the first takes the argmax, the others sample
:func:`follow`              the next viewpoint of given routes, STOP at their end
:func:`decided`             the actions a :class:`Decider` agent picked itself
==========================  =======================================================================

A :class:`Decider` is an agent that picks its actions from the observation itself (a rule, or a
policy run outside the runner): the R2R random-walk baseline and object search's choosers run so.

Used by follower training and evaluation, the R2R baselines, pragmatic proposals, the REPL (an
episode with no goal), the speaker's route features and object search's evaluation, baselines and
verifier-gated episodes. On-policy tasks with auto-reset (continuous rollouts for PPO)
collect with their own loop, since their episodes do not end together.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
import torch

from langnav.env import IGNORE, STOP, BatchNavEnv
from langnav.errors import LangnavError
from langnav.models.outputs import StepOutput

Chooser = Callable[[StepOutput | None, BatchNavEnv], np.ndarray]
"""Picks one action per agent from the agent's decision and the env state."""


class Agent(Protocol):
    """What the runner drives: ``act`` decides from an observation, ``advance`` takes the chosen
    actions (to update recurrent state and the previous-action input). ``active`` (B,) marks the
    agents whose episode has not ended; an agent may skip the others' computation (their
    decisions are ignored)."""

    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> StepOutput: ...

    def advance(self, out: StepOutput, actions: np.ndarray) -> None: ...


def run_episodes(
    env: BatchNavEnv,
    agent: Agent | None,
    choose: Chooser,
    starts: np.ndarray,
    headings: np.ndarray | None = None,
    *,
    on_step: Callable[[StepOutput | None, np.ndarray, dict[str, np.ndarray], BatchNavEnv], Any] | None = None,
) -> BatchNavEnv:
    """Run one episode per agent from ``starts`` until all have ended; returns the env (its
    ``trajectories()`` and final state). ``on_step(out, actions, obs, env)`` runs before each step."""
    obs = env.reset(starts, headings)
    while not env.done.all():
        out = agent.act(obs, ~env.done) if agent is not None else None
        act = np.where(env.done, IGNORE, np.asarray(choose(out, env), dtype=np.int64))
        if on_step is not None:
            on_step(out, act, obs, env)
        if agent is not None:
            agent.advance(out, act)
        obs, _, _ = env.step(act)
    return env


class Decider:
    """Base of agents that pick their actions themselves from the observation — a rule (the R2R
    random walk) or a policy run outside the runner (object search's choosers) — so they run
    through :func:`run_episodes` like a model: :meth:`decide` returns the actions, the chooser
    :func:`decided` takes them, and :meth:`advance` sees what was taken (IGNORE for ended agents)."""

    def decide(self, obs: dict[str, np.ndarray], active: np.ndarray | None) -> np.ndarray:
        """The actions of every agent (those of ended agents are ignored)."""
        raise NotImplementedError

    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> StepOutput:
        """The decision as a :class:`StepOutput` carrying the actions (``extras["actions"]``)."""
        actions = np.asarray(self.decide(obs, active), dtype=np.int64)
        return StepOutput(torch.empty(0), None, extras={"actions": torch.from_numpy(actions)})

    def advance(self, out: StepOutput, actions: np.ndarray) -> None:
        """The actions taken (by default nothing to update)."""


def decided(out: StepOutput, env: BatchNavEnv) -> np.ndarray:
    """The chooser of a :class:`Decider`: the actions it decided."""
    return out.extras["actions"].numpy()


# ----- choosers ------------------------------------------------------------------------------------
class Teacher:
    """The shortest-path action towards global ``goals`` (STOP there). ``target`` keeps this
    step's teacher actions, so an imitation loss can reuse them.

    ``goals`` is one array for the whole episode, or a function of the env giving each step's
    goals (e.g. the nearest of several targets from where each agent stands now)."""

    def __init__(self, goals: np.ndarray | Callable[[BatchNavEnv], np.ndarray]) -> None:
        self.goals = goals
        self.target: np.ndarray | None = None

    def __call__(self, out: StepOutput | None, env: BatchNavEnv) -> np.ndarray:
        goals = self.goals(env) if callable(self.goals) else self.goals
        self.target = env.shortest_path_actions(goals)
        return self.target


def argmax(out: StepOutput, env: BatchNavEnv) -> np.ndarray:
    """The most likely action."""
    return out.logits.argmax(1).numpy()


def sample(*, temperature: float = 1.0, generator: torch.Generator | None = None) -> Chooser:
    """A sample of the policy at ``temperature``."""
    if not temperature > 0:
        raise LangnavError(f"sampling temperature must be positive, not {temperature}")

    def choose(out: StepOutput, env: BatchNavEnv) -> np.ndarray:
        probs = torch.softmax(out.logits.detach() / temperature, 1)
        return torch.multinomial(probs, 1, generator=generator).squeeze(1).numpy()

    return choose


class Mix(Teacher):
    """Per agent and step: the teacher with probability ``teacher_prob``, else a policy sample
    (``target`` keeps the teacher's actions of this step)."""

    def __init__(self, goals: np.ndarray | Callable[[BatchNavEnv], np.ndarray], teacher_prob: float, rng: np.random.Generator) -> None:
        super().__init__(goals)
        self.teacher_prob, self.rng, self.draw = teacher_prob, rng, sample()

    def __call__(self, out: StepOutput, env: BatchNavEnv) -> np.ndarray:
        target = super().__call__(out, env)
        sampled = self.draw(out, env)
        return np.where(self.rng.random(len(target)) < self.teacher_prob, target, sampled)


def greedy_and_samples(k: int, *, temperature: float = 1.0, generator: torch.Generator | None = None) -> Chooser:
    """Agents come in groups of ``k`` (the same episode repeated): the first of each group takes the
    argmax, the other ``k - 1`` sample."""
    draw = sample(temperature=temperature, generator=generator)

    def choose(out: StepOutput, env: BatchNavEnv) -> np.ndarray:
        greedy = (np.arange(env.batch_size) % k) == 0
        return np.where(greedy, argmax(out, env), draw(out, env))

    return choose


def follow(routes: np.ndarray) -> Chooser:
    """Walk given routes: ``routes`` (B, T) global viewpoints padded with -1; STOP at the end.

    Panoramic action space only (a move is the candidate slot of the next viewpoint)."""

    def choose(out: StepOutput | None, env: BatchNavEnv) -> np.ndarray:
        t = np.minimum(env.steps + 1, routes.shape[1] - 1)
        nxt = routes[np.arange(env.batch_size), t]
        moving = (env.steps + 1 < routes.shape[1]) & (nxt >= 0)
        slot = np.where(moving, env.world.candidate_slot(env.viewpoint, np.maximum(nxt, 0)), -1)
        bad = moving & (slot < 0) & ~env.done
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"route {i}: step {int(env.steps[i])} moves between non-adjacent viewpoints")
        return np.where(moving, slot + 1, STOP)

    return choose


FEEDBACK = ("teacher", "student", "mix", "argmax")
"""The ``feedback`` of a supervised rollout (:func:`feedback_chooser`)."""


def feedback_chooser(feedback: str, goals: np.ndarray, *, teacher_prob: float = 0.5, rng: np.random.Generator | None = None) -> Chooser:
    """The chooser of a rollout's ``feedback`` towards ``goals``: ``teacher`` (:class:`Teacher`),
    ``student`` (:func:`sample`), ``mix`` (:class:`Mix` with ``teacher_prob``) or ``argmax``."""
    if feedback == "teacher":
        return Teacher(goals)
    if feedback == "argmax":
        return argmax
    if feedback == "student":
        return sample()
    if feedback == "mix":
        return Mix(goals, teacher_prob, rng)
    raise LangnavError(f"unknown feedback {feedback!r} ({', '.join(FEEDBACK)})")
