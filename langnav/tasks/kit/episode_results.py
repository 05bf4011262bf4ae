"""Per-episode results of an evaluation: the file format, its reader and writer, and pairing by id.

Statistics over seeds *and* episodes (:mod:`langnav.stats`) need each episode's result, not only
a split's means, and a comparison of two rows needs to know which episodes are the same. So every
task's :meth:`~langnav.tasks.base.Task.evaluate` keeps, beside its summary metrics, one value per
episode of each per-episode metric, under the episode's **stable id**: the id the episode already
has in its task's data (an R2R ``instr_id``, a RoomNav / ObjectNav ``episode_id``, a scene id), or
one made from what defines it (house, viewpoint, view, ...) — never a position in a list, so a
run of another seed or another model variant on the same config gives the same episode the same id
and two runs pair by id (:func:`paired`). What each task keeps is in its ``evaluate`` docstring.

**File** (``RUN/metrics/<split>.episodes.json`` of a training run, one split per file beside
``metrics/<split>.json``; ``langnav eval TASK --episodes FILE``, every evaluated split in one
file)::

    {"format": "langnav-episodes", "version": 1, "task": "r2r",
     "splits": {"val_seen": {"ids": ["12_0", "12_1", ...],
                             "metrics": {"SR": [1.0, 0.0, ...], "SPL": [0.8, 0.0, ...], ...}}}}

Per split, ``ids`` are distinct non-empty strings and every metric holds one number per id, in the
order of ``ids``; ``definition`` (optional) is the digest of what defines the episodes
(:func:`definition_digest`: the same ids over other episodes — another generator, other settings —
give another digest, and the reproduce scripts refuse to pair them). **Columns and summaries**: a column named like a summary metric (``SR``,
``SPL``, ``accuracy``, ...) is the per-episode value whose mean *is* that summary figure; a
summary figure that is not a mean over episodes (corpus BLEU, a ratio of sums, a mean over a subset,
a count) is not a column of that name: a task keeps instead what recomputes it (per route: the
summed word loss and the word count; the episode's difficulty or true class, as a numeric code).

**Non-finite values**: JSON has no NaN or infinity, so a value that is not a finite number (an
undefined ratio, the infinite distance to an unreachable goal) is written as ``null`` — as the
metrics files do — and read back as NaN. A file that holds ``NaN`` or ``Infinity`` (Python's JSON
accepts them) is refused, like every other fault: the reader raises a
:class:`~langnav.errors.DataError` naming the file, the record (split, metric, index) and what is
wrong. Files are written atomically (:mod:`langnav.io`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from langnav.errors import DataError, LangnavError
from langnav.io import read_json, write_json

FORMAT = "langnav-episodes"
"""The ``format`` of a per-episode results file."""
VERSION = 1
"""The ``version`` this langnav writes and reads."""
HEADER_KEYS = ("format", "version", "task", "splits")
SPLIT_KEYS = ("ids", "metrics")
OPTIONAL_SPLIT_KEYS = ("definition",)
"""``definition``: the digest of what defines the split's episodes (:func:`definition_digest`), so
that two runs whose episodes share ids but not their definition (built by other code or settings)
are never paired."""


@dataclass(frozen=True, eq=False)
class EpisodeResults:
    """The per-episode results of one split: episode ids and, per metric, one value per id (float64,
    same order; NaN where the value is not a finite number). Build with :meth:`of` (it checks them)."""

    ids: tuple[str, ...]
    metrics: Mapping[str, np.ndarray]
    definition: str | None = None
    """The digest of what defines the episodes (None: the ids alone define them)."""

    @classmethod
    def of(cls, ids: Sequence[str], metrics: Mapping[str, ArrayLike], *, record: str = "", definition: str | None = None) -> EpisodeResults:
        """Checked results: distinct non-empty string ids and one number per id in every metric;
        a fault is a :class:`DataError` naming ``record`` (e.g. the task and split), the metric and
        the index. Infinite values become NaN (they are written as null either way)."""
        ids = tuple(ids)
        _check_ids(ids, file=None, record=record)
        columns: dict[str, np.ndarray] = {}
        for name, values in metrics.items():
            where = _join(record, f"metric {name!r}")
            if not isinstance(name, str) or not name:
                raise DataError("a metric name must be a non-empty string", record=_join(record, f"metric {name!r}"))
            raw = np.asarray(values)
            if raw.dtype.kind not in "biuf":
                raise DataError(f"values must be numbers, not {raw.dtype} ({raw.ravel()[:1].tolist()!r:.60})", record=where)
            col = np.array(raw, dtype=np.float64).ravel()
            if len(col) != len(ids):
                raise DataError(f"{len(col)} values for {len(ids)} episode ids", record=where)
            col[~np.isfinite(col)] = np.nan
            col.setflags(write=False)
            columns[name] = col
        if definition is not None and (not isinstance(definition, str) or not definition):
            raise DataError(f"'definition' must be a digest string, not {definition!r:.60}", record=record)
        return cls(ids, columns, definition)

    def __len__(self) -> int:
        return len(self.ids)

    def column(self, metric: str) -> np.ndarray:
        """The values of ``metric`` (an error lists the metrics there are)."""
        if metric not in self.metrics:
            raise LangnavError(f"no per-episode metric {metric!r}; these results hold: {', '.join(self.metrics) or 'none'}")
        return self.metrics[metric]

    def to_json(self) -> dict[str, Any]:
        """The split's record of the file format (non-finite values as None)."""
        body = {"ids": list(self.ids), "metrics": {k: [None if math.isnan(x) else x for x in v.tolist()] for k, v in self.metrics.items()}}
        return body if self.definition is None else {**body, "definition": self.definition}


