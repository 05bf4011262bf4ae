"""The one trainer: every task's loop, optimiser, stages, checkpoints, logging and DDP.

A run folder holds ``config.yaml`` (resolved), ``command.txt``, ``meta.json`` (git SHA, vocabulary
hash, seed, world size), ``log.csv``, ``checkpoints/last.pt`` and ``best.pt`` (and, with several
stages, ``checkpoints/stage_<i>_<name>.pt`` at the end of each, evaluated there — a pre-trained-only
model, say), and ``metrics/<split>.json`` for every evaluated split (its per-episode results in
``metrics/<split>.episodes.json``). An existing run folder is never overwritten:
``resume=True`` continues it, ``force=True`` replaces it (removing only the files langnav wrote there,
as its marker lists: :mod:`langnav.training.run_folder`), anything else is an error. Every file is
written atomically (:mod:`langnav.io`). A non-finite loss or gradient stops the run before the
optimiser step with an error naming the iteration and the loss terms (``train.nonfinite: skip``
skips the step instead, counted in the log), and a checkpoint is never written with non-finite
weights, so ``last.pt`` and ``best.pt`` keep the last good ones.

Resume is exact: ``last.pt`` holds the weights, the optimiser, the weight average,
the Python / numpy / torch generator states (the numpy generator is what orders the data) and the
task's own state (:meth:`~langnav.tasks.base.Task.state_dict`); on resume ``log.csv`` and
``eval.csv`` are cut back to the checkpoint's iteration, so the continued run writes the same rows
an uninterrupted one would. Under DDP every rank's generators and task state are gathered into
``last.pt`` and each rank gets its own back (resumed on the same number of ranks). SIGINT and SIGTERM finish the current iteration, write ``last.pt`` and
exit (a second signal acts at once). Under ``torchrun`` (``WORLD_SIZE`` > 1) the model
runs one process per rank over gloo: each rank rolls out its own batch and the gradients are
all-reduced before every optimiser step; only rank 0 evaluates, logs and saves.

What happens after each iteration — the log row, evaluation with ``best.pt`` and early stopping,
stage checkpoints and ``last.pt`` — is a list of callbacks (:mod:`langnav.training.callbacks`);
``Trainer(..., callbacks=[...])`` adds a caller's own after them.
"""

from __future__ import annotations

import csv
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from torch import nn

from langnav.checkpoints import save_checkpoint
from langnav.config import to_dict
from langnav.errors import LangnavError
from langnav.io import atomic_open, path_error, write_json, write_text
from langnav.tasks.base import Task, load_checkpoint
from langnav.tasks.hooks import INPUT_FILES
from langnav.provenance import code_digest
from langnav.tasks.kit.episode_results import write_episodes
from langnav.training.callbacks import DEFAULT_CALLBACKS, Callback, Step
from langnav.training.devices import move, place, process_group_backend, resolve_device, unwrap
from langnav.training.state import TrainState
from langnav.versions import installed
from langnav.training.run_folder import RunFolder


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, numpy and torch; returns a numpy Generator for data order."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def git_sha() -> str:
    """The git commit of the langnav source tree (``unknown`` outside a checkout)."""
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def git_dirty() -> bool | None:
    """Whether the checkout has uncommitted changes to tracked files (None outside a checkout):
    with them, ``git_sha`` alone does not name the code a run used (``code`` does)."""
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True, timeout=10)
        return bool(out.stdout.strip()) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


class NonFiniteLossError(LangnavError):
    """Training met a non-finite loss or gradient (``train.nonfinite: stop``)."""


def _distributed_env() -> tuple[int, int]:
    """``WORLD_SIZE`` and ``RANK`` (torchrun's; 1 and 0 without it), checked: one clear error
    for a value that is no whole number or a rank outside 0..WORLD_SIZE-1."""
    values = {}
    for name, default in (("WORLD_SIZE", "1"), ("RANK", "0")):
        text = os.environ.get(name, default)
        try:
            values[name] = int(text)
        except ValueError:
            raise LangnavError(f"environment variable {name}={text!r} is not a whole number (torchrun sets it)") from None
    world, rank = values["WORLD_SIZE"], values["RANK"]
    if not 1 <= world <= 4096 or not 0 <= rank < world:
        raise LangnavError(f"environment variables WORLD_SIZE={world} RANK={rank}: need 1 <= WORLD_SIZE <= 4096 and 0 <= RANK < WORLD_SIZE")
    return world, rank


LIVE_REPORT_EVERY_S = 120.0
"""Shortest wall time between two live pages (``report.html``) written at evaluations (a page takes
about 3 s to draw: every 30 s cost a run of frequent evaluations a tenth of its time)."""


