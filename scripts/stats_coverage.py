"""How often a nominal 95 % interval of a row's mean covers the truth: ``langnav.stats.row_interval``
against a two-level percentile bootstrap (seeds resampled, then episodes within the resampled
grid) and the seed-only percentile bootstrap the tables used before.

Each repetition draws an (S seeds × E episodes) grid X[s, e] = μ + a_s + b_e + ε_se (normal seed,
episode and interaction effects of the given standard deviations) and asks whether each interval
holds μ. The figures justify the choice of :func:`langnav.stats.row_interval` over a bootstrap
(docs/protocol.md).

    python scripts/stats_coverage.py --reps 400 --resamples 999
"""

from __future__ import annotations

import argparse

import numpy as np

from langnav.stats import row_interval, seed_percentile_interval


def two_level_bootstrap(x: np.ndarray, rng: np.random.Generator, resamples: int) -> tuple[float, float]:
    """Percentile interval of the mean: seeds drawn with replacement, then episodes (shared by the
    drawn seeds, as they are in the data) drawn with replacement."""
    s, e = x.shape
    si = rng.integers(s, size=(resamples, s))
    ei = rng.integers(e, size=(resamples, e))
    means = np.array([x[np.ix_(si[k], ei[k])].mean() for k in range(resamples)])
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=400)
    p.add_argument("--resamples", type=int, default=999)
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--sd", default="0.05,0.3,0.3", help="standard deviations of the seed, episode and interaction effects")
    args = p.parse_args(argv)
    sd_a, sd_b, sd_e = (float(v) for v in args.sd.split(","))
    print(f"coverage of a nominal 95 % interval, {args.reps} repetitions, {args.episodes} episodes, sd seed / episode / interaction {sd_a} / {sd_b} / {sd_e}")
    print("| seeds | row_interval | two-level bootstrap | seed percentile bootstrap |")
    print("|---|---|---|---|")
    for seeds in (3, 5, 10):
        rng = np.random.default_rng(seeds)
        hit = np.zeros(3)
        for _ in range(args.reps):
            x = rng.normal(0, sd_a, (seeds, 1)) + rng.normal(0, sd_b, (1, args.episodes)) + rng.normal(0, sd_e, (seeds, args.episodes))
            iv = row_interval(x)
            lo, hi = two_level_bootstrap(x, rng, args.resamples)
            sp = seed_percentile_interval(x.mean(1), resamples=args.resamples)
            hit += [iv.low <= 0 <= iv.high, lo <= 0 <= hi, sp.low <= 0 <= sp.high]
        print(f"| {seeds} | " + " | ".join(f"{100 * h / args.reps:.1f} %" for h in hit) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
