"""A run folder as the report reads it: what any task's ``langnav train`` writes.

``RUN/config.yaml`` (the resolved config), ``RUN/command.txt``, ``RUN/meta.json`` (task, seed,
versions), ``RUN/log.csv`` (one row per logged iteration: losses, rates, reward terms),
``RUN/eval.csv`` (one row per evaluation: ``<split>/<metric>`` columns), and in ``RUN/metrics/``
each evaluated split's summary ``<split>.json``, its per-episode results ``<split>.episodes.json``
(:mod:`langnav.tasks.kit.episode_results`) and, for the navigation tasks, its trajectories
``<split>_results.json`` (R2R's submission format: ``instr_id`` and ``trajectory`` of
``[viewpoint, heading, elevation]``). Every fault is a :class:`~langnav.errors.DataError` naming
the file (and the line of a CSV).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from langnav.errors import DataError
from langnav.tasks.kit.episode_results import EpisodeResults, read_episodes

SUMMARY_SUFFIX = ".json"
EPISODES_SUFFIX = ".episodes.json"
RESULTS_SUFFIX = "_results.json"


@dataclass
class Run:
    """Everything the report shows of one run folder."""

    path: Path
    task: str
    seed: int | None
    config: dict[str, Any]
    config_text: str
    command: str
    meta: dict[str, Any]
    metrics: dict[str, dict[str, float]]
    """Split → its summary metrics (numbers only)."""
    episodes: dict[str, EpisodeResults] = field(default_factory=dict)
    """Split → its per-episode results (where the task keeps them)."""
    trajectories: dict[str, dict[str, list[str]]] = field(default_factory=dict)
    """Split → episode id → the viewpoints it visited, in order (navigation tasks)."""
    log: list[dict[str, Any]] = field(default_factory=list)
    evals: list[dict[str, Any]] = field(default_factory=list)
    final: bool = True
    """Whether ``metrics`` are the final ones (False: a run still training, its latest evaluation)."""

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def splits(self) -> list[str]:
        """The evaluated splits, in the order a reader expects (validation first, test last)."""
        order = {"train": 0, "val_seen": 1, "val": 2, "val_unseen": 3, "test": 5}
        return sorted(self.metrics, key=lambda s: (order.get(s, 4), s))


def read_run(path: str | Path, *, tasks: list[str] | None = None, live: bool = False) -> Run:
    """Read a run folder; ``tasks`` (the registered task names) refuses a run of an unknown task.
    ``live``: a run still training, whose metrics are its latest evaluation (``eval.csv``) until
    the final ones are written."""
    path = Path(path)
    if not path.is_dir():
        raise DataError("not a run folder (a folder that langnav train wrote)", file=path)
    meta = _json(path / "meta.json", "the run's meta.json")
    task = meta.get("task")
    if not isinstance(task, str) or not task:
        raise DataError("has no task name ('task')", file=path / "meta.json")
    if tasks is not None and task not in tasks:
        raise DataError(f"unknown task {task!r} (tasks: {', '.join(sorted(tasks))})", file=path / "meta.json")
    config_path = path / "config.yaml"
    config_text = _text(config_path, "the run's resolved config")
    try:
        config = yaml.safe_load(config_text) or {}
    except yaml.YAMLError as err:
        raise DataError(f"not valid YAML ({str(err).splitlines()[0]})", file=config_path) from None
    if not isinstance(config, dict):
        raise DataError("is not a mapping of settings", file=config_path)
    command = (path / "command.txt").read_text(encoding="utf-8", errors="replace").strip() if (path / "command.txt").is_file() else ""
    evals = _csv(path / "eval.csv")
    final = _summaries(path, live=live)
    run = Run(path, task, meta.get("seed") if isinstance(meta.get("seed"), int) else None, config, config_text, command, meta, final or _latest(evals))
    run.final = bool(final)
    for split in run.metrics:
        ep = path / "metrics" / f"{split}{EPISODES_SUFFIX}"
        if ep.is_file():
            file = read_episodes(ep)
            if split in file.splits:
                run.episodes[split] = file.split(split)
        res = path / "metrics" / f"{split}{RESULTS_SUFFIX}"
        if res.is_file():
            run.trajectories[split] = _trajectories(res)
    run.log = _csv(path / "log.csv")
    run.evals = evals
    return run


def _latest(evals: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Each split's metrics at the latest evaluation (``<split>/<metric>`` columns of eval.csv)."""
    out: dict[str, dict[str, float]] = {}
    for key, value in (evals[-1] if evals else {}).items():
        split, _, metric = key.rpartition("/")
        if split and isinstance(value, float) and math.isfinite(value):
            out.setdefault(split, {})[metric] = value
    return out


