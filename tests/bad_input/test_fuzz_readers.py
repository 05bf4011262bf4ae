"""Property-based fuzzing of two readers: the results-file scorer (``langnav eval r2r --results``)
and the connectivity reader. Arbitrary or mutated JSON gives a correct result or a
:class:`~langnav.errors.LangnavError` naming the file, never another exception.

Example counts are kept small for CI; ``LANGNAV_FUZZ_EXAMPLES=5000`` fuzzes deeper."""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from langnav.errors import LangnavError
from langnav.tasks.r2r.baselines import run_baseline
from langnav.tasks.kit.evaluate import evaluate_results
from langnav.tasks.kit.results import load_results, write_results
from langnav.tasks.r2r.synthetic import routes_to_episodes
from langnav.world import World
from langnav.world.connectivity import dump_connectivity, load_scan
from langnav.world.generated import random_world
from langnav.world.routes import sample_routes

from .conftest import assert_clear_error, run_cli

FUZZ = settings(max_examples=int(os.environ.get("LANGNAV_FUZZ_EXAMPLES", "80")), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**20), 10**20) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12,
)
ODD_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, 10**400, 1e308, -0.0, True, None, "0.5", [], {}])


# ----- results files ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scored():
    world = random_world(2, seed=0, cells=15)
    rng = np.random.default_rng(0)
    episodes = routes_to_episodes(world, sample_routes(world, 6, rng, min_hops=2, max_hops=4), rng)
    results = run_baseline("random", world, episodes, seed=0)
    base = evaluate_results(world, episodes, results, success_radius=3.0).summary
    items = [{"instr_id": k, "trajectory": v} for k, v in results.items()]
    return world, episodes, items, base


def score_file(world, episodes, path: Path):
    """What ``langnav eval r2r --results`` does with the file: (summary, None) or (None, error)."""
    try:
        results = load_results(path)
        ev = evaluate_results(world, episodes, results, success_radius=3.0, file=str(path))
    except LangnavError as err:
        return None, err
    return ev.summary, None


def check_outcome(summary, err, path: Path, n_max: int) -> None:
    if err is not None:
        assert str(path) in str(err), f"error does not name the file: {err}"
        assert "\n" not in str(err)
        return
    assert 1 <= summary["n"] <= n_max
    for key, value in summary.items():
        assert math.isfinite(value), (key, value)
        if key not in ("n", "NE", "TL"):
            assert 0.0 <= value <= 1.0, (key, value)
    json.dumps(summary, allow_nan=False)


MUTATIONS = ["drop key", "replace value", "odd heading", "odd elevation", "viewpoint", "jump", "step shape", "duplicate", "other id", "drop item", "wrap"]


@st.composite
def mutated_results(draw, items: list[dict], world: World):
    items = copy.deepcopy(items)
    for _ in range(draw(st.integers(1, 3))):
        if not isinstance(items, list):  # wrapped: nothing to mutate inside
            break
        kind = draw(st.sampled_from(MUTATIONS))
        i = draw(st.integers(0, len(items) - 1)) if items else 0
        if not items or not isinstance(items[i], dict):
            items.append(draw(json_values))
            continue
        item = items[i]
        traj = item.get("trajectory")
        t = draw(st.integers(0, len(traj) - 1)) if isinstance(traj, list) and traj else 0
        step = traj[t] if isinstance(traj, list) and traj and isinstance(traj[t], list) and len(traj[t]) == 3 else None
        if kind == "drop key":
            item.pop(draw(st.sampled_from(["instr_id", "trajectory"])), None)
        elif kind == "replace value":
            item[draw(st.sampled_from(["instr_id", "trajectory"]))] = draw(json_values)
        elif kind in ("odd heading", "odd elevation") and step is not None:
            step[1 if kind == "odd heading" else 2] = draw(ODD_NUMBERS | st.floats())
        elif kind == "viewpoint" and step is not None:
            step[0] = draw(st.sampled_from(world.viewpoint_ids(np.arange(world.num_viewpoints))) | st.text(max_size=8))
        elif kind == "jump" and isinstance(traj, list):
            traj.insert(t, [world.viewpoint_id(draw(st.integers(0, world.num_viewpoints - 1))), 0.0, 0.0])
        elif kind == "step shape" and isinstance(traj, list) and traj:
            traj[t] = draw(json_values)
        elif kind == "duplicate":
            items.append(copy.deepcopy(item))
        elif kind == "other id":
            item["instr_id"] = draw(st.sampled_from(["999_0", "", "0_0", "1_0"]) | st.text(max_size=6))
        elif kind == "drop item":
            items.pop(i)
        elif kind == "wrap":
            items = draw(st.sampled_from([{"results": items}, [items], None, "text"]))
    return items


@pytest.mark.fault("results files (fuzz)")
@FUZZ
@given(data=st.data())
def test_fuzz_mutated_results(scored, tmp_path_factory, data) -> None:
    world, episodes, items, base = scored
    bad = data.draw(mutated_results(items, world))
    path = tmp_path_factory.mktemp("res") / "results.json"
    path.write_text(json.dumps(bad, allow_nan=True, default=str) if data.draw(st.booleans()) else json.dumps(bad, allow_nan=True, default=str)[: data.draw(st.integers(0, 400))])
    summary, err = score_file(world, episodes, path)
    check_outcome(summary, err, path, len(episodes))


