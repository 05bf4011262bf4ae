"""Why did an object search fail? Failure modes classified automatically, with bootstrap CIs.

Every **failed** episode of a split (not a STOP at a success viewpoint:
:mod:`~langnav.tasks.objectnav.metrics`) gets exactly one mode, from its trajectory, whether it
STOPped, the detector's outputs along it and the house annotations. Successes get none; a failed
episode without usable detector outputs (missing, of the wrong shape, not finite or outside
[0, 1]) is **unclassified**: the report lists it with the reason, leaves it out of the mode shares
and classifies the rest.

**What the rules read.** The trajectory ``v_0 .. v_T`` (global viewpoints, ``v_0`` the start, one
entry per action but STOP: ``env.trajectory_indices()``); step ``t`` is position ``t`` in it.

* ``d(t)`` — geodesic distance from ``v_t`` to the nearest success viewpoint of the goal (DTS, m);
  a *success viewpoint* sees an instance of the goal category within the success distance
  (``data.success_distance_m``, straight line; :mod:`~langnav.tasks.objectnav.episodes`).
* ``reported(t, k)`` — the detector's share of the goal in view ``k`` of ``v_t``
  (``task.goal_shares``) exceeds ``detected_share``. The proximity ``1 / (1 + distance)`` of the
  detection (``task.goals.goal_proximity``) is read for the reasons (how far the detector said it
  was).
* ``in_view(t, k)`` — ground truth: an instance of the goal is truly in view ``k`` of ``v_t`` (its
  share in :func:`~langnav.tasks.objectnav.detector.true_detections` is positive); ``near(t, k)``
  — one is, within the success distance (:func:`~langnav.tasks.objectnav.detector.true_distances`).
  So ``v_t`` is a success viewpoint exactly when ``near(t, k)`` for some ``k``.
* ``seen(t)`` — the goal was **truly seen** at step t: ``reported(t, k) ∧ in_view(t, k)`` for some
  view ``k``; ``t0`` is the first such step (none: never truly seen).
* the floor of a viewpoint is the house's ``vp_floor``; *standing on* a floor means being at a
  viewpoint of it that is not part of a stair chain.
* coverage — the share of the house's viewpoints seen from the trajectory
  (:mod:`~langnav.tasks.objectnav.coverage`, what the exploration reward measures).
* ``visits(v)`` — how many times the trajectory arrives at ``v`` (consecutive repeats, the turns
  of the low-level action space, are one visit; the start counts as one).

**The rules**, tried in this order; the first that holds is the episode's mode (:data:`MODES`):

1. ``false_detection`` — it STOPped at ``v_T`` where the detector reported the goal
   (``reported(T, k)`` for some ``k``) but no reported view truly shows an instance
   (``¬in_view(T, k)`` wherever ``reported(T, k)``), and no instance is truly visible within the
   success distance there (``v_T`` is no success viewpoint; true of every failed STOP). A STOP on
   a *true* detection of a farther instance is not a false detection: see ``last_mile``.
2. ``missed_detection`` — (a) it stood at one or more success viewpoints and at none of them did
   the detector report the goal in a view that truly shows it within the success distance
   (``¬(reported ∧ near)`` there), or (b) an instance was truly in view somewhere along the path
   (``in_view(t, k)`` for some ``t, k``) but the goal was never truly seen (no ``t0``).
3. ``commitment`` — after truly seeing it it came within ``commit_distance_m`` of the success
   region (``m = min_{t ≥ t0} d(t) ≤ commit_distance_m``; ``d = 0`` is standing at a success
   viewpoint) and did not commit: it drove away (ended farther than that, ``d(T) > m``) or stood
   at a success viewpoint before its last step (``d(t) = 0`` for some ``t0 ≤ t < T``) without
   stopping there.
4. ``last_mile`` — it truly saw it and got closer (``min_{t > t0} d(t) ≤ d(t0) − progress_m``) or
   STOPped on a true detection (``seen(T)``, an instance farther than the success distance), yet
   did not succeed: it stopped short, ran out of steps on the way, or reached a success viewpoint
   only with its last action.
5. ``attention`` — it truly saw it (``t0`` exists) but never moved toward it: no later step is
   ``progress_m`` closer to the success region than ``d(t0)``, and it did not STOP on a true
   detection.
6. ``stairs`` — every success viewpoint is on another floor than the start's and the agent never
   stood on any floor that has one (it never took the stairs to the goal's floor).
7. ``trapped`` — it used the whole step budget (no STOP) among at most ``trapped_viewpoints``
   distinct viewpoints or without ever getting farther than ``trapped_radius_m`` (straight line)
   from the start: it could not leave a small region.
8. ``explore`` — it covered at least ``explore_coverage`` of the house but never had the goal in
   view (rules 2–5 take every episode that had).
9. ``loop`` — it arrived at some viewpoint at least ``loop_visits`` times.
10. ``misc`` — none of the above (e.g. a STOP with no report of the goal in a corner it had not
    searched, or a short wander that ran out of steps).

**The table** (:func:`bootstrap_table`): per mode, its count and share of the classified
failures, with a percentile bootstrap confidence interval (``confidence``, 95 %) over episodes:
``resamples`` (10,000) resamples of the split's episodes with replacement, drawn from a generator
seeded with ``seed``; in each, the share of the mode among the resample's classified failures
(resamples without one are left out, and counted). SR and its interval come from the same
resamples (over every episode, unclassified failures included).

``langnav eval objectnav --failures DIR`` writes ``DIR/failures.md`` (the tables), ``failures.json``
(the tables, the settings and every failed episode's mode, reason and evidence) and one top-down
map per mode of a sample episode (:mod:`~langnav.tasks.objectnav.maps`): ``DIR/<mode>.png``, or
``DIR/<split>_<mode>.png`` for several splits. ``--failures-from RESULTS`` classifies the
trajectories of a results file written by ``--results`` instead of running an agent.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np

from langnav.config import MAX_EPISODE_STEPS, NonNegFloat, Probability, Range, Seed
from langnav.errors import DataError, LangnavError
from langnav.tasks.objectnav.episodes import ObjectNavEpisode

if TYPE_CHECKING:
    from langnav.tasks.objectnav.task import ObjectNavTask
    from langnav.world.houses.house import House

MODES = ("false_detection", "missed_detection", "commitment", "last_mile", "attention", "stairs", "trapped", "explore", "loop", "misc")
"""The failure modes in the order their rules are tried (module docstring)."""
MODE_TITLES = {
    "false_detection": "false detection", "missed_detection": "missed detection", "commitment": "commitment",
    "last_mile": "last mile", "attention": "attention", "stairs": "stairs", "trapped": "trapped",
    "explore": "explore", "loop": "loop", "misc": "misc",
}  # fmt: skip
"""How the report names each mode."""
MODE_SUMMARIES = {
    "false_detection": "STOPped on a detection of the goal that is false",
    "missed_detection": "stood where the goal was in view, the detector did not report it",
    "commitment": "came close after seeing it, drove away without stopping",
    "last_mile": "saw it and got closer (or stopped on it too far away), never reached it",
    "attention": "saw it, never moved toward it",
    "stairs": "the goal is only on another floor, never took the stairs there",
    "trapped": "ran out of steps in a tiny region",
    "explore": "covered much of the house, never had the goal in view",
    "loop": "kept revisiting the same viewpoints",
    "misc": "none of the above",
}
"""One line per mode for the report."""
SUCCESS, UNCLASSIFIED = "success", "unclassified"
"""The verdicts of episodes that get no failure mode."""


@dataclass
class FailureConfig:
    """Thresholds of the failure rules and of the bootstrap (``--failures-set KEY=VALUE``)."""

    detected_share: Probability = 0.0
    """The detector reports the goal in a view when its share of the view exceeds this (0: any report)."""
    commit_distance_m: NonNegFloat = 2.0
    """``commitment``: coming this close (m, geodesic) to the success region after seeing the goal
    counts as having reached it (0: only standing at a success viewpoint; 2 m is one short edge)."""
    progress_m: NonNegFloat = 0.5
    """``last_mile`` / ``attention``: moving toward the goal means getting at least this much closer
    (m, geodesic) to the success region than where it was first truly seen (smaller gains are the
    differences between neighbouring viewpoints, not a move toward it)."""
    trapped_viewpoints: Annotated[int, Range(ge=1, le=MAX_EPISODE_STEPS)] = 4
    """``trapped``: at most this many distinct viewpoints in a walk that ran out of steps."""
    trapped_radius_m: NonNegFloat = 2.5
    """``trapped``: or never farther than this (m, straight line) from the start: about one
    viewpoint spacing (2.25 m)."""
    explore_coverage: Probability = 0.5
    """``explore``: the share of the house's viewpoints seen that counts as covering the house."""
    loop_visits: Annotated[int, Range(ge=2, le=MAX_EPISODE_STEPS)] = 3
    """``loop``: arrivals at one viewpoint that make a loop."""
    resamples: Annotated[int, Range(ge=100, le=1_000_000)] = 10_000
    """Bootstrap resamples of the episodes."""
    confidence: Annotated[float, Range(gt=0.0, lt=1.0)] = 0.95
    """Confidence level of the intervals."""
    seed: Seed = 0
    """Seed of the bootstrap and of the choice of each mode's sample episode."""


