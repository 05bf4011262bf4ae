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


def eval_rows(run: Path) -> list[dict[str, str]]:
    """The rows of a run's ``eval.csv`` (one per evaluation during training), as the trainer wrote them."""
    import csv

    with open(Path(run) / "eval.csv", newline="") as f:
        return list(csv.DictReader(f))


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


# ----- the experiment protocol (issue 33): per-episode evidence, intervals, claims, selection -----
def run_episodes(run: Path, split: str, file: Path | None = None):
    """The per-episode results of ``split`` of a run: ``RUN/metrics/<split>.episodes.json`` (the
    trainer's final evaluation) or ``file`` (a ``langnav eval --episodes`` file); an
    :class:`~langnav.tasks.kit.episode_results.EpisodeResults`."""
    from langnav.tasks.kit.episode_results import read_episodes

    path = Path(file) if file is not None else Path(run) / "metrics" / f"{split}.episodes.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no per-episode results of {split!r} (evaluate the run with `langnav eval ... --episodes {path}`)")
    return read_episodes(path).split(split)


def episode_grid(by_seed: dict, metric: str, *, ids: tuple[str, ...] | None = None, subset: set[str] | None = None) -> tuple[list[int], tuple[str, ...], np.ndarray]:
    """(seeds, episode ids, (S, E) array) of ``metric`` over the runs ``by_seed`` ({seed:
    EpisodeResults}), on the episodes every seed holds (or ``ids``; only those in ``subset`` when
    given), in the first seed's order."""
    seeds = sorted(by_seed)
    if not seeds:
        raise SystemExit(f"no run holds per-episode results of {metric!r}")
    if ids is None:
        common = set.intersection(*(set(by_seed[s].ids) for s in seeds))
        ids = tuple(i for i in by_seed[seeds[0]].ids if i in common and (subset is None or i in subset))
    if not ids:
        raise SystemExit(f"the runs of seeds {seeds} share no episode: they were not evaluated on the same episodes")
    same_definition({s: by_seed[s] for s in seeds}, f"{metric} of seeds {seeds}")
    rows = []
    for s in seeds:
        index = {i: k for k, i in enumerate(by_seed[s].ids)}
        missing = [i for i in ids if i not in index]
        if missing:
            raise SystemExit(f"seed {s} lacks episode {missing[0]!r} (and {len(missing) - 1} more) of the other runs")
        rows.append(by_seed[s].column(metric)[[index[i] for i in ids]])
    return seeds, ids, np.stack(rows)


CROSSED = 0.9
"""Seeds whose runs share at least this share of their episodes are *crossed* with the episodes
(every seed on the same episodes: the two-way interval over the shared ones); otherwise each seed
has its own episodes (e.g. the verifier's examples come from each seed's own agent), the episodes
are *nested* in the seeds, and the interval is over the seed means (their spread holds the
episodes' too), t with S − 1 degrees of freedom."""


def crossed(by_seed: dict, subset: set[str] | None = None) -> bool:
    """Whether the runs ``by_seed`` were evaluated on (nearly) the same episodes (:data:`CROSSED`)."""
    sets = [set(r.ids) & subset if subset is not None else set(r.ids) for r in by_seed.values()]
    return len(set.intersection(*sets)) >= CROSSED * max(len(x) for x in sets)


def seed_means(by_seed: dict, metric: str, subset: set[str] | None = None) -> np.ndarray:
    """(S, 1) the mean of ``metric`` over each seed's own episodes (in ``subset``), seeds in order."""
    out = []
    for s in sorted(by_seed):
        r = by_seed[s]
        keep = np.array([subset is None or i in subset for i in r.ids])
        if not keep.any():
            raise SystemExit(f"seed {s} has no episode of the subset")
        out.append(float(np.mean(r.column(metric)[keep])))
    return np.array(out)[:, None]


def same_definition(runs: dict, what: str) -> None:
    """Refuse runs whose episodes share ids but not their definition (the digest their per-episode
    results record: other code or settings built other episodes under the same ids)."""
    digests = {k: r.definition for k, r in runs.items() if r.definition is not None}
    if len(set(digests.values())) > 1:
        shown = ", ".join(f"{k}: {d}" for k, d in list(digests.items())[:4])
        raise SystemExit(f"{what}: the runs' episodes have the same ids but other definitions ({shown}): they were built by other code or settings and cannot be compared episode by episode")