@dataclass(frozen=True, eq=False)
class EpisodesFile:
    """A per-episode results file as read: its task and its splits' results."""

    path: Path
    task: str
    splits: Mapping[str, EpisodeResults]

    def split(self, name: str) -> EpisodeResults:
        """The results of split ``name`` (an error lists the splits the file holds)."""
        if name not in self.splits:
            raise LangnavError(f"{self.path}: no split {name!r}; the file holds: {', '.join(self.splits)}")
        return self.splits[name]


@dataclass(frozen=True, eq=False)
class Paired:
    """A metric of two results on the episodes they share, in the same order (:func:`paired`)."""

    ids: tuple[str, ...]
    a: np.ndarray
    b: np.ndarray
    only_a: int
    """Episodes of the first results that the second lacks (left out)."""
    only_b: int
    """Episodes of the second results that the first lacks (left out)."""


def write_episodes(path: str | PathLike[str], task: str, splits: Mapping[str, EpisodeResults]) -> Path:
    """Write the per-episode results of ``splits`` of a ``task`` evaluation (strict JSON, atomically)."""
    if not isinstance(task, str) or not task:
        raise LangnavError(f"{path}: per-episode results need the task's name, not {task!r}")
    if not splits:
        raise LangnavError(f"{path}: no split's per-episode results to write")
    body = {"format": FORMAT, "version": VERSION, "task": task, "splits": {name: results.to_json() for name, results in splits.items()}}
    return write_json(path, body)


def read_episodes(path: str | PathLike[str], *, task: str | None = None) -> EpisodesFile:
    """Read and check a per-episode results file (``task``: it must be that task's); every fault is
    a :class:`DataError` naming the file, the record and the fault."""
    file = str(path)
    data = read_json(path, f"per-episode results ({FORMAT!r} object)", expect=dict)
    fmt = data.get("format")
    if fmt != FORMAT:
        raise DataError(f"not a per-episode results file: 'format' is {fmt!r}, expected {FORMAT!r}", file=file)
    version = data.get("version")
    if version != VERSION or isinstance(version, bool):
        raise DataError(f"'version' is {version!r}; this langnav reads version {VERSION} (rewrite the file with it)", file=file)
    unknown = [k for k in data if k not in HEADER_KEYS]
    if unknown:
        raise DataError(f"unknown key {unknown[0]!r}; a per-episode results file holds {', '.join(HEADER_KEYS)}", file=file)
    name = data.get("task")
    if not isinstance(name, str) or not name:
        raise DataError(f"'task' must name the task (a non-empty string), not {name!r}", file=file)
    if task is not None and name != task:
        raise DataError(f"per-episode results of task {name!r}, not {task!r}", file=file)
    splits = data.get("splits")
    if not isinstance(splits, dict) or not splits:
        raise DataError("'splits' must be a non-empty object of split name -> {\"ids\", \"metrics\"}", file=file)
    out = {split: _read_split(body, file, f"split {split!r}") for split, body in splits.items()}
    return EpisodesFile(Path(path), name, out)


def paired(a: EpisodeResults, b: EpisodeResults, metric: str, *, names: tuple[str, str] = ("A", "B")) -> Paired:
    """The values of ``metric`` in ``a`` and in ``b`` on the episode ids both hold, in ``a``'s order
    (for a paired comparison of two rows evaluated on the same episodes); episodes only one holds
    are left out and counted. Results that share no id, or lack the metric, are an error naming
    them (``names``)."""
    for results, label in zip((a, b), names):
        if metric not in results.metrics:
            raise LangnavError(f"{label}: no per-episode metric {metric!r}; it holds: {', '.join(results.metrics) or 'none'}")
    index_b = {i: k for k, i in enumerate(b.ids)}
    rows_a = [k for k, i in enumerate(a.ids) if i in index_b]
    if not rows_a:
        first = lambda r: f"first id {r.ids[0]!r}" if len(r) else "no episode"  # noqa: E731
        raise LangnavError(
            f"{names[0]} and {names[1]} share no episode id ({len(a)} episodes, {first(a)}; {len(b)} episodes, {first(b)}): "
            "they were not evaluated on the same episodes, so they cannot be paired"
        )
    ids = tuple(a.ids[k] for k in rows_a)
    rows_b = [index_b[i] for i in ids]
    return Paired(ids, a.metrics[metric][rows_a], b.metrics[metric][rows_b], only_a=len(a) - len(ids), only_b=len(b) - len(ids))


