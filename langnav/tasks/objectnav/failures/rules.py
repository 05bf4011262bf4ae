"""The failure modes of object search and the rules that classify a failed episode.

Every **failed** episode of a split (not a STOP at a success viewpoint:
:mod:`~langnav.tasks.objectnav.search.metrics`) gets exactly one mode, from its trajectory, whether it
STOPped, the detector's outputs along it and the house annotations. Successes get none; a failed
episode without usable detector outputs (missing, of the wrong shape, not finite or outside
[0, 1]) is **unclassified**: the report lists it with the reason, leaves it out of the mode shares
and classifies the rest.

**What the rules read.** The trajectory ``v_0 .. v_T`` (global viewpoints, ``v_0`` the start, one
entry per action but STOP: ``env.trajectory_indices()``); step ``t`` is position ``t`` in it.

* ``d(t)`` — geodesic distance from ``v_t`` to the nearest success viewpoint of the goal (DTS, m);
  a *success viewpoint* sees an instance of the goal category within the success distance
  (``data.success_distance_m``, straight line; :mod:`~langnav.tasks.objectnav.search.data`).
* ``reported(t, k)`` — the detector's share of the goal in view ``k`` of ``v_t``
  (``task.goal_shares``) exceeds ``detected_share``. The proximity ``1 / (1 + distance)`` of the
  detection (``task.goals.goal_proximity``) is read for the reasons (how far the detector said it
  was).
* ``in_view(t, k)`` — ground truth: an instance of the goal is truly in view ``k`` of ``v_t`` (its
  share in :func:`~langnav.tasks.objectnav.search.detector.true_detections` is positive); ``near(t, k)``
  — one is, within the success distance (:func:`~langnav.tasks.objectnav.search.detector.true_distances`).
  So ``v_t`` is a success viewpoint exactly when ``near(t, k)`` for some ``k``.
* ``seen(t)`` — the goal was **truly seen** at step t: ``reported(t, k) ∧ in_view(t, k)`` for some
  view ``k``; ``t0`` is the first such step (none: never truly seen).
* the floor of a viewpoint is the house's ``vp_floor``; *standing on* a floor means being at a
  viewpoint of it that is not part of a stair chain.
* coverage — the share of the house's viewpoints seen from the trajectory
  (:mod:`~langnav.tasks.objectnav.search.coverage`, what the exploration reward measures).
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
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np

from langnav.config import MAX_EPISODE_STEPS, NonNegFloat, Probability, Range, Seed
from langnav.tasks.objectnav.search.data import ObjectNavEpisode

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
