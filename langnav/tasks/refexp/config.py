"""What ``langnav train refexp`` / ``langnav eval refexp`` read: :class:`RefexpConfig`.

Its groups: ``world`` (the procedural houses whose views are the scenes; the keys of a real world are
refused), ``text`` (``min_count``, ``max_length`` and ``embeddings``, one of :data:`EMBEDDINGS`:
:func:`check_embeddings`; ``vocab`` and ``freeze_embeddings`` are refused), ``scenes`` (which scenes
are built: :class:`~langnav.tasks.refexp.data.SceneConfig`), ``loss`` (softmax cross-entropy,
the triplet hinge or both: :class:`RefexpLossConfig`), ``model`` (the listener:
:class:`~langnav.models.listener.ListenerConfig`) and ``train`` (one stage, the checkpoint picked by
``val/accuracy``). :data:`OPTION_RULES` refuses the settings the listener does not read;
``RefexpConfig.moved_keys`` says where the keys of the older shape went.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, ClassVar, Literal

from langnav.config import NonNegFloat, PosFloat, Probability, Range
from langnav.config_moves import Moved
from langnav.config_rules import Needs
from langnav.models.listener import ListenerConfig
from langnav.tasks.kit.config_shape import no_text, procedural_only, synth_moves
from langnav.tasks.refexp.data import SceneConfig
from langnav.tasks.stages import StageConfig, TrainConfig
from langnav.text.config import TextConfig
from langnav.world.config import WorldConfig

EMBEDDINGS = ("learned", "glove")
"""The ``text.embeddings`` the listener supports: learned from scratch, or initialised from GloVe 6B-50d."""


@dataclass
class RefexpLossConfig:
    """Which loss, and its settings."""

    kind: Literal["ce", "hinge", "both"] = "ce"
    """``ce`` (softmax cross-entropy), ``hinge`` (triplet, visual + language negatives) or ``both``."""
    margin: NonNegFloat = 0.1
    """Hinge margin on cosine scores."""
    visual_weight: NonNegFloat = 1.0
    """Weight of the visual-negative hinge term."""
    language_weight: NonNegFloat = 1.0
    """Weight of the language-negative hinge term."""
    same_category_prob: Probability = 0.5
    """Probability that a visual negative is of the target's category (when the scene has one)."""
    negatives: Annotated[int, Range(ge=1, le=32)] = 1
    """Negatives of each kind per scene for the hinge terms: ``negatives`` visual negatives drawn
    from the scene (with replacement) and the expressions of as many other scenes of the batch,
    each term the mean over them (Yu et al.: 1; cross-entropy always reads every candidate)."""
    scale: PosFloat = 10.0
    """Cosines are multiplied by this before the softmax of the cross-entropy."""


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=64,
        stages=[StageConfig(name="listener", iterations=3000)],
        eval_every=500,
        checkpoint_every=500,
        log_every=100,
        select_metric="val/accuracy",
        threads=1,
    )


def _text() -> TextConfig:
    # Every training word is kept; the annotator's expressions have at most about 12 words.
    return TextConfig(max_length=24, min_count=1)


def glove_as_embeddings(glove: bool) -> str:
    """"glove" for true, "learned" for false."""
    return "glove" if glove else "learned"


@dataclass
class RefexpConfig:
    """Everything ``langnav train refexp`` reads."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """Procedural houses (the scenes are their views)."""
    text: TextConfig = field(default_factory=_text)
    """``min_count`` (default 1), ``max_length`` (expression tokens kept, ``<EOS>`` included;
    default 24) and ``embeddings`` (``"learned"`` or ``"glove"``: GloVe 6B-50d, which makes the
    word size 50); ``vocab`` and ``freeze_embeddings`` are refused."""
    scenes: SceneConfig = field(default_factory=SceneConfig)
    loss: RefexpLossConfig = field(default_factory=RefexpLossConfig)
    model: ListenerConfig = field(default_factory=ListenerConfig)
    train: TrainConfig = field(default_factory=_default_train)

    moved_keys: ClassVar[tuple[Moved, ...]] = (
        *synth_moves(),
        Moved("max_length", "text.max_length"),
        Moved("model.glove", "text.embeddings", convert=glove_as_embeddings),
    )
    """Where the keys of the older shape went (``synth.*``: houses to ``world``, routes dropped;
    ``max_length``: ``text.max_length``; ``model.glove``: ``text.embeddings``)."""


OPTION_RULES = (
    *procedural_only("the listener's scenes are views of the procedural houses, whose objects are known"),
    *no_text("the listener builds its vocabulary from its training expressions and always trains its word embeddings", keep=("min_count", "max_length", "embeddings")),
    Needs("loss.scale", "loss.kind", ("ce", "both")),
    *(Needs(f"loss.{k}", "loss.kind", ("hinge", "both")) for k in ("margin", "visual_weight", "language_weight", "same_category_prob")),
)
"""Settings the listener does not read, or reads only with another (:mod:`langnav.config_rules`)."""


def check_embeddings(cfg: RefexpConfig) -> None:
    """``text.embeddings`` must be one the listener supports (:data:`EMBEDDINGS`), else a
    :class:`~langnav.config.ConfigError` naming where it was set."""
    from langnav.config import ConfigError
    from langnav.config_rules import user_source

    value = cfg.text.embeddings
    if value not in EMBEDDINGS:
        where = user_source(cfg, "text.embeddings") or "config"
        raise ConfigError(f"{where}: 'text.embeddings' is {value!r}, which the listener does not support: "
                          f"set it to {' or '.join(map(repr, EMBEDDINGS))} (GloVe 6B-50d)")
