"""What ``langnav train verifier`` reads: :class:`VerifierConfig`.

Its groups: ``world`` and ``text`` (not read: the houses are those of the agent's run and the
verifier reads no language; every key refused), ``data`` (the agent, which examples are drawn and
how the detector's probabilities become inputs:
:class:`~langnav.tasks.objectnav.verifier.data.VerifierDataConfig`), ``semantics`` (the probability
model behind the noisy detector's reports:
:class:`~langnav.tasks.objectnav.verifier.semantics.SemanticsConfig`), ``model`` (the head and its
sizes: :class:`~langnav.models.verifier.VerifierModelConfig`) and ``train`` (one stage, Adam 3e-4,
the checkpoint picked by ``val_seen/balanced_accuracy`` with early stopping). :data:`OPTION_RULES`
refuses the settings the verifier does not read.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from langnav.config_rules import Needs
from langnav.models.verifier import VerifierModelConfig
from langnav.tasks.kit.config_shape import no_text, no_world
from langnav.tasks.objectnav.verifier.data import VerifierDataConfig
from langnav.tasks.objectnav.verifier.semantics import SemanticsConfig
from langnav.tasks.stages import OptimConfig, StageConfig, TrainConfig
from langnav.text.config import TextConfig
from langnav.world.config import WorldConfig


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=128,
        stages=[StageConfig(name="verifier", iterations=6000)],
        optim=OptimConfig(lr=3e-4, grad_clip=0.0),
        eval_every=100,
        checkpoint_every=1000,
        log_every=100,
        select_metric="val_seen/balanced_accuracy",
        patience=10,
        threads=1,
    )


@dataclass
class VerifierConfig:
    """Everything ``langnav train verifier`` reads."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """Not read: the houses are those of the agent's run (``data.agent``; every key refused)."""
    text: TextConfig = field(default_factory=TextConfig)
    """Not read: the verifier reads no language (every key refused)."""
    data: VerifierDataConfig = field(default_factory=VerifierDataConfig)
    semantics: SemanticsConfig = field(default_factory=SemanticsConfig)
    model: VerifierModelConfig = field(default_factory=VerifierModelConfig)
    train: TrainConfig = field(default_factory=_default_train)


LEARNED_HEADS = ("dot", "concat")
OPTION_RULES = (
    *(Needs(f"model.{k}", "model.head", LEARNED_HEADS, wants="is 'dot' or 'concat' (SGE is a logistic regression on the goal channel)") for k in ("channel_dim", "inputs", "encoder")),
    Needs("model.compression", "model.head", ("dot",)),
    Needs("model.target_dim", "model.head", ("concat",)),
    Needs("model.channel_dim", "model.inputs", ("goal_view", "view"), wants="reads the whole view ('goal_view' or 'view')"),
    Needs("data.positives_per_negative", "data.positives", ("matched",)),
    *no_world("the verifier's houses are those of its agent's run, data.agent"),
    *no_text("the verifier reads no language: its examples are detector outputs and view geometry"),
)
"""Settings the verifier does not read, or reads only with another (:mod:`langnav.config_rules`)."""