@pytest.mark.fault("results files (fuzz)")
@FUZZ
@given(value=json_values)
def test_fuzz_arbitrary_json_results(scored, tmp_path_factory, value) -> None:
    world, episodes, _, _ = scored
    path = tmp_path_factory.mktemp("res") / "results.json"
    path.write_text(json.dumps(value, allow_nan=True))
    summary, err = score_file(world, episodes, path)
    check_outcome(summary, err, path, len(episodes))


@pytest.mark.fault("results files (fuzz)")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=200))
def test_fuzz_random_bytes_results(scored, tmp_path_factory, blob: bytes) -> None:
    world, episodes, _, _ = scored
    path = tmp_path_factory.mktemp("res") / "results.json"
    path.write_bytes(blob)
    summary, err = score_file(world, episodes, path)
    check_outcome(summary, err, path, len(episodes))


@pytest.mark.fault("results files (fuzz)", expect="result")
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(angles=st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=2, max_size=2))
def test_fuzz_finite_angles_do_not_change_the_score(scored, tmp_path_factory, angles) -> None:
    """Headings and elevations play no part in the metrics: any finite values give the same score."""
    world, episodes, items, base = scored
    items = copy.deepcopy(items)
    for item in items:
        for step in item["trajectory"]:
            step[1], step[2] = angles
    path = tmp_path_factory.mktemp("res") / "results.json"
    path.write_text(json.dumps(items, allow_nan=False))
    summary, err = score_file(world, episodes, path)
    assert err is None and summary == base


@pytest.mark.fault("results files (fuzz)")
@pytest.mark.parametrize("value, text", [(math.nan, "NaN"), (math.inf, "Infinity"), (-math.inf, "-Infinity")], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("where", [1, 2], ids=["heading", "elevation"])
def test_cli_rejects_non_finite_angles(tmp_path: Path, capsys, value: float, text: str, where: int) -> None:
    base = tmp_path / "base.json"
    flags = ["--gen-scans", "2", "--gen-episodes", "8"]
    code, _, err = run_cli(["eval", "r2r", "--agent", "shortest", "--results", base, *flags], capsys)
    assert code == 0, err
    json.loads(base.read_text())  # strict JSON
    items = json.loads(base.read_text())
    items[3]["trajectory"][1][where] = value
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(items))
    assert text in bad.read_text()
    code, out, err = run_cli(["eval", "r2r", "--results", bad, *flags], capsys)
    line = assert_clear_error(code, err, str(bad), f"instr_id {items[3]['instr_id']}", "trajectory step 1", "non-finite")
    assert ("heading" if where == 1 else "elevation") in line


@pytest.mark.fault("results files (fuzz)")
def test_writing_non_finite_angles_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    with pytest.raises(LangnavError, match=r"r\.json: instr_id 1_0: trajectory step 0 .*finite heading and elevation; nothing written"):
        write_results(path, {"0_0": [["a", 0.0, 0.0]], "1_0": [["b", math.nan, 0.0]]})
    assert not path.exists() and not list(tmp_path.iterdir())
    write_results(path, {"0_0": [["a", 0.5, -0.1]]})
    assert json.loads(path.read_text()) == [{"instr_id": "0_0", "trajectory": [["a", 0.5, -0.1]]}]


# ----- connectivity files ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def connectivity_items() -> list[dict]:
    return dump_connectivity(random_world(1, seed=2, cells=8).scans[0])


CONN_MUTATIONS = ["drop key", "replace value", "pose entry", "flag", "flags length", "included", "height", "duplicate id", "drop item", "add item", "wrap"]


@st.composite
def mutated_connectivity(draw, items: list[dict]):
    items = copy.deepcopy(items)
    keys = ["image_id", "pose", "included", "unobstructed", "visible", "height"]
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(CONN_MUTATIONS))
        if not isinstance(items, list) or not items:
            return items
        i = draw(st.integers(0, len(items) - 1))
        item = items[i]
        if not isinstance(item, dict):
            continue
        if kind == "drop key":
            item.pop(draw(st.sampled_from(keys)), None)
        elif kind == "replace value":
            item[draw(st.sampled_from(keys))] = draw(json_values)
        elif kind == "pose entry" and isinstance(item.get("pose"), list) and item["pose"]:
            item["pose"][draw(st.integers(0, len(item["pose"]) - 1))] = draw(ODD_NUMBERS | st.floats() | st.integers(-(10**30), 10**30))
        elif kind == "flag" and isinstance(item.get("unobstructed"), list) and item["unobstructed"]:
            key = draw(st.sampled_from(["unobstructed", "visible"]))
            if isinstance(item.get(key), list) and item[key]:
                item[key][draw(st.integers(0, len(item[key]) - 1))] = draw(st.sampled_from([0, 1, "false", "true", None, [], 1.0]) | st.booleans())
        elif kind == "flags length" and isinstance(item.get("visible"), list):
            item["visible"] = item["visible"][: draw(st.integers(0, len(item["visible"])))] + draw(st.lists(st.booleans(), max_size=2))
        elif kind == "included":
            item["included"] = draw(st.sampled_from([False, 0, 1, "true", None]) | st.booleans())
        elif kind == "height":
            item["height"] = draw(ODD_NUMBERS | st.floats())
        elif kind == "duplicate id" and len(items) > 1 and isinstance(items[(i + 1) % len(items)], dict):
            item["image_id"] = items[(i + 1) % len(items)].get("image_id")
        elif kind == "drop item":
            items.pop(i)
        elif kind == "add item":
            items.append(draw(json_values))
        elif kind == "wrap":
            items = draw(st.sampled_from([{"items": items}, [items], None, []]))
    return items