def interval(by_seed: dict, metric: str, subset: set[str] | None = None):
    """The row's mean and 95 % interval over seeds and episodes (:func:`langnav.stats.row_interval`;
    over the seed means when the episodes are nested in the seeds, :data:`CROSSED`)."""
    from dataclasses import replace

    from langnav.stats import row_interval

    if len(by_seed) > 1 and not crossed(by_seed, subset):
        iv = row_interval(seed_means(by_seed, metric, subset), what=f"{metric} over seeds {sorted(by_seed)}")
        return replace(iv, episodes=int(np.mean([len(r) if subset is None else len(set(r.ids) & subset) for r in by_seed.values()])), method=f"episodes nested in seeds, {iv.method}")
    seeds, ids, grid = episode_grid(by_seed, metric, subset=subset)
    return row_interval(grid, what=f"{metric} over seeds {seeds}")


def interval_json(by_seed: dict, metric: str, subset: set[str] | None = None, scale: float = 1.0) -> dict:
    """:func:`interval` as a JSON-ready record (mean, low, high, seeds, episodes, method, and
    ``per_seed``: each seed's mean over its own episodes, by seed number)."""
    iv = interval(by_seed, metric, subset)
    per_seed = {str(s): float(m) * scale for s, m in zip(sorted(by_seed), seed_means(by_seed, metric, subset)[:, 0])}
    return {"mean": iv.mean * scale, "low": iv.low * scale, "high": iv.high * scale, "seeds": iv.seeds, "episodes": iv.episodes, "method": iv.method, "per_seed": per_seed}


def icell(by_seed: dict, metric: str, digits: int = 3, scale: float = 1.0, subset: set[str] | None = None) -> str:
    """``mean [low, high]`` of a row over seeds and episodes (times ``scale``)."""
    return interval(by_seed, metric, subset).format(digits, scale)


def claim(name: str, a: dict, b: dict, metric: str, *, seed_direction: str, reference: str = "", precondition=None, scale: float = 1.0, subset: set[str] | None = None) -> dict:
    """A directional claim "A > B" on ``metric`` judged on the paired difference over the seeds both
    rows hold (paired by seed number) and the episodes every run holds (in ``subset`` when given):
    a JSON-ready record with the interval, its method, the verdict and the precondition
    (:mod:`langnav.stats`)."""
    from langnav.stats import judge

    seeds = sorted(set(a) & set(b))
    if not seeds:
        raise SystemExit(f"{name}: the two rows share no seed")
    if len(seeds) > 1 and not crossed({s: a[s] for s in seeds}, subset):
        return _nested_claim(name, {s: a[s] for s in seeds}, {s: b[s] for s in seeds}, metric, seed_direction=seed_direction, reference=reference, precondition=precondition, scale=scale, subset=subset)
    same_definition({**{f"A seed {s}": a[s] for s in seeds}, **{f"B seed {s}": b[s] for s in seeds}}, name)
    _, ids_a, _ = episode_grid({s: a[s] for s in seeds}, metric, subset=subset)
    common = set(ids_a) & set(episode_grid({s: b[s] for s in seeds}, metric, subset=subset)[1])
    ids = tuple(i for i in ids_a if i in common)
    _, _, ga = episode_grid({s: a[s] for s in seeds}, metric, ids=ids)
    _, _, gb = episode_grid({s: b[s] for s in seeds}, metric, ids=ids)
    diff, said = judge(ga, gb, precondition=precondition, what=name)
    return {
        "claim": name, "metric": metric, "seed_direction": seed_direction, "reference": reference,
        "a": float(ga.mean()) * scale, "b": float(gb.mean()) * scale,
        "difference": {"mean": diff.mean * scale, "low": diff.low * scale, "high": diff.high * scale},
        "seeds": seeds, "episodes": len(ids), "method": f"paired, {diff.method}", "verdict": said,
        "precondition": None if precondition is None else precondition.to_json(),
    }


