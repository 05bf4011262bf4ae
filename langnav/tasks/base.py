"""The task plug-in contract and the registry that ``langnav train`` / ``langnav eval`` dispatch through.

A task is a :class:`Task` subclass registered with :func:`register_task`. It supplies

* its config dataclass (``config_class``, with a ``train:`` :class:`~langnav.tasks.stages.TrainConfig`),
  a one-line ``description`` and its CLI options (``add_train_options`` / ``apply_train_options``,
  ``add_eval_options`` / ``run_eval``; presets live in ``configs/<task>/``), the small protocol
  :class:`~langnav.tasks.hooks.CommandHooks`;
* what its checkpoints and run folder carry beyond the weights (extras, input files, its own
  state for exact resume, the upgrade of an older saved config), :class:`~langnav.tasks.hooks.RunHooks`;
* data (``setup``), a model factory (``build_model``) and evaluation (``evaluate``, ``eval_splits``);
  ``evaluate`` leaves its per-episode results on the task (``keep_episodes``; stable episode ids,
  :mod:`langnav.tasks.kit.episode_results`), which the trainer writes to
  ``metrics/<split>.episodes.json`` and ``langnav eval TASK --episodes FILE`` to FILE;
* the settings it does not read, or reads only with another (``option_rules``,
  :mod:`langnav.config_rules`: setting one is an error naming both), and the files its config
  names (``input_files``: recorded by SHA-256, checked on eval and ``--resume``, :mod:`langnav.digests`);
* for supervised stages, named loss terms (``losses``): the stage's ``loss_weights`` weight them,
  every term is logged;
* for on-policy stages, ``collect`` (a :class:`Rollout`) and ``evaluate_actions``; rewards are the
  task's own named terms, computed from measures of the environment state (the env has none).

The trainer (:mod:`langnav.training`) owns the loops, optimiser, checkpoints, logs and DDP; a task
never imports it. Built-in tasks are imported on first lookup; other packages add theirs through
the ``langnav.tasks`` entry-point group or by importing a module that calls :func:`register_task`.
"""

from __future__ import annotations

import dataclasses
import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
import torch
from torch import nn

from langnav.errors import LangnavError
from langnav.tasks.hooks import CommandHooks, RunHooks
from langnav.tasks.kit.episode_results import EpisodeResults
from langnav.tasks.stages import StageConfig, TrainConfig

ON_POLICY_TERMS = ("policy", "value", "entropy")
"""Loss terms of the on-policy update (weights in ``loss_weights`` as for the task's own)."""


@dataclass
class Rollout:
    """What an on-policy ``collect`` returns: T steps of N parallel environments.

    Tensors are time-major, (T, N, ...). ``hidden`` is the policy's recurrent state before step 0
    (a tensor or a tuple of tensors with N first; None for a feed-forward policy); a policy resets
    it where ``episode_starts`` is set. ``advantages`` and ``returns`` are filled by the trainer.
    """

    obs: dict[str, torch.Tensor]
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor
    dones: torch.Tensor
    """(T, N) bool: the episode ended with this step (terminated or truncated)."""
    episode_starts: torch.Tensor
    """(T, N) bool: this step is the first of an episode."""
    last_values: torch.Tensor
    """(N,) value of the state after the last step (bootstraps the returns)."""
    hidden: Any = None
    env_steps: int = 0
    """Agent-steps collected (T × N unless preempted)."""
    logs: dict[str, float] = field(default_factory=dict)
    """Per-collect figures to log: reward terms, episode success, lengths."""
    truncated: torch.Tensor | None = None
    """(T, N) bool: the episode was cut by the step limit (its return is bootstrapped from
    ``truncated_values``) rather than ended by the agent."""
    truncated_values: torch.Tensor | None = None
    """(T, N) value of the state a truncated episode was cut at (0 elsewhere)."""
    advantages: torch.Tensor | None = None
    returns: torch.Tensor | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(T, N)."""
        return tuple(self.actions.shape[:2])

    def select(self, envs: torch.Tensor) -> Rollout:
        """The rollout of the environments ``envs`` only (whole sequences, their initial state)."""

        def pick(x):
            if x is None:
                return None
            if isinstance(x, tuple):
                return tuple(pick(v) for v in x)
            return x[:, envs]

        hidden = None if self.hidden is None else _index_state(self.hidden, envs)
        return dataclasses.replace(
            self,
            obs={k: v[:, envs] for k, v in self.obs.items()},
            actions=pick(self.actions), log_probs=pick(self.log_probs), values=pick(self.values),
            rewards=pick(self.rewards), dones=pick(self.dones), episode_starts=pick(self.episode_starts),
            last_values=self.last_values[envs], hidden=hidden, truncated=pick(self.truncated),
            truncated_values=pick(self.truncated_values), advantages=pick(self.advantages), returns=pick(self.returns),
        )


def _index_state(state: Any, index: torch.Tensor) -> Any:
    if isinstance(state, tuple):
        return tuple(_index_state(s, index) for s in state)
    return state[index]


ConfigT = TypeVar("ConfigT")
"""A task's config dataclass (``Task[MyConfig]`` types :attr:`Task.config`)."""


