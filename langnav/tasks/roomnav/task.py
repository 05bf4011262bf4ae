"""RoomNav ("go to the kitchen") as a trainer plug-in: ``langnav train roomnav`` / ``langnav eval roomnav``.

Data: the procedural houses (:func:`~langnav.world.houses.synth.build_houses`, ``world``), the
RoomNav episodes of every split (:func:`~langnav.tasks.roomnav.data.build_episodes`, ``data``),
the perception features the follower sees in these houses, and a vocabulary of the training
instructions plus every room-type name (so no room word is ever ``<UNK>``; ``text.min_count``,
default 1, and ``text.max_length``, default 20, are the only ``text`` keys it reads). The difficulty
thresholds are fitted on the training episodes and written to ``RUN/difficulty.json``; they are
kept in every checkpoint and evaluation grades every split with them.

Perception (``task.perception``): by default (``"objects"``) a view's feature holds surfaces, depth
and the objects in view but not which room type the pixels belong to, so the agent must infer rooms
from their contents, as from an image; ``"full"`` adds the room-type fractions (the follower's
features), with which the task is nearly solved by walking towards the room seen through a door.
The ground-truth room fractions per view (``room_views``) are labels only, never an input.

Model: the Semantically Grounded Navigator (:class:`~langnav.models.roomnav.RoomNavigator`), every
head on by default (presets ``baseline``, ``cp``, ``sg``, ``full`` switch them), trained by
imitation. The teacher takes, at every step, the shortest-path action towards the target viewpoint
*nearest to where the agent stands* (:meth:`RoomMap.nearest_of_type`; at the start this is the
episode's ``goal``), so it says STOP as soon as the agent is inside a room of the target type, and
after a student's detour it leads to whichever target room is now closest. Loss terms (weighted by a
stage's ``loss_weights``; :meth:`RoomNavTask.loss_names`): ``action`` and one per head switched on
(``next_room``, ``room_sequence``, ``recognizer``, ``current_room``, ``passed_room``), their labels
from :mod:`langnav.tasks.roomnav.labels` and :func:`~langnav.tasks.roomnav.layout.next_room_types`.

Evaluation: greedy episodes on ``val_seen`` / ``val_unseen`` (and ``test`` on request) scored by
:func:`~langnav.tasks.roomnav.metrics.roomnav_metrics` (keys ``n, SR, SR_stop, SPL, nonstop_SPL,
steps, SR_easy, SR_medium, SR_hard``; success = entering a room of the target type); the
trajectories go to an R2R-format results file when asked.

With ``sil.share`` (``langnav eval roomnav --sil-share S``: explore that share of the step
budget; or ``sil.steps``) each house is first adapted to by self-supervised imitation
(:mod:`langnav.tasks.roomnav.sil`).

Nothing carries over between iterations (the task has no :meth:`~langnav.tasks.base.Task.state_dict`):
each batch, the mix feedback's coins and the passed-room questions are drawn from the trainer's
generators, student samples from torch's, SIL's draws from generators seeded per house, so
``--resume`` continues exactly (``tests/bad_input/test_resume_tasks.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.world.houses.priors import resolve_priors
from langnav.env import CANDIDATE_DIM, STOP, BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.models.outputs import StepOutput
from langnav.models.roomnav import RoomNavigator, RoomNavigatorConfig
from langnav.tasks.base import EpisodeView, Task, register_task
from langnav.tasks.kit.episodes import EpisodeSet
from langnav.tasks.roomnav.agent import NavigatorAgent
from langnav.tasks.roomnav.config import OPTION_RULES, RoomNavConfig
from langnav.tasks.roomnav.data import RoomNavEpisode, build_episodes
from langnav.tasks.roomnav.difficulty import FILE_NAME as DIFFICULTY_FILE
from langnav.tasks.roomnav.difficulty import Difficulty
from langnav.tasks.roomnav.labels import current_room_labels, passed_questions, sector_labels, sequence_targets
from langnav.tasks.roomnav.metrics import episode_metrics, roomnav_metrics
from langnav.tasks.roomnav.rooms import RoomMap
from langnav.tasks.stages import StageConfig
from langnav.text.vocab import Tokenizer
from langnav.world.config import synth_config
from langnav.world.geometry import VIEW_HEADINGS, wrap_angle

EVAL_BATCH = 256
"""Episodes per greedy evaluation batch."""


@dataclass
class BatchResult:
    """What one batch of episodes gives: the loss terms (each a mean; empty without learning),
    the env (trajectories), which agents ended with STOP and the room types each stood in."""

    terms: dict[str, torch.Tensor]
    env: BatchNavEnv
    stopped: np.ndarray
    passed: np.ndarray


@register_task
class RoomNavTask(Task[RoomNavConfig]):
    """The RoomNav plug-in (see the module docstring)."""

    name = "roomnav"
    description = 'RoomNav: "go to the kitchen" in the procedural houses (Semantically Grounded Navigator, imitation; SIL at evaluation)'
    eval_help = "evaluate a RoomNav checkpoint (SR, SR_stop, SPL, non-stop SPL, steps, SR by difficulty)"
    config_class = RoomNavConfig
    option_rules = OPTION_RULES
    feedback_modes = ("teacher", "student", "mix")

    @classmethod
    def saved_config(cls, ckpt: dict[str, Any]) -> dict[str, Any]:
        """A checkpoint written before the heads existed (no head switches in its model section,
        no ``task.perception``) is the baseline navigator on the full perception features."""
        config = dict(ckpt["config"])
        model = dict(config.get("model") or {})
        if isinstance(ckpt["config"].get("model"), dict) and "re" not in model:
            model.update(dict.fromkeys(("cp_next", "cp_rs", "re", "sg_crd", "sg_pn"), False))
            config["model"] = model
            config["task"] = {"perception": "full", **dict(config.get("task") or {})}
        return config

    def __init__(self, config: RoomNavConfig | None = None) -> None:
        super().__init__(config)
        m = self.config.model
        sil = self.config.sil
        if sil.explore_steps(self.config.task.max_steps) and not (m.re and (m.sg_crd or m.sg_pn)):
            from langnav.config import ConfigError

            key, value = ("sil.steps", sil.steps) if sil.steps else ("sil.share", sil.share)
            raise ConfigError(
                f"config key '{key}' is {value:g}: self-supervised imitation needs the room recognizer "
                "(model.re) and current-room detection or the passed-room question (model.sg_crd / model.sg_pn)"
            )
        self.rooms: RoomMap | None = None
        self.tokenizer: Tokenizer | None = None
        self.features: np.ndarray | None = None
        self.room_views: np.ndarray | None = None
        """(V, 36, T) ground-truth image fraction of each room type per view (labels, never an input)."""
        self.difficulty: Difficulty | None = None
        self.nearest: np.ndarray | None = None
        """(V, T) nearest target viewpoint of each room type from each viewpoint (the teacher's goals)."""
        self.splits: dict[str, EpisodeSet] = {}
        self.checkpoint_file = "the model"
        """The checkpoint the model came from, for error messages (set by :meth:`check_checkpoint`)."""

    # ----- data -------------------------------------------------------------------------------
    def setup(self, run_dir: Path | None) -> None:
        """Build the houses, episodes, features, vocabulary and difficulty thresholds (and write
        ``vocab.txt`` and ``difficulty.json`` to ``run_dir``)."""
        from langnav.features.procedural import ProceduralFeatures
        from langnav.world.houses.synth import build_houses

        synth = build_houses(synth_config(self.config.world))
        data = build_episodes(synth, self.config.data)
        self.rooms = data.rooms
        world = data.rooms.world
        store = ProceduralFeatures(synth.houses, room_types=self.config.task.perception == "full", keep_raw=True)  # room_fractions reuses them
        self.features = store.table(world)
        self.room_views = store.room_fractions(world)
        self.nearest = self.rooms.nearest_of_type()
        self.crd_labels = current_room_labels(self.rooms)
        self.house_types = np.zeros((len(world.scans), len(self.rooms.types)), dtype=bool)
        for k in range(len(world.scans)):
            self.house_types[k, self.rooms.types_in(k)] = True
        train = data.episodes["train"]
        self.tokenizer = Tokenizer.build([e.instruction for e in train] + list(self.rooms.types), min_count=self.config.text.min_count)
        self.check_room_words()
        self.difficulty = Difficulty.fit(train)
        self.splits = {split: self.episode_set(eps) for split, eps in data.episodes.items()}
        t = self.config.task
        self.env = BatchNavEnv(world, self.features, EnvConfig(action_space=t.action_space, max_steps=t.max_steps))
        if run_dir is not None:
            self.tokenizer.save(Path(run_dir) / "vocab.txt")
            self.difficulty.save(Path(run_dir) / DIFFICULTY_FILE)

    def check_room_words(self) -> None:
        """Every word of every room-type name must be in the vocabulary (the room heads embed the
        names); a ``text.min_count`` above 1 can drop one seen too rarely in the training commands."""
        from langnav.config import ConfigError
        from langnav.config_rules import user_source
        from langnav.text.tokenizer import tokenize

        missing = sorted({w for t in self.rooms.types for w in tokenize(t) if w not in self.tokenizer.index})
        if missing:
            where = user_source(self.config, "text.min_count") or "config"
            raise ConfigError(
                f"{where}: 'text.min_count' is {self.config.text.min_count}: the room words {', '.join(map(repr, missing))} are seen fewer "
                "times in the training commands and room-type names, so they would be <UNK>, but RoomNav's room heads embed every "
                "room type's name: lower text.min_count (default 1)"
            )

    def episode_set(self, episodes: list[RoomNavEpisode]) -> EpisodeSet:
        """Episodes as token and index arrays."""
        ids = [self.tokenizer.encode(e.instruction, self.config.text.max_length) for e in episodes]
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
            targets=self.rooms.type_ids(e.target for e in episodes),
        )

    def episode_views(self, split: str) -> dict[str, EpisodeView]:
        """Each episode's instruction, with every viewpoint of a room of its target type as a goal."""
        data = self.splits.get(split)
        if data is None or self.rooms is None:
            return {}
        world = self.rooms.world
        return {e.episode_id: EpisodeView(e.instruction, (), tuple(world.viewpoint_ids(np.asarray(e.targets)))) for e in data.episodes}

    def report_splits(self) -> list[str]:
        """test (the unseen test houses), evaluated once at the end with best.pt."""
        return [s for s in ("test",) if s in self.splits]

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
        return RoomNavigator(self.config.model, len(self.tokenizer), int(self.features.shape[2]), cand_dim, self.config.task.action_space, room_tokens=self.room_tokens())

    def room_tokens(self) -> torch.Tensor:
        """(T, W) token ids of each room type's name (no ``<EOS>``), 0-padded."""
        ids = [self.tokenizer.encode(t, eos=False) for t in self.rooms.types]
        out = torch.zeros(len(ids), max(len(i) for i in ids), dtype=torch.long)
        for k, i in enumerate(ids):
            out[k, : len(i)] = torch.tensor(i)
        return out

    def input_files(self) -> dict[str, Path]:
        """The prior table the houses are generated from."""
        return {"world.priors": resolve_priors(self.config.world.priors)} if self.config.world.priors else {}

    def checkpoint_extra(self) -> dict[str, Any]:
        """Vocabulary (hash and tokens), feature size and the difficulty thresholds."""
        return {
            "vocab_hash": self.tokenizer.hash,
            "vocab": list(self.tokenizer.tokens),
            "features": f"procedural perception ({self.config.task.perception})",
            "feature_dim": int(self.features.shape[2]),
            "difficulty": {"easy_max": self.difficulty.easy_max, "medium_max": self.difficulty.medium_max, "episodes": self.difficulty.episodes},
        }

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """A checkpoint must use this vocabulary and feature size; its difficulty thresholds (those
        of its training run) grade this evaluation."""
        self.checkpoint_file = file
        self.tokenizer.check(extra.get("vocab_hash", "?"), file=file)
        if extra.get("feature_dim") != int(self.features.shape[2]):
            raise LangnavError(f"{file}: built for {extra.get('feature_dim')}-d features, these are {self.features.shape[2]}-d (procedural perception)")
        ours = f"procedural perception ({self.config.task.perception})"
        theirs = extra.get("features", ours)
        if theirs == "procedural perception":  # written before task.perception existed: the full features
            theirs = "procedural perception (full)"
        if theirs != ours:
            raise LangnavError(f"{file}: trained on {extra.get('features')}, this evaluation has {ours} (set task.perception to match)")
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

    def rollout(
        self,
        model: nn.Module,
        data: EpisodeSet,
        index: np.ndarray,
        *,
        feedback: str,
        teacher_prob: float = 0.5,
        rng: np.random.Generator | None = None,
    ) -> BatchResult:
        """Run a batch of episodes with ``feedback`` ``teacher``, ``student`` (samples), ``mix``
        or ``argmax`` (no loss), and sum the loss terms of the model's heads (:meth:`loss_names`)."""
        from langnav.tasks import runner
        from langnav.tasks.roomnav.layout import next_room_types

        rng = rng or np.random.default_rng()
        goals = self.teacher_goals(data.targets[index])
        choose = runner.feedback_chooser(feedback, goals, teacher_prob=teacher_prob, rng=rng)
        learn = feedback != "argmax"
        cfg: RoomNavigatorConfig = model.config
        plan_targets = None
        if learn and cfg.cp_rs:
            plan_targets = torch.from_numpy(sequence_targets(self.rooms, [data.episodes[i].room_sequence for i in index], cfg.max_rooms))
        agent = NavigatorAgent(model, data.tokens[index], data.lengths[index], visited=cfg.visited_flag, plan_targets=plan_targets)
        sums = {name: torch.zeros(()) for name in self.head_terms(cfg)}
        counts = dict.fromkeys(sums, 0)
        stopped = np.zeros(len(index), dtype=bool)
        passed = np.zeros((len(index), len(self.rooms.types)), dtype=bool)
        last: dict[str, torch.Tensor] = {}

        def add(name: str, value: torch.Tensor, count: int) -> None:
            sums[name] = sums[name] + value
            counts[name] += count

        def on_step(out: StepOutput, act: np.ndarray, obs: dict[str, np.ndarray], env: BatchNavEnv) -> None:
            active = ~env.done
            stopped[(act == STOP) & active] = True
            vp = env.viewpoint
            passed[active] |= self.crd_labels[vp[active]] > 0
            if not learn:
                return
            rows = torch.from_numpy(np.flatnonzero(active))
            here = vp[active]
            known = getattr(choose, "target", None)  # the teacher's actions, when the chooser has them
            target = known if known is not None else env.shortest_path_actions(goals(env))  # -1 for ended agents
            add("action", F.cross_entropy(out.logits, torch.from_numpy(target), ignore_index=-1, reduction="sum"), len(rows))
            if cfg.sg_pn:
                mask = torch.from_numpy(active)[:, None]
                last["stage1"] = torch.where(mask, out.extras["stage1"], last["stage1"]) if "stage1" in last else out.extras["stage1"]
            if cfg.re:
                re_logits = out.extras["re_logits"][rows]
                current = torch.from_numpy(self.rooms.vp_type[here])
                rel = torch.from_numpy(wrap_angle(VIEW_HEADINGS[None, :] - obs["heading"][active][:, None]).astype(np.float32))
                sectors = sector_labels(torch.from_numpy(self.room_views[here]), rel)
                bce = F.binary_cross_entropy_with_logits(re_logits[:, 1:], sectors, reduction="sum") / 3
                add("recognizer", F.cross_entropy(re_logits[:, 0], current, ignore_index=-1, reduction="sum") + bce, len(rows))
            if cfg.sg_crd:
                crd = torch.from_numpy(self.crd_labels[here])
                add("current_room", F.binary_cross_entropy_with_logits(out.extras["crd_logits"][rows], crd, reduction="sum"), len(rows))
            if cfg.cp_next:
                nxt = next_room_types(self.rooms, here, goals(env)[active])
                add("next_room", F.cross_entropy(out.extras["next_logits"][rows], torch.from_numpy(nxt), ignore_index=-1, reduction="sum"), int((nxt >= 0).sum()))

        env = runner.run_episodes(self.env, agent, choose, data.starts[index], data.headings[index], on_step=on_step)
        if learn and cfg.cp_rs:
            logits = agent.plan_logits
            add("room_sequence", F.cross_entropy(logits.flatten(0, 1), plan_targets.flatten(), ignore_index=-1, reduction="sum"), int((plan_targets >= 0).sum()))
        if learn and cfg.sg_pn:
            present = self.house_types[self.rooms.world.scan_of[data.starts[index]]]
            rooms, answers = passed_questions(passed, present, rng)
            logits = model.passed_logits(last["stage1"], torch.from_numpy(rooms))
            add("passed_room", F.binary_cross_entropy_with_logits(logits, torch.from_numpy(answers), reduction="sum"), len(index))
        terms = {name: sums[name] / max(1, counts[name]) for name in sums} if learn else {}
        return BatchResult(terms, env, stopped, passed)

    @staticmethod
    def head_terms(cfg: RoomNavigatorConfig) -> list[str]:
        """Loss terms of a navigator config: ``action`` and one per head switched on."""
        names = {"cp_next": "next_room", "cp_rs": "room_sequence", "re": "recognizer", "sg_crd": "current_room", "sg_pn": "passed_room"}
        return ["action"] + [names[h] for h in cfg.heads]

    def loss_names(self, stage: StageConfig) -> list[str]:
        """``action`` (cross-entropy of the teacher's action per decision) and, per head switched
        on: ``next_room`` (CP_Nxt, cross-entropy per decision with a next room), ``room_sequence``
        (CP_RS, cross-entropy per decoded room), ``recognizer`` (RE: current-room cross-entropy
        plus the sectors' mean multi-label cross-entropy, per decision), ``current_room``
        (SG_CRD, multi-label cross-entropy per decision) and ``passed_room`` (SG_PN, binary
        cross-entropy per episode)."""
        return self.head_terms(self.config.model)

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """The loss terms on a random batch of training episodes (and their success to log)."""
        data = self.split_for(stage)
        index = rng.integers(0, len(data), size=min(self.config.train.batch_size, len(data)))
        roll = self.rollout(model, data, index, feedback=stage.feedback, teacher_prob=stage.teacher_prob, rng=rng)
        eps = [data.episodes[i] for i in index]
        per = episode_metrics(self.rooms, eps, roll.env.trajectory_indices(), stopped=roll.stopped)
        return roll.terms, {"train_SR": float(per["SR"].mean())}

    # ----- evaluation -------------------------------------------------------------------------
    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy episodes on a split: :func:`roomnav_metrics` (and the R2R-format results file when asked).

        With self-supervised imitation on (``sil.share`` or ``sil.steps``) each house of the split
        first adapts a copy of the model (:func:`~langnav.tasks.roomnav.sil.adapt`) on its
        episodes, and that copy navigates them; the metrics then also hold ``sil_steps``, the
        exploration steps per episode.

        Keeps per episode (id: its ``episode_id``, in the split's order) ``SR``, ``SR_stop``,
        ``SPL``, ``nonstop_SPL`` and ``steps`` (means: the summary's) and ``difficulty``, the
        episode's level as an index into :data:`~langnav.tasks.roomnav.difficulty.LEVELS`
        (``SR_<level>`` is the mean SR over the episodes of that level)."""
        from langnav.tasks.kit.results import write_results
        from langnav.tasks.roomnav.sil import adapt, check_model

        data = self.splits[split]
        sil = self.config.sil
        explore = sil.explore_steps(self.config.task.max_steps)
        if explore:
            check_model(model, self.checkpoint_file)
            scans = np.array([e.scan for e in data.episodes])
            batches = [(np.flatnonzero(scans == s), s) for s in dict.fromkeys(scans.tolist())]
        else:
            batches = [(np.arange(lo, min(lo + EVAL_BATCH, len(data))), None) for lo in range(0, len(data), EVAL_BATCH)]
        was = model.training
        model.eval()
        order: list[np.ndarray] = []
        trajectories: list[np.ndarray] = []
        stopped: list[np.ndarray] = []
        results: dict[str, list] = {}
        for index, scan in batches:
            navigator = adapt(self, model, data, index, sil, scan, file=self.checkpoint_file) if scan is not None else model
            with torch.no_grad():
                roll = self.rollout(navigator, data, index, feedback="argmax")
            order.append(index)
            trajectories += roll.env.trajectory_indices()
            stopped.append(roll.stopped)
            if results_path is not None:
                for i, traj in zip(index, roll.env.trajectories()):
                    results[data.episodes[i].episode_id] = traj
        model.train(was)
        if results_path is not None:
            write_results(results_path, results)
        index = np.concatenate(order) if order else np.zeros(0, dtype=np.int64)
        episodes = [data.episodes[i] for i in index]
        stop = np.concatenate(stopped) if stopped else None
        metrics = roomnav_metrics(self.rooms, episodes, trajectories, self.difficulty, stopped=stop)
        if explore:
            metrics["sil_steps"] = explore
        per = episode_metrics(self.rooms, episodes, trajectories, stopped=stop)
        per["difficulty"] = self.difficulty.grade(episodes) if episodes else np.zeros(0)
        rank = np.argsort(index, kind="stable")  # the split's order (SIL evaluates house by house)
        self.keep_episodes(split, [episodes[k].episode_id for k in rank], {k: np.asarray(v)[rank] for k, v in per.items()})
        return metrics

    @classmethod
    def add_eval_options(cls, parser: Any) -> None:
        """The default flags and self-supervised imitation's."""
        from langnav.config import field_flag
        from langnav.tasks.roomnav.sil import SILConfig

        super().add_eval_options(parser)
        parser.add_argument("--sil-share", type=field_flag(SILConfig, "share"), default=None,
                            help="self-supervised imitation: explore this share of the episode step budget (task.max_steps) in each house, adapt, then navigate (the reference: 0.1; default 0: none)")
        parser.add_argument("--sil-steps", type=field_flag(SILConfig, "steps"), default=None, help="self-supervised imitation with this many exploration steps per episode instead of a share (default 0)")
        parser.add_argument("--sil-noise", type=field_flag(SILConfig, "re_noise"), default=None, help="standard deviation of the perception noise on the room recognizer's input during SIL (default 0.1)")
        parser.add_argument("--sil-updates", type=field_flag(SILConfig, "updates"), default=None, help="Adam steps on the pseudo-labels per house (default 5)")
        parser.add_argument("--sil-lr", type=field_flag(SILConfig, "lr"), default=None, help="learning rate of those steps (default 1e-3)")
        parser.add_argument("--sil-confidence", type=field_flag(SILConfig, "min_confidence"), default=None, help="only RE predictions at least this probable become pseudo-labels (default 0: all)")

    def apply_eval_options(self, args: Any) -> None:
        """``--sil-*`` into the ``sil`` section of the config."""
        for flag, key in (("sil_share", "share"), ("sil_steps", "steps"), ("sil_noise", "re_noise"), ("sil_updates", "updates"), ("sil_lr", "lr"), ("sil_confidence", "min_confidence")):
            value = getattr(args, flag, None)
            if value is not None:
                setattr(self.config.sil, key, value)
        given = [f"--{flag.replace('_', '-')}" for flag in ("sil_noise", "sil_updates", "sil_lr", "sil_confidence") if getattr(args, flag, None) is not None]
        if given and not self.config.sil.explore_steps(self.config.task.max_steps):
            raise LangnavError(f"{given[0]} is only read with self-supervised imitation on, and sil.share and sil.steps are 0: give --sil-share S (or --sil-steps N) too, or drop {given[0]}")
