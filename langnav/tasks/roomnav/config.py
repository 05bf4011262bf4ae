"""What ``langnav train roomnav`` / ``langnav eval roomnav`` read: :class:`RoomNavConfig`.

Its groups: ``world`` (the procedural houses; the keys of a real world are refused), ``text`` (the
vocabulary's ``min_count`` and the command length ``max_length``; the other keys are refused),
``data`` (episodes per split, target room types, distance range:
:class:`~langnav.tasks.roomnav.data.RoomNavDataConfig`), ``task`` (action space, step limit and
perception: :class:`RoomNavTaskConfig`), ``model`` (the Semantically Grounded Navigator, every head
on: :class:`~langnav.models.roomnav.RoomNavigatorConfig`), ``train`` (teacher forcing, then mixed
feedback, each head weighted by :data:`HEAD_WEIGHTS`) and ``sil`` (self-supervised imitation at
evaluation: :class:`~langnav.tasks.roomnav.sil.SILConfig`). :data:`OPTION_RULES` refuses the settings
RoomNav does not read; ``RoomNavConfig.moved_keys`` says where the keys of the older shape went.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, ClassVar, Literal

from langnav.config import Range
from langnav.config_moves import Moved
from langnav.config_rules import Needs
from langnav.models.roomnav import RoomNavigatorConfig
from langnav.tasks.kit.config_shape import no_text, procedural_only, synth_moves
from langnav.tasks.roomnav.data import RoomNavDataConfig
from langnav.tasks.roomnav.sil import SILConfig
from langnav.tasks.stages import StageConfig, TrainConfig
from langnav.text.config import TextConfig
from langnav.world.config import WorldConfig


@dataclass
class RoomNavTaskConfig:
    """Action space, step limit and perception (the instruction length is ``text.max_length``)."""

    action_space: Literal["panoramic", "low_level"] = "panoramic"
    """``"panoramic"`` (choose a neighbour or STOP) or ``"low_level"`` (turn / look / forward / STOP;
    episodes take about three times as many actions: raise ``max_steps``, see ``configs/roomnav/low_level.yaml``)."""
    max_steps: Annotated[int, Range(ge=1, le=1000)] = 20
    """Actions an agent may take before its episode is truncated."""
    perception: Literal["objects", "full"] = "objects"
    """What a view's feature holds: ``"objects"`` — surfaces, depth and the objects in view, so which
    room the agent sees must be inferred from its contents, as from an image; ``"full"`` — also the
    image fraction of each room type (the follower's procedural features), which gives rooms away
    and makes the task much easier (see the docs on sizing the task)."""


HEAD_WEIGHTS = {"next_room": 0.5, "room_sequence": 0.5, "recognizer": 1.0, "current_room": 0.5, "passed_room": 0.5}
"""λ of each head's loss term in the default (full-model) stages, chosen on val_unseen from the grid
λ_CP = λ_SG ∈ {0.25, 0.5, 1} (and the mixed pairs) in docs/results/roomnav.md; ``action`` has λ = 1. The
recognizer's outputs are detached, so its λ only scales its own learning rate and stays 1. A
preset without some head lists only its own terms (a weight naming a term that is off is an error)."""


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=64,
        # Teacher forcing, then mixed feedback (each step the teacher or a sample of the policy with
        # probability 1/2), as the follower trains: the mix shows the agent the states its own
        # mistakes lead to, and the nearest-target teacher labels them.
        stages=[
            StageConfig(name="teacher", iterations=600, feedback="teacher", loss_weights=dict(HEAD_WEIGHTS)),
            StageConfig(name="mix", iterations=600, feedback="mix", teacher_prob=0.5, loss_weights=dict(HEAD_WEIGHTS)),
        ],
        eval_every=300,
        checkpoint_every=300,
        log_every=25,
        threads=1,
    )


def _full_model() -> RoomNavigatorConfig:
    return RoomNavigatorConfig(cp_next=True, cp_rs=True, re=True, sg_crd=True, sg_pn=True)


def _text() -> TextConfig:
    # Every word of the training commands is kept (the paraphrases have at most 10 words).
    return TextConfig(max_length=20, min_count=1)


@dataclass
class RoomNavConfig:
    """Everything ``langnav train roomnav`` reads (the default is the full navigator)."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """Procedural houses (no routes: RoomNav samples its own episodes, ``data``)."""
    text: TextConfig = field(default_factory=_text)
    """The vocabulary's ``min_count`` (default 1: every training word) and the command length
    ``max_length`` (default 20 tokens); the other keys are refused."""
    data: RoomNavDataConfig = field(default_factory=RoomNavDataConfig)
    """Episodes per split, target room types, distance range."""
    task: RoomNavTaskConfig = field(default_factory=RoomNavTaskConfig)
    model: RoomNavigatorConfig = field(default_factory=_full_model)
    """The full Semantically Grounded Navigator by default (every head on; ``--preset baseline`` for none)."""
    train: TrainConfig = field(default_factory=_default_train)
    sil: SILConfig = field(default_factory=SILConfig)
    """Self-supervised imitation at evaluation (off unless ``steps > 0``)."""

    moved_keys: ClassVar[tuple[Moved, ...]] = (
        *synth_moves(),
        Moved("task.max_length", "text.max_length"),
    )
    """Where the keys of the older shape went (``synth.*``: houses to ``world``, routes dropped;
    ``task.max_length``: ``text.max_length``)."""


OPTION_RULES = (
    *procedural_only("RoomNav runs in the procedural houses, whose rooms are labelled"),
    *no_text("RoomNav builds its vocabulary from its training commands and learns its word embeddings", keep=("min_count", "max_length")),
    Needs("sil.*", "sil", test=lambda sil: sil.explore_steps(1) > 0, wants="has 'sil.share' or 'sil.steps' above 0 (self-supervised imitation on)", keep=("share", "steps")),
    *(Needs(f"model.{k}", "model.cp_rs", (True,)) for k in ("room_dim", "rs_hidden", "max_rooms")),
    Needs("model.question_hidden", "model.sg_pn", (True,)),
    Needs("model.re_hidden", "model.re", (True,)),
    Needs("model.cand_dim", "task.action_space", ("panoramic",)),
)
"""Settings RoomNav does not read, or reads only with another (:mod:`langnav.config_rules`)."""