@dataclass(frozen=True)
class EpisodeView:
    """What an episode asks, as a report shows it beside the agent's trajectory."""

    text: str
    """The request in words: an instruction, "find a toilet", ..."""
    path: tuple[str, ...] = ()
    """The reference path (viewpoint ids), where the task has one."""
    goals: tuple[str, ...] = ()
    """The viewpoints where stopping succeeds, where the task has them (viewpoint ids)."""


class Task(RunHooks, CommandHooks, ABC, Generic[ConfigT]):
    """A task plug-in (see the module docstring). Subclasses set ``name``, ``description`` and
    ``config_class`` and are registered with :func:`register_task`; ``class MyTask(Task[MyConfig])``
    types :attr:`config`."""

    name: ClassVar[str] = "task"
    description: ClassVar[str] = ""
    """One line for ``langnav train --help``."""
    eval_help: ClassVar[str] = ""
    """One line for ``langnav eval --help`` (default: evaluate a checkpoint)."""
    config_class: ClassVar[type] = type(None)
    """The task's config dataclass; its ``train`` field is a :class:`TrainConfig`."""
    eval_commands: ClassVar[str] = ""
    """Dotted name of the module that holds this task's ``langnav eval`` command, for a task whose
    command needs more than the task (a report, another task's run): its functions
    ``add_eval_options(parser)``, ``eval_setup(cls, args)`` and ``run_eval(args)``, where defined,
    replace the defaults below. It is imported when the command runs, so the task module never
    imports it (the command module imports the task, one way)."""
    feedback_modes: ClassVar[tuple[str, ...]] = ()
    """The ``feedback`` values this task's supervised losses read (e.g. the follower's rollouts
    follow the teacher, samples or a mix); empty: they read none, and a stage that sets one is an
    error (:meth:`check_stages`)."""
    option_rules: ClassVar[tuple[Any, ...]] = ()
    """Fields this task never reads or reads only when another is on (:mod:`langnav.config_rules`):
    setting one is an error naming both."""

    def __init__(self, config: Any = None) -> None:
        from langnav.config import validate
        from langnav.config_rules import check_option_rules

        self._config = validate(config if config is not None else self.config_class())  # bad values fail here, not at first use
        check_option_rules(self._config, self.option_rules, task=self.name)

    @property
    def config(self) -> ConfigT:
        """The task's full (resolved) config."""
        return self._config

    @property
    def train_config(self) -> TrainConfig:
        """The trainer part of the config."""
        return self.config.train

    # ----- data, model, evaluation ---------------------------------------------------------------
    @abstractmethod
    def setup(self, run_dir: Path | None) -> None:
        """Load or build data and environment (write split files to ``run_dir`` when given)."""

    @abstractmethod
    def build_model(self) -> nn.Module:
        """A fresh model."""

    @abstractmethod
    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Metrics of the model on an evaluation split (and its results file when asked); keeps the
        per-episode results (:meth:`keep_episodes`)."""

    @abstractmethod
    def eval_splits(self) -> list[str]:
        """Splits evaluated during and at the end of training."""

    def report_splits(self) -> list[str]:
        """Splits evaluated once, at the end of training with the best checkpoint, and never during
        it: the held-out test splits a table reports, on which no choice (checkpoint, early
        stopping, settings) can be made. ``train.select_metric`` may not name one. Default: none."""
        return []

    # ----- per-episode results -------------------------------------------------------------------
    def keep_episodes(self, split: str, ids: Sequence[str], metrics: Mapping[str, Any]) -> EpisodeResults:
        """Keep the per-episode results of an evaluation of ``split``: the episodes' stable ids and,
        per metric, one value per id (:mod:`langnav.tasks.kit.episode_results`: a column named like
        a summary metric has that metric as its mean). Every task's :meth:`evaluate` calls this;
        the last call per split wins. Bad results (duplicate ids, lengths that differ) are an error."""
        results = EpisodeResults.of(ids, metrics, record=f"task {self.name}, split {split}", definition=self.split_definition(split))
        self._episodes()[split] = results
        return results

    def split_definition(self, split: str) -> str | None:
        """The digest of what defines the episodes of ``split`` (recorded beside their per-episode
        results; :func:`~langnav.tasks.kit.episode_results.definition_digest` of ``self.splits[split]``),
        or None where the ids alone define them (a task without ``splits``, or one that says so)."""
        from langnav.tasks.kit.episode_results import definition_digest

        data = getattr(self, "splits", {}).get(split) if isinstance(getattr(self, "splits", None), dict) else None
        return None if data is None else definition_digest(data)

    def episode_views(self, split: str) -> dict[str, EpisodeView]:
        """What each episode of a split asks (:class:`EpisodeView`), by its stable id, after
        :meth:`setup`: what ``langnav report`` shows beside a trajectory (default: nothing)."""
        return {}

    def last_episodes(self, split: str) -> EpisodeResults | None:
        """The per-episode results the last evaluation of ``split`` kept (None: it kept none)."""
        return self._episodes().get(split)

    def forget_episodes(self, split: str) -> None:
        """Drop the kept per-episode results of ``split`` (before an evaluation, so what is kept
        afterwards is its own)."""
        self._episodes().pop(split, None)

    def evaluate_with_episodes(self, split: str, evaluate: Callable[[str], dict[str, float]]) -> tuple[dict[str, float], EpisodeResults | None]:
        """``evaluate(split)`` (this task's :meth:`evaluate` of a model, or an eval command's split
        evaluation) and the per-episode results it kept (None: it kept none, as a plug-in that
        predates them). Results of another number of episodes than the metrics' ``n`` are an error."""
        self.forget_episodes(split)
        metrics = evaluate(split)
        kept = self.last_episodes(split)
        n = metrics.get("n") if isinstance(metrics, Mapping) else None
        if kept is not None and isinstance(n, (int, float)) and not isinstance(n, bool) and n != len(kept):
            raise LangnavError(f"task {self.name!r}, split {split!r}: the evaluation kept the results of {len(kept)} episodes, but its metrics count n = {n:g}")
        return metrics, kept

    def _episodes(self) -> dict[str, EpisodeResults]:
        return self.__dict__.setdefault("_kept_episodes", {})

    # ----- supervised loss terms -----------------------------------------------------------------
    def loss_names(self, stage: StageConfig) -> list[str]:
        """Names of the terms :meth:`losses` returns in ``stage``."""
        return []

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Named loss terms of one training batch and other values to log."""
        raise LangnavError(f"task {self.name!r} has no supervised losses; give its stages 'loop: on_policy'")

    def loss(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        """The stage-weighted sum of :meth:`losses` and the logs (every term included)."""
        terms, logs = self.losses(model, stage, rng)
        total, term_logs = weighted_sum(terms, stage.loss_weights, task=self.name)
        return total, {**term_logs, **logs}

    # ----- on-policy -----------------------------------------------------------------------------
    @property
    def on_policy(self) -> bool:
        """Whether the task implements :meth:`collect` and :meth:`evaluate_actions`."""
        return type(self).collect is not Task.collect

    def reward_names(self) -> list[str]:
        """Names of the task's reward terms (weighted in its config, each logged)."""
        return []

    def collect(self, model: nn.Module, steps: int, rng: np.random.Generator, *, envs: int = 32, should_stop: Callable[[int], bool] | None = None, data: str = "train") -> Rollout:
        """Run the policy for ``steps`` steps of ``envs`` parallel environments (episodes carry
        over between calls) on the episodes of ``data`` (the stage's ``data``). ``should_stop(t)``
        after step t asks to end early (DD-PPO preemption)."""
        raise LangnavError(f"task {self.name!r} has no on-policy rollouts (collect); use 'loop: supervised' stages")

    def evaluate_actions(self, model: nn.Module, batch: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log_prob, value, entropy), each (T, n), of ``batch.actions`` under the current policy."""
        raise LangnavError(f"task {self.name!r} has no on-policy rollouts (evaluate_actions)")

    # ----- checks the trainer runs before anything is written ------------------------------------
    def check_stages(self, *, terms: bool = True) -> None:
        """Every stage's loop and (``terms``; needs ``setup``) loss weights fit this task;
        errors name the stage and list the valid values."""
        from langnav.config_rules import user_changed, user_source

        for i, stage in enumerate(self.train_config.stages):
            where = f"train.stages[{i}] ({stage.name})"  # values and ranges: checked when the config was built
            if stage.loop != "supervised" and not self.on_policy:
                raise LangnavError(f"{where}: loop {stage.loop!r} needs on-policy rollouts, and task {self.name!r} has no collect()")
            if stage.loop != "on_policy" and stage.feedback not in self.feedback_modes and user_changed(stage, "feedback"):
                reads = f"reads feedback {', '.join(self.feedback_modes)}" if self.feedback_modes else "reads no feedback"
                raise LangnavError(f"{user_source(stage, 'feedback')}: {where}: feedback {stage.feedback!r} is not read: task {self.name!r} {reads}; drop it")
            if not terms:
                continue
            names = list(self.loss_names(stage)) if stage.loop != "on_policy" else []
            if stage.loop != "supervised":
                names += list(ON_POLICY_TERMS)
            unknown = sorted(set(stage.loss_weights) - set(names))
            if unknown:
                raise LangnavError(f"{where}: unknown loss term {unknown[0]!r} in loss_weights; task {self.name!r} has: {', '.join(names) or 'none'}")

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path, what: str | None = None) -> tuple[Task, nn.Module]:
        """The task set up from a checkpoint's config, with the trained model (eval mode);
        ``what`` names the kind of checkpoint in errors (:func:`load_run`)."""
        run = load_run(checkpoint, cls, what)
        task = run.task
        task.check_inputs(run.extra, str(checkpoint))  # before set-up reads them
        task.setup(None)
        task.check_checkpoint(run.extra, str(checkpoint))
        task.warn_other_episodes(run.extra, str(checkpoint))
        return task, run.load_model(task.build_model())

    def split_definitions(self) -> dict[str, str]:
        """{split: :meth:`split_definition`} of the evaluation and report splits (those that have one)."""
        out = {}
        for split in dict.fromkeys([*self.eval_splits(), *self.report_splits()]):
            digest = self.split_definition(split)
            if digest is not None:
                out[split] = digest
        return out

    def warn_other_episodes(self, extra: Mapping[str, Any], file: str) -> None:
        """Warn (stderr) when set-up built other episodes for a split than the ones the checkpoint's
        run was evaluated on (its ``split_definitions``: other code or settings): its recorded
        metrics and today's evaluation are then not comparable episode by episode."""
        import sys

        recorded = extra.get("split_definitions") if isinstance(extra, Mapping) else None
        if not isinstance(recorded, Mapping):
            return
        now = self.split_definitions()
        differ = [s for s, d in recorded.items() if s in now and now[s] != d]
        if differ:
            print(f"langnav: warning: {file}: the episodes of {', '.join(differ)} differ from the ones its run was evaluated on (built by other code or settings); "
                  "its recorded metrics and this evaluation are not comparable episode by episode", file=sys.stderr)


