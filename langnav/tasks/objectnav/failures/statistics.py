"""The failure table of a split: per mode, its count and share, with bootstrap intervals.

**The table** (:func:`bootstrap_table`): per mode, its count and share of the classified
failures, with a percentile bootstrap confidence interval (``confidence``, 95 %) over episodes:
``resamples`` (10,000) resamples of the split's episodes with replacement, drawn from a generator
seeded with ``seed``; in each, the share of the mode among the resample's classified failures
(resamples without one are left out, and counted). SR and its interval come from the same
resamples (over every episode, unclassified failures included).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from langnav.tasks.objectnav.failures.rules import MODES, SUCCESS, UNCLASSIFIED, FailureConfig, Verdict


@dataclass
class ModeRow:
    """One row of the table: a mode's count, share of the classified failures and its interval."""

    count: int
    share: float | None
    ci_low: float | None
    ci_high: float | None


@dataclass
class SplitFailures:
    """The failure analysis of one split."""

    split: str
    verdicts: list[Verdict]
    """Every episode, in the split's order."""
    table: dict[str, ModeRow]
    sr: float
    sr_ci: tuple[float, float]
    resamples_without_failures: int
    config: FailureConfig

    @property
    def n(self) -> int:
        """Episodes of the split."""
        return len(self.verdicts)

    @property
    def failures(self) -> list[Verdict]:
        """Failed episodes with a mode."""
        return [v for v in self.verdicts if v.mode in MODES]

    @property
    def unclassified(self) -> list[Verdict]:
        """Failed episodes without usable detector outputs."""
        return [v for v in self.verdicts if v.mode == UNCLASSIFIED]

    def to_json(self) -> dict[str, Any]:
        """The table, the unclassified episodes and every failure's mode, reason and evidence."""
        return {
            "n": self.n, "SR": self.sr, "SR_ci": list(self.sr_ci),
            "failures": self.n - sum(v.mode == SUCCESS for v in self.verdicts), "classified": len(self.failures),
            "unclassified": [{"episode_id": v.episode_id, "reason": v.reason} for v in self.unclassified],
            "confidence": self.config.confidence, "resamples": self.config.resamples, "seed": self.config.seed,
            "resamples_without_failures": self.resamples_without_failures,
            "modes": {m: dataclasses.asdict(r) for m, r in self.table.items()},
            "episodes": [{"episode_id": v.episode_id, "mode": v.mode, "reason": v.reason, **v.facts} for v in self.failures],
        }  # fmt: skip


def bootstrap_table(codes: np.ndarray, num_modes: int, *, resamples: int = 10_000, seed: int = 0, confidence: float = 0.95, chunk: int = 1000) -> tuple[list[ModeRow], float, tuple[float, float], int]:
    """Per-mode rows, SR, its interval and the number of resamples without a classified failure.

    ``codes`` holds one entry per episode: -1 success, -2 unclassified failure, ``k`` a failure of
    mode ``k``. Percentile bootstrap over episodes (module docstring)."""
    codes = np.asarray(codes, np.int64)
    n, M = len(codes), num_modes
    if n == 0:
        return [ModeRow(0, None, None, None) for _ in range(M)], math.nan, (math.nan, math.nan), 0
    counts = np.bincount(codes[codes >= 0], minlength=M)
    classified = int(counts.sum())
    rng = np.random.default_rng(seed)
    shares, srs = [], []
    for lo in range(0, resamples, chunk):
        r = min(chunk, resamples - lo)
        c = codes[rng.integers(0, n, size=(r, n))] + 2  # 0 unclassified, 1 success, 2.. modes
        tally = np.bincount((np.arange(r)[:, None] * (M + 2) + c).ravel(), minlength=r * (M + 2)).reshape(r, M + 2)
        srs.append(tally[:, 1] / n)
        fails = tally[:, 2:].sum(1)
        keep = fails > 0
        shares.append(tally[keep, 2:] / fails[keep, None])
    share_draws, sr_draws = np.concatenate(shares), np.concatenate(srs)
    q = [50 * (1 - confidence), 50 * (1 + confidence)]
    rows = []
    for k in range(M):
        if classified == 0:
            rows.append(ModeRow(0, None, None, None))
            continue
        lo_, hi_ = np.percentile(share_draws[:, k], q)
        rows.append(ModeRow(int(counts[k]), float(counts[k] / classified), float(lo_), float(hi_)))
    sr_lo, sr_hi = np.percentile(sr_draws, q)
    return rows, float((codes == -1).mean()), (float(sr_lo), float(sr_hi)), int(resamples - len(share_draws))
