"""Intervals over seeds *and* episodes, paired differences, and verdicts on a claimed direction.

A row of a results table is the mean of a per-episode result (success 0/1, SPL, ...) over S training
seeds, each evaluated on the same E episodes: an (S, E) array X. Both are samples: another seed
trains another model, other episodes of the same houses test it differently, and a row's interval
must cover both. Model (two-way random effects, one value per cell):

    X[s, e] = μ + a_s + b_e + ε_se,   Var a = σ_a² (seeds), Var b = σ_b² (episodes), Var ε = σ_ε²,

and the row's mean m = mean(X) has Var m = σ_a²/S + σ_b²/E + σ_ε²/(S·E). With the seed means
x_s = mean_e X[s, e], the episode means y_e = mean_s X[s, e] and the residuals r_se = X[s, e] − x_s −
y_e + m, the mean squares

    V_s = Σ_s (x_s − m)² / (S − 1)          estimates σ_a² + σ_ε²/E,
    V_e = Σ_e (y_e − m)² / (E − 1)          estimates σ_b² + σ_ε²/S,
    V_r = Σ r_se² / ((S − 1)(E − 1))        estimates σ_ε²,

give the unbiased estimate  v = V_s/S + V_e/E − V_r/(S·E)  of Var m (floored at V_r/(S·E), the
interaction alone). Its degrees of freedom follow Welch–Satterthwaite,

    ν = w² / [ (k·V_s/S)²/(S − 1) + (V_e/E)²/(E − 1) + (V_r/(S·E))²/((S − 1)(E − 1)) ],
    w = k·V_s/S + V_e/E − V_r/(S·E),

computed with V_s scaled by k = (S − 1)/χ²_{0.45, S−1} (1.67 for three seeds, 1.14 for ten): V_s
has only S − 1 degrees of freedom, and when it comes out small by chance the plain Satterthwaite ν
comes out large and the interval too narrow on both counts (coverage 92–93 % for three seeds where
the seed and episode terms are alike, in the simulation below); scaled as if V_s had fallen a little
below its median, it does not. The interval is m ± t_{ν, (1+c)/2} · √v
(Student's t, confidence c). With few seeds the seed term dominates and ν is near S − 1, so three
seeds get t_{2} = 4.30, not 1.96: this is what keeps a nominal 95 % interval at 93–97 % coverage
for 3, 5 and 10 seeds over 300 episodes of normal and Bernoulli (success) results with seed, episode
and interaction terms of every relative size tried (``tests/shared/test_stats.py`` simulates it; the
highest, 97.1 %, for three seeds where the interaction dwarfs both the seed and the episode terms). A percentile bootstrap of the three seed means —
what the tables used before (:func:`seed_percentile_interval`) — returns about their range and
covers the truth far less often (about 75 % for 3 seeds in the same simulation), and it ignores
the episodes. One seed: the interval covers the episodes only (V_e/E, ν = E − 1; the method says
so); one value per seed (E = 1): the seeds only (V_s/S, ν = S − 1).

A claimed direction "A > B" is judged on the **paired** difference D = A − B (the same episodes,
seeds paired by index), whose episode effects cancel: :func:`paired_interval` is
:func:`row_interval` of D, and :func:`verdict` says ``holds`` (the interval lies above 0),
``reversed`` (below 0), ``inconclusive`` (it contains 0), or ``untestable here`` when the study's
precondition — the property the claim needs — is absent from this world.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from langnav.errors import LangnavError

Verdict = Literal["holds", "reversed", "inconclusive", "untestable here"]
"""What a paired interval says about a claimed direction A > B."""
VERDICTS: tuple[str, ...] = ("holds", "reversed", "inconclusive", "untestable here")


@dataclass(frozen=True)
class Interval:
    """A mean, its interval, and what it rests on."""

    mean: float
    low: float
    high: float
    seeds: int
    episodes: int
    method: str
    """``"seeds × episodes (t, ν = …)"``, ``"episodes only (1 seed)"``, ``"seeds only"``, …"""
    confidence: float = 0.95

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in [low, high]."""
        return self.low <= value <= self.high

    def format(self, digits: int = 3, scale: float = 1.0) -> str:
        """``0.612 [0.570, 0.655]`` (times ``scale``)."""
        m, lo, hi = (scale * x for x in (self.mean, self.low, self.high))
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"

    def __str__(self) -> str:
        return f"{self.format()} ({self.seeds} seeds × {self.episodes} episodes, {self.method})"