# ----- inputs ------------------------------------------------------------------------------------------
@dataclass
class EpisodeTrace:
    """One finished episode as the analysis reads it."""

    episode: ObjectNavEpisode
    trajectory: np.ndarray
    """(T + 1,) global viewpoints, the start first."""
    stopped: bool
    """Whether it ended with STOP (else the step limit cut it)."""
    shares: np.ndarray | None = None
    """(T + 1, 36) the detector's share of the goal in each view at each step (None: missing)."""
    proximity: np.ndarray | None = None
    """(T + 1, 36) ``1 / (1 + distance)`` of its detections (0: none; None: missing)."""


@dataclass
class Verdict:
    """The mode of one episode (or :data:`SUCCESS` / :data:`UNCLASSIFIED`), why, and the evidence."""

    episode_id: str
    mode: str
    reason: str
    facts: dict[str, Any] = field(default_factory=dict)
    mark: tuple[int, str] | None = None
    """A global viewpoint the map marks, with a label (where the failure happened)."""
    episode: ObjectNavEpisode | None = None
    trajectory: np.ndarray | None = None
    """(T + 1,) global viewpoints (for the map; not written to the JSON)."""


@dataclass
class HouseTruth:
    """Ground truth of one house: what each view truly shows of each goal category, floors, coverage."""

    house: House
    offset: int
    """First global viewpoint of the house."""
    in_view: np.ndarray
    """(n, 36, C) bool: an instance of category c is in the view."""
    distance: np.ndarray
    """(n, 36, C) metres to the nearest such instance (inf: none)."""
    visibility: np.ndarray
    """(n, n) :func:`~langnav.tasks.objectnav.coverage.visibility`."""


def detector_fault(trace: EpisodeTrace) -> str | None:
    """Why an episode's detector outputs cannot be used, or None."""
    steps = len(trace.trajectory)
    # shares are summed box areas (overlapping boxes can exceed the view), so only proximity is capped at 1
    for name, arr, top in (("shares", trace.shares, np.inf), ("proximity", trace.proximity, 1.0)):
        if arr is None:
            return f"no detector outputs ({name} missing)"
        a = np.asarray(arr)
        if a.shape != (steps, 36):
            return f"detector {name} of shape {a.shape}, expected ({steps}, 36): one panorama per trajectory step"
        bad = ~np.isfinite(a) | (a < 0) | (a > top)
        if bad.any():
            t, k = (int(x) for x in np.argwhere(bad)[0])
            return f"detector {name} at step {t}, view {k} is {float(a[t, k])!r}, " + ("not a number in [0, 1]" if top == 1.0 else "not a finite number >= 0")
    return None


