"""langnav.stats: intervals over seeds and episodes cover the truth as often as they say; verdicts."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.errors import LangnavError
from langnav.stats import Interval, paired_interval, row_interval, seed_percentile_interval, verdict

EPISODES = 300
REPS = 3000  # the coverage's own standard error is about 0.4 points


def _normal(rng, seeds, reps, sa, sb, se, mu=0.5):
    """(reps, seeds, episodes) results: μ + seed + episode + interaction terms."""
    return mu + rng.normal(0, sa, (reps, seeds, 1)) + rng.normal(0, sb, (reps, 1, EPISODES)) + rng.normal(0, se, (reps, seeds, EPISODES))


def _bernoulli(rng, seeds, reps, sa=0.3, sb=1.5):
    """Successes: P(success) = sigmoid(seed + episode terms on the logit); the truth is 0.5 (symmetric)."""
    logit = rng.normal(0, sa, (reps, seeds, 1)) + rng.normal(0, sb, (reps, 1, EPISODES))
    return (rng.random((reps, seeds, EPISODES)) < 1 / (1 + np.exp(-logit))).astype(np.float64)


MODELS = {
    "normal, seeds and episodes alike": lambda rng, s, n: _normal(rng, s, n, 0.05, 0.25, 0.35),
    "normal, seed-dominated": lambda rng, s, n: _normal(rng, s, n, 0.2, 0.2, 0.2),
    "normal, episode-dominated": lambda rng, s, n: _normal(rng, s, n, 0.02, 0.3, 0.3),
    "bernoulli successes": _bernoulli,
}


@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("seeds", [3, 5, 10])
def test_a_nominal_95_percent_interval_covers_the_truth_93_to_97_percent_of_the_time(model, seeds):
    rng = np.random.default_rng(seeds * 101 + len(model))
    runs = MODELS[model](rng, seeds, REPS)
    coverage = np.mean([row_interval(x).contains(0.5) for x in runs])
    assert 0.93 <= coverage <= 0.97, f"{model}, {seeds} seeds: coverage {coverage:.3f}"


@pytest.mark.parametrize("seeds", [3, 5, 10])
def test_the_old_seed_only_percentile_interval_does_not(seeds):
    rng = np.random.default_rng(7 + seeds)
    runs = MODELS["normal, seeds and episodes alike"](rng, seeds, 300)
    coverage = np.mean([seed_percentile_interval(x.mean(1), resamples=999).contains(0.5) for x in runs])
    assert coverage < 0.90, f"{seeds} seeds: the seed percentile interval covered {coverage:.3f}"


@pytest.mark.parametrize("seeds", [3, 5, 10])
def test_the_paired_interval_covers_the_true_difference(seeds):
    """Two rows on the same episodes (shared difficulty), the first better by 0.03."""
    rng = np.random.default_rng(seeds)
    shared = rng.normal(0, 0.3, (REPS, 1, EPISODES))
    a = 0.53 + shared + rng.normal(0, 0.05, (REPS, seeds, 1)) + rng.normal(0, 0.35, (REPS, seeds, EPISODES))
    b = 0.50 + shared + rng.normal(0, 0.05, (REPS, seeds, 1)) + rng.normal(0, 0.35, (REPS, seeds, EPISODES))
    coverage = np.mean([paired_interval(x, y).contains(0.03) for x, y in zip(a, b)])
    assert 0.93 <= coverage <= 0.97, f"{seeds} seeds: coverage {coverage:.3f}"


def test_pairing_cancels_the_episodes_own_difficulty():
    rng = np.random.default_rng(0)
    shared = rng.normal(0, 0.4, (1, EPISODES))
    a = 0.6 + shared + rng.normal(0, 0.05, (5, EPISODES))
    b = 0.5 + shared + rng.normal(0, 0.05, (5, EPISODES))
    paired = paired_interval(a, b)
    unpaired_width = (row_interval(a).high - row_interval(a).low) + (row_interval(b).high - row_interval(b).low)
    assert paired.high - paired.low < unpaired_width / 4
    assert verdict(paired) == "holds" and verdict(paired_interval(b, a)) == "reversed"


def test_verdicts():
    assert verdict(Interval(0.02, 0.01, 0.03, 3, 100, "t")) == "holds"
    assert verdict(Interval(-0.02, -0.03, -0.01, 3, 100, "t")) == "reversed"
    assert verdict(Interval(0.01, -0.01, 0.03, 3, 100, "t")) == "inconclusive"
    assert verdict(Interval(0.02, 0.01, 0.03, 3, 100, "t"), testable=False) == "untestable here"


def test_one_seed_covers_the_episodes_only_and_says_so():
    x = np.array([1.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    one = row_interval(x)
    assert one.seeds == 1 and one.episodes == 6 and one.method.startswith("episodes only (1 seed)")
    assert one.mean == pytest.approx(4 / 6) and one.low < one.mean < one.high
    seeds = row_interval(np.array([[0.6], [0.7], [0.65]]))
    assert seeds.method.startswith("seeds only") and seeds.episodes == 1
    assert "3 seeds × 1 episodes" in str(seeds)


def test_no_spread_is_a_point_and_bad_input_names_the_fault():
    flat = row_interval(np.ones((3, 10)))
    assert flat.low == flat.high == flat.mean == 1.0
    with pytest.raises(LangnavError, match=r"success: seed 1, episode 2 is nan"):
        row_interval([[1, 0, 1], [1, 1, np.nan]], what="success")
    with pytest.raises(LangnavError, match=r"the same seeds and episodes, got shapes \(2, 3\) and \(2, 4\)"):
        paired_interval(np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(LangnavError, match=r"expected an \(seeds, episodes\) array"):
        row_interval(np.zeros((2, 3, 4)))
    with pytest.raises(LangnavError, match=r"confidence must be in \(0, 1\)"):
        row_interval(np.zeros((2, 3)), confidence=95)
