"""Settings of ``langnav train pointnav``: episodes, success and rewards, the route rule of the
episodes, the policy, the on-policy trainer; the option rules and the moved keys of older configs."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Annotated, ClassVar, Literal

from langnav.config import EpisodeSteps, PosFloat, Range
from langnav.config_moves import Moved
from langnav.config_rules import Derived
from langnav.models.policy import CandidatePolicyConfig
from langnav.tasks.kit.config_shape import no_text, procedural_only, synth_moves
from langnav.tasks.measures import GOAL_TERMS
from langnav.tasks.stages import PPOConfig, TrainConfig, on_policy_train
from langnav.text.config import TextConfig
from langnav.world.config import RouteConfig, WorldConfig
from langnav.world.houses.synth import MAX_INSTRUCTIONS, MAX_ROUTES


@dataclass
class PointNavTaskConfig:
    """Episodes, success and rewards."""

    success_radius: PosFloat = 3.0
    """STOP within this shortest-path distance (m) of the goal succeeds."""
    max_steps: EpisodeSteps = 30
    """Actions before an episode is truncated."""
    action_space: Literal["panoramic", "low_level"] = "panoramic"
    """``"panoramic"`` or ``"low_level"``."""
    rewards: dict[str, float] = field(default_factory=lambda: {"distance_progress": 1.0, "success": 2.5, "slack": -0.01})
    """Weights of the reward terms (:data:`langnav.tasks.measures.GOAL_TERMS`)."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """Reward weights must name reward terms."""
        unknown = sorted(set(self.rewards) - set(GOAL_TERMS))
        if unknown:
            yield "rewards", f"has an unknown reward term {unknown[0]!r} (terms: {', '.join(GOAL_TERMS)})"


def _default_train() -> TrainConfig:
    return on_policy_train(400_000, PPOConfig(num_envs=32, rollout_steps=32))


@dataclass
class PointNavDataConfig(RouteConfig):
    """The route rules: the training start/goal pairs follow ``min_hops``, ``max_hops`` and
    ``min_distance_m``; evaluation episodes are the houses' val_seen / val_unseen routes (the
    routes and their instructions are drawn as the benchmark's, so all six keys decide them)."""

    train_routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 1
    """Routes in train (drawn, though training samples its own start/goal pairs: they advance the
    generator's random draws, so they decide the evaluation routes too)."""
    val_routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 300
    """Routes in each of val_seen, val_unseen and test: the evaluation episodes of val_seen and val_unseen."""
    instructions_per_route: Annotated[int, Range(ge=1, le=MAX_INSTRUCTIONS)] = 1
    """Instructions drawn per route (never read by the agent; they advance the random draws)."""


@dataclass
class PointNavConfig:
    """Everything ``langnav train pointnav`` reads."""

    train: TrainConfig = field(default_factory=_default_train)
    model: CandidatePolicyConfig = field(default_factory=CandidatePolicyConfig)
    task: PointNavTaskConfig = field(default_factory=PointNavTaskConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    """Procedural houses."""
    data: PointNavDataConfig = field(default_factory=PointNavDataConfig)
    """The route rule of the episodes; evaluation episodes are the houses' val_seen / val_unseen routes."""
    text: TextConfig = field(default_factory=TextConfig)
    """Not read (every key refused): a point goal has no words."""

    moved_keys: ClassVar[tuple[Moved, ...]] = synth_moves(routes="data")
    """Where the keys of the older shape went (``synth.*``: houses to ``world``, routes to ``data``)."""


OPTION_RULES = (
    Derived("model.action_space", by="task.action_space", why="the policy is built for the task's action space"),
    *procedural_only("point-goal navigation runs in the procedural houses and sees no view features"),
    *no_text("point-goal navigation reads no language"),
)
"""Settings point-goal navigation does not read, or takes from another (:mod:`langnav.config_rules`)."""
