"""Settings of ``langnav train speaker``: the speaker's config groups, its option rules and its moved keys.

The task, world, data and text groups are the follower's R2R route settings
(:mod:`langnav.tasks.kit.route_config`); the model group is the speaker's
(:class:`~langnav.models.speaker.SpeakerConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from langnav.config_moves import Moved
from langnav.config_rules import Needs, unused
from langnav.models.speaker import SpeakerConfig
from langnav.tasks.kit.config_shape import ROUTE_WORLD_MOVES
from langnav.tasks.kit.route_config import RL_FIELDS, ROUTE_RULES, R2RDataConfig, R2RTaskConfig
from langnav.tasks.stages import StageConfig, TrainConfig
from langnav.text.config import TextConfig
from langnav.world.config import WorldConfig


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=64,
        stages=[StageConfig(name="speaker", iterations=3000, feedback="teacher")],
        eval_every=500,
        checkpoint_every=500,
        select_metric="val_unseen/BLEU",
    )


@dataclass
class SpeakerTaskConfig:
    """Everything ``langnav train speaker`` reads."""

    moved_keys: ClassVar[tuple[Moved, ...]] = (
        *ROUTE_WORLD_MOVES,
        # The speaker read model.max_words (default 80) where the follower reads text.max_length; its
        # own text.max_length was never read, so a saved config's model.max_words replaces it.
        Moved("model.max_words", "text.max_length", overwrite=True),
    )
    """The follower's world moves (``data.world`` → ``world.source``, ``data.synth.houses`` →
    ``world.houses``...) and the speaker's longest instruction, ``model.max_words`` → ``text.max_length``."""

    train: TrainConfig = field(default_factory=_default_train)
    model: SpeakerConfig = field(default_factory=SpeakerConfig)
    task: R2RTaskConfig = field(default_factory=R2RTaskConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    data: R2RDataConfig = field(default_factory=R2RDataConfig)
    text: TextConfig = field(default_factory=TextConfig)
    """Vocabulary, word vectors and ``max_length``: the tokens of a target instruction kept in
    training and the most a generated one has (including ``<EOS>``)."""


OPTION_RULES = (
    *ROUTE_RULES,
    *unused("task", RL_FIELDS, "they are the follower's IL + RL rewards; the speaker has no RL stage"),
    Needs("model.grounding", "model.landmark_head", (True,)),
)
"""Settings the speaker does not read, or reads only with another (:mod:`langnav.config_rules`)."""