# ----- the rules ---------------------------------------------------------------------------------------
@dataclass
class Evidence:
    """What the rules read of one failed episode (module docstring); arrays are per step."""

    episode: ObjectNavEpisode
    trajectory: np.ndarray
    stopped: bool
    viewpoint_ids: list[str]
    dts: np.ndarray
    """(T + 1,) ``d(t)``."""
    success: np.ndarray
    """(T + 1,) bool: ``v_t`` is a success viewpoint."""
    share: np.ndarray
    proximity: np.ndarray
    reported: np.ndarray
    """(T + 1, 36)."""
    in_view: np.ndarray
    near: np.ndarray
    true_distance: np.ndarray
    """(T + 1, 36) metres to the nearest instance in the view (inf: none)."""
    start_floor: int
    goal_floors: set[int]
    floors_stood: set[int]
    coverage: float
    distinct: int
    radius_m: float
    """Largest straight-line distance from the start along the path."""
    visits: dict[int, int]
    config: FailureConfig

    @property
    def category(self) -> str:
        """The goal category."""
        return self.episode.category

    @property
    def seen(self) -> np.ndarray:
        """(T + 1,) ``seen(t)``."""
        return (self.reported & self.in_view).any(1)

    @property
    def first_seen(self) -> int | None:
        """``t0`` or None."""
        s = np.flatnonzero(self.seen)
        return int(s[0]) if len(s) else None

    def at(self, t: int) -> str:
        """``step t (viewpoint id)``."""
        return f"step {t} ({self.viewpoint_ids[t]})"

    def report(self, t: int) -> str:
        """What the detector reported of the goal at step t: its largest share and the distance it gave."""
        k = int(np.argmax(self.share[t]))
        p = float(self.proximity[t].max())
        far = f", nearest detection {1.0 / p - 1.0:.1f} m" if p > 0 else ""
        return f"{self.share[t, k]:.1%} of view {k}{far}"


Rule = Callable[[Evidence], "tuple[str, tuple[int, str] | None] | None"]
"""A failure rule: the evidence of one failed episode → (reason, mark) when it holds, else None."""


def _false_detection(e: Evidence):
    """Rule 1: a STOP on a report of the goal that no reported view bears out."""
    T = len(e.trajectory) - 1
    if not e.stopped or not e.reported[T].any() or (e.reported[T] & e.in_view[T]).any() or e.near[T].any():
        return None
    truth = e.true_distance[T][np.isfinite(e.true_distance[T])]
    really = f"a {e.category} is truly in view {truth.min():.1f} m away, beyond the success distance, in views the detector did not report" if len(truth) else f"no {e.category} is in view there"
    return f"STOPped at {e.at(T)} on a detection of the {e.category} ({e.report(T)}) that is false: {really}", (int(e.trajectory[T]), "STOP on a false detection")


def _missed_detection(e: Evidence):
    """Rule 2: in view (at a success viewpoint, or anywhere without ever being truly reported), not reported."""
    at_success = np.flatnonzero(e.success)
    if len(at_success) and not (e.reported[at_success] & e.near[at_success]).any():
        t = int(at_success[0])
        n = len(set(e.trajectory[at_success].tolist()))
        return (
            f"stood at {n} success viewpoint{'' if n == 1 else 's'} (first {e.at(t)}, a {e.category} {np.nanmin(np.where(e.near[t], e.true_distance[t], np.inf)):.1f} m away in view) "
            f"but the detector reported it in none of the views that show it", (int(e.trajectory[t]), "missed: the goal is in view here")
        )
    if e.in_view.any() and e.first_seen is None:
        t = int(np.flatnonzero(e.in_view.any(1))[0])
        return f"a {e.category} was truly in view at {e.at(t)} ({e.true_distance[t].min():.1f} m) but the detector never reported one where one truly was", (int(e.trajectory[t]), "missed: the goal is in view here")
    return None


def _commitment(e: Evidence):
    """Rule 3: close to the success region after seeing the goal, then away (or no STOP at it)."""
    t0 = e.first_seen
    if t0 is None:
        return None
    T = len(e.trajectory) - 1
    closest = float(e.dts[t0:].min())
    if closest > e.config.commit_distance_m:
        return None
    at_success = [t for t in range(t0, T) if e.dts[t] == 0]
    if not (e.dts[T] > closest or at_success):
        return None
    t = at_success[0] if at_success else t0 + int(np.argmin(e.dts[t0:]))
    where = "stood at a success viewpoint" if e.dts[t] == 0 else f"came within {e.dts[t]:.1f} m of the success region"
    if e.dts[T] > e.dts[t]:
        then = f"drove away: it {'STOPped' if e.stopped else 'ended'} {e.dts[T]:.1f} m from it"
    else:
        then = "did not STOP there before the step limit"
    return f"truly saw the {e.category} at {e.at(t0)}, {where} at {e.at(t)} and {then}", (int(e.trajectory[t]), "closest after seeing it")


def _closer(e: Evidence, t0: int) -> bool:
    """Whether a step after ``t0`` is ``progress_m`` closer to the success region than ``d(t0)``."""
    return len(e.trajectory) - 1 > t0 and float(e.dts[t0 + 1 :].min()) <= e.dts[t0] - e.config.progress_m


