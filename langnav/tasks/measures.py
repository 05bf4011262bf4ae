"""Measures of the environment state that tasks build success and rewards from.

The environment is reward-free; a task owns

* **one success measure**, used by its training, its evaluation and its Gymnasium env alike —
  for goal-reaching tasks :class:`StopWithin`: the agent STOPs within ``radius`` metres of
  shortest-path distance of the goal (the boundary counts; R2R: 3 m);
* **named reward terms** from the one registry :data:`REWARD_TERMS`, each a function of the step's
  measures (:class:`StepMeasures`), weighted in the task's config (a recipe is a dict of weights:
  data) and logged one by one; a task offers the terms its measures support:

  ============================  ===================================================================
  ``distance_progress``         d(s_t, goal) − d(s_{t+1}, goal): metres of shortest path gained
  ``progress``                  the same for agents whose episodes never pause (object search's name)
  ``distance_progress_sign``    its sign on a move (±1, 0 when unchanged; R2R-EnvDrop's reward)
  ``success``                   1 on a STOP that succeeds
  ``failure``                   1 on a STOP that does not (weight it negative)
  ``slack``                     1 on every step (weight it slightly negative: a time penalty)
  ``walked``                    metres a move walked (a jump on a graph map walks its whole path)
  ``progress_after_seen``       ``progress`` once the goal has been detected (object search)
  ``exploration``               the share of the house newly seen (object search)
  ``exploration_until_seen``    ``exploration`` until the goal is detected
  ``goal_seen``                 1 on the step the goal is first detected
  ``largest_goal_box``          the goal's detected share when it is the largest so far (RTNet)
  ``idle``                      1 on a step that neither succeeds nor sees a larger goal box
  ============================  ===================================================================

  The object-search terms read the task's own measures in :attr:`StepMeasures.extra`
  (``explored``, ``was_seen``, ``now_seen``, ``box``, ``larger``).

and the efficiency measures every task reports the same way (Anderson et al. 2018; Datta et al.
2020), per episode, with ``l`` the shortest-path length from the start to the goal and ``L`` the
length walked:

* :func:`path_weight` ``l / max(L, l)``, 1 when both are 0 (start on the goal and never move);
* :func:`spl` ``S · l / max(L, l)`` (0 for a failure, even where the ratio is undefined);
* :func:`soft_spl` ``(1 − d_T / l) · l / max(L, l)`` clipped to [0, 1] (progress instead of
  success), ``S`` where ``l = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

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
    """The agent chose STOP on this step (acting agents only)."""
    success: np.ndarray
    """The success measure holds where the agent stands (a STOP there succeeds)."""
    active: np.ndarray
    walked: np.ndarray | None = None
    """Metres this step walked (the ``walked`` term)."""
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    """A task's own measures that its terms read (see the module docstring)."""


def _gain(m: StepMeasures) -> np.ndarray:
    return m.distance_before - m.distance_after


def _moved(m: StepMeasures) -> np.ndarray:
    return m.active & ~m.stopped


REWARD_TERMS: dict[str, Callable[[StepMeasures], np.ndarray]] = {
    "distance_progress": lambda m: np.where(_moved(m), _gain(m), 0.0),
    "progress": _gain,
    "distance_progress_sign": lambda m: np.where(_moved(m), np.sign(_gain(m)), 0.0),
    "success": lambda m: (m.stopped & m.success).astype(np.float64),
    "failure": lambda m: (m.stopped & ~m.success).astype(np.float64),
    "slack": lambda m: m.active.astype(np.float64),
    "walked": lambda m: np.where(_moved(m), m.walked, 0.0),
    "progress_after_seen": lambda m: np.where(m.extra["was_seen"], _gain(m), 0.0),
    "exploration": lambda m: m.extra["explored"],
    "exploration_until_seen": lambda m: np.where(m.extra["was_seen"], 0.0, m.extra["explored"]),
    "goal_seen": lambda m: (~m.extra["was_seen"] & m.extra["now_seen"]).astype(np.float64),
    "largest_goal_box": lambda m: np.where(m.extra["larger"], m.extra["box"], 0.0),
    "idle": lambda m: (~(m.stopped & m.success) & ~m.extra["larger"]).astype(np.float64),
}
"""The reward terms by name (see the module docstring)."""
GOAL_TERMS = ("distance_progress", "success", "failure", "slack")
"""The terms of a task whose measures are the distance to a goal and the success measure."""


def check_reward_weights(weights: Mapping[str, float], *, where: str = "task.rewards", terms: Sequence[str] = GOAL_TERMS) -> None:
    """A term the task does not offer (``terms``) is an error listing the ones it does."""
    unknown = sorted(set(weights) - set(terms))
    if unknown:
        raise LangnavError(f"{where}: unknown reward term {unknown[0]!r}; terms: {', '.join(terms)}")
    bad = [k for k, v in weights.items() if not math.isfinite(float(v))]
    if bad:
        raise LangnavError(f"{where}: weight of {bad[0]!r} must be a finite number")


def rewards(weights: Mapping[str, float], measures: StepMeasures, *, terms: Sequence[str] = GOAL_TERMS) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The weighted reward per agent and every term's unweighted value (the task's ``terms``)."""
    check_reward_weights(weights, terms=terms)
    values = {name: REWARD_TERMS[name](measures) for name in weights}
    weighted = [float(w) * values[name] for name, w in weights.items()]
    total = np.zeros(len(measures.active)) if not weighted else np.sum(weighted, axis=0)
    return total, values


def path_weight(shortest: np.ndarray, walked: np.ndarray) -> np.ndarray:
    """``l / max(L, l)`` per episode, 1 where both are 0 (the module docstring)."""
    shortest, walked = np.asarray(shortest, dtype=np.float64), np.asarray(walked, dtype=np.float64)
    denom = np.maximum(walked, shortest)
    with np.errstate(invalid="ignore"):  # inf / inf towards an unreachable goal: NaN, which spl() zeroes
        return np.where(denom > 0, shortest / np.where(denom > 0, denom, 1.0), 1.0)


def spl(success: np.ndarray, shortest: np.ndarray, walked: np.ndarray) -> np.ndarray:
    """Success weighted by path length per episode: ``path_weight`` where ``success``, else 0."""
    return np.where(np.asarray(success, dtype=bool), path_weight(shortest, walked), 0.0)


def soft_spl(success: np.ndarray, shortest: np.ndarray, walked: np.ndarray, remaining: np.ndarray) -> np.ndarray:
    """SoftSPL per episode: the progress ``1 − remaining / shortest`` (clipped to [0, 1]) weighted
    by ``path_weight``; ``success`` where ``shortest`` is 0."""
    shortest, remaining = np.asarray(shortest, dtype=np.float64), np.asarray(remaining, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        progress = np.clip(1.0 - remaining / np.where(shortest > 0, shortest, 1.0), 0.0, 1.0)
    return np.where(shortest > 0, progress * path_weight(shortest, walked), np.asarray(success, dtype=np.float64))
