"""Settings of the tasks on R2R routes (the follower and the speaker): the task's rules
(:class:`R2RTaskConfig`), where episodes come from and their route rules (:class:`R2RDataConfig`),
the files their ``world``, ``data`` and ``text`` groups name (:func:`data_input_files`) and the
option rules of those groups (:data:`ROUTE_RULES`). The ``world`` and ``text`` groups are every
task's (:class:`~langnav.world.config.WorldConfig`, :class:`~langnav.text.config.TextConfig`)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from langnav.world.houses.priors import resolve_priors
from langnav.config import MAX_EPISODE_STEPS, DropoutRate, EpisodeSteps, NonNegFloat, PosFloat, Range
from langnav.config_rules import Needs, is_set
from langnav.tasks.kit.config_shape import REAL_WORLD_RULES
from langnav.text.config import TextConfig
from langnav.world.config import ROUTE_FIELDS, RouteConfig, WorldConfig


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


@dataclass
class R2RDataConfig(RouteConfig):
    """Where the episodes come from beside the world (real R2R files, augmented data), the
    ablations, and the route rules of the procedural houses (:class:`RouteConfig`'s keys)."""

    r2r_dir: str | None = None
    """Folder with ``R2R_train.json`` and ``R2R_val_seen.json`` (real world)."""
    train_fraction: Annotated[float, Range(gt=0, le=1)] = 1.0
    """Share of training instructions used (low-data experiments)."""
    unk_instructions: bool = False
    """Ablation: replace every instruction word by ``<UNK>`` (does the benchmark need language?)."""
    zero_features: bool = False
    """Ablation: zero all view features (does it need perception?)."""
    augmented: str | None = None
    """R2R file of extra (e.g. speaker-written) training data: splits ``augmented`` and
    ``train+augmented`` for stages to draw from (``langnav data augment`` writes one)."""
    augmented_share: Annotated[float, Range(ge=0, le=1)] | None = None
    """Stages drawing from ``train+augmented``: the share of every batch taken from the augmented
    episodes (e.g. 0.5, R2R-EnvDrop's alternation of real and augmented batches); None: batches
    drawn uniformly over the union, so the larger set dominates."""
    env_dropout: DropoutRate = 0.0
    """Training only: drop each feature channel with this probability, the same channels for a
    whole episode (environmental dropout, Tan et al. 2019)."""


def data_input_files(world: WorldConfig, data: R2RDataConfig, text: TextConfig) -> dict[str, Path]:
    """The files the R2R world, data and text settings make a run read, by config key
    (:meth:`~langnav.tasks.base.Task.input_files`): a connectivity folder's digest covers its files."""
    files: dict[str, Path] = {}
    if world.source == "real":
        if world.connectivity:
            files["world.connectivity"] = Path(world.connectivity)
        if data.r2r_dir:
            for name in ("R2R_train.json", "R2R_val_seen.json"):
                if name == "R2R_train.json" or (Path(data.r2r_dir) / name).exists():  # val_seen is optional
                    files[f"data.r2r_dir/{name}"] = Path(data.r2r_dir) / name
    elif world.priors:
        files["world.priors"] = resolve_priors(world.priors)
    if world.features:
        files["world.features"] = Path(world.features)
    if data.augmented:
        files["data.augmented"] = Path(data.augmented)
    if text.vocab:
        files["text.vocab"] = Path(text.vocab)
    if text.embeddings not in ("learned", "glove", "word2vec"):
        files["text.embeddings"] = Path(text.embeddings)
    return files


ROUTE_RULES = (
    *REAL_WORLD_RULES,
    *(Needs(f"data.{k}", "world.source", ("procedural",)) for k in ROUTE_FIELDS),
    Needs("data.r2r_dir", "world.source", ("real",)),
    Needs("data.augmented_share", "data.augmented", test=is_set, wants="names a file of augmented episodes"),
    Needs("text.min_count", "text.vocab", test=lambda vocab: not vocab, wants="is empty (a given vocabulary is used as it is)"),
    Needs("text.freeze_embeddings", "text.embeddings", test=lambda e: e != "learned", wants="names pretrained vectors (not 'learned')"),
    Needs("model.word_dim", "text.embeddings", ("learned",), wants="is 'learned' (pretrained vectors bring their own size)"),
)
"""Rules of the world, data, vocabulary and word settings of the tasks on R2R routes (the
follower's and the speaker's): the house and route keys only on the procedural houses, the
real-world keys only on a real world (:data:`~langnav.tasks.kit.config_shape.REAL_WORLD_RULES`)."""
RL_FIELDS = ("step_reward", "success_reward", "failure_penalty", "walk_penalty")
"""``task`` settings read only by IL + RL stages."""
