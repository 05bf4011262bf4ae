"""Settings of the R2R task shared by evaluation, baselines and (later) training."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, Literal

from langnav.config import MAX_EPISODE_STEPS, EpisodeSteps, NonNegFloat, PosFloat, Range


@dataclass
class R2RTaskConfig:
    """R2R task settings."""

    success_radius: PosFloat = 3.0
    """An episode succeeds when the agent stops within this shortest-path distance (m) of the goal."""
    max_steps: EpisodeSteps = 30
    """Panoramic actions an agent may take before its episode is truncated."""
    random_min_steps: Annotated[int, Range(ge=0, le=MAX_EPISODE_STEPS)] = 4
    """Fewest moves the random baseline makes (R2R routes have 4–6 edges)."""
    random_max_steps: Annotated[int, Range(ge=0, le=MAX_EPISODE_STEPS)] = 6
    """Most moves the random baseline makes."""
    step_reward: Literal["sign", "distance"] = "sign"
    """IL + RL stages: the reward of a move, the reduction of the shortest-path distance to the
    goal — its sign (±1, 0 when unchanged; as R2R-EnvDrop) or in metres."""
    success_reward: NonNegFloat = 3.0
    """IL + RL stages: the reward of a STOP within ``success_radius`` of the goal."""
    failure_penalty: NonNegFloat = 3.0
    """IL + RL stages: the penalty of a STOP farther away (truncated episodes get none; their
    return is bootstrapped from the critic)."""
    walk_penalty: NonNegFloat = 0.0
    """IL + RL stages: a further reward of −``walk_penalty`` per metre a move walks. On a graph map
    a jump walks the whole known path, and without a cost per metre the discount per decision makes
    long jumps pay (fewer decisions to the goal)."""

    active_only: bool = False
    """Rollouts run the follower only for the agents whose episode has not ended (the same
    decisions, faster when episodes end at different steps, as sampled and IL + RL rollouts do;
    dropout masks are then drawn for fewer agents, so runs differ from ``false`` in their random
    draws). Off by default, so earlier runs reproduce bit for bit."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """The random baseline's range of moves must not be empty."""
        if self.random_max_steps < self.random_min_steps:
            yield "random_max_steps", f"must be >= random_min_steps ({self.random_min_steps})"