def read_connectivity(path: Path):
    try:
        return load_scan(path, cache=False), None
    except LangnavError as err:
        return None, err


def check_scan(scan, err, path: Path, items) -> None:
    if err is not None:
        assert str(path) in str(err), f"error does not name the file: {err}"
        assert "\n" not in str(err)
        return
    n = scan.num_viewpoints
    included = [it["image_id"] for it in items if it["included"] is True]
    assert list(map(str, scan.viewpoints)) == included
    assert np.isfinite(scan.positions).all() and np.isfinite(scan.heights).all()
    assert scan.edges.size == 0 or (scan.edges.min() >= 0 and scan.edges.max() < n and (scan.edges[:, 0] < scan.edges[:, 1]).all())
    world = World([scan])  # usable: the env's tables build
    assert (world.distance(np.arange(n), np.arange(n)) == 0).all()
    assert (scan.distances >= 0).all()


@pytest.mark.fault("connectivity files (fuzz)")
@FUZZ
@given(data=st.data())
def test_fuzz_mutated_connectivity(connectivity_items, tmp_path_factory, data) -> None:
    bad = data.draw(mutated_connectivity(connectivity_items))
    path = tmp_path_factory.mktemp("conn") / "fuzz_connectivity.json"
    text = json.dumps(bad, allow_nan=True)
    if data.draw(st.booleans()):
        text = text[: data.draw(st.integers(0, len(text)))]
    path.write_text(text)
    scan, err = read_connectivity(path)
    check_scan(scan, err, path, bad)


@pytest.mark.fault("connectivity files (fuzz)")
@FUZZ
@given(value=json_values)
def test_fuzz_arbitrary_json_connectivity(tmp_path_factory, value) -> None:
    path = tmp_path_factory.mktemp("conn") / "fuzz_connectivity.json"
    path.write_text(json.dumps(value, allow_nan=True))
    scan, err = read_connectivity(path)
    check_scan(scan, err, path, value)


@pytest.mark.fault("connectivity files (fuzz)")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=200))
def test_fuzz_random_bytes_connectivity(tmp_path_factory, blob: bytes) -> None:
    path = tmp_path_factory.mktemp("conn") / "fuzz_connectivity.json"
    path.write_bytes(blob)
    scan, err = read_connectivity(path)
    assert err is not None and str(path) in str(err)


@pytest.mark.fault("connectivity files (fuzz)")
@pytest.mark.parametrize(
    "mutate, fault",
    [
        (lambda items: items[0].__setitem__("unobstructed", ["false"] * len(items)), "'unobstructed' must hold booleans"),
        (lambda items: items[1].__setitem__("height", math.nan), "'height' must be a finite number"),
        (lambda items: items[1]["pose"].__setitem__(3, 10**400), "'pose' has a number too large"),
        (lambda items: items[1]["pose"].__setitem__(3, "1.0"), "'pose' must be a list of 16 numbers"),
        (lambda items: items[2]["pose"].__setitem__(7, 1e9), "more than 1e+06 m from the origin"),
    ],
    ids=["string flags", "nan height", "huge int", "string coordinate", "far away"],
)
def test_connectivity_values_that_used_to_pass(connectivity_items, tmp_path: Path, mutate, fault: str) -> None:
    items = copy.deepcopy(connectivity_items)
    mutate(items)
    path = tmp_path / "x_connectivity.json"
    path.write_text(json.dumps(items, allow_nan=True))
    with pytest.raises(LangnavError) as info:
        load_scan(path, cache=False)
    assert str(path) in str(info.value) and fault in str(info.value)


@pytest.mark.fault("connectivity files (fuzz)", expect="result")
def test_written_connectivity_is_strict_json_and_reads_back(tmp_path: Path) -> None:
    from langnav.world.connectivity import write_connectivity

    scans = random_world(2, seed=3, cells=10).scans
    write_connectivity(scans, tmp_path / "c")
    for scan in scans:
        text = (tmp_path / "c" / f"{scan.name}_connectivity.json").read_text()
        json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
        again = load_scan(tmp_path / "c" / f"{scan.name}_connectivity.json", cache=False)
        np.testing.assert_allclose(again.distances, scan.distances, rtol=1e-6)
