"""``langnav eval objectnav``: a checkpoint's greedy policy or a baseline agent, with the failure-mode
report (:mod:`~langnav.tasks.objectnav.failures`) and the verifier-gated STOP
(:mod:`~langnav.tasks.objectnav.verifier.gate`). It sits above the search task, the failure analysis and
the verifier, which never import it (:attr:`~langnav.tasks.base.Task.eval_commands`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from langnav.config import Seed, flag_type
from langnav.env import BatchNavEnv
from langnav.errors import LangnavError
from langnav.tasks.hooks import add_episodes_option
from langnav.tasks.objectnav.failures.cli import add_failure_options, eval_output_settings, failures_from_setup, with_failures
from langnav.tasks.objectnav.search.task import BASELINES, ObjectNavTask
from langnav.tasks.objectnav.verifier.gate import add_gate_options, gated_eval_setup


def add_eval_options(parser: Any) -> None:
    """A checkpoint or a baseline agent, splits, results and metrics files, the failure report,
    the verifier-gated STOP."""
    parser.add_argument("--checkpoint", type=Path, help="checkpoint of an objectnav run (RUN/checkpoints/best.pt)")
    parser.add_argument("--agent", choices=tuple(BASELINES), help="a baseline instead of a checkpoint: " + "; ".join(f"{k}: {v}" for k, v in BASELINES.items()))
    parser.add_argument("--split", action="append", help="split to evaluate (repeatable; default val_seen and val_unseen)")
    parser.add_argument("--results", type=Path, help="write the trajectories (R2R results format) here (one split)")
    parser.add_argument("--metrics", type=Path, help="write the metrics JSON here")
    add_episodes_option(parser)
    parser.add_argument("--seed", type=flag_type(Seed), default=None, help="seed of the random agent (default 0; with --agent only)")
    add_failure_options(parser)
    add_gate_options(parser)


def eval_setup(cls: type[ObjectNavTask], args: Any) -> tuple[ObjectNavTask, Callable[[str], dict[str, float]]]:
    """A checkpoint's greedy policy or a baseline agent (``--agent``), with ``--results``;
    ``--failures DIR`` adds the failure-mode report, ``--failures-from RESULTS`` classifies a
    results file instead of running an agent (:mod:`~langnav.tasks.objectnav.failures`);
    ``--verifier VER_CKPT`` gates the checkpoint's STOPs and reports both runs
    (:mod:`~langnav.tasks.objectnav.verifier.gate`)."""
    if args.seed is not None and not args.agent:  # a checkpoint's greedy policy and --failures-from draw nothing
        raise LangnavError("--seed seeds a baseline --agent's walk: give --agent random|random_near, or drop --seed")
    seed = 0 if args.seed is None else args.seed
    if getattr(args, "verifier", None):
        return gated_eval_setup(cls, args)
    if getattr(args, "gate_action", None) or getattr(args, "gate_patience", None) is not None or getattr(args, "gate_threshold", None) is not None:
        raise LangnavError("--gate-action, --gate-patience and --gate-threshold set the verifier-gated STOP: give --verifier VER_CKPT too")
    if getattr(args, "failures_from", None):
        return failures_from_setup(cls, args)
    if bool(args.checkpoint) == bool(args.agent):
        raise LangnavError(f"give exactly one of --checkpoint CKPT and --agent {'|'.join(BASELINES)}")
    settings = eval_output_settings(args)
    if args.checkpoint:
        task, model = cls.from_checkpoint(args.checkpoint)
        if settings is None:
            return task, lambda split: task.evaluate(model, split, args.results)

        def run(split: str) -> tuple[BatchNavEnv, np.ndarray]:  # task.evaluate's rollout (the model is in eval mode)
            return task.rollout_split(split, task.greedy(model, len(task.splits[split])))

        source = f"checkpoint {args.checkpoint} (greedy)"
    else:
        task = cls()
        task.setup(None)
        rng = np.random.default_rng(seed)

        def run(split: str) -> tuple[BatchNavEnv, np.ndarray]:
            return task.baseline(split, args.agent, rng)

        if settings is None:
            return task, lambda split: task.score(split, *run(split), args.results)
        source = f"baseline agent {args.agent} (seed {seed})"
    return task, with_failures(task, args, run, source, settings)