# ----- checks ----------------------------------------------------------------------------------------
def _join(*parts: str) -> str:
    return ", ".join(p for p in parts if p)


def _check_ids(ids: Sequence[Any], *, file: str | None, record: str) -> None:
    seen: dict[str, int] = {}
    for k, i in enumerate(ids):
        if not isinstance(i, str) or not i:
            raise DataError(f"an episode id must be a non-empty string, not {i!r:.60}", file=file, record=_join(record, f"ids[{k}]"))
        if i in seen:
            raise DataError(f"duplicate episode id {i!r} (also ids[{seen[i]}])", file=file, record=_join(record, f"ids[{k}]"))
        seen[i] = k


def _read_split(body: Any, file: str, record: str) -> EpisodeResults:
    if not isinstance(body, dict):
        raise DataError('expected an object {"ids": [...], "metrics": {...}}', file=file, record=record)
    missing = [k for k in SPLIT_KEYS if k not in body]
    if missing:
        raise DataError(f"missing {missing[0]!r} (a split holds {', '.join(SPLIT_KEYS)})", file=file, record=record)
    unknown = [k for k in body if k not in SPLIT_KEYS and k not in OPTIONAL_SPLIT_KEYS]
    if unknown:
        raise DataError(f"unknown key {unknown[0]!r} (a split holds {', '.join(SPLIT_KEYS)})", file=file, record=record)
    ids, metrics = body["ids"], body["metrics"]
    if not isinstance(ids, list):
        raise DataError("'ids' must be a list of episode ids (strings)", file=file, record=record)
    _check_ids(ids, file=file, record=record)
    if not isinstance(metrics, dict):
        raise DataError("'metrics' must be an object of metric name -> one value per episode id", file=file, record=record)
    columns = {}
    for name, values in metrics.items():
        where = f"{record}, metric {name!r}"
        if not name:
            raise DataError("a metric name must be a non-empty string", file=file, record=where)
        if not isinstance(values, list):
            raise DataError("expected a list of one number (or null) per episode id", file=file, record=where)
        if len(values) != len(ids):
            raise DataError(f"{len(values)} values for {len(ids)} episode ids", file=file, record=where)
        columns[name] = [_number(v, file, f"{where}[{k}]") for k, v in enumerate(values)]
    return EpisodeResults.of(ids, columns, record=record, definition=body.get("definition"))


def definition_digest(split: Any) -> str:
    """The SHA-256 (first 20 hex digits) of what defines a split's episodes, in their order: the
    ``episodes`` of an episode set, else the split itself — dataclasses field by field, arrays by
    dtype, shape and bytes, containers item by item, numbers and strings by value."""
    import dataclasses
    import hashlib

    h = hashlib.sha256()

    def feed(x: Any) -> None:
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            h.update(f"<{type(x).__name__}>".encode())
            for f in dataclasses.fields(x):
                h.update(f.name.encode())
                feed(getattr(x, f.name))
        elif isinstance(x, np.ndarray):
            h.update(f"{x.dtype.str}{x.shape}".encode())
            h.update(np.ascontiguousarray(x).tobytes() if x.dtype != object else repr(x.tolist()).encode())
        elif isinstance(x, Mapping):
            h.update(b"{")
            for k in sorted(x, key=str):
                h.update(str(k).encode())
                feed(x[k])
            h.update(b"}")
        elif isinstance(x, (list, tuple)):
            h.update(f"[{len(x)}".encode())
            for v in x:
                feed(v)
        elif x is None or isinstance(x, (str, int, float, bool, np.generic)):
            h.update(repr(x).encode())
        else:
            raise LangnavError(f"cannot digest a {type(x).__name__} of a split's definition")
        h.update(b";")

    feed(getattr(split, "episodes", split))
    return h.hexdigest()[:20]


def _number(value: Any, file: str, record: str) -> float:
    """A value of a metric column: a finite number, or null (NaN)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataError(f"{value!r:.60} is not a number (a value is a number, or null where it is not a finite number)", file=file, record=record)
    try:
        x = float(value)
    except OverflowError:
        raise DataError("the number is too large", file=file, record=record) from None
    if not math.isfinite(x):
        raise DataError(f"{value!r} is not a finite number (strict JSON has none: a value that is not finite is null)", file=file, record=record)
    return x
