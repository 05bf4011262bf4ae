"""What ``langnav train objectnav`` / ``langnav eval objectnav`` read: :class:`ObjectNavConfig`.

Its groups: ``world`` (the procedural houses; the keys of a real world are refused), ``text`` (not
read: every key refused), ``data`` (houses, goal categories, distances and episodes per split:
:class:`~langnav.tasks.objectnav.search.data.ObjectNavDataConfig`), ``task`` (inputs, detector,
rewards and step limit: :class:`ObjectNavTaskConfig`; the reward terms :data:`SEARCH_TERMS` and the
recipes :data:`RECIPES`), ``thda`` (the objects THDA inserts:
:class:`~langnav.tasks.objectnav.search.thda.THDAConfig`), ``model`` (the recurrent actor-critic and
its scene-graph encoder: :class:`~langnav.models.scene_graph.ObjectNavModelConfig`) and ``train``
(one PPO stage, :func:`~langnav.tasks.stages.on_policy_train`). :data:`OPTION_RULES` refuses the
settings object search does not read; ``ObjectNavConfig.moved_keys`` says where the keys of the
older shape went.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

from langnav.config import EpisodeSteps, Probability
from langnav.config_moves import Added, Moved
from langnav.config_rules import Derived, Needs
from langnav.models.scene_graph import ObjectNavModelConfig
from langnav.tasks.kit.config_shape import no_text, procedural_only, synth_moves
from langnav.tasks.objectnav.search.data import ObjectNavDataConfig
from langnav.tasks.objectnav.search.detector import DetectorConfig
from langnav.tasks.objectnav.search.thda import THDAConfig
from langnav.tasks.stages import PPOConfig, StageConfig, TrainConfig, on_policy_train
from langnav.text.config import TextConfig
from langnav.world.config import WorldConfig

SEARCH_TERMS = ("slack", "success", "progress", "progress_after_seen", "exploration", "exploration_until_seen", "goal_seen", "largest_goal_box", "idle")
"""The reward terms of object search (:data:`langnav.tasks.measures.REWARD_TERMS`)."""
RECIPES: dict[str, dict[str, float]] = {
    "explore_till_seen": {"slack": -0.01, "exploration_until_seen": 25.0, "goal_seen": 3.0, "progress_after_seen": 1.0, "success": 10.0},
    "dense": {"slack": -0.01, "progress": 1.0, "success": 10.0},
    "sparse": {"success": 10.0},
    "sparse_explore": {"slack": -0.01, "exploration": 25.0, "success": 10.0},
    "rtnet": {"success": 5.0, "largest_goal_box": 1.0, "idle": -0.01},
}
"""Reward recipes (``--reward``): the reference's ExploreTillSeen, dense path efficiency, sparse
success, sparse success with an exploration bonus throughout, and RTNet's (+5 on success, the goal's
box area when it is the largest seen this episode, −0.01 otherwise)."""


@dataclass
class ObjectNavTaskConfig:
    """Inputs, detector, rewards, step limit."""

    action_space: Literal["panoramic", "low_level"] = "panoramic"
    """``"panoramic"`` or ``"low_level"`` (raise ``max_steps`` about threefold)."""
    max_steps: EpisodeSteps = 40
    """Actions before an episode is truncated."""
    inputs: Literal["goalseg", "full"] = "goalseg"
    """``goalseg`` (geometry + the goal category's share per view) or ``full`` (every category's)."""
    detector: Literal["noisy", "gt"] = "noisy"
    """Where the category shares come from: the noisy detector or the ground truth."""
    detector_settings: DetectorConfig = field(default_factory=DetectorConfig)
    reward: Literal["explore_till_seen", "dense", "sparse", "sparse_explore", "rtnet"] = "explore_till_seen"
    """The reward recipe (:data:`RECIPES`) when ``rewards`` is empty."""
    rewards: dict[str, float] = field(default_factory=dict)
    """Weights of the reward terms (empty: the recipe's)."""
    seen_share: Probability = 0.03
    """The goal counts as detected when it covers more than this share of a view."""
    coverage: Literal["panorama", "frustum"] = "panorama"
    """What a step shows of the house for the exploration terms: everything around the viewpoint
    (``panorama``, as a panoramic observation does) or what the camera faces (``frustum``, the
    reference's projected viewing frustum; for low-level actions)."""
    goal_seen_from: Literal["detector", "truth"] = "truth"
    """What decides, for the reward terms ``goal_seen``, ``exploration_until_seen`` and
    ``progress_after_seen``, that the goal was seen: ``"truth"`` (the ground-truth goal
    segmentation, as the reference computes it, a privileged signal of training only; the policy's
    own "seen" input stays the detector's) or ``"detector"`` (the agent's own detections, which a
    false detection can trigger; every run before 2026-12-25, whose saved configs lack the key or
    give it)."""

    def invalid_fields(self):
        """Reward weights name reward terms."""
        unknown = sorted(set(self.rewards) - set(SEARCH_TERMS))
        if unknown:
            yield "rewards", f"has an unknown reward term {unknown[0]!r} (terms: {', '.join(SEARCH_TERMS)})"

    @property
    def weights(self) -> dict[str, float]:
        """The reward weights in force."""
        return dict(self.rewards) if self.rewards else dict(RECIPES[self.reward])


def _default_train() -> TrainConfig:
    return on_policy_train(600_000, PPOConfig(num_envs=32, rollout_steps=64, epochs=4, minibatches=2))


@dataclass
class ObjectNavConfig:
    """Everything ``langnav train objectnav`` reads."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """The procedural houses (their number, seed, split shares and prior table); the keys of a
    real world are refused."""
    text: TextConfig = field(default_factory=TextConfig)
    """Not read: goals are category names, embedded with the shipped GloVe vectors (every key refused)."""
    data: ObjectNavDataConfig = field(default_factory=ObjectNavDataConfig)
    task: ObjectNavTaskConfig = field(default_factory=ObjectNavTaskConfig)
    thda: THDAConfig = field(default_factory=THDAConfig)
    model: ObjectNavModelConfig = field(default_factory=lambda: ObjectNavModelConfig(hidden=128, recurrent="lstm"))
    """One LSTM layer of 128 (the reference: 2 × 512; 128 trains twice as fast as 256 on a CPU
    core and learns as well here); ``graph`` adds a scene-graph encoder (:mod:`langnav.models.scene_graph`)."""
    train: TrainConfig = field(default_factory=_default_train)

    moved_keys: ClassVar[tuple[Moved | Added, ...]] = (*synth_moves(), Added("task.goal_seen_from", "detector"), Added("model.zone_relations", False))
    """The older ``synth:`` group: its house keys are ``world.*``; its route keys were never read
    (the task builds only the houses and samples its own episodes) and are dropped. A run saved
    before ``task.goal_seen_from`` existed rewarded the detector's "seen"; one before
    ``model.zone_relations``, a scene-graph policy without the zone guidance."""


GRAPHS = ("gcn", "rtnet")


SEEN_TERMS = ("goal_seen", "exploration_until_seen", "progress_after_seen")
"""The reward terms that depend on when the goal was seen (``task.goal_seen_from``)."""


def _uses_seen(task: ObjectNavTaskConfig) -> bool:
    return any(task.weights.get(t, 0.0) for t in SEEN_TERMS)


def _thda_stage(stages: list[StageConfig]) -> bool:
    return any(st.data != "train" for st in stages)  # thda (data that do not exist: setup's error says which do)


OPTION_RULES = (
    Derived("model.action_space", by="task.action_space", why="the policy is built for the task's action space"),
    *procedural_only("object search runs on the procedural houses, perceived by its detector"),
    *no_text("object search reads no language: goals are category names embedded with the shipped GloVe vectors"),
    Needs("task.detector_settings.*", "task.detector", ("noisy",), keep=("seed",)),  # the seed also draws the scene-graph nodes
    Needs("task.reward", "task.rewards", test=lambda weights: not weights, wants="is empty (given weights replace the recipe)"),
    Needs("task.coverage", "task", test=lambda task: any(task.weights.get(t, 0.0) for t in ("exploration", "exploration_until_seen")), wants="weighs an exploration term"),
    Needs("task.goal_seen_from", "task", test=_uses_seen, wants=f"weighs one of the reward terms {', '.join(SEEN_TERMS)}"),
    Needs("thda.*", "train.stages", test=_thda_stage, wants="has a stage with data 'thda' (--thda)"),
    *(Needs(f"model.{k}", "model.graph", GRAPHS) for k in ("hzg", "graph_source", "hzg_fraction", "graph_dim")),
    *(Needs(f"model.{k}", "model.graph", ("rtnet",)) for k in ("attention", "layers", "pair_nodes", "graph_dropout")),
    Needs("model.graph_dropout", "model.attention", (True,)),
)
"""Settings object search does not read, or reads only with another (:mod:`langnav.config_rules`)."""