def _text(path: Path, what: str) -> str:
    if not path.is_file():
        raise DataError(f"missing: {what} is not there, so this is no run folder (or an unfinished one)", file=path)
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"cannot read {what} ({err})", file=path) from None


def _json(path: Path, what: str) -> Any:
    text = _text(path, what)
    try:
        body = json.loads(text)
    except json.JSONDecodeError as err:
        raise DataError(f"not valid JSON ({err.msg}, line {err.lineno})", file=path) from None
    if not isinstance(body, dict):
        raise DataError("is not a JSON object", file=path)
    return body


def _summaries(path: Path, *, live: bool = False) -> dict[str, dict[str, float]]:
    """Each split's final metrics; a run still training (``live``) may have none yet ({})."""
    folder = path / "metrics"
    files = sorted(p for p in folder.glob(f"*{SUMMARY_SUFFIX}") if not p.name.endswith((EPISODES_SUFFIX, RESULTS_SUFFIX))) if folder.is_dir() else []
    if not files and live:
        return {}
    if not files:
        raise DataError("holds no metrics (metrics/<split>.json): the run has not been evaluated", file=folder)
    out = {}
    for p in files:
        body = _json(p, f"split {p.stem}'s metrics")
        numbers = {k: float(v) for k, v in body.items() if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))}
        if numbers:  # (a file of another shape, such as a table's pick of checkpoints, is no split)
            out[p.stem] = numbers
    if not out and not live:
        raise DataError("holds no split's metrics (metrics/<split>.json with numbers)", file=folder)
    return out


def _trajectories(path: Path) -> dict[str, list[str]]:
    try:
        body = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DataError(f"cannot read the trajectories ({err})", file=path) from None
    if not isinstance(body, list) or not body or not (isinstance(body[0], dict) and "trajectory" in body[0]):
        return {}  # not a navigation task's results (a listener's picks, a speaker's instructions, ...): no maps
    out = {}
    for i, item in enumerate(body):
        try:
            out[str(item["instr_id"])] = [str(step[0]) for step in item["trajectory"]]
        except (KeyError, TypeError, IndexError):
            raise DataError("is not an instr_id / trajectory record", file=path, record=f"item {i}") from None
    return out


def _csv(path: Path) -> list[dict[str, Any]]:
    """The rows of a log CSV, numbers as floats (empty when the file is absent)."""
    if not path.is_file():
        return []
    rows: list[dict[str, Any]] = []
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.reader(handle)
            header = next(reader, None)
            if not header:
                raise DataError("is empty: no header row", file=path)
            for row in reader:
                if not row:
                    continue
                if len(row) != len(header):
                    raise DataError(f"has {len(row)} fields, the header {len(header)} (a damaged or truncated log)", file=path, record=f"line {reader.line_num}")
                rows.append({k: _number(v) for k, v in zip(header, row)})
    except (csv.Error, UnicodeDecodeError) as err:
        raise DataError(f"is not a readable CSV log ({err})", file=path) from None
    return rows


def _number(value: str) -> Any:
    try:
        return float(value)
    except ValueError:
        return value
