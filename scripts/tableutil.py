"""Shared parts of the reproduction scripts: mean and 95 % bootstrap CI over seeds, the table cell
that shows them, and running a ``langnav`` command of this environment on one torch thread.
Importing it warns when a library is installed in another version than ``constraints.txt`` pins."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np


CONSTRAINTS = Path(__file__).resolve().parents[1] / "constraints.txt"
"""The versions the documented figures were measured with."""


def check_versions() -> None:
    """Warn (stderr) for each library installed in another version than ``constraints.txt`` pins
    (:func:`langnav.versions.warn_if_unpinned`); every reproduce script does this first."""
    from langnav.versions import warn_if_unpinned

    if CONSTRAINTS.is_file():
        warn_if_unpinned(CONSTRAINTS)


check_versions()


def bin_path(name: str) -> str:
    """A console script of this Python environment (``langnav``, ``torchrun``)."""
    return str(Path(sys.executable).parent / name)


def call(cmd: list[str]) -> None:
    """Run ``cmd`` with one OpenMP thread; exit with its last stderr lines if it fails."""
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")


def check_out(out: Path | None, folders: list[Path], flag: str = "--out") -> None:
    """Exit before any work when ``out`` lies in one of the run ``folders`` the script trains or
    reads (it would overwrite a checkpoint or the metrics a finished run is recognised by)."""
    if out is None:
        return
    target = Path(out).resolve()
    for folder in folders:
        if target.is_relative_to(Path(folder).resolve()):
            raise SystemExit(f"{out}: {flag} is inside the run folder {folder}, whose files the script reads; give {flag} a path outside it")


def ci(values) -> tuple[float, float, float]:
    """Mean and 95 % bootstrap CI (scipy.stats.bootstrap, percentile, 9,999 resamples, seeded);
    the CI of a single value or of equal values is the value itself."""
    from scipy.stats import bootstrap

    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2 or np.all(v == v[0]):
        return float(v.mean()), float(v.mean()), float(v.mean())
    res = bootstrap((v,), np.mean, confidence_level=0.95, n_resamples=9999, method="percentile", random_state=0)
    return float(v.mean()), float(res.confidence_interval.low), float(res.confidence_interval.high)


def cell(values, digits: int = 3, scale: float = 1.0, *, single: bool = False) -> str:
    """``mean [low, high]`` of ``values`` times ``scale``; only the mean when ``single`` is set and
    there is no interval (one value, or equal values)."""
    m, lo, hi = (scale * x for x in ci(values))
    if single and lo == hi:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