def weighted_sum(terms: Mapping[str, torch.Tensor], weights: Mapping[str, float], *, task: str = "task") -> tuple[torch.Tensor, dict[str, float]]:
    """Σ weight · term (a missing weight is 1) and every term's unweighted value for the log
    (as ``<name>_loss``).

    A weight naming no term is an error listing the terms."""
    unknown = sorted(set(weights) - set(terms))
    if unknown:
        raise LangnavError(f"unknown loss term {unknown[0]!r} in loss_weights; task {task!r} has: {', '.join(terms) or 'none'}")
    if not terms:
        raise LangnavError(f"task {task!r} returned no loss terms")
    total = sum(float(weights.get(name, 1.0)) * value for name, value in terms.items())
    return total, {f"{name}_loss": float(value.detach()) for name, value in terms.items()}


def load_checkpoint(path: str | Path, task: str, what: str | None = None, *, resume: bool = False) -> dict[str, Any]:
    """A checkpoint of a ``task`` run as a dict, read safely and its structure checked
    (:mod:`langnav.checkpoints`; ``resume``: also what ``--resume`` needs); errors name the file
    and say what it holds."""
    from langnav.checkpoints import check_payload, read_checkpoint

    ckpt = read_checkpoint(path)
    held = ckpt.get("task")
    if isinstance(held, str) and held != task:
        raise LangnavError(f"{path}: not {what or f'a {task!r}'} checkpoint (task {held})")
    cls = _TASKS.get(task)
    # Names a missing or non-str task too; the saved config's sections are checked against today's config.
    check_payload(ckpt, path, resume=resume, config=cls.config_class() if cls is not None else None)
    ckpt.setdefault("extra", {})  # optional in the format; readers index it
    return ckpt


