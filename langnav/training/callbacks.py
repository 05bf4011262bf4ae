"""What the trainer does after each iteration, as callbacks: logging, evaluation (best.pt and early
stopping), stage checkpoints and ``last.pt``.

After every optimiser iteration the trainer builds one :class:`Step` and calls each callback's
:meth:`Callback.on_iteration` in order (a callback may ask to stop: ``step.stop = True``); then the
ranks of a distributed run agree whether to stop and whether a signal arrived, and each callback's
:meth:`Callback.on_agreed` runs (``last.pt`` is written there, so every rank saves the same
decision). :data:`DEFAULT_CALLBACKS` are the trainer's own, in this order:

1. :class:`LogRow` — a row of ``log.csv`` (and TensorBoard) every ``train.log_every`` iterations,
   the progress bar's loss and best value;
2. :class:`Evaluate` — every ``train.eval_every`` iterations, at the end of each stage and when
   ``train.time_limit_min`` is over: the evaluation splits, ``eval.csv``, ``best.pt`` by
   ``train.select_metric``, and a stop after ``train.patience`` evaluations without a better one
   (or when out of time);
3. :class:`StageCheckpoint` — ``checkpoints/stage_<k>_<name>.pt`` at the end of each stage of a
   curriculum with several;
4. :class:`LastCheckpoint` — ``checkpoints/last.pt`` (with every rank's generators and task state,
   for exact ``--resume``) every ``train.checkpoint_every`` iterations, at the end, on a stop and
   on a signal.

A user's callbacks (``Trainer(task, run, callbacks=[...])``) run after these, as
stable-baselines3's do: e.g. one that stops a run when a metric crosses a bar, or copies
``best.pt`` elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch
    from torch import nn

    from langnav.tasks.stages import StageConfig
    from langnav.training.state import TrainState


@dataclass
class Step:
    """The iteration just done, as the callbacks see it."""

    trainer: Any
    """The :class:`~langnav.training.trainer.Trainer` (its ``cfg``, ``run_dir``, ``is_main`` and the
    methods the callbacks below call: ``log_row``, ``show_progress``, ``evaluate_now``, ``save``,
    ``save_last``)."""
    model: nn.Module
    optim: torch.optim.Optimizer
    state: TrainState
    stage: StageConfig
    """The stage that ran this iteration."""
    stage_index: int
    row: dict[str, Any]
    """The iteration's log row (``iteration``, ``stage``, ``lr``, the losses and other logs)."""
    stage_over: bool
    """The stage is done (the next iteration starts another, or none)."""
    finished: bool
    """Every stage is done."""
    out_of_time: bool
    """``train.time_limit_min`` is over."""
    stop: bool = False
    """Set by a callback to end training after this iteration (agreed over the ranks)."""
    interrupted: bool = False
    """A signal arrived on some rank (set before :meth:`Callback.on_agreed`)."""

    @property
    def iteration(self) -> int:
        """Iterations done, this one included."""
        return self.state.iteration


class Callback:
    """A hook of the trainer's loop (see the module docstring); both methods do nothing by default."""

    def on_iteration(self, step: Step) -> None:
        """After an iteration, before the ranks agree whether to stop."""

    def on_agreed(self, step: Step) -> None:
        """After the ranks agreed on ``step.stop`` and ``step.interrupted``."""


class LogRow(Callback):
    """``log.csv`` and TensorBoard every ``train.log_every`` iterations (and the first); the progress bar."""

    def on_iteration(self, step: Step) -> None:  # noqa: D102
        trainer, it = step.trainer, step.iteration
        if trainer.is_main and (it % trainer.cfg.log_every == 0 or it == 1):
            trainer.log_row(step.row)
        trainer.show_progress(step.row, step.state)


class Evaluate(Callback):
    """The evaluation splits, ``best.pt`` and early stopping (see the module docstring)."""

    def on_iteration(self, step: Step) -> None:  # noqa: D102
        if step.iteration % step.trainer.cfg.eval_every == 0 or step.stage_over or step.out_of_time:
            stop = step.trainer.evaluate_now(step.model, step.state, step.optim, step.stage.name)
            step.stop = step.stop or stop or step.out_of_time


class StageCheckpoint(Callback):
    """``checkpoints/stage_<k>_<name>.pt`` when a stage of a several-stage curriculum ends (e.g. a
    pre-trained-only model to evaluate)."""

    def on_iteration(self, step: Step) -> None:  # noqa: D102
        trainer = step.trainer
        if step.stage_over and len(trainer.cfg.stages) > 1 and trainer.is_main:
            trainer.save(trainer.run_dir / "checkpoints" / f"stage_{step.stage_index}_{step.stage.name}.pt", step.model, step.optim, step.state)


class LastCheckpoint(Callback):
    """``checkpoints/last.pt`` for ``--resume``: every ``train.checkpoint_every`` iterations, at the
    end, on a stop and on a signal (every rank takes part: it gathers their generators)."""

    def on_agreed(self, step: Step) -> None:  # noqa: D102
        trainer = step.trainer
        if step.iteration % trainer.cfg.checkpoint_every == 0 or step.finished or step.stop or step.interrupted:
            trainer.save_last(step.model, step.optim, step.state)


DEFAULT_CALLBACKS: tuple[type[Callback], ...] = (LogRow, Evaluate, StageCheckpoint, LastCheckpoint)
"""The trainer's own callbacks, in the order they run."""
