"""A toy task registered from outside the package: fit y = 2x + 1 (the plug-in example of docs/results/platform.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
import torch
from torch import nn

from langnav.config import Range
from langnav.tasks.base import Task, register_task
from langnav.tasks.stages import OptimConfig, StageConfig, TrainConfig


@dataclass
class ToyConfig:
    """Everything ``langnav train toy`` reads."""

    train: TrainConfig = field(default_factory=lambda: TrainConfig(batch_size=32, stages=[StageConfig(name="fit", iterations=200)], eval_every=100, checkpoint_every=100, select_metric="val/neg_mse", optim=OptimConfig(lr=0.05)))
    noise: float = 0.05
    """Noise on the targets."""
    nan_at: Annotated[int, Range(ge=0, le=10**6)] = 0
    """Make the loss NaN at this training batch (1-based; 0: never) — the non-finite tests."""


@register_task
class ToyTask(Task):
    """Linear regression with two named loss terms."""

    name = "toy"
    description = "toy regression task registered from tests/plugins"
    config_class = ToyConfig

    def setup(self, run_dir: Path | None) -> None:
        rng = np.random.default_rng(0)
        self.x = rng.uniform(-1, 1, (256, 1)).astype(np.float32)

    def build_model(self) -> nn.Module:
        return nn.Linear(1, 1)

    def loss_names(self, stage: StageConfig) -> list[str]:
        return ["mse", "l1"]

    def losses(self, model, stage, rng):
        x = torch.from_numpy(rng.uniform(-1, 1, (self.train_config.batch_size, 1)).astype(np.float32))
        y = 2 * x + 1 + self.config.noise * torch.randn_like(x)
        err = model(x) - y
        self.batches = getattr(self, "batches", 0) + 1
        if self.batches == self.config.nan_at:
            err = err * float("nan")
        return {"mse": (err**2).mean(), "l1": err.abs().mean()}, {"batch": float(len(x))}

    def eval_splits(self) -> list[str]:
        return ["val"]

    def evaluate(self, model, split, results_path=None):
        x = torch.from_numpy(self.x)
        mse = float(((model(x) - (2 * x + 1)) ** 2).mean())
        return {"mse": mse, "neg_mse": -mse}