@dataclass
class Run:
    """A run's checkpoint, read and checked by :func:`load_run`: the task built from its saved
    config (not set up: :meth:`Task.from_checkpoint` sets it up, a caller that needs only the
    model restores what it needs from :attr:`extra`) and the raw checkpoint."""

    path: Path
    task: Task
    checkpoint: dict[str, Any]

    @property
    def extra(self) -> dict[str, Any]:
        """What the task stored beside the weights (:meth:`Task.checkpoint_extra`)."""
        return self.checkpoint["extra"]

    def tokenizer(self) -> Any:
        """The run's vocabulary (a :class:`~langnav.text.vocab.Tokenizer`), checked against its hash."""
        from langnav.text.vocab import Tokenizer

        missing = [k for k in ("vocab", "vocab_hash") if k not in self.extra]  # their types: load_checkpoint
        if missing:
            raise LangnavError(f"{self.path}: damaged checkpoint: 'extra' lacks {' and '.join(repr(k) for k in missing)} (the run's vocabulary)")
        try:
            tokenizer = Tokenizer(self.extra["vocab"])
        except LangnavError as err:
            raise LangnavError(f"{self.path}: damaged checkpoint: its vocabulary: {err}") from None
        tokenizer.check(self.extra["vocab_hash"], file=str(self.path))
        return tokenizer

    def load_model(self, model: nn.Module) -> nn.Module:
        """``model`` (built by the task) with the run's weights, in eval mode; weights that do not
        fit are an error naming the file."""
        try:
            model.load_state_dict(self.checkpoint["model"])
        except RuntimeError as err:  # missing, unexpected or differently shaped weights
            lines = [x.strip() for x in str(err).strip().splitlines() if x.strip()]
            raise LangnavError(
                f"{self.path}: its weights do not fit the {self.task.name} model its config builds ({lines[-1] if lines else type(err).__name__}); "
                "it was saved by a version of langnav with other inputs or layers: retrain it"
            ) from None
        model.eval()
        return model


