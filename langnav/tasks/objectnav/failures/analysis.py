"""The failure rules (:mod:`~langnav.tasks.objectnav.failures.rules`) bound to a set-up object-search
task: the houses' ground truth, the evidence of each episode, its verdict, a split's table
(:mod:`~langnav.tasks.objectnav.failures.statistics`) and the sample map of a failure."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.objectnav.failures.rules import MODE_TITLES, MODES, SUCCESS, UNCLASSIFIED, EpisodeTrace, Evidence, FailureConfig, Verdict, classify_evidence, detector_fault
from langnav.tasks.objectnav.failures.statistics import SplitFailures, bootstrap_table
from langnav.tasks.objectnav.search.data import ObjectNavEpisode

if TYPE_CHECKING:
    from langnav.tasks.objectnav.search.task import ObjectNavTask
    from langnav.world.houses.house import House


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
    """(n, n) :func:`~langnav.tasks.objectnav.search.coverage.visibility`."""


class FailureAnalysis:
    """The failure rules bound to a set-up object-search task and its houses (:mod:`~langnav.tasks.objectnav.failures.rules`).

    Args:
        task: a set-up :class:`~langnav.tasks.objectnav.search.task.ObjectNavTask`.
        config: the thresholds (default :class:`FailureConfig`).
        houses: the task's houses (default: rebuilt from its ``world`` config, as ``task.setup`` built them).
    """

    def __init__(self, task: ObjectNavTask, config: FailureConfig | None = None, houses: Sequence[House] | None = None) -> None:
        from langnav.config import validate

        self.task = task
        self.config = validate(config or FailureConfig())
        if houses is None:
            houses = task.build_houses().houses
        self.houses = {h.name: h for h in houses}
        self._truth: dict[int, HouseTruth] = {}

    def truth(self, scan: int) -> HouseTruth:
        """The ground truth of scan ``scan`` of the task's world (computed once)."""
        if scan in self._truth:
            return self._truth[scan]
        from langnav.features.procedural import ProceduralFeatures
        from langnav.tasks.objectnav.search.coverage import visibility
        from langnav.tasks.objectnav.search.detector import true_detections, true_distances
        from langnav.world.houses.priors import load_priors

        task = self.task
        name = task.world.scan_names[scan]
        house = self.houses.get(name)
        if house is None or not np.array_equal(house.scan.viewpoints, task.world.scans[scan].viewpoints):
            raise LangnavError(f"house {name}: the house generator builds another house than the task's; use the langnav the checkpoint was made with")
        priors = load_priors(task.config.world.priors)
        store = ProceduralFeatures([house], priors)
        keep = [list(priors.categories).index(c) for c in task.categories]
        in_view = true_detections(store.raw(name), priors)[..., keep] > 0
        distance = true_distances(house, store.boxes(name), priors)[..., keep]
        table = task.coverage_tables[scan] if task.coverage_tables[scan] is not None else visibility(house)
        if table.ndim == 3:  # frustum coverage: what any heading shows
            table = table.any(axis=1)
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
        """Verdicts of every episode of a split and the table (:mod:`~langnav.tasks.objectnav.failures.statistics`)."""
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
        from langnav.tasks.objectnav.search.maps import goal_map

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