def _grid(results: ArrayLike, what: str) -> np.ndarray:
    x = np.asarray(results, dtype=np.float64)
    if x.ndim == 1:
        x = x[None, :]  # one seed
    if x.ndim != 2 or x.size == 0:
        raise LangnavError(f"{what}: expected an (seeds, episodes) array of per-episode results, got shape {x.shape}")
    if not np.isfinite(x).all():
        s, e = np.argwhere(~np.isfinite(x))[0]
        raise LangnavError(f"{what}: seed {s}, episode {e} is {x[s, e]} (not a finite number)")
    return x


def variance_of_mean(x: np.ndarray) -> tuple[float, float, str]:
    """(estimated Var of the mean, its degrees of freedom, the method) of an (S, E) grid (see the
    module docstring)."""
    s, e = x.shape
    m = x.mean()
    if s == 1 and e == 1:
        return 0.0, math.inf, "a single value"
    if s == 1:
        return float(x[0].var(ddof=1) / e), float(e - 1), "episodes only (1 seed)"
    seed_means = x.mean(1)
    if e == 1:
        return float(seed_means.var(ddof=1) / s), float(s - 1), "seeds only"
    ep_means = x.mean(0)
    vs = float(((seed_means - m) ** 2).sum() / (s - 1))
    ve = float(((ep_means - m) ** 2).sum() / (e - 1))
    resid = x - seed_means[:, None] - ep_means[None, :] + m
    vr = float((resid**2).sum() / ((s - 1) * (e - 1)))
    v = max(vs / s + ve / e - vr / (s * e), vr / (s * e))
    # The degrees of freedom, with the seed mean square scaled as if it had fallen a little below its
    # median (see the module docstring): a V_s that came out small by chance must not also buy a small t.
    terms = np.array([vs * _df_scale(s - 1) / s, ve / e, -vr / (s * e)])
    dfs = np.array([s - 1, e - 1, (s - 1) * (e - 1)], dtype=np.float64)
    v_df = max(float(terms.sum()), vr / (s * e))
    denominator = float((terms**2 / dfs).sum())
    nu = v_df**2 / denominator if denominator > 0 else math.inf
    return float(v), float(nu), "seeds × episodes"


DF_QUANTILE = 0.45
"""The quantile of the seed mean square's χ² distribution at which the degrees of freedom are
computed (the module docstring; chosen by the coverage simulation of ``tests/shared/test_stats.py``)."""


@functools.cache
def _df_scale(df: int) -> float:
    """df / χ²_{q, df}, q = :data:`DF_QUANTILE`: the factor that takes a mean square with ``df``
    degrees of freedom to the variance it estimates had it fallen at that quantile (1.67 for 2,
    1.14 for 9)."""
    from scipy.stats import chi2

    return float(df / chi2.ppf(DF_QUANTILE, df))


def row_interval(results: ArrayLike, *, confidence: float = 0.95, what: str = "row") -> Interval:
    """The interval of a row's mean over seeds and episodes: ``results`` is (S, E), seed s's result
    on episode e (the same episodes for every seed; a 1-D array is one seed). See the module
    docstring for the formulas."""
    from scipy.stats import t as student_t

    if not 0 < confidence < 1:
        raise LangnavError(f"{what}: confidence must be in (0, 1), got {confidence}")
    x = _grid(results, what)
    s, e = x.shape
    m = float(x.mean())
    v, nu, method = variance_of_mean(x)
    if v == 0:
        return Interval(m, m, m, s, e, method if method == "a single value" else f"{method}, no spread", confidence)
    half = float(student_t.ppf(0.5 + confidence / 2, nu)) * math.sqrt(v) if math.isfinite(nu) else 1.959963984540054 * math.sqrt(v)
    label = f"{method} (t, ν = {nu:.1f})" if math.isfinite(nu) else method
    return Interval(m, m - half, m + half, s, e, label, confidence)


