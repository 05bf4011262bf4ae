"""Per-episode results files (langnav/tasks/kit/episode_results.py): the round trip (non-finite values
as null), pairing two results by episode id, and every fault of a file as one DataError naming the
file, the record (split, metric, index) and what is wrong."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from langnav.errors import DataError, LangnavError
from langnav.tasks.kit.episode_results import FORMAT, VERSION, EpisodeResults, paired, read_episodes, write_episodes


def results(ids=("a_0", "b_0", "c_0"), **metrics) -> EpisodeResults:
    return EpisodeResults.of(ids, metrics or {"SR": [1.0, 0.0, 1.0], "SPL": [0.5, 0.0, 0.25]})


def body(**split) -> dict:
    """A valid file's content, its one split (``val``) replaced by ``split`` keys."""
    record = {"ids": ["a_0", "b_0", "c_0"], "metrics": {"SR": [1, 0, 1.0], "NE": [0.5, None, 2.0]}, **split}
    return {"format": FORMAT, "version": VERSION, "task": "r2r", "splits": {"val": record}}


# ----- the round trip ----------------------------------------------------------------------------------
def test_round_trip_keeps_ids_order_and_values(tmp_path: Path) -> None:
    val = results()
    test = EpisodeResults.of(["z", "y"], {"accuracy": np.array([True, False]), "kind": np.array([1, 0])})
    path = write_episodes(tmp_path / "e.json", "r2r", {"val": val, "test": test})
    read = read_episodes(path, task="r2r")
    assert read.task == "r2r" and list(read.splits) == ["val", "test"]
    assert read.split("val").ids == ("a_0", "b_0", "c_0") and read.split("test").ids == ("z", "y")
    for name in ("val", "test"):
        for metric, column in (val if name == "val" else test).metrics.items():
            assert np.array_equal(read.split(name).column(metric), column)  # floats written as repr: exact
    assert read.split("test").column("accuracy").dtype == np.float64
    assert [p.name for p in tmp_path.iterdir()] == ["e.json"]  # atomic: no temporary file left


def test_non_finite_values_are_null_and_read_back_as_nan(tmp_path: Path) -> None:
    path = write_episodes(tmp_path / "e.json", "r2r", {"val": results(NE=[math.inf, math.nan, 1.5])})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text)["splits"]["val"]["metrics"]["NE"] == [None, None, 1.5]
    ne = read_episodes(path).split("val").column("NE")
    assert np.isnan(ne[:2]).all() and ne[2] == 1.5


def test_the_header_is_the_documented_one(tmp_path: Path) -> None:
    data = json.loads(write_episodes(tmp_path / "e.json", "speaker", {"val_seen": results()}).read_text())
    assert {k: data[k] for k in ("format", "version", "task")} == {"format": "langnav-episodes", "version": 1, "task": "speaker"}
    assert data["splits"]["val_seen"] == {"ids": ["a_0", "b_0", "c_0"], "metrics": {"SR": [1.0, 0.0, 1.0], "SPL": [0.5, 0.0, 0.25]}}


def test_missing_split_and_metric_are_named(tmp_path: Path) -> None:
    read = read_episodes(write_episodes(tmp_path / "e.json", "r2r", {"val": results()}))
    with pytest.raises(LangnavError, match=r"no split 'test'; the file holds: val"):
        read.split("test")
    with pytest.raises(LangnavError, match=r"no per-episode metric 'CLS'; these results hold: SR, SPL"):
        read.split("val").column("CLS")


def test_writing_nothing_is_refused(tmp_path: Path) -> None:
    with pytest.raises(LangnavError, match="no split"):
        write_episodes(tmp_path / "e.json", "r2r", {})
    assert not (tmp_path / "e.json").exists()


# ----- results built in code ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("ids", "metrics", "fault"),
    [
        (["a", "a"], {"SR": [1, 0]}, r"task t, split val, ids\[1\]: duplicate episode id 'a' \(also ids\[0\]\)"),
        (["a", ""], {"SR": [1, 0]}, r"task t, split val, ids\[1\]: an episode id must be a non-empty string"),
        (["a", 3], {"SR": [1, 0]}, r"ids\[1\]: an episode id must be a non-empty string, not 3"),
        (["a", "b"], {"SR": [1, 0, 1]}, r"task t, split val, metric 'SR': 3 values for 2 episode ids"),
        (["a", "b"], {"SR": ["1", "0"]}, r"task t, split val, metric 'SR': values must be numbers"),
    ],
)
def test_bad_results_in_code_are_refused(ids, metrics, fault) -> None:
    with pytest.raises(DataError, match=fault):
        EpisodeResults.of(ids, metrics, record="task t, split val")


# ----- pairing -----------------------------------------------------------------------------------------
def test_paired_gives_the_common_episodes_in_the_first_order() -> None:
    a = EpisodeResults.of(["e1", "e2", "e3", "e4"], {"SR": [1, 0, 1, 0]})
    b = EpisodeResults.of(["e5", "e3", "e1", "e2"], {"SR": [1, 1, 0, 1], "SPL": [0.5, 0.4, 0.0, 0.3]})
    p = paired(a, b, "SR")
    assert p.ids == ("e1", "e2", "e3")
    assert p.a.tolist() == [1.0, 0.0, 1.0] and p.b.tolist() == [0.0, 1.0, 1.0]
    assert (p.only_a, p.only_b) == (1, 1)


