"""The find evaluation spread over processes: :func:`fork_map` runs ``fn(item)`` for each item in
forked worker processes that inherit ``fn`` and what it holds — the loaded components of every
seed, the houses — so that no model is pickled; only the items (agent configs, seed numbers) and
the results (per-episode arrays) cross. Each worker runs one torch thread: the agent steps one request at a
time, so two workers on two cores do twice the work of one process with two threads.

Every evaluation call seeds itself (the listener's and the sessions' generators are derived from
the house and the request), so the results are the same for any number of workers.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from typing import Any

_WORK: Callable[[Any], Any] | None = None
"""The function of the running :func:`fork_map`, inherited by its workers."""


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _call(item: Any) -> Any:
    assert _WORK is not None, "fork_map's workers inherit its function"
    return _WORK(item)


def fork_map(fn: Callable[[Any], Any], items: Sequence[Any], jobs: int) -> list[Any]:
    """``[fn(item) for item in items]``, in that order; with ``jobs`` > 1, in that many forked
    processes (module docstring). ``fn`` is not pickled (a closure will do); items and results are."""
    global _WORK
    if jobs <= 1 or len(items) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [fn(item) for item in items]
    _WORK = fn
    try:
        with multiprocessing.get_context("fork").Pool(min(jobs, len(items)), initializer=_one_thread) as pool:
            return pool.map(_call, list(items), chunksize=1)
    finally:
        _WORK = None
