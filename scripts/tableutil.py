"""Shared statistics of the reproduction scripts: mean and 95 % bootstrap CI over seeds, and the
table cell that shows them."""

from __future__ import annotations

import numpy as np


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
