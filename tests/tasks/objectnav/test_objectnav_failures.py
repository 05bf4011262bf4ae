"""Failure modes of object search: each rule on a hand-built trajectory with hand-set detector
outputs in the tiny task, the priority order, the bootstrap interval against the normal
approximation and exact degenerate bounds, and ``langnav eval objectnav --failures`` writing the
report (checkpoint, random agent over two splits, a results file read back)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
from langnav.tasks.objectnav.failures.rules import MODES, SUCCESS, EpisodeTrace, FailureConfig
from langnav.tasks.objectnav.failures.statistics import bootstrap_table
from langnav.tasks.objectnav.search.task import ObjectNavTask
from langnav.world.routes import shortest_path
from tests.helpers.tiny import OBJECTNAV, objectnav_task, sets

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task()


@pytest.fixture(scope="module")
def analysis(task: ObjectNavTask) -> FailureAnalysis:
    return FailureAnalysis(task)


# ----- hand-built episodes ------------------------------------------------------------------------------
class Scene:
    """One (house, goal) of the tiny task with its ground truth, for building trajectories by hand."""

    def __init__(self, analysis: FailureAnalysis, scan: int, c: int) -> None:
        task = analysis.task
        self.analysis, self.task, self.scan, self.c = analysis, task, scan, c
        self.truth = analysis.truth(scan)
        self.lo = self.truth.offset
        self.n = task.world.scans[scan].num_viewpoints
        self.vps = self.lo + np.arange(self.n)
        self.name = task.world.scan_names[scan]
        self.category = task.categories[c]
        self.success = set(task.data.success[(scan, c)].tolist())
        self.dts = task.dts(self.vps, np.full(self.n, c))
        self.in_view = self.truth.in_view[:, :, c]
        self.floor = np.asarray(self.truth.house.vp_floor)
        self.kind = np.asarray(self.truth.house.vp_kind)

    def episode(self, start: int):
        from langnav.tasks.objectnav.search.data import ObjectNavEpisode

        return ObjectNavEpisode(episode_id="hand_0", split="hand", scan=self.name, start=int(start), heading=0.0, category=self.category, start_dts_m=float(self.dts[start - self.lo]))

    def neighbours(self, g: int) -> list[int]:
        w = self.task.world
        return [int(x) for x in w.neighbours[g] if x >= 0]

    def sees(self, g: int) -> bool:
        return bool(self.in_view[g - self.lo].any())

    def d(self, g: int) -> float:
        return float(self.dts[g - self.lo])

    def silent(self, traj) -> tuple[np.ndarray, np.ndarray]:
        """The detector reports nothing anywhere."""
        z = np.zeros((len(traj), 36))
        return z, z.copy()

    def truthful(self, traj) -> tuple[np.ndarray, np.ndarray]:
        """The detector reports exactly the views that truly show the goal (share 0.1, true distance)."""
        local = np.asarray(traj) - self.lo
        view = self.in_view[local]
        dist = self.truth.distance[local, :, self.c]
        return np.where(view, 0.1, 0.0), np.where(view, 1.0 / (1.0 + np.where(view, dist, 0.0)), 0.0)

    def mode(self, traj, stopped: bool, outputs, analysis: FailureAnalysis | None = None) -> str:
        traj = np.asarray(traj, np.int64)
        trace = EpisodeTrace(self.episode(traj[0]), traj, stopped, *outputs)
        return (analysis or self.analysis).classify(trace).mode


def scenes(analysis: FailureAnalysis):
    for s, c in sorted(analysis.task.data.success):
        yield Scene(analysis, s, c)


def blind_walk(scene: Scene, start: int, steps: int) -> list[int] | None:
    """A walk of distinct viewpoints of the start's floor from which the goal is never in view
    (None: there is none this long)."""
    path = [start]
    while len(path) <= steps:
        options = [v for v in scene.neighbours(path[-1]) if v not in path and not scene.sees(v) and scene.kind[v - scene.lo] != "stair" and scene.floor[v - scene.lo] == scene.floor[start - scene.lo]]
        if not options:
            return None
        path.append(options[0])
    return path


def blind_start(scene: Scene, steps: int = 4) -> tuple[int, list[int]]:
    """A viewpoint on a floor with a success viewpoint and a blind walk of ``steps`` from it."""
    floors = {int(scene.floor[v - scene.lo]) for v in scene.success}
    for g in scene.vps.tolist():
        if scene.floor[g - scene.lo] in floors and not scene.sees(g) and math.isfinite(scene.d(g)):
            walk = blind_walk(scene, g, steps)
            if walk:
                return g, walk
    raise LookupError("no blind start")


def find(analysis: FailureAnalysis, want):
    """The first (scene, value) for which ``want(scene)`` returns a value."""
    for scene in scenes(analysis):
        got = want(scene)
        if got is not None:
            return scene, got
    raise LookupError("no scene of the tiny task fits")


def route(scene: Scene, a: int, b: int) -> list[int]:
    return shortest_path(scene.task.world, a, b).tolist()


def approach(scene: Scene):
    """A start whose route to the nearest success viewpoint first shows the goal before the end,
    at least ``progress_m`` farther from the success region than the step before the end."""
    for g in scene.vps.tolist():
        d = scene.d(g)
        if not (math.isfinite(d) and d >= 5.0) or scene.sees(g):
            continue
        path = route(scene, g, int(scene.task.nearest_success(np.array([g]), np.array([scene.c]))[0]))
        seen = [t for t, v in enumerate(path) if scene.sees(v)]
        if seen and seen[0] < len(path) - 2 and scene.d(path[seen[0]]) - scene.d(path[-2]) >= 0.5 and scene.d(path[-2]) > 0:
            return path
    return None


# ----- the rules, one by one ----------------------------------------------------------------------------
def test_false_detection_and_a_stop_on_a_true_but_far_detection(analysis: FailureAnalysis) -> None:
    scene, (g, k) = find(analysis, lambda sc: next(((g, int(np.flatnonzero(~sc.in_view[g - sc.lo])[0])) for g in sc.vps.tolist() if g not in sc.success and math.isfinite(sc.d(g)) and sc.sees(g)), None))
    shares, prox = scene.silent([g])
    shares[0, k], prox[0, k] = 0.2, 0.5  # a report in a view that shows no instance
    assert scene.mode([g], True, (shares, prox)) == "false_detection"
    assert scene.mode([g], False, (shares, prox)) != "false_detection"  # no STOP, no false-detection failure
    # the same STOP on the views that truly show a (farther) instance is a premature stop: last mile
    assert scene.mode([g], True, scene.truthful([g])) == "last_mile"
    # and with a report in both, one of them true, the detection is not false either
    both = scene.truthful([g])
    both[0][0, k] = 0.2
    assert scene.mode([g], True, both) == "last_mile"


def test_missed_detection_at_a_success_viewpoint_and_in_view(analysis: FailureAnalysis) -> None:
    scene, path = find(analysis, approach)
    walk = path + [v for v in scene.neighbours(path[-1]) if v != path[-2]][:1]  # through the success viewpoint and on
    assert scene.mode(walk, False, scene.silent(walk)) == "missed_detection"
    assert scene.mode(walk, False, scene.truthful(walk)) != "missed_detection"
    # (b): truly in view on the way, never reported, no success viewpoint visited
    short = path[:-1]
    assert not any(v in scene.success for v in short)
    assert scene.mode(short, False, scene.silent(short)) == "missed_detection"
    # a report only in views that do not show it is still a miss
    shares, prox = scene.silent(short)
    local = np.asarray(short) - scene.lo
    shares[~scene.in_view[local]] = 0.05
    assert scene.mode(short, False, (shares, prox)) == "missed_detection"


def test_commitment_came_close_and_drove_away(analysis: FailureAnalysis) -> None:
    scene, path = find(analysis, approach)
    there_and_back = path + route(scene, path[-1], path[0])[1:]
    assert scene.mode(there_and_back, False, scene.truthful(there_and_back)) == "commitment"
    # standing at the success viewpoint (turning in place) until the step limit, never STOPping
    stay = path + [path[-1]]
    assert scene.mode(stay, False, scene.truthful(stay)) == "commitment"
    # one step short of it, then away: commitment when that is within commit_distance_m, else last mile
    near_and_back = path[:-1] + route(scene, path[-2], path[0])[1:]
    close = scene.d(path[-2])
    assert close > 0
    within = FailureAnalysis(scene.task, FailureConfig(commit_distance_m=close), houses=[scene.truth.house])
    short = FailureAnalysis(scene.task, FailureConfig(commit_distance_m=close - 0.01), houses=[scene.truth.house])
    assert scene.mode(near_and_back, False, scene.truthful(near_and_back), within) == "commitment"
    assert scene.mode(near_and_back, False, scene.truthful(near_and_back), short) == "last_mile"


def test_last_mile_got_closer_but_not_there(analysis: FailureAnalysis) -> None:
    scene, path = find(analysis, approach)
    short = path[:-1]  # ends at its closest approach, one step short
    assert scene.mode(short, False, scene.truthful(short)) == "last_mile"
    assert scene.mode(short, True, scene.truthful(short)) in ("last_mile", "false_detection")
    # reached a success viewpoint only with its last action (the step limit cut it there)
    assert scene.mode(path, False, scene.truthful(path)) == "last_mile"
    reason = analysis.classify(EpisodeTrace(scene.episode(path[0]), np.array(path), False, *scene.truthful(path))).reason
    assert "only with its last action" in reason


def test_attention_saw_it_and_walked_away(analysis: FailureAnalysis) -> None:
    def away(scene: Scene):
        for g in scene.vps.tolist():
            if g in scene.success or not scene.sees(g) or not math.isfinite(scene.d(g)):
                continue
            walk = [g]
            for _ in range(4):
                options = [v for v in scene.neighbours(walk[-1]) if scene.d(v) > scene.d(walk[-1]) and v not in walk]
                if not options:
                    break
                walk.append(max(options, key=scene.d))
            if len(walk) >= 3:
                return walk
        return None

    scene, walk = find(analysis, away)
    assert scene.mode(walk, False, scene.truthful(walk)) == "attention"
    # seen, then straight to the goal and back is not attention
    assert scene.mode(walk[::-1], False, scene.truthful(walk[::-1])) != "attention"


def test_stairs_goal_only_on_the_other_floor(analysis: FailureAnalysis) -> None:
    def other_floor(scene: Scene):
        floors = {int(scene.floor[v - scene.lo]) for v in scene.success}
        if len(set(scene.floor.tolist())) < 2 or len(floors) != 1:
            return None
        for g in scene.vps.tolist():
            if scene.floor[g - scene.lo] not in floors and scene.kind[g - scene.lo] != "stair" and math.isfinite(scene.d(g)):
                walk = blind_walk(scene, g, 3)
                if walk:
                    return walk
        return None

    scene, walk = find(analysis, other_floor)
    assert scene.mode(walk, False, scene.silent(walk)) == "stairs"
    # climbing to the goal's floor (and wandering there blind) is no stairs failure
    goal_floor = int(scene.floor[next(iter(scene.success)) - scene.lo])
    up = next(v for v in scene.vps.tolist() if scene.floor[v - scene.lo] == goal_floor and scene.kind[v - scene.lo] != "stair" and not scene.sees(v) and math.isfinite(scene.d(v)))
    climb = route(scene, walk[0], up)
    assert scene.mode(climb, False, scene.silent(climb)) not in ("stairs", "misc")  # missed_detection if it passes the goal
    assert scene.mode(climb, False, scene.truthful(climb)) not in ("stairs", "misc")


def _narrow(scene: Scene) -> tuple[int, list[int]] | None:
    """A blind start of a one-floor scene whose walk sees less than ``explore_coverage`` of the house."""
    if len(set(scene.floor.tolist())) != 1:
        return None
    g, walk = blind_start(scene)
    seen = float(scene.truth.visibility[np.asarray(walk) - scene.lo].any(0).mean())
    return (g, walk) if seen < FailureConfig().explore_coverage else None


def test_trapped_loop_explore_and_misc(analysis: FailureAnalysis) -> None:
    scene, (g, walk) = next((sc, found) for sc in scenes(analysis) if (found := _narrow(sc)) is not None)
    a, b = walk[0], walk[1]
    pace = [a, b] * 20 + [a]  # 40 actions between two viewpoints
    assert scene.mode(pace, False, scene.silent(pace)) == "trapped"
    assert scene.mode(pace, True, scene.silent(pace)) == "loop"  # it STOPped: not trapped, but it looped
    # a walk that leaves the start region but keeps coming back to it
    loop = walk + walk[-2::-1] + walk[1:] + walk[-2::-1]
    assert max(loop.count(v) for v in loop) >= 3
    assert scene.mode(loop, False, scene.silent(loop)) == "loop"
    # a blind walk without revisits: misc, or explore when its coverage counts as covering the house
    cover = float(scene.truth.visibility[np.asarray(walk) - scene.lo].any(0).mean())
    assert scene.mode(walk, True, scene.silent(walk)) == "misc"
    lenient = FailureAnalysis(scene.task, FailureConfig(explore_coverage=cover), houses=[scene.truth.house])
    assert scene.mode(walk, True, scene.silent(walk), lenient) == "explore"
    # the thresholds are settings: with loop_visits 10 no viewpoint of that walk is visited often enough
    assert scene.mode(loop, False, scene.silent(loop), FailureAnalysis(scene.task, FailureConfig(loop_visits=10), houses=[scene.truth.house])) == "misc"


def test_priority_and_successes(analysis: FailureAnalysis, task: ObjectNavTask) -> None:
    scene, path = find(analysis, approach)
    # came close, drove away and STOPped on a false detection: the STOP decides
    there_and_back = path + route(scene, path[-1], path[0])[1:]
    shares, prox = scene.truthful(there_and_back)
    last = np.asarray(there_and_back[-1]) - scene.lo
    free = np.flatnonzero(~scene.in_view[last])
    shares[-1], prox[-1] = 0.0, 0.0
    shares[-1, free[0]], prox[-1, free[0]] = 0.3, 0.4
    assert scene.mode(there_and_back, True, (shares, prox)) == "false_detection"
    assert scene.mode(there_and_back, False, (shares, prox)) == "commitment"
    # a STOP at a success viewpoint is a success, whatever the detector says
    assert scene.mode(path, True, scene.silent(path)) == SUCCESS
    env, stopped = task.baseline("val_unseen", "oracle", np.random.default_rng(0))
    result = analysis.analyse_split("val_unseen", env.trajectory_indices(), stopped)
    assert result.sr == 1.0 and not result.failures and all(row.count == 0 and row.share is None for row in result.table.values())


def test_every_failure_gets_exactly_one_mode(analysis: FailureAnalysis, task: ObjectNavTask) -> None:
    env, stopped = task.baseline("val_seen", "random", np.random.default_rng(1))
    r = analysis.analyse_split("val_seen", env.trajectory_indices(), stopped)
    sr = task.score("val_seen", env, stopped)["SR"]
    assert r.sr == pytest.approx(sr) and r.n == 20
    assert len(r.failures) == round(20 * (1 - sr)) and all(v.mode in MODES and v.reason for v in r.failures)
    assert sum(row.count for row in r.table.values()) == len(r.failures)
    assert sum(row.share for row in r.table.values() if row.share is not None) == pytest.approx(1.0)


# ----- the bootstrap ------------------------------------------------------------------------------------
def test_bootstrap_matches_the_normal_approximation() -> None:
    """400 failures, 100 of mode 0: share 0.25, 95 % CI ≈ 0.25 ± 1.96 √(0.25 · 0.75 / 400) = ± 0.0424."""
    codes = np.array([0] * 100 + [1] * 300)
    rows, sr, sr_ci, empty = bootstrap_table(codes, 3, resamples=10_000, seed=0)
    half = 1.96 * math.sqrt(0.25 * 0.75 / 400)
    assert rows[0].count == 100 and rows[0].share == 0.25
    assert rows[0].ci_low == pytest.approx(0.25 - half, abs=0.006) and rows[0].ci_high == pytest.approx(0.25 + half, abs=0.006)
    assert rows[1].ci_low == pytest.approx(0.75 - half, abs=0.006) and rows[1].ci_high == pytest.approx(0.75 + half, abs=0.006)
    assert (rows[2].count, rows[2].share, rows[2].ci_low, rows[2].ci_high) == (0, 0.0, 0.0, 0.0)
    assert sr == 0.0 and sr_ci == (0.0, 0.0) and empty == 0
    # seeded: the same draws every time, other draws with another seed
    assert bootstrap_table(codes, 3, resamples=10_000, seed=0)[0] == rows
    assert bootstrap_table(codes, 3, resamples=10_000, seed=1)[0][0].ci_low != rows[0].ci_low


def test_bootstrap_degenerate_cases_and_successes() -> None:
    rows, sr, sr_ci, _ = bootstrap_table(np.zeros(30, np.int64), 2, resamples=1000)
    assert (rows[0].share, rows[0].ci_low, rows[0].ci_high) == (1.0, 1.0, 1.0)
    assert (rows[1].share, rows[1].ci_low, rows[1].ci_high) == (0.0, 0.0, 0.0)
    # successes (-1) and unclassified failures (-2) count for SR, not for the mode shares
    codes = np.array([-1] * 300 + [-2] * 50 + [0] * 50 + [1] * 600)
    rows, sr, sr_ci, _ = bootstrap_table(codes, 2, resamples=10_000, seed=3)
    assert rows[0].share == pytest.approx(50 / 650) and sr == pytest.approx(0.3)
    half = 1.96 * math.sqrt(0.3 * 0.7 / 1000)
    assert sr_ci[0] == pytest.approx(0.3 - half, abs=0.005) and sr_ci[1] == pytest.approx(0.3 + half, abs=0.005)
    # only successes: no share, a count of resamples without failures
    rows, sr, _, empty = bootstrap_table(np.full(5, -1), 2, resamples=200)
    assert rows[0].share is None and sr == 1.0 and empty == 200


# ----- the CLI ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("failures") / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 16}}]"
    assert main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV), "--set", stage, "--set", "train.eval_every=1000"]) == 0
    return run / "checkpoints" / "best.pt"


def check_report(folder: Path, splits: list[str], n: int) -> dict:
    j = json.loads((folder / "failures.json").read_text())
    md = (folder / "failures.md").read_text()
    assert list(j["splits"]) == splits and j["modes"] == list(MODES) and j["config"]["resamples"] == 10_000
    for split, table in j["splits"].items():
        assert f"## {split}" in md and table["n"] == n
        assert sum(row["count"] for row in table["modes"].values()) == table["classified"] == len(table["episodes"])
        for mode, row in table["modes"].items():
            if row["count"]:
                assert (folder / row["map"]).read_bytes()[:8] == PNG_MAGIC and row["map"] in md
                assert row["ci_low"] <= row["share"] <= row["ci_high"]
            else:
                assert row["map"] is None
    return j


def test_eval_failures_with_a_checkpoint_and_a_results_file(checkpoint: Path, tmp_path: Path, capsys) -> None:
    out, results = tmp_path / "report", tmp_path / "val_unseen.json"
    code = main(["eval", "objectnav", "--checkpoint", str(checkpoint), "--split", "val_unseen", "--failures", str(out), "--results", str(results)])
    assert code == 0
    j = check_report(out, ["val_unseen"], 20)
    assert {p.name for p in out.glob("*.png")} == {f"{m}.png" for m, row in j["splits"]["val_unseen"]["modes"].items() if row["count"]}
    assert "val_unseen failures:" in capsys.readouterr().out
    # the same trajectories read back from the results file give the same verdicts
    again = tmp_path / "again"
    assert main(["eval", "objectnav", "--checkpoint", str(checkpoint), "--split", "val_unseen", "--failures", str(again), "--failures-from", str(results)]) == 0
    assert check_report(again, ["val_unseen"], 20)["splits"] == j["splits"]


def test_eval_failures_of_the_random_agent_over_two_splits(tmp_path: Path) -> None:
    """``--agent`` runs the default config (300 episodes a split): one table and map set per split."""
    out = tmp_path / "random"
    assert main(["eval", "objectnav", "--agent", "random", "--failures", str(out), "--failures-set", "loop_visits=4"]) == 0
    j = check_report(out, ["val_seen", "val_unseen", "test"], 300)  # the default splits: evaluation and report
    assert j["config"]["loop_visits"] == 4 and j["source"] == "baseline agent random (seed 0)" and j["detector"] == "noisy"
    names = {p.name for p in out.glob("*.png")}
    assert names == {row["map"] for t in j["splits"].values() for row in t["modes"].values() if row["map"]}
    assert all(n.startswith(("val_seen_", "val_unseen_", "test_")) for n in names)
    # the noisy detector's false detections are a large share of the random walk's failures
    assert j["splits"]["val_unseen"]["modes"]["false_detection"]["share"] > 0.1
