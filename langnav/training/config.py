"""Trainer settings shared by every task: optimiser, schedule, stages, checkpoints, logging."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class OptimConfig:
    """Adam with weight decay, gradient clipping and a learning-rate schedule."""

    lr: float = 1e-3
    """Peak learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay (L2)."""
    grad_clip: float = 5.0
    """Clip the gradient norm to this (0: no clipping)."""
    schedule: str = "constant"
    """``"constant"``, ``"cosine"`` (to 10% over all iterations) or ``"step"`` (×0.5 every ``step_every``)."""
    step_every: int = 2000
    """Iterations between halvings for the ``step`` schedule."""
    warmup: int = 0
    """Linear warm-up iterations."""
    ema: float = 0.0
    """Decay of an exponential moving average of the weights, which is then what is evaluated and
    saved as the model (0: off; e.g. 0.999)."""


@dataclass
class StageConfig:
    """One stage of a training curriculum (stages run in order)."""

    name: str = "train"
    """Stage name (shown in logs and checkpoints)."""
    iterations: int = 1000
    """Optimiser steps in this stage."""
    feedback: str = "teacher"
    """How the agent acts while learning: ``"teacher"`` forcing, ``"student"`` (sample from the
    policy, teacher labels every step), ``"mix"`` (teacher with probability ``teacher_prob``)."""
    teacher_prob: float = 0.5
    """Probability of following the teacher in ``mix`` feedback."""
    lr_scale: float = 1.0
    """Multiplier on the optimiser's learning rate during this stage."""
    data: str = "train"
    """Which training data the task draws from (e.g. ``"train"``, ``"augmented"``)."""
    loss_weights: dict[str, float] = field(default_factory=dict)
    """Per-loss weights for tasks with several losses (e.g. auxiliary heads)."""


@dataclass
class TrainConfig:
    """The training loop."""

    seed: int = 0
    """Seed of torch, numpy and data order (each DDP rank adds its rank)."""
    batch_size: int = 64
    """Episodes per optimiser step (per process under DDP)."""
    stages: list[StageConfig] = field(default_factory=lambda: [StageConfig()])
    """The curriculum."""
    optim: OptimConfig = field(default_factory=OptimConfig)
    """Optimiser."""
    eval_every: int = 500
    """Evaluate the validation splits every this many iterations (and at the end)."""
    checkpoint_every: int = 500
    """Write ``checkpoints/last.pt`` every this many iterations."""
    select_metric: str = "val_unseen/SR"
    """Validation metric that picks ``checkpoints/best.pt`` (``split/KEY``; higher is better)."""
    patience: int = 0
    """Stop after this many evaluations without improvement (0: never stop early)."""
    log_every: int = 50
    """Write a CSV log row every this many iterations."""
    tensorboard: bool = False
    """Also log to TensorBoard (when it is installed)."""
    threads: int = 0
    """torch intra-op threads (0: leave torch's default)."""
    time_limit_min: float = 0.0
    """Stop training (after a final evaluation) past this many minutes (0: no limit)."""