def _last_mile(e: Evidence):
    """Rule 4: saw it, got closer or STOPped short on a true detection, did not get there."""
    t0 = e.first_seen
    if t0 is None:
        return None
    T = len(e.trajectory) - 1
    closer = _closer(e, t0)
    stopped_on_it = e.stopped and bool(e.seen[T])
    if not (closer or stopped_on_it):
        return None
    seen = f"truly saw the {e.category} at {e.at(t0)}, {e.dts[t0]:.1f} m from the success region"
    if stopped_on_it:
        far = float(e.true_distance[T][e.reported[T] & e.in_view[T]].min())
        return f"{seen}, and STOPped at {e.at(T)} on a true detection of one {far:.1f} m away, beyond the success distance ({e.dts[T]:.1f} m short of the success region)", (int(e.trajectory[T]), "STOP short of it")
    if e.dts[T] == 0:
        return f"{seen}, and reached a success viewpoint only with its last action, when the step limit ended the episode", (int(e.trajectory[t0]), "first saw it")
    t = t0 + int(np.argmin(e.dts[t0:]))
    return f"{seen}, got to {e.dts[t]:.1f} m at {e.at(t)} but never reached it ({'STOPped' if e.stopped else 'ended'} {e.dts[T]:.1f} m away)", (int(e.trajectory[t0]), "first saw it")


def _attention(e: Evidence):
    """Rule 5: saw it, never moved toward it."""
    t0 = e.first_seen
    if t0 is None:
        return None
    T = len(e.trajectory) - 1
    return f"truly saw the {e.category} at {e.at(t0)}, {e.dts[t0]:.1f} m from the success region, and never moved toward it ({'STOPped' if e.stopped else 'ended'} {e.dts[T]:.1f} m away)", (int(e.trajectory[t0]), "saw it, ignored it")


def _stairs(e: Evidence):
    """Rule 6: the goal only on other floors, none of them reached."""
    if not e.goal_floors or e.start_floor in e.goal_floors or e.floors_stood & e.goal_floors:
        return None
    floors = ", ".join(str(f) for f in sorted(e.goal_floors))
    stood = ", ".join(str(f) for f in sorted(e.floors_stood)) or str(e.start_floor)
    return f"the {e.category} is seen only from floor {floors}; the agent started on floor {e.start_floor} and stood only on floor {stood}", None


def _trapped(e: Evidence):
    """Rule 7: the step budget spent among a few viewpoints or near the start."""
    c = e.config
    if e.stopped or not (e.distinct <= c.trapped_viewpoints or e.radius_m <= c.trapped_radius_m):
        return None
    T = len(e.trajectory) - 1
    return f"used all {T} actions among {e.distinct} viewpoint{'' if e.distinct == 1 else 's'}, never more than {e.radius_m:.1f} m from the start", None


def _explore(e: Evidence):
    """Rule 8: much of the house seen, the goal never in view."""
    if e.coverage < e.config.explore_coverage or e.in_view.any():
        return None
    return f"saw {e.coverage:.0%} of the house but never had a {e.category} in view", None


def _loop(e: Evidence):
    """Rule 9: one viewpoint arrived at ``loop_visits`` times or more."""
    v, k = max(e.visits.items(), key=lambda x: (x[1], -x[0]))
    if k < e.config.loop_visits:
        return None
    T = len(e.trajectory) - 1
    t = int(np.flatnonzero(e.trajectory == v)[0])
    return f"arrived at {e.viewpoint_ids[t]} {k} times ({e.distinct} distinct viewpoints in {T} actions)", (int(v), f"visited {k} times")


def _misc(e: Evidence):
    """Rule 10: everything else."""
    T = len(e.trajectory) - 1
    how = f"STOPped at {e.at(T)} with {'a' if e.reported[T].any() else 'no'} report of the {e.category}" if e.stopped else f"ran out of steps after {T} actions"
    return f"{how}, {e.dts[T]:.1f} m from the success region; no rule applies", None


RULES: dict[str, Rule] = dict(zip(MODES, (_false_detection, _missed_detection, _commitment, _last_mile, _attention, _stairs, _trapped, _explore, _loop, _misc)))
"""Each mode's rule, in priority order: ``rule(evidence) -> (reason, mark) | None``."""


def classify_evidence(e: Evidence) -> tuple[str, str, tuple[int, str] | None]:
    """(mode, reason, mark) of one failed episode: the first rule of :data:`RULES` that holds."""
    for mode, rule in RULES.items():
        hit = rule(e)
        if hit is not None:
            return mode, hit[0], hit[1]
    raise AssertionError("misc always holds")  # pragma: no cover


# ----- the analysis of a split ------------------------------------------------------------------------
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


