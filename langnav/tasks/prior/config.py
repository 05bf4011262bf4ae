"""Settings of ``langnav train prior``: where the examples come from, the houses, the model and the
trainer; the option rules and the moved keys of older configs."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

from langnav.config import Probability, Seed
from langnav.config_moves import Moved
from langnav.config_rules import Needs, is_set
from langnav.models.prior import PriorModelConfig
from langnav.tasks.kit.config_shape import no_text, procedural_only, synth_moves
from langnav.tasks.stages import StageConfig, TrainConfig
from langnav.text.config import TextConfig
from langnav.world.config import HOUSE_FIELDS, WorldConfig


@dataclass
class PriorDataConfig:
    """Where the examples come from."""

    unit: Literal["view", "room"] = "view"
    """An example is the objects one horizontal view sees (``"view"``) or all the objects of a room (``"room"``)."""
    csv: str = ""
    """A user CSV of ``objects,room`` rows instead of the houses (objects ';'-separated)."""
    csv_val_fraction: Probability = 0.1
    """Share of the CSV rows held out for ``val`` (and as many for ``test``)."""
    seed: Seed = 0
    """Seed of the CSV split."""


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=32,
        stages=[StageConfig(name="prior", iterations=4000)],
        eval_every=100,
        checkpoint_every=500,
        log_every=100,
        select_metric="val/accuracy",
        patience=10,
        threads=1,
    )


@dataclass
class PriorConfig:
    """Everything ``langnav train prior`` reads."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """Procedural houses (the examples' source unless ``data.csv`` is set; ``world.priors`` names
    the object categories either way)."""
    text: TextConfig = field(default_factory=TextConfig)
    """Not read (every key refused): the prior's input is object presence, not words."""
    data: PriorDataConfig = field(default_factory=PriorDataConfig)
    model: PriorModelConfig = field(default_factory=PriorModelConfig)
    train: TrainConfig = field(default_factory=_default_train)

    moved_keys: ClassVar[tuple[Moved, ...]] = synth_moves()
    """Where the keys of the older shape went (``synth.*``: houses to ``world``, routes dropped)."""


OPTION_RULES = (
    *procedural_only("the prior's examples are the procedural houses' views or rooms, or data.csv's rows"),
    *no_text("the prior's input is which objects are present, not words; the zero-shot GloVe prior is a fixed baseline, not a setting"),
    *(Needs(f"data.{k}", "data.csv", test=is_set, wants="names a CSV") for k in ("csv_val_fraction", "seed")),
    Needs("data.unit", "data.csv", test=lambda csv: not csv, wants="is empty (the examples come from the houses)"),
    # With a CSV no house is built (setup); the prior table (world.priors) still names the object categories.
    *(Needs(f"world.{k}", "data.csv", test=lambda csv: not csv, wants="is empty (the examples come from the houses)") for k in HOUSE_FIELDS if k != "priors"),
)
"""Settings the prior does not read, or reads only with another (:mod:`langnav.config_rules`)."""
