"""RoomNav ("go to the kitchen") as a trainer plug-in: ``langnav train roomnav`` / ``langnav eval roomnav``.

Data: the procedural houses (:func:`~langnav.world.houses.synth.build_houses`, ``synth``), the
RoomNav episodes of every split (:func:`~langnav.tasks.roomnav.episodes.build_episodes`, ``data``),
the perception features the follower sees in these houses, and a vocabulary of the training
instructions plus every room-type name (so no room word is ever ``<UNK>``). The difficulty
thresholds are fitted on the training episodes and written to ``RUN/difficulty.json``; they are
kept in every checkpoint and evaluation grades every split with them.

Model: the base navigator (:class:`~langnav.models.roomnav.RoomNavigator`), trained by imitation.
The teacher takes, at every step, the shortest-path action towards the target viewpoint *nearest
to where the agent stands* (:meth:`RoomMap.nearest_of_type`; at the start this is the episode's
``goal``), so it says STOP as soon as the agent is inside a room of the target type, and after a
student's detour it leads to whichever target room is now closest. Loss terms (weighted by a
stage's ``loss_weights``): ``action``, the cross-entropy of the teacher's action per decision.
The semantic-grounding and common-sense heads of issue 12 will add their own named terms.

Evaluation: greedy episodes on ``val_seen`` / ``val_unseen`` (and ``test`` on request) scored by
:func:`~langnav.tasks.roomnav.metrics.roomnav_metrics` (keys ``n, SR, SR_stop, SPL, nonstop_SPL,
steps, SR_easy, SR_medium, SR_hard``; success = entering a room of the target type); the
trajectories go to an R2R-format results file when asked.

The default config is the baseline navigator (the preset ``configs/roomnav/baseline.yaml`` writes it
out); when the heads land the default becomes the full model and the baseline stays a preset.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.config import Range
from langnav.env import CANDIDATE_DIM, STOP, BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.models.outputs import StepOutput
from langnav.models.roomnav import RoomNavigator, RoomNavigatorConfig
from langnav.tasks.base import Task, register_task
from langnav.tasks.r2r.follower_task import follower_inputs
from langnav.tasks.roomnav.difficulty import FILE_NAME as DIFFICULTY_FILE
from langnav.tasks.roomnav.difficulty import Difficulty
from langnav.tasks.roomnav.episodes import (
    RoomNavDataConfig,
    RoomNavEpisode,
    build_episodes,
)
from langnav.tasks.roomnav.metrics import episode_metrics, roomnav_metrics
from langnav.tasks.roomnav.rooms import RoomMap
from langnav.tasks.stages import StageConfig, TrainConfig
from langnav.text.vocab import Tokenizer
from langnav.world.geometry import VIEW_HEADINGS, wrap_angle
from langnav.world.houses.synth import SynthConfig

EVAL_BATCH = 256
"""Episodes per greedy evaluation batch."""


@dataclass
class RoomNavTaskConfig:
    """Action space, step limit and instruction length."""

    action_space: Literal["panoramic", "low_level"] = "panoramic"
    """``"panoramic"`` (choose a neighbour or STOP) or ``"low_level"`` (turn / look / forward / STOP;
    episodes take about three times as many actions: raise ``max_steps``, see ``configs/roomnav/low_level.yaml``)."""
    max_steps: Annotated[int, Range(ge=1, le=1000)] = 20
    """Actions an agent may take before its episode is truncated."""
    max_length: Annotated[int, Range(ge=2, le=200)] = 20
    """Instruction tokens kept (including ``<EOS>``); the paraphrases have at most 10 words."""


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=64,
        # Teacher forcing, then mixed feedback (each step the teacher or a sample of the policy with
        # probability 1/2), as the follower trains: the mix shows the agent the states its own
        # mistakes lead to, and the nearest-target teacher labels them.
        stages=[
            StageConfig(name="teacher", iterations=600, feedback="teacher"),
            StageConfig(name="mix", iterations=600, feedback="mix", teacher_prob=0.5),
        ],
        eval_every=300,
        checkpoint_every=300,
        log_every=25,
        threads=1,
    )


@dataclass
class RoomNavConfig:
    """Everything ``langnav train roomnav`` reads (the default is the baseline navigator)."""

    synth: SynthConfig = field(default_factory=SynthConfig)
    """Procedural houses (their routes are not used: RoomNav samples its own episodes)."""
    data: RoomNavDataConfig = field(default_factory=RoomNavDataConfig)
    """Episodes per split, target room types, distance range."""
    task: RoomNavTaskConfig = field(default_factory=RoomNavTaskConfig)
    model: RoomNavigatorConfig = field(default_factory=RoomNavigatorConfig)
    train: TrainConfig = field(default_factory=_default_train)


@dataclass
class EpisodeSet:
    """Episodes of one split as arrays ready for batched rollouts."""

    episodes: list[RoomNavEpisode]
    tokens: np.ndarray
    lengths: np.ndarray
    starts: np.ndarray
    headings: np.ndarray
    targets: np.ndarray
    """Target room-type id of each episode."""

    def __len__(self) -> int:
        return len(self.episodes)


@dataclass
class BatchResult:
    """What one batch of episodes gives: the summed imitation loss, the decisions it sums over, the
    env (trajectories) and which agents ended with STOP."""

    loss: torch.Tensor
    decisions: int
    env: BatchNavEnv
    stopped: np.ndarray


@register_task
class RoomNavTask(Task):
    """The RoomNav plug-in (see the module docstring)."""

    name = "roomnav"
    description = 'RoomNav: "go to the kitchen" in the procedural houses (base navigator, imitation learning)'
    eval_help = "evaluate a RoomNav checkpoint (SR, SR_stop, SPL, non-stop SPL, steps, SR by difficulty)"
    config_class = RoomNavConfig

    def __init__(self, config: RoomNavConfig | None = None) -> None:
        super().__init__(config)
        self.rooms: RoomMap | None = None
        self.tokenizer: Tokenizer | None = None
        self.features: np.ndarray | None = None
        self.difficulty: Difficulty | None = None
        self.nearest: np.ndarray | None = None
        """(V, T) nearest target viewpoint of each room type from each viewpoint (the teacher's goals)."""
        self.splits: dict[str, EpisodeSet] = {}

    @property
    def config(self) -> RoomNavConfig:
        """The full config."""
        return self._config

    # ----- data -------------------------------------------------------------------------------
    def setup(self, run_dir: Path | None) -> None:
        """Build the houses, episodes, features, vocabulary and difficulty thresholds (and write
        ``vocab.txt`` and ``difficulty.json`` to ``run_dir``)."""
        from langnav.features.procedural import ProceduralFeatures
        from langnav.world.houses.synth import build_houses

        synth = build_houses(self.config.synth)
        data = build_episodes(synth, self.config.data)
        self.rooms = data.rooms
        world = data.rooms.world
        self.features = ProceduralFeatures(synth.houses).table(world)
        self.nearest = self.rooms.nearest_of_type()
        train = data.episodes["train"]
        self.tokenizer = Tokenizer.build([e.instruction for e in train] + list(self.rooms.types), min_count=1)
        self.difficulty = Difficulty.fit(train)
        self.splits = {split: self.episode_set(eps) for split, eps in data.episodes.items()}
        t = self.config.task
        self.env = BatchNavEnv(world, self.features, EnvConfig(action_space=t.action_space, max_steps=t.max_steps))
        if run_dir is not None:
            self.tokenizer.save(Path(run_dir) / "vocab.txt")
            self.difficulty.save(Path(run_dir) / DIFFICULTY_FILE)

    def episode_set(self, episodes: list[RoomNavEpisode]) -> EpisodeSet:
        """Episodes as token and index arrays."""
        ids = [self.tokenizer.encode(e.instruction, self.config.task.max_length) for e in episodes]
        lengths = np.array([len(s) for s in ids], dtype=np.int64)
        tokens = np.zeros((len(ids), max(1, int(lengths.max(initial=1)))), dtype=np.int64)
        for i, s in enumerate(ids):
            tokens[i, : len(s)] = s
        return EpisodeSet(
            episodes,
            tokens,
            lengths,
            np.array([e.start for e in episodes], dtype=np.int64),
            np.array([e.heading for e in episodes], dtype=np.float64),
            self.rooms.type_ids(e.target for e in episodes),
        )

    def eval_splits(self) -> list[str]:
        """val_seen (training houses, new episodes) and val_unseen (unseen houses)."""
        return [s for s in ("val_seen", "val_unseen") if s in self.splits]

    def split_for(self, stage: StageConfig) -> EpisodeSet:
        """The episodes a stage trains on (``stage.data``; the error lists the splits)."""
        if stage.data not in self.splits:
            raise LangnavError(f"stage {stage.name!r}: no data {stage.data!r}; available: {', '.join(self.splits)}")
        return self.splits[stage.data]

    # ----- model ------------------------------------------------------------------------------
    def build_model(self) -> nn.Module:
        """A fresh base navigator sized for this vocabulary, these features and the action space."""
        cand_dim = CANDIDATE_DIM + int(self.config.model.visited_flag)
        return RoomNavigator(self.config.model, len(self.tokenizer), int(self.features.shape[2]), cand_dim, self.config.task.action_space)

    def checkpoint_extra(self) -> dict[str, Any]:
        """Vocabulary (hash and tokens), feature size and the difficulty thresholds."""
        return {
            "vocab_hash": self.tokenizer.hash,
            "vocab": list(self.tokenizer.tokens),
            "features": "procedural perception",
            "feature_dim": int(self.features.shape[2]),
            "difficulty": {"easy_max": self.difficulty.easy_max, "medium_max": self.difficulty.medium_max, "episodes": self.difficulty.episodes},
        }

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """A checkpoint must use this vocabulary and feature size; its difficulty thresholds (those
        of its training run) grade this evaluation."""
        self.tokenizer.check(extra.get("vocab_hash", "?"), file=file)
        if extra.get("feature_dim") != int(self.features.shape[2]):
            raise LangnavError(f"{file}: built for {extra.get('feature_dim')}-d features, these are {self.features.shape[2]}-d (procedural perception)")
        saved = extra.get("difficulty")
        if isinstance(saved, dict):
            try:
                self.difficulty = Difficulty(float(saved["easy_max"]), float(saved["medium_max"]), int(saved.get("episodes", 0)))
            except (KeyError, TypeError, ValueError) as err:
                raise LangnavError(f"{file}: damaged difficulty thresholds ({err})") from None

    # ----- rollouts ---------------------------------------------------------------------------
    def teacher_goals(self, targets: np.ndarray) -> Callable[[BatchNavEnv], np.ndarray]:
        """The teacher's goals as a function of the env: for each agent the viewpoint of its target
        type nearest to where it stands now."""
        return lambda env: self.nearest[env.viewpoint, targets]

    def rollout(self, model: nn.Module, data: EpisodeSet, index: np.ndarray, *, feedback: str, teacher_prob: float = 0.5, rng: np.random.Generator | None = None) -> BatchResult:
        """Run a batch of episodes with ``feedback`` ``teacher``, ``student`` (samples), ``mix``
        or ``argmax`` (no loss)."""
        from langnav.tasks import runner

        rng = rng or np.random.default_rng()
        goals = self.teacher_goals(data.targets[index])
        choosers = {"teacher": lambda: runner.Teacher(goals), "argmax": lambda: runner.argmax, "student": runner.sample, "mix": lambda: runner.Mix(goals, teacher_prob, rng)}
        if feedback not in choosers:
            raise LangnavError(f"unknown feedback {feedback!r} (teacher, student, mix, argmax)")
        choose = choosers[feedback]()
        agent = NavigatorAgent(model, data.tokens[index], data.lengths[index], visited=self.config.model.visited_flag)
        acc = {"loss": torch.zeros(()), "decisions": 0}
        stopped = np.zeros(len(index), dtype=bool)

        def on_step(out: StepOutput, act: np.ndarray, obs: dict[str, np.ndarray], env: BatchNavEnv) -> None:
            stopped[(act == STOP) & ~env.done] = True
            if feedback == "argmax":
                return
            known = getattr(choose, "target", None)  # the teacher's actions, when the chooser has them
            target = known if known is not None else env.shortest_path_actions(goals(env))  # -1 for ended agents
            acc["loss"] = acc["loss"] + F.cross_entropy(out.logits, torch.from_numpy(target), ignore_index=-1, reduction="sum")
            acc["decisions"] += int((~env.done).sum())

        env = runner.run_episodes(self.env, agent, choose, data.starts[index], data.headings[index], on_step=on_step)
        return BatchResult(acc["loss"], acc["decisions"], env, stopped)

    def loss_names(self, stage: StageConfig) -> list[str]:
        """``action``: cross-entropy of the teacher's action per decision."""
        return ["action"]

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """The imitation term on a random batch of training episodes (and their success to log)."""
        data = self.split_for(stage)
        index = rng.integers(0, len(data), size=min(self.config.train.batch_size, len(data)))
        roll = self.rollout(model, data, index, feedback=stage.feedback, teacher_prob=stage.teacher_prob, rng=rng)
        eps = [data.episodes[i] for i in index]
        per = episode_metrics(self.rooms, eps, roll.env.trajectory_indices(), stopped=roll.stopped)
        return {"action": roll.loss / max(1, roll.decisions)}, {"train_SR": float(per["SR"].mean())}

    # ----- evaluation -------------------------------------------------------------------------
    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy episodes on a split: :func:`roomnav_metrics` (and the R2R-format results file when asked)."""
        from langnav.tasks.r2r.results import write_results

        data = self.splits[split]
        was = model.training
        model.eval()
        trajectories: list[np.ndarray] = []
        stopped: list[np.ndarray] = []
        results: dict[str, list] = {}
        with torch.no_grad():
            for lo in range(0, len(data), EVAL_BATCH):
                index = np.arange(lo, min(lo + EVAL_BATCH, len(data)))
                roll = self.rollout(model, data, index, feedback="argmax")
                trajectories += roll.env.trajectory_indices()
                stopped.append(roll.stopped)
                if results_path is not None:
                    for i, traj in zip(index, roll.env.trajectories()):
                        results[data.episodes[i].episode_id] = traj
        model.train(was)
        if results_path is not None:
            write_results(results_path, results)
        return roomnav_metrics(self.rooms, data.episodes, trajectories, self.difficulty, stopped=np.concatenate(stopped) if stopped else None)


class NavigatorAgent:
    """The base navigator as a runner agent: instructions encoded once, LSTM state and previous action kept."""

    def __init__(self, model: RoomNavigator, tokens: np.ndarray, lengths: np.ndarray, *, visited: bool = True) -> None:
        self.model = model
        tokens_t, lengths_t = torch.from_numpy(tokens), torch.from_numpy(lengths)
        self.instruction = model.encode(tokens_t[:, : int(lengths_t.max())], lengths_t)
        self.state = model.initial_state(len(lengths))
        self.prev = model.start_action(len(lengths))
        self.rows = torch.arange(len(lengths))
        self.visited = visited

    def act(self, obs: dict[str, np.ndarray]) -> StepOutput:
        """Logits of this step."""
        pano, _, cand, mask = follower_inputs(obs, visited=self.visited)
        rel = torch.from_numpy(wrap_angle(VIEW_HEADINGS[None, :] - obs["heading"][:, None]).astype(np.float32))
        return self.model.step(self.instruction, self.state, self.prev, pano, rel, cand, mask)

    def advance(self, out: StepOutput, actions: np.ndarray) -> None:
        """Keep the new state; the chosen action becomes the previous-action input."""
        self.state = out.hidden
        a_t = torch.from_numpy(np.maximum(actions, 0))
        options = out.extras["options"]
        self.prev = options[self.rows, a_t] if options.numel() else a_t