def _nested_claim(name: str, a: dict, b: dict, metric: str, *, seed_direction: str, reference: str, precondition, scale: float, subset: set[str] | None) -> dict:
    """:func:`claim` when each seed has its own episodes: per seed, A and B are paired on the
    episodes both hold; the interval is over the seeds' paired differences."""
    from langnav.stats import judge

    ma, mb, sizes = [], [], []
    for s in sorted(a):
        index = {i: k for k, i in enumerate(b[s].ids)}
        ids = [i for i in a[s].ids if i in index and (subset is None or i in subset)]
        if not ids:
            raise SystemExit(f"{name}: seed {s}'s two runs share no episode")
        ka = {i: k for k, i in enumerate(a[s].ids)}
        ma.append(float(np.mean(a[s].column(metric)[[ka[i] for i in ids]])))
        mb.append(float(np.mean(b[s].column(metric)[[index[i] for i in ids]])))
        sizes.append(len(ids))
    ga, gb = np.array(ma)[:, None], np.array(mb)[:, None]
    diff, said = judge(ga, gb, precondition=precondition, what=name)
    return {
        "claim": name, "metric": metric, "seed_direction": seed_direction, "reference": reference,
        "a": float(ga.mean()) * scale, "b": float(gb.mean()) * scale,
        "difference": {"mean": diff.mean * scale, "low": diff.low * scale, "high": diff.high * scale},
        "seeds": sorted(a), "episodes": int(np.mean(sizes)), "method": f"paired within each seed, episodes nested in seeds, {diff.method}", "verdict": said,
        "precondition": None if precondition is None else precondition.to_json(),
    }


def claim_line(c: dict, digits: int = 3) -> str:
    """One printed line of a :func:`claim` record."""
    d = c["difference"]
    return (
        f"{c['claim']}: {c['a']:.{digits}f} vs {c['b']:.{digits}f}, difference {d['mean']:+.{digits}f} [{d['low']:+.{digits}f}, {d['high']:+.{digits}f}] "
        f"({len(c['seeds'])} seeds × {c['episodes']} episodes, {c['method']}) -> {c['verdict']}"
    )


def selection_of(run: Path) -> str:
    """The split a run chose its checkpoint on (its ``train.select_metric``, ``split/KEY``)."""
    import yaml

    path = Path(run) / "config.yaml"
    try:
        cfg = yaml.safe_load(path.read_text())
        return str(cfg["train"]["select_metric"]).split("/")[0]
    except (OSError, KeyError, TypeError, yaml.YAMLError) as err:
        raise SystemExit(f"{path}: cannot read the run's train.select_metric ({err})") from None


def houses_of(runs) -> str:
    """The prior table the houses of ``runs`` (run folders) were drawn from — ``world.priors`` of
    their saved configs (``null``: the first table, ``shipped``) — for a table JSON's ``houses``;
    an error when the runs differ."""
    import yaml

    seen = set()
    for run in runs:
        path = Path(run) / "config.yaml"
        try:
            world = (yaml.safe_load(path.read_text()) or {}).get("world") or {}
        except (OSError, yaml.YAMLError) as err:
            raise SystemExit(f"{path}: cannot read the run's world.priors ({err})") from None
        seen.add(str(world.get("priors") or "shipped"))
    if len(seen) != 1:
        raise SystemExit(f"the runs of one table were drawn from different houses: {', '.join(sorted(seen))}")
    return seen.pop()


def check_selection(row: str, selection: str | list[str], report: str) -> None:
    """Refuse a row whose choices (checkpoint, early stopping, settings) were made on the split it
    reports: ``selection`` names the split(s) they were made on."""
    chosen = [selection] if isinstance(selection, str) else list(selection)
    if report in chosen:
        raise SystemExit(f"{row}: chosen on {report!r} and reported on {report!r}; report a split no choice was made on (choose on val, report test)")


def seed_interval(values):
    """The mean of one value per seed and its interval, Student's t over the seeds
    (:func:`langnav.stats.row_interval` of an (S, 1) grid): for a figure that is not a mean over
    shared episodes (episodes nested in seeds, a ratio, a count, a share of failures)."""
    from langnav.stats import row_interval

    return row_interval(np.asarray(values, dtype=np.float64)[:, None], what="seed values")


def seed_cell(values, digits: int = 3, scale: float = 1.0) -> str:
    """``mean [low, high]`` of one value per seed (:func:`seed_interval`)."""
    return seed_interval(values).format(digits, scale)


def with_balanced(results, label: str):
    """``results`` with a ``balanced`` column: accuracy × N / (K × the episodes of its class, the
    ``label`` column), K the classes present, so that its mean over the split is the balanced
    accuracy (the mean of the per-class accuracies)."""
    from langnav.tasks.kit.episode_results import EpisodeResults

    y, acc = results.column(label), results.column("accuracy")
    classes, inverse, counts = np.unique(y, return_inverse=True, return_counts=True)
    share = (counts / len(y))[inverse]
    return EpisodeResults.of(results.ids, {**results.metrics, "balanced": acc / (len(classes) * share)}, definition=results.definition)