def test_paired_refuses_results_with_no_common_episode() -> None:
    a, b = EpisodeResults.of(["e1"], {"SR": [1]}), EpisodeResults.of(["f1", "f2"], {"SR": [0, 1]})
    with pytest.raises(LangnavError, match=r"seed 0 and seed 1 share no episode id \(1 episodes, first id 'e1'; 2 episodes, first id 'f1'\)"):
        paired(a, b, "SR", names=("seed 0", "seed 1"))


def test_paired_names_the_results_that_lack_the_metric() -> None:
    a, b = EpisodeResults.of(["e1"], {"SR": [1], "SPL": [1]}), EpisodeResults.of(["e1"], {"SR": [0]})
    with pytest.raises(LangnavError, match=r"B: no per-episode metric 'SPL'; it holds: SR"):
        paired(a, b, "SPL")


# ----- bad files: one DataError naming the file, the record and the fault -----------------------------
BAD = {
    "not JSON": ("{", None, r"not valid JSON"),
    "not an object": ("[]", None, r"expected a JSON object"),
    "another format": ({**body(), "format": "langnav-run"}, None, r"not a per-episode results file: 'format' is 'langnav-run'"),
    "no format": ({k: v for k, v in body().items() if k != "format"}, None, r"'format' is None"),
    "another version": ({**body(), "version": 2}, None, r"'version' is 2; this langnav reads version 1"),
    "version true": ({**body(), "version": True}, None, r"'version' is True"),
    "unknown key": ({**body(), "seed": 3}, None, r"unknown key 'seed'"),
    "no task": ({**body(), "task": ""}, None, r"'task' must name the task"),
    "splits a list": ({**body(), "splits": []}, None, r"'splits' must be a non-empty object"),
    "no split": ({**body(), "splits": {}}, None, r"'splits' must be a non-empty object"),
    "split a list": ({**body(), "splits": {"val": []}}, "split 'val'", r"expected an object"),
    "no ids": ({**body(), "splits": {"val": {"metrics": {}}}}, "split 'val'", r"missing 'ids'"),
    "no metrics": ({**body(), "splits": {"val": {"ids": []}}}, "split 'val'", r"missing 'metrics'"),
    "unknown split key": (body(n=3), "split 'val'", r"unknown key 'n'"),
    "ids an object": (body(ids={"a": 1}), "split 'val'", r"'ids' must be a list"),
    "id a number": (body(ids=["a_0", 7, "c_0"]), r"split 'val', ids\[1\]", r"an episode id must be a non-empty string, not 7"),
    "empty id": (body(ids=["a_0", "", "c_0"]), r"split 'val', ids\[1\]", r"non-empty string"),
    "duplicate id": (body(ids=["a_0", "b_0", "a_0"]), r"split 'val', ids\[2\]", r"duplicate episode id 'a_0' \(also ids\[0\]\)"),
    "metrics a list": (body(metrics=[1, 0, 1]), "split 'val'", r"'metrics' must be an object"),
    "empty metric name": (body(metrics={"": [1, 0, 1]}), "split 'val', metric ''", r"non-empty string"),
    "values an object": (body(metrics={"SR": {"a_0": 1}}), "split 'val', metric 'SR'", r"expected a list of one number"),
    "fewer values": (body(metrics={"SR": [1, 0]}), "split 'val', metric 'SR'", r"2 values for 3 episode ids"),
    "more values": (body(metrics={"SR": [1, 0, 1, 1]}), "split 'val', metric 'SR'", r"4 values for 3 episode ids"),
    "a string value": (body(metrics={"SR": [1, "0", 1]}), r"split 'val', metric 'SR'\[1\]", r"'0' is not a number"),
    "a bool value": (body(metrics={"SR": [1, 0, True]}), r"split 'val', metric 'SR'\[2\]", r"True is not a number"),
    "a list value": (body(metrics={"SR": [[1], 0, 1]}), r"split 'val', metric 'SR'\[0\]", r"\[1\] is not a number"),
    "a huge number": ('{"format": "langnav-episodes", "version": 1, "task": "r2r", "splits": {"val": {"ids": ["a"], "metrics": {"SR": [' + "9" * 400 + "]}}}}", r"split 'val', metric 'SR'\[0\]", r"too large"),
    "a NaN literal": ('{"format": "langnav-episodes", "version": 1, "task": "r2r", "splits": {"val": {"ids": ["a"], "metrics": {"NE": [NaN]}}}}', r"split 'val', metric 'NE'\[0\]", r"nan is not a finite number"),
    "an Infinity literal": ('{"format": "langnav-episodes", "version": 1, "task": "r2r", "splits": {"val": {"ids": ["a"], "metrics": {"NE": [Infinity]}}}}', r"split 'val', metric 'NE'\[0\]", r"inf is not a finite number"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_file_names_the_file_the_record_and_the_fault(case: str, tmp_path: Path) -> None:
    content, record, fault = BAD[case]
    path = tmp_path / "bad.episodes.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    with pytest.raises(DataError) as err:
        read_episodes(path)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message
    assert err.value.file == str(path)
    if record is not None:
        assert err.value.record is not None and re.fullmatch(record, err.value.record), message
    assert re.search(fault, err.value.fault), message
    assert "\n" not in message


def test_a_file_of_another_task_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "e.json"
    path.write_text(json.dumps(body()))
    with pytest.raises(DataError, match=rf"{path}: per-episode results of task 'r2r', not 'speaker'"):
        read_episodes(path, task="speaker")


def test_a_missing_file_is_a_data_error(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=rf"{tmp_path / 'none.json'}: cannot read per-episode results"):
        read_episodes(tmp_path / "none.json")