class FailureAnalysis:
    """The failure rules bound to a set-up object-search task and its houses (module docstring).

    Args:
        task: a set-up :class:`~langnav.tasks.objectnav.task.ObjectNavTask`.
        config: the thresholds (default :class:`FailureConfig`).
        houses: the task's houses (default: rebuilt from its ``synth`` config, as ``task.setup`` built them).
    """

    def __init__(self, task: ObjectNavTask, config: FailureConfig | None = None, houses: Sequence[House] | None = None) -> None:
        from langnav.config import validate

        self.task = task
        self.config = validate(config or FailureConfig())
        if houses is None:
            from langnav.world.houses.synth import build_houses

            houses = build_houses(task.config.synth).houses
        self.houses = {h.name: h for h in houses}
        self._truth: dict[int, HouseTruth] = {}

    def truth(self, scan: int) -> HouseTruth:
        """The ground truth of scan ``scan`` of the task's world (computed once)."""
        if scan in self._truth:
            return self._truth[scan]
        from langnav.features.procedural import ProceduralFeatures
        from langnav.tasks.objectnav.coverage import visibility
        from langnav.tasks.objectnav.detector import true_detections, true_distances
        from langnav.world.houses.priors import load_priors

        task = self.task
        name = task.world.scan_names[scan]
        house = self.houses.get(name)
        if house is None or not np.array_equal(house.scan.viewpoints, task.world.scans[scan].viewpoints):
            raise LangnavError(f"house {name}: the house generator builds another house than the task's; use the langnav the checkpoint was made with")
        priors = load_priors(task.config.synth.priors)
        store = ProceduralFeatures([house], priors)
        keep = [list(priors.categories).index(c) for c in task.categories]
        in_view = true_detections(store.raw(name), priors)[..., keep] > 0
        distance = true_distances(house, store.boxes(name), priors)[..., keep]
        table = task.coverage_tables[scan] if task.coverage_tables[scan] is not None else visibility(house)
        self._truth[scan] = HouseTruth(house, int(task.world.offsets[scan]), in_view, distance, table)
        return self._truth[scan]

    def traces(self, episodes: Sequence[ObjectNavEpisode], trajectories: Sequence[np.ndarray], stopped: np.ndarray) -> list[EpisodeTrace]:
        """Episodes with their trajectories, whether they STOPped and the task's detector outputs along them."""
        task = self.task
        out = []
        for ep, traj, stop in zip(episodes, trajectories, np.asarray(stopped, bool)):
            traj = np.asarray(traj, np.int64)
            slot = np.full(len(traj), self.slot(ep))
            out.append(EpisodeTrace(ep, traj, bool(stop), task.goal_shares(traj, slot), task.goals.goal_proximity(traj, slot)))
        return out

    def slot(self, episode: ObjectNavEpisode) -> int:
        """The goal slot of an episode of the houses' own objects."""
        if episode.inserted >= 0:
            raise LangnavError(f"episode {episode.episode_id}: a THDA inserted-object goal; the failure analysis covers the houses' own objects (the house annotations know no inserted ones)")
        return self.task.cat_index[episode.category]

    def evidence(self, trace: EpisodeTrace) -> Evidence:
        """What the rules read of one episode (its detector outputs must be usable)."""
        task, ep = self.task, trace.episode
        traj = np.asarray(trace.trajectory, np.int64)
        s = task.world.scan_index(ep.scan)
        truth = self.truth(s)
        c = self.slot(ep)
        local = traj - truth.offset
        slots = np.full(len(traj), c)
        share = np.asarray(trace.shares, np.float64)
        house = truth.house
        floor, kind = np.asarray(house.vp_floor), np.asarray(house.vp_kind)
        success_local = task.data.success[(s, c)] - truth.offset
        pos = house.scan.positions
        arrivals = traj[np.concatenate([[True], traj[1:] != traj[:-1]])]
        dist = truth.distance[local, :, c]
        return Evidence(
            episode=ep, trajectory=traj, stopped=trace.stopped, viewpoint_ids=task.world.viewpoint_ids(traj),
            dts=np.asarray(task.dts(traj, slots), np.float64), success=np.asarray(task.is_success(traj, slots), bool),
            share=share, proximity=np.asarray(trace.proximity, np.float64), reported=share > self.config.detected_share,
            in_view=truth.in_view[local, :, c], near=dist <= task.config.data.success_distance_m, true_distance=dist,
            start_floor=int(floor[local[0]]), goal_floors={int(f) for f in floor[success_local]},
            floors_stood={int(floor[v]) for v in local if kind[v] != "stair"},
            coverage=float(truth.visibility[local].any(0).mean()), distinct=len(set(traj.tolist())),
            radius_m=float(np.linalg.norm(pos[local] - pos[local[0]], axis=1).max()),
            visits={int(v): int(k) for v, k in Counter(arrivals.tolist()).items()}, config=self.config,
        )  # fmt: skip

    def classify(self, trace: EpisodeTrace) -> Verdict:
        """The verdict of one episode: success, unclassified (with the fault) or its failure mode."""
        task, ep = self.task, trace.episode
        traj = np.asarray(trace.trajectory, np.int64)
        last = traj[-1:]
        if trace.stopped and bool(task.is_success(last, np.array([self.slot(ep)]))[0]):
            return Verdict(ep.episode_id, SUCCESS, "STOPped at a success viewpoint", episode=ep, trajectory=traj)
        fault = detector_fault(trace)
        if fault is not None:
            return Verdict(ep.episode_id, UNCLASSIFIED, fault, episode=ep, trajectory=traj)
        e = self.evidence(trace)
        mode, reason, mark = classify_evidence(e)
        t0 = e.first_seen
        facts = {
            "house": ep.scan, "category": ep.category, "stopped": e.stopped, "actions": len(traj) - 1,
            "start_dts_m": float(e.dts[0]), "final_dts_m": float(e.dts[-1]), "min_dts_m": float(e.dts.min()),
            "first_seen_step": t0, "visited_success": bool(e.success.any()), "coverage": e.coverage,
            "distinct_viewpoints": e.distinct, "max_visits": max(e.visits.values()),
        }  # fmt: skip
        return Verdict(ep.episode_id, mode, reason, facts, mark, ep, traj)

    def analyse(self, split: str, traces: Sequence[EpisodeTrace]) -> SplitFailures:
        """Verdicts of every episode of a split and the table (module docstring)."""
        cfg = self.config
        verdicts = [self.classify(t) for t in traces]
        index = {m: k for k, m in enumerate(MODES)}
        codes = np.array([-1 if v.mode == SUCCESS else -2 if v.mode == UNCLASSIFIED else index[v.mode] for v in verdicts], np.int64)
        rows, sr, sr_ci, empty = bootstrap_table(codes, len(MODES), resamples=cfg.resamples, seed=cfg.seed, confidence=cfg.confidence)
        return SplitFailures(split, verdicts, dict(zip(MODES, rows)), sr, sr_ci, empty, cfg)

    def analyse_split(self, split: str, trajectories: Sequence[np.ndarray], stopped: np.ndarray) -> SplitFailures:
        """:meth:`analyse` of a split's episodes from their trajectories (``env.trajectory_indices()``)."""
        episodes = self.task.splits[split]
        if len(trajectories) != len(episodes) or len(stopped) != len(episodes):
            raise LangnavError(f"split {split} has {len(episodes)} episodes, got {len(trajectories)} trajectories and {len(stopped)} STOP flags")
        return self.analyse(split, self.traces(episodes, trajectories, stopped))

    # ----- maps --------------------------------------------------------------------------------
    def sample_map(self, split: str, verdict: Verdict) -> np.ndarray:
        """The top-down map of one failed episode: its path, the goal's instances and success
        viewpoints, the mark of its rule, and its mode and reason as the caption."""
        from langnav.tasks.objectnav.maps import goal_map

        task, ep, traj = self.task, verdict.episode, verdict.trajectory
        if ep is None or traj is None:
            raise LangnavError(f"episode {verdict.episode_id}: a verdict without its episode and trajectory has no map")
        s = task.world.scan_index(ep.scan)
        truth = self.truth(s)
        success = task.data.success[(s, self.slot(ep))] - truth.offset
        marks = [(verdict.mark[0] - truth.offset, verdict.mark[1])] if verdict.mark else []
        end = "STOPped" if verdict.facts.get("stopped") else "ran out of steps"
        caption = f"{split} episode {ep.episode_id} in {ep.scan}: find the {ep.category} ({end}) - {MODE_TITLES[verdict.mode]}: {verdict.reason}"
        return goal_map(truth.house, (traj - truth.offset).tolist(), category=ep.category, success=success.tolist(), marks=marks, caption=caption)


