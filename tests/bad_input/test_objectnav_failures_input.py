"""The object-search failure analysis on bad input: a results file of another split or another task,
one with episodes missing, unknown viewpoints, jumps or more moves than the step limit, flags that do
not go together and bad threshold settings each give one clear error naming the culprit; episodes
without usable detector outputs are named in the report and the rest are classified."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from langnav.config import ConfigError, apply_overrides, parse_set
from langnav.errors import DataError
from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
from langnav.tasks.objectnav.failures.report import FailureReport
from langnav.tasks.objectnav.failures.results import read_results
from langnav.tasks.objectnav.failures.rules import MODES, UNCLASSIFIED, detector_fault
from langnav.tasks.objectnav.search.task import ObjectNavTask
from tests.helpers.tiny import objectnav_task

from .conftest import assert_clear_error, assert_nothing_written, run_cli

FAULT = "objectnav failures"


@pytest.fixture(scope="module")
def task() -> ObjectNavTask:
    return objectnav_task()


@pytest.fixture(scope="module")
def results(task: ObjectNavTask, tmp_path_factory) -> dict[str, Path]:
    """Results files of the random agent on val_seen and val_unseen (R2R format, as --results writes them)."""
    folder = tmp_path_factory.mktemp("failure-results")
    out = {}
    for split in ("val_seen", "val_unseen"):
        env, stopped = task.baseline(split, "random", np.random.default_rng(0))
        task.score(split, env, stopped, folder / f"{split}.json")
        out[split] = folder / f"{split}.json"
    return out


def edited(path: Path, tmp_path: Path, edit) -> Path:
    items = json.loads(path.read_text())
    edit(items)
    out = tmp_path / "edited.json"
    out.write_text(json.dumps(items))
    return out


def one_line(err: pytest.ExceptionInfo, *culprits: str) -> str:
    text = str(err.value)
    assert "\n" not in text, text
    for c in culprits:
        assert c in text, f"{c!r} not in {text!r}"
    return text


# ----- results files -------------------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
def test_results_of_another_split_name_the_split(task, results) -> None:
    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", results["val_seen"])
    one_line(err, str(results["val_seen"]), "20 of its 20 instr_ids are no episode of objectnav split val_unseen", "val_seen (20)", "pass --split val_seen")


@pytest.mark.fault(FAULT, expect="error")
def test_results_of_another_task_through_the_cli(tmp_path: Path, capsys) -> None:
    """A real R2R results file (``langnav eval r2r --agent shortest --results``): its ids look like
    objectnav train ids, its trajectories start elsewhere."""
    r2r = tmp_path / "r2r.json"
    code, _, _ = run_cli(["eval", "r2r", "--agent", "shortest", "--results", r2r], capsys)
    assert code == 0
    report = tmp_path / "report"
    code, _, err = run_cli(["eval", "objectnav", "--split", "val_unseen", "--failures", report, "--failures-from", r2r], capsys)
    line = assert_clear_error(code, err, str(r2r), "no episode of objectnav split val_unseen", "another task")
    assert "pass --split" not in line
    code, _, err = run_cli(["eval", "objectnav", "--split", "train", "--failures", report, "--failures-from", r2r], capsys)
    assert_clear_error(code, err, str(r2r), "do not start at their objectnav episode's start", "instr_id 0_0", "another task")
    assert_nothing_written(tmp_path, {"r2r.json"})


@pytest.mark.fault(FAULT, expect="error")
def test_ids_of_no_objectnav_episode(task, results, tmp_path) -> None:
    path = edited(results["val_unseen"], tmp_path, lambda items: items.append({"instr_id": "r2r_4332_0", "trajectory": items[0]["trajectory"]}))
    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", path)
    one_line(err, "1 of its 21 instr_ids", "r2r_4332_0", "1 are no objectnav episode of this config at all", "another task")


@pytest.mark.fault(FAULT, expect="error")
def test_missing_episodes(task, results, tmp_path) -> None:
    path = edited(results["val_unseen"], tmp_path, lambda items: items.pop(3))
    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", path)
    one_line(err, "1 of the 20 episodes of split val_unseen have no trajectory", task.splits["val_unseen"][3].episode_id, "--split val_unseen --results FILE")
    empty = tmp_path / "empty.json"
    empty.write_text("[]")
    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", empty)
    one_line(err, "20 of the 20 episodes")


@pytest.mark.fault(FAULT, expect="error")
def test_wrong_start_unknown_viewpoint_and_jump(task, results, tmp_path) -> None:
    items = json.loads(results["val_unseen"].read_text())
    k = next(i for i, it in enumerate(items) if len(it["trajectory"]) >= 3 and it["trajectory"][2][0] != it["trajectory"][0][0])
    iid = items[k]["instr_id"]

    def swap_start(items):
        items[k]["trajectory"][0][0] = items[k]["trajectory"][2][0]

    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", edited(results["val_unseen"], tmp_path, swap_start))
    one_line(err, f"instr_id {iid} starts at", "another task")

    def unknown(items):
        items[k]["trajectory"][1][0] = "not_a_viewpoint"

    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", edited(results["val_unseen"], tmp_path, unknown))
    one_line(err, f"instr_id {iid}", "unknown viewpoint 'not_a_viewpoint'", "another task or config")

    def jump(items):
        t = items[k]["trajectory"]
        far = next(step for it in items if it["instr_id"] != iid for step in it["trajectory"] if step[0] not in [s[0] for s in t])
        t.insert(1, list(far))

    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", edited(results["val_unseen"], tmp_path, jump))
    one_line(err, f"instr_id {iid}", "step 1 moves between non-adjacent viewpoints")


@pytest.mark.fault(FAULT, expect="error")
def test_more_moves_than_the_step_limit(task, results, tmp_path) -> None:
    items = json.loads(results["val_unseen"].read_text())
    k = next(i for i, it in enumerate(items) if len(it["trajectory"]) >= 2)
    a, b = items[k]["trajectory"][:2]
    items[k]["trajectory"] = [a, b] * 21  # 41 moves, the limit is 40
    path = tmp_path / "long.json"
    path.write_text(json.dumps(items))
    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", path)
    one_line(err, f"instr_id {items[k]['instr_id']}", "41 actions", "task.max_steps 40")


@pytest.mark.fault(FAULT, expect="result")
def test_stop_flags_are_read_back_from_the_trajectory_lengths(task, results) -> None:
    env, stopped = task.baseline("val_unseen", "random", np.random.default_rng(0))
    trajectories, read = read_results(task, "val_unseen", results["val_unseen"])
    assert np.array_equal(read, stopped)
    assert all(np.array_equal(a, b) for a, b in zip(trajectories, env.trajectory_indices()))


@pytest.mark.fault(FAULT, expect="error")
def test_malformed_results_file(task, tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('[{"instr_id": "4300_0"}]')
    with pytest.raises(DataError) as err:
        read_results(task, "val_unseen", path)
    one_line(err, str(path), "item 0", "'trajectory'")


# ----- detector outputs ----------------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="result")
def test_episodes_without_detector_outputs_are_named_and_the_rest_classified(task, tmp_path) -> None:
    env, stopped = task.baseline("val_unseen", "random", np.random.default_rng(0))
    analysis = FailureAnalysis(task)
    traces = analysis.traces(task.splits["val_unseen"], env.trajectory_indices(), stopped)
    failed = [i for i, t in enumerate(traces) if analysis.classify(t).mode in MODES]
    a, b, c = failed[:3]
    traces[a].shares = None
    traces[b].proximity = traces[b].proximity.copy()
    traces[b].proximity[0, 5] = np.nan
    traces[c].shares = traces[c].shares[:-1]
    report = FailureReport(analysis, tmp_path / "report", ["val_unseen"], "test")
    r = report.add("val_unseen", [], stopped, traces=traces)
    ids = [traces[i].episode.episode_id for i in (a, b, c)]
    assert [v.episode_id for v in r.unclassified] == ids and all(v.mode == UNCLASSIFIED for v in r.unclassified)
    reasons = {v.episode_id: v.reason for v in r.unclassified}
    assert reasons[ids[0]] == "no detector outputs (shares missing)"
    assert "proximity at step 0, view 5 is nan" in reasons[ids[1]]
    assert "expected (" in reasons[ids[2]] and "one panorama per trajectory step" in reasons[ids[2]]
    assert len(r.failures) == len(failed) - 3 and sum(row.count for row in r.table.values()) == len(failed) - 3
    md = (tmp_path / "report" / "failures.md").read_text()
    assert "3 failed episodes without usable detector outputs, not classified" in md and all(f"- {i}: " in md for i in ids)
    j = json.loads((tmp_path / "report" / "failures.json").read_text())["splits"]["val_unseen"]
    assert [u["episode_id"] for u in j["unclassified"]] == ids and j["classified"] == len(failed) - 3 and j["failures"] == len(failed)


# ----- flags and settings --------------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(
    "args, message",
    [
        (["--split", "val_unseen", "--failures-from", "r.json"], "--failures-from RESULTS classifies a results file: give --failures DIR"),
        (["--agent", "random", "--split", "val_unseen", "--failures", "out", "--failures-from", "r.json"], "drop --agent"),
        (["--split", "val_unseen", "--split", "val_seen", "--failures", "out", "--failures-from", "r.json"], "--failures-from takes one --split"),
        (["--split", "val_unseen", "--failures", "out", "--failures-from", "missing.json"], "missing.json: no such results file"),
        (["--agent", "random", "--failures-set", "loop_visits=4"], "give --failures DIR too"),
        (["--agent", "random", "--failures", "out", "--failures-set", "loop_visit=4"], "loop_visits"),
        (["--agent", "random", "--failures", "out", "--failures-set", "loop_visits=1"], "loop_visits"),
        (["--agent", "random", "--failures", "out", "--failures-set", "explore_coverage=1.5"], "explore_coverage"),
        (["--agent", "random", "--failures", "out", "--failures-set", "resamples"], "--failures-set expects KEY=VALUE, got 'resamples'"),
    ],
)
def test_flags_that_do_not_go_together(args, message, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r.json").write_text("[]")
    code, _, err = run_cli(["eval", "objectnav", *args], capsys)
    assert_clear_error(code, err, message)
    assert_nothing_written(tmp_path, {"r.json"})


@pytest.mark.fault(FAULT, expect="error")
def test_report_folder_that_is_a_file(tmp_path, capsys) -> None:
    (tmp_path / "report").write_text("x")
    code, _, err = run_cli(["eval", "objectnav", "--agent", "random", "--failures", tmp_path / "report"], capsys)
    assert_clear_error(code, err, str(tmp_path / "report"), "not a folder")


@pytest.mark.fault(FAULT, expect="error")
def test_unknown_setting_names_the_nearest() -> None:
    from langnav.tasks.objectnav.failures.rules import FailureConfig

    with pytest.raises(ConfigError, match="trapped_viewpoints"):
        apply_overrides(FailureConfig(), parse_set(["trapped_viewpoint=3"]))


@pytest.mark.fault(FAULT, expect="result")
def test_shares_above_one_from_overlapping_boxes_are_classified(task) -> None:
    """A view's share is the sum of its boxes' areas, so overlapping boxes give more than 1: that is
    a detector output like any other, not a fault (a proximity above 1 is)."""
    env, stopped = task.baseline("val_unseen", "random", np.random.default_rng(0))
    analysis = FailureAnalysis(task)
    traces = analysis.traces(task.splits["val_unseen"], env.trajectory_indices(), stopped)
    t = traces[0]
    t.shares = t.shares.copy()
    t.shares[0, 3] = 1.4
    assert detector_fault(t) is None
    t.proximity = t.proximity.copy()
    t.proximity[0, 3] = 1.25
    assert "proximity at step 0, view 3 is 1.25, not a number in [0, 1]" in detector_fault(t)