class Trainer:
    """Runs a task plug-in's curriculum (see the module docstring)."""

    def __init__(self, task: Task, run_dir: str | Path, *, resume: bool = False, force: bool = False, command: list[str] | None = None,
                 callbacks: Iterable[Callback] = ()) -> None:
        if resume and force:
            raise LangnavError("--resume continues a run and --force replaces it: give one of them")
        self._ema = None
        self._skipped = 0  # optimiser steps skipped for a non-finite loss (train.nonfinite: skip)
        self._step_at: tuple[int, str] = (0, "")
        self._signalled: int | None = None
        self._live_at: float | None = None
        self._resume_ckpt: dict[str, Any] = {}
        self.task = task
        self.cfg = task.train_config
        self.run_dir = Path(run_dir)
        self.resume = resume
        self.force = force
        self.command = command if command is not None else sys.argv
        self.world_size, self.rank = _distributed_env()
        self.is_main = self.rank == 0
        self.device = resolve_device(self.cfg.device)
        """Where the model computes (``train.device``, :mod:`langnav.training.devices`)."""
        self.callbacks: list[Callback] = [cb() for cb in DEFAULT_CALLBACKS] + list(callbacks)
        """What runs after each iteration (:mod:`langnav.training.callbacks`): the trainer's own, then the caller's."""

    # ----- set-up -----------------------------------------------------------------------------
    def _init_distributed(self) -> None:
        if self.world_size > 1 and not torch.distributed.is_initialized():
            try:
                if self.device.type == "cuda":
                    torch.cuda.set_device(self.device)
                torch.distributed.init_process_group(process_group_backend(self.device))
            except (ValueError, RuntimeError) as err:  # a rendezvous variable missing or wrong (torchrun sets them)
                raise LangnavError(f"WORLD_SIZE={self.world_size}: cannot join the process group ({str(err).splitlines()[0]}); start distributed runs with torchrun") from None

    def _claim_run_dir(self) -> None:
        """Refuse to overwrite a run (see the module docstring); nothing is written here except
        that ``force`` removes the old run's files (only those its marker lists)."""
        d = self.run_dir
        if d.exists() and not d.is_dir():
            raise LangnavError(f"{d}: run folder is a file")
        if self.resume:
            last = d / "checkpoints" / "last.pt"
            if not last.is_file():
                raise LangnavError(f"--resume: no checkpoint at {last}")
            # Read (and check) before anything is written, so a damaged last.pt changes nothing.
            self._resume_ckpt = load_checkpoint(last, self.task.name, f"a {self.task.name!r} run's", resume=True)
            self.task.check_inputs(self._resume_ckpt.get("extra", {}), str(last))  # the files it read first: they explain the rest
        # The marker says what langnav wrote here: --force removes only that (langnav.training.run_folder).
        self._folder = RunFolder.claim(d, self.task.name, resume=self.resume, force=self.force, command=self.command, config=to_dict(self.task.config))

    def _write_run_files(self) -> None:
        (self.run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        (self.run_dir / "metrics").mkdir(exist_ok=True)
        write_text(self.run_dir / "config.yaml", yaml.safe_dump(to_dict(self.task.config), sort_keys=False))
        with open(self.run_dir / "command.txt", "a") as f:
            f.write(" ".join(self.command) + "\n")
        meta = {
            "task": self.task.name,
            "git_sha": git_sha(),
            "git_dirty": git_dirty(),
            "code": code_digest(),  # the package source the run used (langnav.provenance), commit or not
            "seed": self.cfg.seed,
            "world_size": self.world_size,
            "torch": torch.__version__,
            "versions": installed(),  # Python, langnav and the libraries the numbers depend on (langnav.versions)
            **{k: v for k, v in self.task.checkpoint_extra().items() if isinstance(v, (str, int, float))},
            "input_files": self.task.input_digests(),  # the files the run read, by SHA-256 (checked on --resume and eval)
        }
        write_json(self.run_dir / "meta.json", meta, indent=2)

    # ----- the loop ---------------------------------------------------------------------------
    def fit(self) -> dict[str, dict[str, float]]:
        """Train through every stage, then evaluate every split with the best checkpoint."""
        from tqdm import tqdm

        self._init_distributed()
        if self.cfg.threads:
            torch.set_num_threads(self.cfg.threads)
        rng = seed_everything(self.cfg.seed + self.rank)
        self.task.check_stages(terms=False)  # loops and sizes, before anything is loaded or written
        if self.is_main:
            self._claim_run_dir()
        created = self.is_main and not self.run_dir.exists()
        try:
            if self.is_main:
                try:
                    self.run_dir.mkdir(parents=True, exist_ok=True)
                except OSError as err:
                    raise path_error(self.run_dir, err, "cannot create the run folder") from None
                self._folder.begin()
            self.task.setup(self.run_dir if self.is_main else None)
            self.task.check_stages()
            self._check_selection()
            torch.manual_seed(self.cfg.seed)  # identical initial weights on every rank
            model = place(self.task.build_model(), self.device)  # (here: a word-vector file it reads may be refused too)
            if self.is_main:
                self._write_run_files()
                self._folder.commit(self.cfg.stages, [*self.task.eval_splits(), *self.task.report_splits()])
        except BaseException:
            if self.is_main:  # nothing half-written: what this call wrote goes again (and a folder it made)
                self._folder.abandon(created)
            raise
        if self.world_size > 1:
            torch.manual_seed(self.cfg.seed + 1000 * self.rank)  # then each rank its own dropout and action samples
        optim = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=self.cfg.optim.lr, weight_decay=self.cfg.optim.weight_decay)
        total = self._planned_iterations()
        # stage_progress: [iterations, env steps] done in each stage, so a resumed run whose
        # curriculum was lengthened continues the stage it was in.
        state = TrainState()
        last = self.run_dir / "checkpoints" / "last.pt"
        ckpt: dict[str, Any] = {}
        if self.resume:
            ckpt = self._resume_ckpt if self.is_main else load_checkpoint(last, self.task.name, resume=True)
            self.task.check_checkpoint(ckpt.get("extra", {}), str(last))
            try:
                model.load_state_dict(ckpt.get("train_model", ckpt["model"]))
                optim.load_state_dict(ckpt["optim"])
            except (KeyError, ValueError, RuntimeError) as err:
                raise LangnavError(f"{last}: does not fit this run's model ({str(err).splitlines()[0]})") from None
            state = TrainState.from_dict(ckpt["state"])
            if not state.stage_progress:  # checkpoints of supervised-only versions
                left = state.iteration
                for stage in self.cfg.stages:
                    state.stage_progress.append([min(left, stage.iterations), 0])
                    left -= min(left, stage.iterations)
        ema = None
        if self.cfg.optim.ema > 0:
            from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

            ema = AveragedModel(unwrap(model), multi_avg_fn=get_ema_multi_avg_fn(self.cfg.optim.ema), use_buffers=True)
            if "ema" in ckpt:
                ema.load_state_dict(ckpt["ema"])  # with its update count, so the average continues
            elif self.resume:
                ema.module.load_state_dict(ckpt["model"])
        self._ema = ema
        log_file = self.run_dir / "log.csv"
        if self.resume:
            rng = self._restore(ckpt, model, rng, state.iteration)
            if self.is_main:  # rows past the checkpoint are written again by the continued run
                for path in (log_file, self.run_dir / "eval.csv"):
                    _truncate_csv(path, state.iteration)
        self._rng = rng
        writer = _TensorBoard(self.run_dir) if (self.cfg.tensorboard and self.is_main) else None
        tty = sys.stderr.isatty()
        bar = tqdm(
            total=total, initial=min(state.iteration, total), disable=not self.is_main, desc=self.task.name,
            dynamic_ncols=True, mininterval=0.5 if tty else 60.0,
        )
        handlers = self._catch_signals()
        self._log_file, self._writer, self._bar = log_file, writer, bar
        try:
            self._loop(model, optim, state, rng, total)
        finally:
            for signum, handler in handlers.items():
                signal.signal(signum, handler)
            bar.close()
        final = self._final(model)
        if self.is_main:
            plot_curves(self.run_dir, self.cfg.select_metric)
            self._live_report(final=True)
        if self.world_size > 1:
            torch.distributed.barrier()
        return final

    def _loop(self, model, optim, state, rng, total) -> None:
        start_time = time.time()
        stop_early = False
        while not stop_early and self._next_stage(state):
            stage = self.cfg.stages[state.stage]
            it = state.iteration
            lr = self._lr(it, total) * stage.lr_scale
            for group in optim.param_groups:
                group["lr"] = lr
            model.train()
            self._step_at = (it + 1, stage.name)  # named by a non-finite loss's error
            if stage.loop == "supervised":
                loss, logs = self.task.loss(model, stage, rng)
                self._optimizer_step(model, optim, loss, logs)
                logs = {"loss": float(loss.detach()), **logs}
            else:
                logs = self._on_policy_iteration(model, optim, stage, state, rng)
            state.iteration = it = it + 1
            state.stage_progress[state.stage][0] += 1
            self._bar.update(1)
            if self.cfg.nonfinite == "skip":
                state.nonfinite_skipped = (state.nonfinite_skipped or 0) + self._skipped
                self._skipped = 0
                logs["nonfinite_skipped"] = state.nonfinite_skipped
            row = {"iteration": it, "stage": stage.name, "lr": lr, **({"env_steps": state.env_steps} if state.env_steps else {}), **logs}
            running = state.stage
            finished = not self._next_stage(state)
            step = Step(self, model, optim, state, stage, running, row, stage_over=finished or state.stage != running, finished=finished,
                        out_of_time=self.cfg.time_limit_min > 0 and (time.time() - start_time) / 60 > self.cfg.time_limit_min)
            for callback in self.callbacks:
                callback.on_iteration(step)
            step.interrupted = self._agree(self._signalled is not None)
            step.stop = stop_early = self._agree(step.stop)
            for callback in self.callbacks:
                callback.on_agreed(step)
            if step.interrupted:
                name = signal.Signals(self._signalled).name if self._signalled else "a signal on another rank"
                if self.is_main:
                    print(f"\nlangnav: {name} at iteration {it}: saved {self.run_dir / 'checkpoints' / 'last.pt'}; continue with --resume", file=sys.stderr)
                raise KeyboardInterrupt

    # ----- what the callbacks call (langnav.training.callbacks) ----------------------------------
    def log_row(self, row: dict[str, Any]) -> None:
        """Append an iteration's row to ``log.csv`` (and TensorBoard)."""
        _append_csv(self._log_file, row)
        if self._writer:
            self._writer.log(row, row["iteration"])

    def show_progress(self, row: dict[str, Any], state: TrainState) -> None:
        """The progress bar's loss and best value."""
        best = f"{state.best:.3f}" if state.best > -math.inf else "-"
        self._bar.set_postfix(loss=f"{row.get('loss', float('nan')):.3f}", best=best, refresh=False)

    def evaluate_now(self, model, state: TrainState, optim, stage: str) -> bool:
        """Evaluate (rank 0; :meth:`_evaluate`); whether to stop early."""
        return self._evaluate(model, state, optim, self._log_file, self._writer, state.iteration, stage)

    def save(self, path: Path, model, optim, state: TrainState) -> None:
        """Write a checkpoint of the weights, optimiser and state (no per-rank generators)."""
        self._save(path, model, optim, state)

    def save_last(self, model, optim, state: TrainState) -> None:
        """``checkpoints/last.pt`` with every rank's generators and task state (every rank calls it)."""
        ranks = self._gather({"generators": self._generators(), "task_state": self.task.state_dict()})
        if self.is_main:
            self._save(self.run_dir / "checkpoints" / "last.pt", model, optim, state, ranks=ranks)

    def _catch_signals(self) -> dict[int, Any]:
        """SIGINT / SIGTERM set a flag the loop checks after each iteration (then a second signal
        acts at once); returns the handlers to put back."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        previous: dict[int, Any] = {}

        def handler(signum: int, frame: Any) -> None:
            self._signalled = signum
            signal.signal(signum, previous[signum])

        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, handler)
        return previous

    def _generators(self) -> dict[str, Any]:
        return {
            "numpy": self._rng.bit_generator.state,
            "numpy_global": np.random.get_state(legacy=False),
            "python": random.getstate(),
            "torch": torch.get_rng_state(),
        }

    def _gather(self, local: dict[str, Any]) -> list[dict[str, Any]]:
        """``local`` of every rank, in rank order (on every rank)."""
        if self.world_size == 1:
            return [local]
        out: list[Any] = [None] * self.world_size
        torch.distributed.all_gather_object(out, local)
        return out

    def _restore(self, ckpt: dict[str, Any], model: nn.Module, rng: np.random.Generator, iteration: int) -> np.random.Generator:
        """This rank's sampling generators and task state as they were when ``ckpt`` was written;
        with another number of ranks (or a checkpoint of an older version) the generators are
        reseeded from (seed, rank, iteration) instead, and the task starts its state afresh."""
        ranks = ckpt.get("ranks") or []
        if len(ranks) != self.world_size:
            if self.is_main:
                print(f"langnav: warning: checkpoint written by {len(ranks) or 'an unknown number of'} rank(s), resumed on {self.world_size}: "
                      "samplers reseeded, so the continuation is not the run that was interrupted", file=sys.stderr)
            torch.manual_seed(self.cfg.seed + 1000 * self.rank + 7919 * iteration)
            return np.random.default_rng(self.cfg.seed + self.rank + 7919 * iteration)
        mine = ranks[self.rank]
        try:
            self.task.load_state_dict(mine.get("task_state", {}), model)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError, RuntimeError) as err:
            last = self.run_dir / "checkpoints" / "last.pt"
            raise LangnavError(f"{last}: damaged checkpoint: 'ranks'[{self.rank}].task_state does not fit task {self.task.name!r} ({type(err).__name__}: {err})") from None
        saved = mine["generators"]
        rng.bit_generator.state = saved["numpy"]
        np.random.set_state(saved["numpy_global"])
        version, internal, gauss = saved["python"]
        random.setstate((version, tuple(internal), gauss))
        torch.set_rng_state(saved["torch"])
        return rng

    def _next_stage(self, state: TrainState) -> bool:
        """Point ``state.stage`` at the first unfinished stage; False once every stage is done."""
        progress = state.stage_progress
        progress += [[0, 0] for _ in range(len(self.cfg.stages) - len(progress))]
        for i, stage in enumerate(self.cfg.stages):
            iters, steps = progress[i]
            sized_in_steps = stage.loop != "supervised" and stage.env_steps > 0
            if (steps < stage.env_steps) if sized_in_steps else (iters < stage.iterations):
                state.stage = i
                return True
        state.stage = len(self.cfg.stages)
        return False

    def _planned_iterations(self) -> int:
        """Iterations of the whole curriculum (env-step-sized stages: collects needed at full size)."""
        total = 0
        for stage in self.cfg.stages:
            if stage.loop != "supervised" and stage.env_steps > 0:
                per = stage.ppo.rollout_steps * stage.ppo.num_envs * self.world_size
                total += math.ceil(stage.env_steps / max(1, per))
            else:
                total += stage.iterations
        return max(1, total)

    def _optimizer_step(self, model: nn.Module, optim: torch.optim.Optimizer, loss: torch.Tensor, terms: dict[str, float] | None = None) -> None:
        """Backward, (DDP) average, clip and step; a non-finite loss or gradient stops the run
        before the step, or skips it with ``train.nonfinite: skip`` (:meth:`_nonfinite`)."""
        optim.zero_grad(set_to_none=True)
        loss.backward()
        if self.world_size > 1:
            self._average_gradients(model)
        params = [p for p in model.parameters() if p.grad is not None]
        if self.cfg.optim.grad_clip > 0:
            norm = nn.utils.clip_grad_norm_(params, self.cfg.optim.grad_clip)
        else:
            norm = nn.utils.get_total_norm([p.grad for p in params]) if params else torch.zeros(())
        bad_loss, bad_grad = not bool(torch.isfinite(loss.detach()).all()), not bool(torch.isfinite(norm))
        if self._agree(bad_loss or bad_grad):
            self._nonfinite(optim, loss, terms or {}, "loss" if bad_loss else "gradient" if bad_grad else "loss or gradient on another rank")
            return
        optim.step()
        if self._ema is not None:
            self._ema.update_parameters(unwrap(model))

    def _nonfinite(self, optim: torch.optim.Optimizer, loss: torch.Tensor, terms: dict[str, float], what: str) -> None:
        """A non-finite ``what`` at the current iteration: raise naming it and the loss terms
        (``train.nonfinite: stop``), or skip the step with a warning and count it (``skip``)."""
        optim.zero_grad(set_to_none=True)
        it, stage = self._step_at
        values = ", ".join(f"{k}={v:.4g}" for k, v in terms.items() if k.endswith("_loss")) or "no named terms"
        where = f"iteration {it} (stage {stage})"
        if self.cfg.nonfinite == "skip":
            self._skipped += 1
            if self.is_main:
                print(f"langnav: warning: {where}: non-finite {what} (loss {float(loss.detach()):.4g}; {values}): optimiser step skipped", file=sys.stderr)
            return
        raise NonFiniteLossError(
            f"{where}: the {what} is not finite (loss {float(loss.detach()):.4g}; {values}); stopped before the optimiser step, "
            "so checkpoints/last.pt and best.pt keep the last good weights; lower train.optim.lr, set train.optim.grad_clip, "
            "or skip such steps with train.nonfinite=skip"
        )

    def _on_policy_iteration(self, model: nn.Module, optim, stage, state: TrainState, rng: np.random.Generator) -> dict[str, float]:
        """Collect a rollout, compute GAE, run the PPO / A2C epochs (plus the supervised terms in a
        ``mixed`` stage); returns the values to log."""
        from langnav.tasks.base import weighted_sum
        from langnav.training.onpolicy import compute_gae, explained_variance, ppo_terms

        p = stage.ppo
        t0 = time.perf_counter()
        should_stop = self._preemption(state.iteration, p) if (p.preempt and self.world_size > 1) else None
        model.eval()
        with torch.no_grad():
            rollout = self.task.collect(model, p.rollout_steps, rng, envs=p.num_envs, should_stop=should_stop, data=stage.data)
        if should_stop is not None:
            self._store.add(f"collected/{state.iteration}", 1)
        collect_s = time.perf_counter() - t0
        model.train()
        compute_gae(rollout, p.gamma, p.gae_lambda)
        steps = rollout.env_steps
        if self.world_size > 1:
            t = torch.tensor([float(steps)], device=self.device)
            torch.distributed.all_reduce(t)
            steps = int(t.item())
        state.env_steps += steps
        state.stage_progress[state.stage][1] += steps
        epochs, minibatches = (1, 1) if p.algo == "a2c" else (p.epochs, p.minibatches)
        n = rollout.shape[1]
        gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
        sums: dict[str, float] = {}
        updates = 0
        for _ in range(epochs):
            for envs in torch.randperm(n, generator=gen).chunk(max(1, min(minibatches, n))):
                batch = rollout.select(envs)
                log_prob, value, entropy = self.task.evaluate_actions(model, batch)
                terms, diag = ppo_terms(batch, log_prob, value, entropy, p)
                extra: dict[str, float] = {}
                if stage.loop == "mixed":
                    sup, extra = self.task.losses(model, stage, rng)
                    terms = {**terms, **sup}
                loss, term_logs = weighted_sum(terms, stage.loss_weights, task=self.task.name)
                self._optimizer_step(model, optim, loss, term_logs)
                for k, v in {"loss": float(loss.detach()), **term_logs, **diag, **extra}.items():
                    sums[k] = sums.get(k, 0.0) + v
                updates += 1
        logs = {k: v / updates for k, v in sums.items()}
        logs["explained_variance"] = explained_variance(rollout.values.flatten(), rollout.returns.flatten())
        logs["collect_steps_per_s"] = rollout.env_steps / max(collect_s, 1e-9)
        logs["train_steps_per_s"] = steps / max(time.perf_counter() - t0, 1e-9)  # collect + update, every rank's steps
        return {**logs, **rollout.logs}

    def _preemption(self, iteration: int, p) -> Any:
        """DD-PPO's straggler rule for this collect (:func:`~langnav.training.onpolicy.preemption_rule`)."""
        from langnav.training.onpolicy import preemption_rule

        if getattr(self, "_store", None) is None:
            from datetime import timedelta

            addr, port = os.environ.get("MASTER_ADDR", "127.0.0.1"), int(os.environ.get("MASTER_PORT", "29500")) + 1
            self._store = torch.distributed.TCPStore(addr, port, self.world_size, self.rank == 0, timeout=timedelta(seconds=300))
        return preemption_rule(self._store, f"collected/{iteration}", self.world_size, p)

    def _average_gradients(self, model: nn.Module) -> None:
        """All-reduce gradients over ranks (tasks run their own rollouts, so no DDP forward hooks)."""
        params = [p for p in model.parameters() if p.requires_grad]
        flat = torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in params])
        torch.distributed.all_reduce(flat)
        flat /= self.world_size
        offset = 0
        for p in params:
            n = p.numel()
            p.grad = flat[offset : offset + n].view_as(p).clone()
            offset += n

    def _lr(self, it: int, total: int) -> float:
        o = self.cfg.optim
        scale = 1.0
        if o.warmup and it < o.warmup:
            scale = (it + 1) / o.warmup
        elif o.schedule == "cosine":
            scale = 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(it, total) / max(1, total)))  # preempted collects can overrun the plan
        elif o.schedule == "step":
            scale = 0.5 ** (it // max(1, o.step_every))
        return o.lr * scale

    def _evaluate(self, model, state, optim, log_file, writer, it: int, stage: str) -> bool:
        """Evaluate on rank 0 (the weight average when ``optim.ema`` is set); update best.pt;
        returns whether to stop early."""
        if not self.is_main:
            return False
        if self._ema is not None:
            model = place(self._ema.module, self.device)
        model.eval()
        row: dict[str, Any] = {"iteration": it, "stage": stage, **({"env_steps": state.env_steps} if state.env_steps else {})}
        with torch.no_grad():
            for split in self.task.eval_splits():
                for k, v in self.task.evaluate(model, split).items():
                    row[f"{split}/{k}"] = v
        metric = row.get(self.cfg.select_metric)
        if metric is None:
            raise LangnavError(f"select_metric {self.cfg.select_metric!r} is not among the evaluated values {sorted(row)}")
        state.history.append(row)
        _append_csv(self.run_dir / "eval.csv", row)
        self._live_report()
        if writer:
            writer.log(row, it)
        if metric > state.best:
            state.best, state.stale = float(metric), 0
            self._save(self.run_dir / "checkpoints" / "best.pt", model, optim, state)
        else:
            state.stale += 1
        summary = "  ".join(f"{k}={v:.3f}" for k, v in row.items() if isinstance(v, float) and (k.endswith(("/SR", "/SPL")) or k == self.cfg.select_metric))
        print(f"\n[{self.task.name}] iteration {it}: {summary}", file=sys.stderr)
        return bool(self.cfg.patience and state.stale >= self.cfg.patience)

    def _live_report(self, *, final: bool = False) -> None:
        """``report.html`` (``train.report``): at an evaluation at most every :data:`LIVE_REPORT_EVERY_S`
        seconds (a page takes about a second to draw), and at the end; a page that cannot be made
        warns, never stops training."""
        if not self.cfg.report:
            return
        now = time.monotonic()
        if not final and self._live_at is not None and now - self._live_at < LIVE_REPORT_EVERY_S:
            return
        self._live_at = now
        from langnav.report.live import write_live

        try:
            write_live(self.run_dir)
        except Exception as err:  # the live page is a view: the run goes on without it
            print(f"warning: report.html not written ({type(err).__name__}: {err})", file=sys.stderr)

    def _agree(self, flag: bool) -> bool:
        if self.world_size == 1:
            return flag
        t = torch.tensor([1.0 if flag else 0.0], device=self.device)
        torch.distributed.all_reduce(t)
        return bool(t.item() > 0)

    def _save(self, path: Path, model, optim, state, *, ranks: list[dict[str, Any]] | None = None) -> None:
        """A checkpoint (:mod:`langnav.checkpoints`); ``ranks`` (every rank's generators and task
        state) is what exact resume needs beyond the weights."""
        bad = [name for name, p in model.named_parameters() if not bool(torch.isfinite(p).all())]
        if bad:
            raise NonFiniteLossError(
                f"iteration {state.iteration}: the weights are not finite ({bad[0]}{f' and {len(bad) - 1} more' if len(bad) > 1 else ''}); "
                f"{path.name} not written, so the checkpoints keep the last good weights; lower train.optim.lr or set train.optim.grad_clip"
            )
        extra: dict[str, Any] = {}
        if self._ema is not None and unwrap(model) is not self._ema.module:
            # "model" is always the weights to evaluate; the raw ones are kept for --resume.
            extra["train_model"] = model.state_dict()
            extra["ema"] = self._cpu(self._ema.state_dict())
            model = place(self._ema.module, self.device)
        if ranks is not None:
            extra["ranks"] = ranks
        save_checkpoint(
            path,
            {
                **extra,
                "task": self.task.name,
                "model": model.state_dict(),
                "optim": self._cpu(optim.state_dict()),
                "state": state.to_dict(),
                "config": to_dict(self.task.config),
                "extra": {**self.task.checkpoint_extra(), **self._input_extra(), **self._definitions()},
            },
        )

    def _cpu(self, state: dict[str, Any]) -> dict[str, Any]:
        """A state dict of tensors on the device as CPU tensors (checkpoints load anywhere)."""
        return state if self.device.type == "cpu" else move(state, torch.device("cpu"))

    def _definitions(self) -> dict[str, Any]:
        """``{"split_definitions": …}``: what defines each evaluated split's episodes (computed once;
        :meth:`Task.split_definitions`), so a later evaluation can tell that it runs on other ones."""
        if not hasattr(self, "_split_definitions"):
            self._split_definitions = self.task.split_definitions()
        return {"split_definitions": self._split_definitions} if self._split_definitions else {}

    def _check_selection(self) -> None:
        """Refuse a ``train.select_metric`` on a report split (:meth:`Task.report_splits`): the
        checkpoint is chosen on a validation split, never on the split that is reported."""
        split = self.cfg.select_metric.split("/")[0]
        if split in self.task.report_splits():
            raise LangnavError(
                f"train.select_metric {self.cfg.select_metric!r} chooses the checkpoint on {split!r}, the split task {self.task.name!r} reports; "
                f"choose on a validation split ({', '.join(self.task.eval_splits())})"
            )

    def _input_extra(self) -> dict[str, Any]:
        """``{"input_files": …}``: the files the run read, by SHA-256 (checked on --resume and eval)."""
        inputs = self.task.input_digests()
        return {INPUT_FILES: inputs} if inputs else {}

    def _final(self, model) -> dict[str, dict[str, float]]:
        """Evaluate every split (the evaluation splits, then the report splits) with best.pt; write metrics/<split>.json, results files and the
        per-episode results the task kept, metrics/<split>.episodes.json (one split per file,
        :mod:`langnav.tasks.kit.episode_results`; none for a task that keeps none)."""
        if not self.is_main:
            return {}
        best = self.run_dir / "checkpoints" / "best.pt"
        if best.exists():
            model.load_state_dict(load_checkpoint(best, self.task.name)["model"])
        model.eval()
        out = {}
        folder = self.run_dir / "metrics"
        with torch.no_grad():
            for split in [*self.task.eval_splits(), *self.task.report_splits()]:
                metrics, episodes = self.task.evaluate_with_episodes(split, lambda s: self.task.evaluate(model, s, folder / f"{s}_results.json"))
                write_json(folder / f"{split}.json", metrics, indent=2)
                if episodes is not None:
                    write_episodes(folder / f"{split}.episodes.json", self.task.name, {split: episodes})
                out[split] = metrics
        return out


def _write_csv(path: Path, header: list[str], rows: list[dict[str, Any]]) -> None:
    with atomic_open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header)
        w.writeheader()
        w.writerows(rows)