# ----- the report --------------------------------------------------------------------------------------
def _pct(x: float | None) -> str:
    """A share as a percentage with one decimal, ``—`` when there is none."""
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


class FailureReport:
    """The report folder of ``--failures DIR``: rewritten after each split is analysed.

    Args:
        analysis: the rules bound to the task.
        folder: where ``failures.md``, ``failures.json`` and the maps go.
        splits: every split the report will hold (maps are ``<mode>.png`` for one split,
            ``<split>_<mode>.png`` for several).
        source: what was analysed (the agent or the results file), for the report's heading.
    """

    def __init__(self, analysis: FailureAnalysis, folder: Path, splits: Sequence[str], source: str) -> None:
        from langnav.outdir import claim_folder

        self.analysis, self.folder, self.splits, self.source = analysis, Path(folder), list(splits), source
        self.results: dict[str, SplitFailures] = {}
        self.maps: dict[str, dict[str, tuple[str, str]]] = {}
        # An earlier langnav report here is cleared at the first write, a folder of other files refused now.
        claim_folder(self.folder, "report", "--failures")
        self._manifest: Any = None

    def files(self) -> list[str]:
        """Every file name the report may write (for the check that no other output or input is one)."""
        return ["failures.md", "failures.json", *(self.map_name(split, mode) for split in self.splits for mode in MODES)]

    def _record(self, *names: str) -> None:
        """List ``names`` in the folder's marker before they are written (the first call clears
        the earlier report: :mod:`langnav.outdir`)."""
        from langnav.outdir import start_folder

        if self._manifest is None:
            self._manifest = start_folder(self.folder, "report", self.analysis.task.name, "--failures")
        if not set(names) <= self._manifest.files:
            self._manifest.add(*names)
            self._manifest.save()

    def map_name(self, split: str, mode: str) -> str:
        """The file name of a mode's sample map."""
        return f"{mode}.png" if len(self.splits) <= 1 else f"{split}_{mode}.png"

    def add(self, split: str, trajectories: Sequence[np.ndarray], stopped: np.ndarray, traces: Sequence[EpisodeTrace] | None = None) -> SplitFailures:
        """Analyse a split (from its trajectories, or from ready ``traces``), draw its maps and rewrite the report."""
        from langnav.world.houses.render import write_image

        a = self.analysis
        episodes = a.task.splits[split]
        if traces is None:
            if len(trajectories) != len(episodes):
                raise LangnavError(f"split {split} has {len(episodes)} episodes, got {len(trajectories)} trajectories")
            traces = a.traces(episodes, trajectories, stopped)
        result = a.analyse(split, traces)
        self.results[split] = result
        self._record()
        rng = np.random.default_rng([a.config.seed, self.splits.index(split) if split in self.splits else len(self.splits)])
        self.maps[split] = {}
        for mode in MODES:
            of_mode = [v for v in result.failures if v.mode == mode]
            if not of_mode:
                continue
            v = of_mode[int(rng.integers(len(of_mode)))]
            name = self.map_name(split, mode)
            self._record(name)
            write_image(self.folder / name, a.sample_map(split, v))
            self.maps[split][mode] = (name, v.episode_id)
        self.write()
        return result

    def to_json(self) -> dict[str, Any]:
        """``failures.json``: what was analysed, the settings, and per split the table and the failures."""
        task = self.analysis.task
        out: dict[str, Any] = {
            "source": self.source, "detector": task.config.task.detector, "modes": list(MODES),
            "config": dataclasses.asdict(self.analysis.config), "splits": {},
        }  # fmt: skip
        for split, r in self.results.items():
            j = r.to_json()
            for mode, row in j["modes"].items():
                name, sample = self.maps[split].get(mode, (None, None))
                row.update(map=name, sample=sample)
            out["splits"][split] = j
        return out

    def markdown(self) -> str:
        """``failures.md``: one table per split, the rules and the unclassified episodes."""
        task = self.analysis.task
        cfg = self.analysis.config
        conf = f"{100 * cfg.confidence:g} %"
        lines = [
            "# Failure modes of object search", "",
            f"{self.source}; detector: {task.config.task.detector}. Share of the classified failures per mode with a "
            f"{conf} percentile bootstrap interval over episodes ({cfg.resamples:,} resamples, seed {cfg.seed}); "
            "rules: `langnav/tasks/objectnav/failures.py`, tried in the order of the table.", "",
        ]  # fmt: skip
        for split, r in self.results.items():
            failed = r.n - sum(v.mode == SUCCESS for v in r.verdicts)
            lines += [f"## {split}", "", f"{r.n} episodes, SR {_pct(r.sr)} % ({conf} CI {_pct(r.sr_ci[0])}–{_pct(r.sr_ci[1])}); {failed} failures, {len(r.failures)} classified.", ""]
            lines += [f"| mode | what | failures | share % | {conf} CI | sample map |", "|---|---|---:|---:|---|---|"]
            for mode, row in r.table.items():
                name, sample = self.maps.get(split, {}).get(mode, (None, None))
                half = f" ± {_pct((row.ci_high - row.ci_low) / 2)}" if row.ci_low is not None else ""
                ci = f"{_pct(row.ci_low)}–{_pct(row.ci_high)}" if row.ci_low is not None else "—"
                link = f"[{sample}]({name})" if name else "—"
                lines.append(f"| {MODE_TITLES[mode]} | {MODE_SUMMARIES[mode]} | {row.count} | {_pct(row.share)}{half} | {ci} | {link} |")
            if r.unclassified:
                lines += ["", f"**{len(r.unclassified)} failed episode{'' if len(r.unclassified) == 1 else 's'} without usable detector outputs, not classified:**", ""]
                lines += [f"- {v.episode_id}: {v.reason}" for v in r.unclassified]
            lines.append("")
        lines += [
            "Settings: " + ", ".join(f"`{k}` {v}" for k, v in dataclasses.asdict(cfg).items() if k not in ("resamples", "confidence", "seed")) + ".", "",
        ]  # fmt: skip
        return "\n".join(lines)

    def write(self) -> list[Path]:
        """Write ``failures.md`` and ``failures.json``; returns their paths."""
        from langnav.io import write_json, write_text

        self._record("failures.md", "failures.json")
        return [write_text(self.folder / "failures.md", self.markdown()), write_json(self.folder / "failures.json", self.to_json(), indent=2)]