def paired_interval(a: ArrayLike, b: ArrayLike, *, confidence: float = 0.95, what: str = "A − B") -> Interval:
    """The interval of mean(A) − mean(B) for two rows evaluated on the same episodes (seeds paired
    by index): :func:`row_interval` of the difference grid, in which the episodes' own difficulty
    cancels."""
    x, y = _grid(a, f"{what}: A"), _grid(b, f"{what}: B")
    if x.shape != y.shape:
        raise LangnavError(f"{what}: the two rows must hold the same seeds and episodes, got shapes {x.shape} and {y.shape}")
    return row_interval(x - y, confidence=confidence, what=what)


def verdict(difference: Interval, *, testable: bool = True) -> Verdict:
    """The verdict on a claimed direction A > B from the paired interval of A − B; ``testable``
    False (the study's precondition fails) is ``untestable here`` whatever the interval says."""
    if not testable:
        return "untestable here"
    if difference.low > 0:
        return "holds"
    if difference.high < 0:
        return "reversed"
    return "inconclusive"


def seed_percentile_interval(seed_means: ArrayLike, *, confidence: float = 0.95, resamples: int = 9999, seed: int = 0) -> Interval:
    """The interval the tables used before: a percentile bootstrap of the seed means alone
    (``scipy.stats.bootstrap``). Kept to show what it misses (the module docstring): with 3 seeds it
    is about their range, and it ignores the episodes."""
    from scipy.stats import bootstrap

    v = np.asarray(seed_means, dtype=np.float64).ravel()
    m = float(v.mean())
    if len(v) < 2 or np.all(v == v[0]):
        return Interval(m, m, m, len(v), 1, "seed percentile bootstrap", confidence)
    res = bootstrap((v,), np.mean, confidence_level=confidence, n_resamples=resamples, method="percentile", random_state=seed)
    return Interval(m, float(res.confidence_interval.low), float(res.confidence_interval.high), len(v), 1, "seed percentile bootstrap", confidence)


@dataclass(frozen=True)
class Precondition:
    """The property of this world a claim needs, measured before the claim is judged: ``figure``
    must be at least (``at_least``) or at most ``threshold``, else the claim is ``untestable here``.
    ``why`` justifies the threshold (the docs repeat it)."""

    name: str
    figure: float
    threshold: float
    at_least: bool = True
    why: str = ""

    @property
    def met(self) -> bool:
        """Whether the property is present (a figure that is not a number is not)."""
        if not math.isfinite(self.figure):
            return False
        return self.figure >= self.threshold if self.at_least else self.figure <= self.threshold

    def line(self) -> str:
        """``precondition: <name> = 0.031 (needs >= 0.100): not met -> untestable here``."""
        need = ">=" if self.at_least else "<="
        return f"precondition: {self.name} = {self.figure:.3f} (needs {need} {self.threshold:.3f}): {'met' if self.met else 'not met -> untestable here'}"

    def to_json(self) -> dict:
        return {"name": self.name, "figure": self.figure, "threshold": self.threshold, "needs": ">=" if self.at_least else "<=", "met": self.met, "why": self.why}


def judge(a: ArrayLike, b: ArrayLike, *, precondition: Precondition | None = None, confidence: float = 0.95, what: str = "A − B") -> tuple[Interval, Verdict]:
    """The paired interval of A − B and the verdict on the direction A > B (``untestable here``
    when ``precondition`` is given and not met)."""
    diff = paired_interval(a, b, confidence=confidence, what=what)
    return diff, verdict(diff, testable=precondition is None or precondition.met)
