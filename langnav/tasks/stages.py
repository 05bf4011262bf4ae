"""Trainer settings shared by every task: optimiser, schedule, stages (curricula as data), logging.

Declared on the tasks side so a task's config can hold them without importing the trainer. A stage
runs one of three loops (``StageConfig.loop``):

* ``supervised`` — per iteration one batch of the task's named loss terms, one optimiser step;
* ``on_policy`` — per iteration the task collects a rollout, the trainer computes GAE returns and
  runs ``ppo.epochs`` × ``ppo.minibatches`` clipped-PPO updates (A2C: one epoch, one minibatch,
  no clipping — the synchronous form of A3C); sized in iterations or in env steps;
* ``mixed`` — the on-policy loop whose every update also adds a fresh batch of the supervised
  terms (imitation + reinforcement, as R2R-EnvDrop fine-tunes its follower).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from typing import Annotated, Literal

from langnav.config import BatchSize, DropoutRate, Interval, Iterations, NonNegFloat, PosFloat, Probability, Range, Seed, Threads

MAX_ENVS = 4096
"""Most parallel environments per process (``ppo.num_envs``); beyond it a rollout's tensors
outgrow the memory of the machines this runs on."""
MAX_ROLLOUT_STEPS = 4096
"""Most steps per environment and collect (``ppo.rollout_steps``), for the same reason."""
MAX_EPOCHS = 1000
"""Most PPO passes over one rollout (the default is 4)."""
MAX_ENV_STEPS = 10**12
"""Most env steps of an on-policy stage (the presets use up to 600,000)."""


@dataclass
class OptimConfig:
    """Adam with weight decay, gradient clipping and a learning-rate schedule."""

    lr: PosFloat = 1e-3
    """Peak learning rate."""
    weight_decay: NonNegFloat = 0.0
    """Adam weight decay (L2)."""
    grad_clip: NonNegFloat = 5.0
    """Clip the gradient norm to this (0: no clipping)."""
    schedule: Literal["constant", "cosine", "step"] = "constant"
    """``"constant"``, ``"cosine"`` (to 10% over all iterations) or ``"step"`` (×0.5 every ``step_every``)."""
    step_every: Interval = 2000
    """Iterations between halvings for the ``step`` schedule."""
    warmup: Iterations = 0
    """Linear warm-up iterations."""
    ema: DropoutRate = 0.0
    """Decay of an exponential moving average of the weights, which is then what is evaluated and
    saved as the model (0: off; e.g. 0.999)."""


@dataclass
class PPOConfig:
    """The on-policy update (PPO, or A2C with ``algo: a2c``) and its rollouts."""

    algo: Literal["ppo", "a2c"] = "ppo"
    """``"ppo"`` (clipped ratio, ``epochs`` × ``minibatches``) or ``"a2c"`` (one epoch, one
    minibatch, no clipping: synchronous advantage actor-critic)."""
    rollout_steps: Annotated[int, Range(ge=1, le=MAX_ROLLOUT_STEPS)] = 32
    """Steps each parallel environment runs per collect."""
    num_envs: Annotated[int, Range(ge=1, le=MAX_ENVS)] = 32
    """Parallel environments (agents of the batched env) per process."""
    gamma: Probability = 0.99
    """Discount."""
    gae_lambda: Probability = 0.95
    """λ of generalised advantage estimation (1: Monte-Carlo returns)."""
    clip: PosFloat = 0.2
    """PPO ratio clip ε."""
    value_clip: bool = False
    """Clip the value update to ±``clip`` around the collect-time value."""
    value_coef: NonNegFloat = 0.5
    """Weight of the value loss."""
    entropy_coef: NonNegFloat = 0.01
    """Weight of the entropy bonus."""
    epochs: Annotated[int, Range(ge=1, le=MAX_EPOCHS)] = 4
    """Passes over each rollout."""
    minibatches: Annotated[int, Range(ge=1, le=MAX_ENVS)] = 2
    """Minibatches per pass (split over environments, so recurrent sequences stay whole)."""
    normalize_advantage: bool = True
    """Normalise advantages to zero mean, unit variance per minibatch."""
    preempt: bool = False
    """DD-PPO straggler preemption: a rank stops collecting once ``sync_fraction`` of the ranks have
    finished their rollout (Wijmans et al. 2020)."""
    sync_fraction: Annotated[float, Range(gt=0, le=1)] = 0.6
    """Share of ranks that must finish before the others are preempted (rounded up to whole ranks:
    with 2 ranks 0.6 means both, so nothing is ever preempted; 0.5 preempts the slower one)."""
    min_collect: Probability = 0.25
    """A preempted rank still collects at least this share of ``rollout_steps``."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """A2C runs one epoch of one minibatch and clips no value update: the PPO-only settings,
        given by the user, would do nothing."""
        from langnav.config_rules import user_changed

        if self.algo == "a2c":
            for name in ("epochs", "minibatches", "value_clip"):
                if user_changed(self, name):
                    yield name, "is only read when 'algo' is 'ppo' (A2C runs one epoch of one minibatch and clips nothing): drop it or set algo: ppo"


IL_RL_PPO_FIELDS = ("gamma", "value_coef", "entropy_coef", "normalize_advantage")
"""The ``ppo`` settings a supervised stage with feedback ``il_rl`` reads (its advantage
actor-critic terms, :func:`langnav.tasks.r2r.reinforce.il_rl_terms`); a supervised stage with any
other feedback reads none."""


@dataclass
class StageConfig:
    """One stage of a training curriculum (stages run in order)."""

    name: str = "train"
    """Stage name (shown in logs and checkpoints)."""
    loop: Literal["supervised", "on_policy", "mixed"] = "supervised"
    """``"supervised"``, ``"on_policy"`` or ``"mixed"`` (see the module docstring)."""
    iterations: Iterations = 1000
    """Iterations in this stage (supervised: optimiser steps; on-policy: collect + update rounds)."""
    env_steps: Annotated[int, Range(ge=0, le=MAX_ENV_STEPS)] = 0
    """On-policy stages: end the stage once this many env steps were collected (summed over DD-PPO
    ranks) instead of after ``iterations`` (0: use ``iterations``)."""
    feedback: Literal["teacher", "student", "mix", "il_rl"] = "teacher"
    """How the agent acts while learning: ``"teacher"`` forcing, ``"student"`` (sample from the
    policy, teacher labels every step), ``"mix"`` (teacher with probability ``teacher_prob``), or
    ``"il_rl"`` (the R2R follower: teacher forcing for the ``imitation`` term plus a sampled
    rollout for advantage actor-critic terms ``policy`` / ``value`` / ``entropy``, each iteration,
    as R2R-EnvDrop trains; ``ppo.gamma``, ``value_coef``, ``entropy_coef`` and
    ``normalize_advantage`` apply)."""
    teacher_prob: Probability = 0.5
    """Probability of following the teacher in ``mix`` feedback."""
    lr_scale: PosFloat = 1.0
    """Multiplier on the optimiser's learning rate during this stage."""
    data: str = "train"
    """Which training data the task draws from (e.g. ``"train"``, ``"augmented"``)."""
    loss_weights: dict[str, float] = field(default_factory=dict)
    """Weights of the task's named loss terms (a missing name weighs 1; an unknown name is an
    error listing the terms). On-policy terms are ``policy``, ``value`` and ``entropy``."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """On-policy settings (``on_policy`` and ``mixed`` stages)."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """A size in env steps only means something to an on-policy loop, and ``teacher_prob``
        only to ``mix`` feedback (a value the user gave, not the default)."""
        from langnav.config_rules import user_changed

        if self.env_steps and self.loop == "supervised":
            yield "env_steps", "must be 0 in a 'supervised' stage (it sizes on-policy stages; set 'iterations')"
        if self.feedback != "mix" and user_changed(self, "teacher_prob"):
            yield "teacher_prob", f"is only read with feedback 'mix' (this stage's feedback is {self.feedback!r}): drop it or set feedback: mix"

    def ppo_read(self) -> tuple[str, ...]:
        """The ``ppo`` settings this stage reads: all of them in an ``on_policy`` or ``mixed`` loop,
        :data:`IL_RL_PPO_FIELDS` in a supervised stage with feedback ``il_rl``, else none."""
        if self.loop != "supervised":
            return tuple(f.name for f in fields(PPOConfig))
        return IL_RL_PPO_FIELDS if self.feedback == "il_rl" else ()


DEVICE_CHOICES = ("auto", "cpu", "cuda", "cuda:N")
"""What ``train.device`` accepts (N: a GPU index)."""


def device_fault(spec: str) -> str | None:
    """Why ``spec`` is not a ``train.device`` value (None when it is one)."""
    if spec in ("auto", "cpu", "cuda"):
        return None
    head, _, index = spec.partition(":")
    if head == "cuda" and index.isdigit() and len(index) <= 4:
        return None
    return f"must be one of {', '.join(DEVICE_CHOICES)}, not {spec!r}"


@dataclass
class TrainConfig:
    """The training loop."""

    seed: Seed = 0
    """Seed of torch, numpy and data order (each DDP rank adds its rank)."""
    batch_size: BatchSize = 64
    """Episodes per optimiser step (per process under DDP)."""
    stages: list[StageConfig] = field(default_factory=lambda: [StageConfig()])
    """The curriculum."""
    optim: OptimConfig = field(default_factory=OptimConfig)
    """Optimiser."""
    eval_every: Interval = 500
    """Evaluate the validation splits every this many iterations (and at the end)."""
    checkpoint_every: Interval = 500
    """Write ``checkpoints/last.pt`` every this many iterations."""
    select_metric: str = "val_unseen/SR"
    """Validation metric that picks ``checkpoints/best.pt`` (``split/KEY``; higher is better)."""
    patience: Iterations = 0
    """Stop after this many evaluations without improvement (0: never stop early)."""
    log_every: Interval = 50
    """Write a CSV log row every this many iterations."""
    tensorboard: bool = False
    """Also log to TensorBoard (when it is installed)."""
    threads: Threads = 0
    """torch intra-op threads (0: leave torch's default)."""
    device: str = "auto"
    """Where the model computes: ``auto`` (this process's GPU when torch sees one, else the CPU),
    ``cpu``, ``cuda`` or ``cuda:N`` (:mod:`langnav.training.devices`)."""
    time_limit_min: NonNegFloat = 0.0
    """Stop training (after a final evaluation) past this many minutes (0: no limit)."""
    report: bool = True
    """Write ``report.html`` into the run folder at the evaluations (at most every 2 min) and at the
    end: the page of ``langnav report`` without maps, which reloads itself every minute, to follow
    the run in a browser (:mod:`langnav.report.live`)."""
    nonfinite: Literal["stop", "skip"] = "stop"
    """What a non-finite loss or gradient does: ``"stop"`` ends training with an error naming the
    iteration and the loss terms, before the optimiser step, so the checkpoints keep the last good
    weights; ``"skip"`` skips that optimiser step (logged as ``nonfinite_skipped``, with a warning)."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """A curriculum needs a stage."""
        if not self.stages:
            yield "stages", "must hold at least one stage"
        fault = device_fault(self.device)
        if fault:
            yield "device", fault

    def option_errors(self, prefix: str = "train.") -> Iterator[str]:
        """One message per ``ppo`` setting the user gave a stage that does not read it
        (:meth:`StageConfig.ppo_read`; checked with the task's rules, :mod:`langnav.config_rules`):
        PPO settings in a stage that runs no rollout would do nothing."""
        from langnav.config_rules import user_changed, user_source

        for i, stage in enumerate(self.stages):
            read = stage.ppo_read()
            for name in (f.name for f in fields(stage.ppo)):
                if name in read or not user_changed(stage.ppo, name):
                    continue
                yield (
                    f"{user_source(stage.ppo, name)}: '{prefix}stages[{i}].ppo.{name}' is only read when the stage's 'loop' is 'on_policy' or 'mixed'"
                    f" (ppo.{', '.join(IL_RL_PPO_FIELDS)} also with feedback 'il_rl'), and stage {stage.name!r} is {stage.loop!r}"
                    f" with feedback {stage.feedback!r}, so ppo.{name} = "
                    f"{getattr(stage.ppo, name)!r} would do nothing: drop it, or set the stage's loop (or feedback) accordingly"
                )


def on_policy_train(env_steps: int, ppo: PPOConfig) -> TrainConfig:
    """The trainer settings of an on-policy task's default run (PointNav, object search): one PPO
    stage of ``env_steps`` with the ``ppo`` settings, Adam at 2.5e-4 with gradients clipped at 0.5
    (habitat-lab's PPO defaults), evaluation and checkpoints every 25 iterations, a log row every 5,
    ``best.pt`` by ``val_seen/SR``, one torch thread."""
    return TrainConfig(
        batch_size=32,
        stages=[StageConfig(name="ppo", loop="on_policy", iterations=0, env_steps=env_steps, ppo=ppo)],
        optim=OptimConfig(lr=2.5e-4, grad_clip=0.5),
        eval_every=25,
        checkpoint_every=25,
        log_every=5,
        select_metric="val_seen/SR",
        threads=1,
    )