def summary_line(r: SplitFailures) -> str:
    """One line for the terminal: the split, SR and the modes by share."""
    parts = [f"{MODE_TITLES[m]} {_pct(row.share)} %" for m, row in sorted(r.table.items(), key=lambda x: -(x[1].share or 0)) if row.count]
    extra = f", {len(r.unclassified)} unclassified (no detector outputs)" if r.unclassified else ""
    return f"{r.split} failures: {len(r.failures)} classified of {r.n} episodes (SR {_pct(r.sr)} %){extra}: " + (", ".join(parts) or "none")


# ----- results files ------------------------------------------------------------------------------------
def read_results(task: ObjectNavTask, split: str, path: str | Path) -> tuple[list[np.ndarray], np.ndarray]:
    """Trajectories (global viewpoints) and STOP flags of a split's episodes from a results file
    written by ``langnav eval objectnav --results`` (R2R format). An episode STOPped when it has
    fewer moves than the step limit (the env records every action but STOP). Errors name the file
    and the record: instr_ids that are no episode of the split (and which split or task they may
    belong to), episodes without a trajectory, unknown viewpoints, a wrong start, a jump between
    non-adjacent viewpoints, more moves than the step limit."""
    from langnav.tasks.kit.results import load_results

    file = str(path)
    results = load_results(path)
    world = task.world
    episodes = task.splits[split]
    by_id = {e.episode_id: (s, e) for s, eps in task.splits.items() for e in eps}

    def starts_right(k: str) -> bool:  # the trajectory starts at the start of the episode of that id
        return k in by_id and results[k][0][0] == world.viewpoint_id(by_id[k][1].start)

    ids = {e.episode_id for e in episodes}
    unknown = [k for k in results if k not in ids]
    if unknown:
        head = f"{len(unknown)} of its {len(results)} instr_ids are no episode of objectnav split {split} (first: {', '.join(unknown[:3])})"
        if all(starts_right(k) for k in unknown):
            others = Counter(by_id[k][0] for k in unknown)
            listed = ", ".join(f"{s} ({n})" for s, n in others.most_common())
            raise DataError(f"{head}; they are episodes of {listed}: pass --split {others.most_common(1)[0][0]}", file=file)
        strangers = sum(k not in by_id for k in unknown)
        why = f"{strangers} are no objectnav episode of this config at all" if strangers else "their trajectories do not start where the objectnav episodes of those ids start"
        raise DataError(f"{head}; {why}: is it a results file of another task, or of another config (checkpoint)?", file=file)
    wrong = [k for k in results if not starts_right(k)]
    if wrong:
        e = by_id[wrong[0]][1]
        raise DataError(
            f"{len(wrong)} of its {len(results)} trajectories do not start at their objectnav episode's start (instr_id {wrong[0]} starts at {results[wrong[0]][0][0]}, "
            f"the episode at {world.viewpoint_id(e.start)} in {e.scan}): a results file of another task, or of another config (checkpoint)?", file=file,
        )  # fmt: skip
    missing = [e.episode_id for e in episodes if e.episode_id not in results]
    if missing:
        raise DataError(f"{len(missing)} of the {len(episodes)} episodes of split {split} have no trajectory (first: {', '.join(missing[:3])}); write the results of the whole split (--split {split} --results FILE)", file=file)
    max_steps = task.config.task.max_steps
    trajectories, stopped = [], []
    for e in episodes:
        traj = results[e.episode_id]
        rec = f"instr_id {e.episode_id}"
        try:
            g = np.array([world.global_index(e.scan, step[0], file=file, record=rec) for step in traj], np.int64)
        except DataError as err:
            raise DataError(f"{err.fault}: not a trajectory of this objectnav config's houses (a results file of another task or config?)", file=file, record=rec) from None
        k = world.first_jump(g, allow_repeats=True)
        if k is not None:
            raise DataError(f"step {k + 1} moves between non-adjacent viewpoints {traj[k][0]} -> {traj[k + 1][0]}", file=file, record=rec)
        if len(g) - 1 > max_steps:
            raise DataError(f"{len(g) - 1} actions, more than this config's step limit (task.max_steps {max_steps}): results of another config?", file=file, record=rec)
        trajectories.append(g)
        stopped.append(len(g) - 1 < max_steps)
    return trajectories, np.array(stopped, bool)