def _truncate_csv(path: Path, iteration: int) -> None:
    """Drop the rows of a log past ``iteration`` (a resumed run writes them again)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        header, rows = list(reader.fieldnames or []), list(reader)
    keep = [r for r in rows if r.get("iteration", "").isdigit() and int(r["iteration"]) <= iteration]
    if len(keep) != len(rows):
        _write_csv(path, header, keep)


def _append_csv(path: Path, row: dict[str, Any]) -> None:
    new = not path.exists()
    if not new:
        with open(path) as f:
            header = f.readline().strip().split(",")
        if set(row) - set(header):
            # New columns (e.g. a later stage logs more): rewrite with the wider header.
            with open(path) as f:
                rows = list(csv.DictReader(f))
            header = header + [k for k in row if k not in header]
            _write_csv(path, header, rows)
    else:
        header = list(row)
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header)
        if new:
            w.writeheader()
        w.writerow(row)


class _TensorBoard:
    def __init__(self, run_dir: Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            self.writer = None
            return
        self.writer = SummaryWriter(str(run_dir / "tb"))

    def log(self, row: dict[str, Any], step: int) -> None:
        if self.writer is None:
            return
        for k, v in row.items():
            if isinstance(v, (int, float)) and k != "iteration":
                self.writer.add_scalar(k, v, step)


def plot_curves(run_dir: Path, metric: str) -> Path | None:
    """``curves.png`` in the run folder: the selection metric of every evaluation (and the training
    loss) against iterations, or env steps where the run counted them."""
    eval_csv, log_csv = run_dir / "eval.csv", run_dir / "log.csv"
    if not eval_csv.exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def read(path: Path) -> list[dict[str, str]]:
        with open(path) as f:
            return list(csv.DictReader(f))

    evals = read(eval_csv)
    logs = read(log_csv) if log_csv.exists() else []
    x_key = "env_steps" if evals and evals[0].get("env_steps") else "iteration"
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for split_metric in [k for k in evals[0] if k.endswith("/" + metric.split("/")[-1])] if evals else []:
        pts = [(float(r[x_key]), float(r[split_metric])) for r in evals if r.get(split_metric) not in (None, "")]
        axes[0].plot(*zip(*pts), marker="o", label=split_metric)
    axes[0].set_xlabel(x_key)
    axes[0].set_title(f"evaluation ({metric.split('/')[-1]})")
    axes[0].legend(fontsize=8)
    # On-policy runs: the success rate of the training episodes; otherwise the training loss.
    y_key = "train/SR" if logs and "train/SR" in logs[0] else "loss"
    pts = [(float(r[x_key]), float(r[y_key])) for r in logs if r.get(y_key) not in (None, "", "nan") and r.get(x_key) not in (None, "")]
    if pts:
        axes[1].plot(*zip(*pts))
    axes[1].set_xlabel(x_key)
    axes[1].set_title("training episodes (SR)" if y_key == "train/SR" else "training loss")
    fig.tight_layout()
    out = run_dir / "curves.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
