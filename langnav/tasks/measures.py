"""Measures of the environment state that tasks build success and rewards from.

The environment is reward-free; a task owns

* **one success measure**, used by its training, its evaluation and its Gymnasium env alike —
  for goal-reaching tasks :class:`StopWithin`: the agent STOPs within ``radius`` metres of
  shortest-path distance of the goal (the boundary counts; R2R: 3 m);
* **named reward terms**, each a function of the step's measures, weighted in the task's config
  and logged one by one (:data:`REWARD_TERMS`):

  ============================  ===================================================================
  ``distance_progress``         d(s_t, goal) − d(s_{t+1}, goal): metres of shortest path gained
  ``success``                   1 on a STOP that succeeds
  ``failure``                   1 on a STOP that does not (weight it negative)
  ``slack``                     1 on every step (weight it slightly negative: a time penalty)
  ============================  ===================================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from langnav.errors import LangnavError
from langnav.world import World


@dataclass(frozen=True)
class StopWithin:
    """Success: STOP within ``radius`` metres (shortest-path distance) of the goal."""

    radius: float

    def __post_init__(self) -> None:
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise LangnavError(f"success radius must be a positive number of metres, not {self.radius!r}")

    def within(self, distance: np.ndarray) -> np.ndarray:
        """Whether each distance to the goal (metres) is within the radius."""
        return np.asarray(distance) <= self.radius

    def __call__(self, world: World, viewpoints: np.ndarray, goals: np.ndarray, stopped: np.ndarray | None = None) -> np.ndarray:
        """Whether each agent at ``viewpoints`` (global) succeeded: within the radius of its goal
        and, where ``stopped`` is given, having chosen STOP there (an episode cut by the step
        limit then fails)."""
        ok = self.within(world.distance(np.asarray(viewpoints), np.asarray(goals)))
        return ok if stopped is None else ok & np.asarray(stopped, dtype=bool)


@dataclass
class StepMeasures:
    """What reward terms see of one env step, per agent (arrays of shape (B,))."""

    distance_before: np.ndarray
    distance_after: np.ndarray
    stopped: np.ndarray
    success: np.ndarray
    active: np.ndarray


REWARD_TERMS = {
    "distance_progress": lambda m: np.where(m.active, m.distance_before - m.distance_after, 0.0),
    "success": lambda m: (m.stopped & m.success).astype(np.float64),
    "failure": lambda m: (m.stopped & ~m.success).astype(np.float64),
    "slack": lambda m: m.active.astype(np.float64),
}
"""Reward terms by name (see the module docstring)."""


def check_reward_weights(weights: Mapping[str, float], *, where: str = "task.rewards") -> None:
    """An unknown reward term is an error listing the valid ones."""
    unknown = sorted(set(weights) - set(REWARD_TERMS))
    if unknown:
        raise LangnavError(f"{where}: unknown reward term {unknown[0]!r}; terms: {', '.join(REWARD_TERMS)}")
    bad = [k for k, v in weights.items() if not math.isfinite(float(v))]
    if bad:
        raise LangnavError(f"{where}: weight of {bad[0]!r} must be a finite number")


def rewards(weights: Mapping[str, float], measures: StepMeasures) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The weighted reward per agent and every weighted term on its own (for the log)."""
    check_reward_weights(weights)
    terms = {name: float(w) * REWARD_TERMS[name](measures) for name, w in weights.items()}
    total = np.zeros(len(measures.active)) if not terms else np.sum(list(terms.values()), axis=0)
    return total, terms
