"""The ``--failures``, ``--failures-from`` and ``--failures-set`` options of ``langnav eval objectnav``
and the split evaluations that add each split to the report."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
from langnav.tasks.objectnav.failures.report import FailureReport, summary_line
from langnav.tasks.objectnav.failures.results import read_results
from langnav.tasks.objectnav.failures.rules import FailureConfig

if TYPE_CHECKING:
    from langnav.tasks.objectnav.search.task import ObjectNavTask


def add_failure_options(parser: Any) -> None:
    """``--failures DIR``, ``--failures-from RESULTS``, ``--failures-set KEY=VALUE``."""
    parser.add_argument("--failures", type=Path, metavar="DIR", help="classify every failed episode into a failure mode and write DIR/failures.md, DIR/failures.json and one map per mode (DIR/<mode>.png)")
    parser.add_argument("--failures-from", type=Path, metavar="RESULTS", help="with --failures: classify the trajectories of a results file written by --results instead of running an agent (one --split; the houses and detector of --checkpoint, else of the default config)")
    parser.add_argument("--failures-set", action="append", default=[], metavar="KEY=VALUE", help="a threshold of the failure rules or the bootstrap, e.g. loop_visits=4 (keys: " + ", ".join(f.name for f in dataclasses.fields(FailureConfig)) + ")")


def failure_config(args: Any) -> FailureConfig:
    """The :class:`FailureConfig` of ``--failures-set``; an error naming a bad key or value."""
    from langnav.config import apply_overrides, parse_set, validate

    items = list(getattr(args, "failures_set", None) or [])
    if items and not getattr(args, "failures", None):
        raise LangnavError("--failures-set sets the failure analysis: give --failures DIR too")
    for item in items:
        if "=" not in item or not item.partition("=")[0].strip():
            raise LangnavError(f"--failures-set expects KEY=VALUE, got {item!r} (keys: {', '.join(f.name for f in dataclasses.fields(FailureConfig))})")
    return validate(apply_overrides(FailureConfig(), parse_set(items, "--failures-set"), source="--failures-set"), source="--failures-set")


def eval_output_settings(args: Any) -> FailureConfig | None:
    """Check an evaluation's ``--results`` (one ``--split``, a writable file) and ``--failures``
    folder before anything runs; the failure settings when a report is asked for, else None."""
    from langnav.io import check_writable

    if args.results:
        if args.split is None or len(args.split) != 1:
            raise LangnavError("--results takes one --split")
        check_writable(args.results)
    if not (getattr(args, "failures", None) or getattr(args, "failures_set", None)):
        return None
    settings = failure_config(args)  # bad settings fail before the evaluation
    check_writable(args.failures, folder=True)
    return settings


def failures_from_setup(cls: type[ObjectNavTask], args: Any) -> tuple[ObjectNavTask, Callable[[str], dict[str, float]]]:
    """``--failures-from RESULTS``: the task of ``--checkpoint`` (or the default config) and a
    split evaluation that scores and classifies the file's trajectories."""
    from langnav.io import check_writable
    from langnav.tasks.objectnav.search.metrics import objectnav_metrics

    if not args.failures:
        raise LangnavError("--failures-from RESULTS classifies a results file: give --failures DIR for the report")
    if args.agent:
        raise LangnavError("--failures-from classifies a results file, no agent runs: drop --agent (give --checkpoint CKPT for a checkpoint's houses and detector)")
    if args.results:
        raise LangnavError("--failures-from reads trajectories, no agent runs to write --results: drop --results")
    if getattr(args, "episodes", None):
        raise LangnavError("--failures-from scores a results file outside the task's evaluation, which keeps no per-episode results: drop --episodes")
    if args.split is None or len(args.split) != 1:
        raise LangnavError("--failures-from takes one --split (the split the results file holds)")
    if not Path(args.failures_from).is_file():
        raise LangnavError(f"{args.failures_from}: no such results file")
    config = failure_config(args)
    check_writable(args.failures, folder=True)
    if args.checkpoint:
        task, _ = cls.from_checkpoint(args.checkpoint)
        source = f"results file {args.failures_from} (houses and detector of checkpoint {args.checkpoint})"
    else:
        task = cls()
        task.setup(None)
        source = f"results file {args.failures_from} (houses and detector of the default config)"
    report = FailureReport(FailureAnalysis(task, config), args.failures, args.split, source)
    check_report_paths(report, args)

    def evaluate(split: str) -> dict[str, float]:
        trajectories, stopped = read_results(task, split, args.failures_from)
        metrics = objectnav_metrics(task.data, task.splits[split], trajectories, stopped)
        print(summary_line(report.add(split, trajectories, stopped)))
        print(f"wrote the failure report to {report.folder / 'failures.md'}")
        return metrics

    return task, evaluate


def check_report_paths(report: FailureReport, args: Any) -> None:
    """No other output (``--metrics``, ``--results``) and no input of the command is a file of
    the ``--failures`` report."""
    from langnav.io import check_distinct

    inputs = {flag: getattr(args, dest, None) for dest, flag in (("checkpoint", "--checkpoint"), ("failures_from", "--failures-from"), ("verifier", "--verifier"))}
    outputs = {"--metrics": getattr(args, "metrics", None), "--results": getattr(args, "results", None), "--failures": [report.folder / n for n in report.files()]}
    check_distinct(inputs, outputs)


def with_failures(task: ObjectNavTask, args: Any, run: Callable[[str], tuple[Any, np.ndarray]], source: str, config: FailureConfig) -> Callable[[str], dict[str, float]]:
    """A split evaluation that runs the agent (``run(split) -> (env, stopped)``), scores it (and
    writes ``--results``) and adds the split to the ``--failures`` report."""
    splits = args.split or [*task.eval_splits(), *task.report_splits()]  # as langnav eval's default
    report = FailureReport(FailureAnalysis(task, config), args.failures, splits, source)
    check_report_paths(report, args)

    def evaluate(split: str) -> dict[str, float]:
        env, stopped = run(split)
        metrics = task.score(split, env, stopped, args.results)
        print(summary_line(report.add(split, env.trajectory_indices(), stopped)))
        print(f"wrote the failure report to {report.folder / 'failures.md'}")
        return metrics

    return evaluate