# ----- the CLI -------------------------------------------------------------------------------------------
def add_failure_options(parser: Any) -> None:
    """``--failures DIR``, ``--failures-from RESULTS``, ``--failures-set KEY=VALUE``."""
    parser.add_argument("--failures", type=Path, metavar="DIR", help="classify every failed episode into a failure mode and write DIR/failures.md, DIR/failures.json and one map per mode (DIR/<mode>.png)")
    parser.add_argument("--failures-from", type=Path, metavar="RESULTS", help="with --failures: classify the trajectories of a results file written by --results instead of running an agent (one --split; the houses and detector of --checkpoint, else of the default config)")
    parser.add_argument("--failures-set", action="append", default=[], metavar="KEY=VALUE", help="a threshold of the failure rules or the bootstrap, e.g. loop_visits=4 (keys: " + ", ".join(f.name for f in dataclasses.fields(FailureConfig)) + ")")


def failure_config(args: Any) -> FailureConfig:
    """The :class:`FailureConfig` of ``--failures-set``; an error naming a bad key or value."""
    from langnav.config import apply_overrides, parse_set, validate

    items = list(getattr(args, "failures_set", None) or [])
    if items and not getattr(args, "failures", None):
        raise LangnavError("--failures-set sets the failure analysis: give --failures DIR too")
    for item in items:
        if "=" not in item or not item.partition("=")[0].strip():
            raise LangnavError(f"--failures-set expects KEY=VALUE, got {item!r} (keys: {', '.join(f.name for f in dataclasses.fields(FailureConfig))})")
    return validate(apply_overrides(FailureConfig(), parse_set(items, "--failures-set"), source="--failures-set"), source="--failures-set")


def failures_from_setup(cls: type[ObjectNavTask], args: Any) -> tuple[ObjectNavTask, Callable[[str], dict[str, float]]]:
    """``--failures-from RESULTS``: the task of ``--checkpoint`` (or the default config) and a
    split evaluation that scores and classifies the file's trajectories."""
    from langnav.io import check_writable
    from langnav.tasks.objectnav.metrics import objectnav_metrics

    if not args.failures:
        raise LangnavError("--failures-from RESULTS classifies a results file: give --failures DIR for the report")
    if args.agent:
        raise LangnavError("--failures-from classifies a results file, no agent runs: drop --agent (give --checkpoint CKPT for a checkpoint's houses and detector)")
    if args.results:
        raise LangnavError("--failures-from reads trajectories, no agent runs to write --results: drop --results")
    if args.split is None or len(args.split) != 1:
        raise LangnavError("--failures-from takes one --split (the split the results file holds)")
    if not Path(args.failures_from).is_file():
        raise LangnavError(f"{args.failures_from}: no such results file")
    config = failure_config(args)
    check_writable(args.failures, folder=True)
    if args.checkpoint:
        task, _ = cls.from_checkpoint(args.checkpoint)
        source = f"results file {args.failures_from} (houses and detector of checkpoint {args.checkpoint})"
    else:
        task = cls()
        task.setup(None)
        source = f"results file {args.failures_from} (houses and detector of the default config)"
    report = FailureReport(FailureAnalysis(task, config), args.failures, args.split, source)
    check_report_paths(report, args)

    def evaluate(split: str) -> dict[str, float]:
        trajectories, stopped = read_results(task, split, args.failures_from)
        metrics = objectnav_metrics(task.data, task.splits[split], trajectories, stopped)
        print(summary_line(report.add(split, trajectories, stopped)))
        print(f"wrote the failure report to {report.folder / 'failures.md'}")
        return metrics

    return task, evaluate


def check_report_paths(report: FailureReport, args: Any) -> None:
    """No other output (``--metrics``, ``--results``) and no input of the command is a file of
    the ``--failures`` report."""
    from langnav.io import check_distinct

    inputs = {flag: getattr(args, dest, None) for dest, flag in (("checkpoint", "--checkpoint"), ("failures_from", "--failures-from"), ("verifier", "--verifier"))}
    outputs = {"--metrics": getattr(args, "metrics", None), "--results": getattr(args, "results", None), "--failures": [report.folder / n for n in report.files()]}
    check_distinct(inputs, outputs)


def with_failures(task: ObjectNavTask, args: Any, run: Callable[[str], tuple[Any, np.ndarray]], source: str, config: FailureConfig) -> Callable[[str], dict[str, float]]:
    """A split evaluation that runs the agent (``run(split) -> (env, stopped)``), scores it (and
    writes ``--results``) and adds the split to the ``--failures`` report."""
    splits = args.split or task.eval_splits()
    report = FailureReport(FailureAnalysis(task, config), args.failures, splits, source)
    check_report_paths(report, args)

    def evaluate(split: str) -> dict[str, float]:
        env, stopped = run(split)
        metrics = task.score(split, env, stopped, args.results)
        print(summary_line(report.add(split, env.trajectory_indices(), stopped)))
        print(f"wrote the failure report to {report.folder / 'failures.md'}")
        return metrics

    return evaluate
