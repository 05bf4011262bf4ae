"""The task plug-in interface and the registry the trainer looks tasks up in."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from langnav.errors import LangnavError
from langnav.training.config import StageConfig, TrainConfig


class TaskPlugin(ABC):
    """What a task supplies to the trainer: data, model factory, losses and evaluation.

    The trainer owns the loop, optimiser, schedule, stages, checkpoints, logging, early stopping
    and DDP; a plug-in never sees them.
    """

    name: str = "task"

    @property
    @abstractmethod
    def config(self) -> Any:
        """The task's full (resolved) config dataclass, whose ``train`` field is a TrainConfig."""

    @abstractmethod
    def setup(self, run_dir: Path | None) -> None:
        """Load or build data, vocabulary and environment (write split files to ``run_dir``)."""

    @abstractmethod
    def build_model(self) -> nn.Module:
        """A fresh model."""

    @abstractmethod
    def loss(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        """Loss on one training batch of ``train.batch_size`` episodes and values to log."""

    @abstractmethod
    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Metrics of the model on an evaluation split (and its results file when asked)."""

    @abstractmethod
    def eval_splits(self) -> list[str]:
        """Evaluation splits, evaluated during and at the end of training."""

    def checkpoint_extra(self) -> dict[str, Any]:
        """Extra values stored in checkpoints (e.g. vocabulary hash and tokens)."""
        return {}

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Raise when a checkpoint does not fit this task (e.g. another vocabulary)."""

    @property
    def train_config(self) -> TrainConfig:
        """The trainer part of the config."""
        return self.config.train


_TASKS: dict[str, Callable[..., TaskPlugin]] = {}


def register_task(name: str) -> Callable[[Callable[..., TaskPlugin]], Callable[..., TaskPlugin]]:
    """Class decorator registering a task plug-in factory under ``name``."""

    def wrap(factory: Callable[..., TaskPlugin]) -> Callable[..., TaskPlugin]:
        _TASKS[name] = factory
        return factory

    return wrap


def get_task(name: str) -> Callable[..., TaskPlugin]:
    """The factory of task ``name``; the error lists the registered ones."""
    _load_builtin()
    if name not in _TASKS:
        raise LangnavError(f"unknown task {name!r}; registered: {', '.join(sorted(_TASKS))}")
    return _TASKS[name]


def task_names() -> list[str]:
    """Registered task names."""
    _load_builtin()
    return sorted(_TASKS)


def _load_builtin() -> None:
    import langnav.tasks.r2r.follower_task  # noqa: F401  (registers "r2r")
    import langnav.tasks.speaker.task  # noqa: F401  (registers "speaker")
