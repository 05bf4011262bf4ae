"""Settings of ``langnav train r2r``: the follower's config groups, its option rules and its moved keys.

The task, world, data and text groups are the R2R route settings of the kit
(:mod:`langnav.tasks.kit.route_config`); the model group is the follower's
(:class:`~langnav.models.follower.FollowerConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from langnav.config_moves import Moved
from langnav.config_rules import Needs
from langnav.models.follower import FollowerConfig
from langnav.tasks.kit.config_shape import ROUTE_WORLD_MOVES
from langnav.tasks.kit.route_config import RL_FIELDS, ROUTE_RULES, R2RDataConfig, R2RTaskConfig
from langnav.tasks.stages import StageConfig, TrainConfig
from langnav.text.config import TextConfig
from langnav.world.config import WorldConfig


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=64,
        # Teacher forcing, then mixed feedback (each step follows the teacher or a sample of the
        # policy with probability 1/2). Pure student forcing never learned to stop here (see
        # docs/results/r2r-procedural.md); the mix fixes teacher forcing's exposure bias: +19 points val_unseen SR.
        stages=[
            StageConfig(name="teacher", iterations=1200, feedback="teacher"),
            StageConfig(name="mix", iterations=1200, feedback="mix", teacher_prob=0.5),
        ],
        eval_every=600,
        checkpoint_every=600,
    )


@dataclass
class R2RFollowerConfig:
    """Everything ``langnav train r2r`` reads."""

    moved_keys: ClassVar[tuple[Moved, ...]] = ROUTE_WORLD_MOVES
    """The world settings that were in ``data`` before every task got a ``world`` group
    (``data.world`` → ``world.source``, ``data.synth.houses`` → ``world.houses``,
    ``data.synth.train_routes`` → ``data.train_routes``...)."""

    train: TrainConfig = field(default_factory=_default_train)
    model: FollowerConfig = field(default_factory=FollowerConfig)
    task: R2RTaskConfig = field(default_factory=R2RTaskConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    data: R2RDataConfig = field(default_factory=R2RDataConfig)
    text: TextConfig = field(default_factory=TextConfig)


def _il_rl(stages: list[StageConfig]) -> bool:
    return any(st.feedback == "il_rl" for st in stages)


OPTION_RULES = (
    *ROUTE_RULES,
    *(Needs(f"task.{k}", "train.stages", test=_il_rl, wants="has an IL + RL stage (feedback il_rl)") for k in RL_FIELDS),
    Needs("model.map_size", "model.graph_map", (True,)),
)
"""Settings the follower does not read, or reads only with another (:mod:`langnav.config_rules`)."""