def load_run(checkpoint: str | Path, task: str | type[Task], what: str | None = None) -> Run:
    """The one way to open a run's checkpoint: read safely and checked (:func:`load_checkpoint`;
    ``what`` names the kind of checkpoint in errors), its saved config over today's defaults
    (:meth:`Task.saved_config`), and the task built from it (:class:`Run`)."""
    from langnav.config import apply_overrides
    from langnav.config_rules import saved_source

    cls = get_task(task) if isinstance(task, str) else task
    ckpt = load_checkpoint(checkpoint, cls.name, what)
    config = apply_overrides(cls.config_class(), cls.upgraded_config(cls.saved_config(ckpt), str(checkpoint)), source=saved_source(checkpoint))
    return Run(Path(checkpoint), cls(config), ckpt)


# ----- the registry --------------------------------------------------------------------------------
_TASKS: dict[str, type[Task]] = {}
BUILTIN_TASKS = ("langnav.tasks.r2r.task", "langnav.tasks.speaker.task", "langnav.tasks.pointnav.task", "langnav.tasks.roomnav.task", "langnav.tasks.prior.task", "langnav.tasks.refexp.task", "langnav.tasks.objectnav.search.task", "langnav.tasks.objectnav.verifier.task", "langnav.tasks.find.policy")
"""Modules of the built-in tasks (imported on the first registry lookup)."""
ENTRY_POINT_GROUP = "langnav.tasks"
"""Entry-point group through which other packages register tasks."""
_loaded = False


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator: register a :class:`Task` subclass under its ``name``."""
    if not (isinstance(cls, type) and issubclass(cls, Task)):
        raise TypeError("register_task decorates a Task subclass")
    if not cls.description:
        raise TypeError(f"task {cls.name!r} needs a one-line description")
    if not dataclasses.is_dataclass(cls.config_class) or "train" not in {f.name for f in dataclasses.fields(cls.config_class)}:
        raise TypeError(f"task {cls.name!r}: config_class must be a dataclass with a 'train' field")
    _TASKS[cls.name] = cls
    return cls


def get_task(name: str) -> type[Task]:
    """The task class registered as ``name``; the error lists the registered ones."""
    load_tasks()
    if name not in _TASKS:
        raise LangnavError(f"unknown task {name!r}; registered: {', '.join(sorted(_TASKS))}")
    return _TASKS[name]


def task_names() -> list[str]:
    """Registered task names."""
    load_tasks()
    return sorted(_TASKS)


def load_tasks() -> None:
    """Import the built-in tasks and those of installed packages' ``langnav.tasks`` entry points."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    for module in BUILTIN_TASKS:
        importlib.import_module(module)
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            ep.load()
        except Exception as err:  # a broken third-party plug-in must not break the built-in tasks
            print(f"langnav: could not load task plug-in {ep.name!r} ({ep.value}): {err}")
