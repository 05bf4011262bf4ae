"""Tests for R2R data: loading episodes, results files, trajectory checks and baseline scores."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from langnav.errors import DataError, LangnavError
from langnav.tasks.metrics import SUMMARY_KEYS
from langnav.tasks.r2r.baselines import AGENTS, run_baseline
from langnav.tasks.kit.route_config import R2RTaskConfig
from langnav.tasks.kit.episodes import episode_indices, load_r2r, write_r2r
from langnav.tasks.kit.evaluate import evaluate_results, format_table
from langnav.tasks.kit.results import check_trajectories, load_results, match_results, write_results
from langnav.world import World, load_world
from langnav.world.generated import random_world
from langnav.world.routes import sample_routes

RADIUS = R2RTaskConfig().success_radius


@pytest.fixture(scope="module")
def world() -> World:
    return random_world(3, seed=11, cells=40)


@pytest.fixture(scope="module")
def items(world: World) -> list[dict]:
    """R2R path records on the generated world: 30 paths with 1..3 instructions each."""
    routes = sample_routes(world, 30, np.random.default_rng(0), min_hops=3, max_hops=6)
    out = []
    for k, r in enumerate(routes):
        out.append(
            {
                "scan": world.scan_name_of(int(r[0])),
                "path_id": 1000 + k,
                "path": world.viewpoint_ids(r),
                "heading": 0.1 * k,
                "distance": float(world.distance(r[:1], r[-1:])[0]),
                "instructions": [f"walk {j} of path {k}" for j in range(1 + k % 3)],
            }
        )
    return out


def write_json(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def mutate(items: list[dict], index: int, **changes) -> list[dict]:
    out = json.loads(json.dumps(items))
    for key, value in changes.items():
        if value is KeyError:
            out[index].pop(key)
        else:
            out[index][key] = value
    return out


def first_non_adjacent(world: World, scan: str, vp: str) -> str:
    s = world.scan(scan)
    i = s.index[vp]
    j = next(j for j in range(s.num_viewpoints) if j != i and not np.isin(j, s.neighbours[i]))
    return str(s.viewpoints[j])


# ----- loading R2R ----------------------------------------------------------------------------
def test_one_episode_per_instruction(tmp_path: Path, world: World, items: list[dict]) -> None:
    path = tmp_path / "R2R_gen.json"
    write_r2r(path, items)
    data = load_r2r(path, world)
    assert len(data) == sum(len(it["instructions"]) for it in items)
    assert data.skipped == []
    assert data.file == str(path)
    by_id = data.by_id()
    for it in items:
        for k, text in enumerate(it["instructions"]):
            e = by_id[f"{it['path_id']}_{k}"]
            assert e.instruction == text
            assert e.scan == it["scan"] and e.path == tuple(it["path"]) and e.path_id == str(it["path_id"])
            assert e.heading == pytest.approx(it["heading"]) and e.distance == pytest.approx(it["distance"])
            assert e.has_reference
    # episodes keep file order: path by path, instruction by instruction
    assert [e.instr_id for e in data.episodes[:3]] == ["1000_0", "1001_0", "1001_1"]
    starts, goals, refs = episode_indices(world, data.episodes)
    for e, s, g, r in zip(data.episodes, starts, goals, refs):
        assert world.viewpoint_id(int(s)) == e.path[0] and world.viewpoint_id(int(g)) == e.path[-1]
        assert world.viewpoint_ids(r) == list(e.path)


def test_load_without_world_and_string_path_ids(tmp_path: Path, items: list[dict]) -> None:
    raw = mutate(items, 0, path_id="abc", scan="notValidatedWithoutWorld")
    data = load_r2r(write_json(tmp_path / "r.json", raw))
    assert data.episodes[0].instr_id == "abc_0"
    assert data.episodes[0].scan == "notValidatedWithoutWorld"
    single = mutate(items, 0, instruction="one text")
    del single[0]["instructions"]
    assert load_r2r(write_json(tmp_path / "s.json", single)).episodes[0].instruction == "one text"


def test_test_split_with_only_start(tmp_path: Path, world: World, items: list[dict]) -> None:
    test_items = [{k: v for k, v in it.items() if k != "distance"} | {"path": it["path"][:1]} for it in items]
    data = load_r2r(write_json(tmp_path / "R2R_test.json", test_items), world)
    assert len(data) == sum(len(it["instructions"]) for it in items)
    assert not any(e.has_reference for e in data.episodes)
    assert all(e.distance is None for e in data.episodes)
    # baselines that need no goal run; the oracle refuses, naming an episode
    stop = run_baseline("stop", world, data.episodes)
    assert all(len(t) == 1 for t in stop.values())
    with pytest.raises(LangnavError, match="1000_0"):
        run_baseline("shortest", world, data.episodes)
    with pytest.raises(LangnavError, match="no reference paths"):
        evaluate_results(world, data.episodes, stop, success_radius=RADIUS)


BAD_RECORDS = {
    "missing_scan": (dict(scan=KeyError), r"'scan'"),
    "scan_not_string": (dict(scan=7), r"'scan'"),
    "unknown_scan": (dict(scan="noSuchScan"), r"unknown scan 'noSuchScan'"),
    "unknown_viewpoint": (dict(path=["__VP__", "noSuchViewpoint"]), r"unknown viewpoint 'noSuchViewpoint'"),
    "non_adjacent": (dict(path="__JUMP__"), r"path step 0 moves between non-adjacent viewpoints"),
    "heading_string": (dict(heading="north"), r"'heading' must be a finite number"),
    "heading_bool": (dict(heading=True), r"'heading' must be a finite number"),
    "heading_nan": (dict(heading=float("nan")), r"'heading' must be a finite number"),
    "path_empty": (dict(path=[]), r"'path' must be a non-empty list"),
    "path_id_missing": (dict(path_id=KeyError), r"'path_id'"),
    "instructions_empty": (dict(instructions=[]), r"'instructions'"),
    "distance_string": (dict(distance="far"), r"'distance' must be a number"),
}


@pytest.mark.parametrize("case", sorted(BAD_RECORDS))
def test_bad_record_names_file_and_item(tmp_path: Path, world: World, items: list[dict], case: str) -> None:
    changes, fault = BAD_RECORDS[case]
    changes = dict(changes)
    if changes.get("path") == "__JUMP__":
        start = items[4]["path"][0]
        changes["path"] = [start, first_non_adjacent(world, items[4]["scan"], start)]
    elif changes.get("path") == ["__VP__", "noSuchViewpoint"]:
        changes["path"] = [items[4]["path"][0], "noSuchViewpoint"]
    path = write_json(tmp_path / "R2R_bad.json", mutate(items, 4, **changes))
    with pytest.raises(DataError, match=fault) as info:
        load_r2r(path, world)
    msg = str(info.value)
    assert str(path) in msg
    assert "item 4" in msg, msg
    if case not in ("path_id_missing",):
        assert "path_id 1004" in msg, msg
    if case == "non_adjacent":
        assert changes["path"][0] in msg and changes["path"][1] in msg
    if case == "unknown_viewpoint":
        assert items[4]["scan"] in msg


def test_file_level_errors(tmp_path: Path, world: World, items: list[dict]) -> None:
    for content, fault in (("[{", "not valid JSON"), ('{"a": 1}', "expected a JSON list"), ("[1]", "expected an object")):
        path = write_json(tmp_path / "R2R_x.json", content)
        with pytest.raises(DataError, match=fault) as info:
            load_r2r(path, world)
        assert str(path) in str(info.value)
    with pytest.raises(DataError, match="cannot read R2R file") as info:
        load_r2r(tmp_path / "missing.json")
    assert "missing.json" in str(info.value)
    dup = items[:3] + [dict(items[1])]
    with pytest.raises(DataError, match="duplicate instr_id 1001_0") as info:
        load_r2r(write_json(tmp_path / "dup.json", dup), world)
    assert "item 3" in str(info.value)


def test_skip_invalid_counts_skipped(tmp_path: Path, world: World, items: list[dict]) -> None:
    bad = mutate(items, 2, scan="noSuchScan")
    bad = mutate(bad, 5, heading="x")
    bad[7] = "not an object"
    path = write_json(tmp_path / "R2R_some_bad.json", bad)
    with pytest.raises(DataError, match="item 2"):
        load_r2r(path, world)
    data = load_r2r(path, world, skip_invalid=True)
    assert len(data.skipped) == 3
    assert "item 2" in data.skipped[0] and "noSuchScan" in data.skipped[0]
    assert "item 5" in data.skipped[1] and "item 7" in data.skipped[2]
    assert all(str(path) in s for s in data.skipped)
    kept = [it for k, it in enumerate(items) if k not in (2, 5, 7)]
    assert len(data) == sum(len(it["instructions"]) for it in kept)
    assert not any(e.path_id in ("1002", "1005", "1007") for e in data.episodes)


# ----- results files ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def episodes(tmp_path_factory: pytest.TempPathFactory, world: World, items: list[dict]):
    path = tmp_path_factory.mktemp("r2r") / "R2R_gen.json"
    write_r2r(path, items)
    return load_r2r(path, world).episodes


def test_results_round_trip(tmp_path: Path, world: World, episodes) -> None:
    results = run_baseline("random", world, episodes, seed=3)
    assert set(results) == {e.instr_id for e in episodes}
    path = tmp_path / "results.json"
    write_results(path, results)
    raw = json.loads(path.read_text())
    assert isinstance(raw, list) and set(raw[0]) == {"instr_id", "trajectory"}
    assert load_results(path) == results
    a = evaluate_results(world, episodes, results, success_radius=RADIUS)
    b = evaluate_results(world, episodes, load_results(path), success_radius=RADIUS, file=str(path))
    assert a.summary == b.summary
    assert tuple(a.summary) == SUMMARY_KEYS


RESULT_FORMAT_ERRORS = {
    "not_json": ("[{", None, "not valid JSON"),
    "not_list": ({"instr_id": "1_0"}, None, "expected a JSON list"),
    "item_not_object": ([["1_0"]], "item 0", "expected an object with 'instr_id' and 'trajectory'"),
    "missing_trajectory": ([{"instr_id": "1_0"}], "item 0", "'trajectory'"),
    "instr_id_not_string": ([{"instr_id": 10, "trajectory": [["a", 0, 0]]}], "item 0", "'instr_id' must be a string"),
    "empty_trajectory": ([{"instr_id": "1_0", "trajectory": []}], "item 0 (instr_id 1_0)", "non-empty list"),
    "bad_step_length": ([{"instr_id": "1_0", "trajectory": [["a", 0, 0], ["b", 0]]}], "item 0 (instr_id 1_0)", "trajectory step 1"),
    "bad_step_types": ([{"instr_id": "1_0", "trajectory": [["a", "0", 0]]}], "item 0 (instr_id 1_0)", "trajectory step 0"),
    "bad_step_bool": ([{"instr_id": "1_0", "trajectory": [["a", 0, True]]}], "item 0 (instr_id 1_0)", "trajectory step 0"),
    "bad_step_vp": ([{"instr_id": "1_0", "trajectory": [[5, 0, 0]]}], "item 0 (instr_id 1_0)", "trajectory step 0"),
    "duplicate_instr_id": (
        [{"instr_id": "1_0", "trajectory": [["a", 0, 0]]}, {"instr_id": "1_0", "trajectory": [["a", 0, 0]]}],
        "item 1 (instr_id 1_0)",
        "duplicate instr_id",
    ),
}


@pytest.mark.parametrize("case", sorted(RESULT_FORMAT_ERRORS))
def test_load_results_format_errors(tmp_path: Path, case: str) -> None:
    content, record, fault = RESULT_FORMAT_ERRORS[case]
    path = write_json(tmp_path / "results.json", content)
    with pytest.raises(DataError, match=fault) as info:
        load_results(path)
    msg = str(info.value)
    assert str(path) in msg
    if record:
        assert record in msg, msg
    with pytest.raises(DataError, match="cannot read results file"):
        load_results(tmp_path / "absent.json")


def _shortest(world: World, episodes):
    return run_baseline("shortest", world, episodes)


def test_check_trajectories_start_and_jumps(world: World, episodes) -> None:
    results = _shortest(world, episodes)
    e = episodes[3]
    # accepted as is, and with consecutive repeats (turning in place)
    traj = results[e.instr_id]
    turned = [traj[0], [traj[0][0], 1.0, 0.0], [traj[0][0], 1.5, 0.5]] + traj[1:] + [traj[-1]]
    out = check_trajectories(world, [e], {e.instr_id: turned}, file="res.json")
    assert world.viewpoint_ids(out[0]) == [t[0] for t in turned]

    # not starting at the start
    wrong = [[e.path[1], 0.0, 0.0]] + traj[1:]
    with pytest.raises(DataError) as info:
        check_trajectories(world, [e], {e.instr_id: wrong}, file="res.json")
    msg = str(info.value)
    assert "res.json" in msg and e.instr_id in msg and e.path[0] in msg and e.path[1] in msg
    assert "starts at" in msg

    # a jump between non-adjacent viewpoints
    far = first_non_adjacent(world, e.scan, traj[1][0])
    jump = traj[:2] + [[far, 0.0, 0.0]]
    with pytest.raises(DataError, match="step 2 moves between non-adjacent viewpoints") as info:
        check_trajectories(world, [e], {e.instr_id: jump}, file="res.json")
    msg = str(info.value)
    assert e.instr_id in msg and traj[1][0] in msg and far in msg and "res.json" in msg

    # a viewpoint of another scan (or none at all)
    with pytest.raises(DataError, match="unknown viewpoint 'ghost'") as info:
        check_trajectories(world, [e], {e.instr_id: traj[:1] + [["ghost", 0, 0]]}, file="res.json")
    assert e.instr_id in str(info.value) and e.scan in str(info.value)


def test_match_results_missing_unknown(world: World, episodes) -> None:
    results = _shortest(world, episodes)
    partial = dict(results)
    gone = [episodes[0].instr_id, episodes[5].instr_id]
    for k in gone:
        del partial[k]
    partial["999999_0"] = results[episodes[1].instr_id]
    with pytest.raises(DataError) as info:
        match_results(partial, episodes, file="res.json")
    msg = str(info.value)
    assert "res.json" in msg and "2 instr_ids of the data have no trajectory" in msg
    assert all(k in msg for k in gone) and "999999_0" in msg and "1 instr_ids are not in the data" in msg
    scored, missing, unknown = match_results(partial, episodes, file="res.json", allow_partial=True)
    assert missing == gone and unknown == ["999999_0"]
    assert len(scored) == len(episodes) - 2
    ev = evaluate_results(world, episodes, partial, success_radius=RADIUS, allow_partial=True)
    assert ev.summary["n"] == len(episodes) - 2 and ev.missing == gone and ev.unknown == ["999999_0"]
    assert ev.summary["SR"] == 1.0
    with pytest.raises(LangnavError, match="nothing to score"):
        evaluate_results(world, episodes, {"999999_0": []}, success_radius=RADIUS, allow_partial=True)


def test_baselines_on_generated(world: World, episodes) -> None:
    shortest = evaluate_results(world, episodes, _shortest(world, episodes), success_radius=RADIUS).summary
    assert shortest["SR"] == 1.0 and shortest["NE"] == 0.0 and shortest["nDTW"] == pytest.approx(1.0)
    assert shortest["SPL"] == pytest.approx(1.0, abs=1e-6) and shortest["CLS"] == pytest.approx(1.0)
    stop = evaluate_results(world, episodes, run_baseline("stop", world, episodes), success_radius=RADIUS).summary
    assert stop["TL"] == 0.0 and stop["n"] == len(episodes)
    rnd = run_baseline("random", world, episodes, seed=1)
    cfg = R2RTaskConfig()
    for e in episodes:
        moves = len(rnd[e.instr_id]) - 1
        assert cfg.random_min_steps <= moves <= cfg.random_max_steps
    assert rnd == run_baseline("random", world, episodes, seed=1)
    assert rnd != run_baseline("random", world, episodes, seed=2)
    assert run_baseline("shortest", world, episodes, batch_size=7) == _shortest(world, episodes)
    with pytest.raises(LangnavError, match="unknown baseline agent 'oracle'"):
        run_baseline("oracle", world, episodes)
    assert set(AGENTS) == {"stop", "random", "shortest"}
    table = format_table(shortest, "title")
    assert table.splitlines()[0] == "title" and "SR" in table and "100.0" in table


# ----- real data -------------------------------------------------------------------------------------
@pytest.mark.realdata
def test_real_train_shortest_agent_is_perfect(real_world: World, r2r_train: Path) -> None:
    data = load_r2r(r2r_train, real_world)
    assert len(data) == 14039 and not data.skipped
    per_path: dict[str, list[str]] = {}
    for e in data.episodes:
        per_path.setdefault(e.path_id, []).append(e.instr_id)
    assert len(per_path) == 4675
    assert all(ids == [f"{p}_{k}" for k in range(len(ids))] for p, ids in per_path.items())
    results = run_baseline("shortest", real_world, data.episodes)
    s = evaluate_results(real_world, data.episodes, results, success_radius=RADIUS).summary
    assert s["n"] == 14039
    assert s["SR"] == 1.0
    assert s["SPL"] > 0.999
    assert s["nDTW"] == pytest.approx(1.0, abs=1e-9)
    assert s["NE"] == pytest.approx(0.0, abs=1e-6)
    assert s["OSR"] == 1.0


@pytest.mark.realdata
def test_real_val_seen_stop_agent_and_round_trip(tmp_path: Path, real_world: World, r2r_val_seen: Path) -> None:
    data = load_r2r(r2r_val_seen, real_world)
    assert len(data) == 1021
    stop = run_baseline("stop", real_world, data.episodes)
    s = evaluate_results(real_world, data.episodes, stop, success_radius=RADIUS).summary
    assert s["SR"] == 0.0 and s["TL"] == 0.0
    rnd = run_baseline("random", real_world, data.episodes, seed=0)
    path = tmp_path / "val_seen_random.json"
    write_results(path, rnd)
    back = load_results(path)
    assert back == rnd
    a = evaluate_results(real_world, data.episodes, rnd, success_radius=RADIUS).summary
    b = evaluate_results(real_world, data.episodes, back, success_radius=RADIUS, file=str(path)).summary
    assert a == b
    assert 0.0 <= a["SR"] < 0.5


@pytest.mark.realdata
def test_real_r2r_reference_distance_matches_graph(real_world: World, r2r_val_seen: Path) -> None:
    """R2R's ``distance`` field is the path length along the graph (a check of units and poses)."""
    data = load_r2r(r2r_val_seen, real_world)
    starts, goals, refs = episode_indices(real_world, data.episodes)
    lengths = np.array([np.linalg.norm(np.diff(real_world.positions[r], axis=0), axis=1).sum() for r in refs])
    given = np.array([e.distance for e in data.episodes])
    assert np.median(np.abs(lengths - given)) < 0.05
    assert math.isclose(float(np.mean(real_world.hops(starts, goals) >= 4)), 1.0, abs_tol=0.05)


def test_load_world_generated_dir_used_by_r2r(tmp_path: Path, world: World, items: list[dict]) -> None:
    """An R2R file validates against graphs written and read back as connectivity JSON."""
    from langnav.world import write_connectivity

    write_connectivity(world.scans, tmp_path / "conn")
    loaded = load_world(tmp_path / "conn")
    path = tmp_path / "R2R_gen.json"
    write_r2r(path, items)
    assert len(load_r2r(path, loaded)) == len(load_r2r(path, world))
