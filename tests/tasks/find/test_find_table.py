"""The find evaluation table: every row on the same episodes for each seed; the modular agent with
every trained component, its ablations and oracles, a verdict per claim from the paired interval;
rows whose component is missing are listed as not run; the margin is chosen on val."""

from __future__ import annotations

import json

import numpy as np
import pytest

from langnav.tasks.find.agent import Components
from langnav.tasks.find.components import LearnedListener, LearnedRoomNav, LearnedSearch, LearnedVerifier, load_prior
from langnav.tasks.find.table import ROWS, SeedParts, choose_margin, claims, markdown, needs, run_rows, to_json
from tests.helpers.tiny import ROOMNAV_MODEL
from tests.tasks.find.conftest import SUCCESS_M


@pytest.fixture(scope="module")
def seed_parts(runs) -> SeedParts:
    searcher = LearnedSearch(runs["search"])
    parts = Components(listener=LearnedListener(runs["listener"]), navigator=LearnedRoomNav(runs["roomnav"]), searcher=searcher,
                       verifier=LearnedVerifier(runs["verifier"], searcher))  # fmt: skip
    return SeedParts(load_prior(runs["prior"]), parts)


def test_every_row_runs_on_the_same_episodes_and_each_claim_gets_a_verdict(world, seed_parts) -> None:
    synth, episodes = world
    eps = episodes[:6]
    results = run_rows(synth.houses, eps, [seed_parts, seed_parts], success_distance_m=SUCCESS_M, margin=0.05)
    assert [r.row.name for r in results] == [r.name for r in ROWS] and all(r.metrics is not None for r in results)
    for r in results:
        assert r.metrics["SR"].shape == (2, len(eps)) and (r.metrics["SR"] <= r.metrics["stage_verified"]).all()
    best = next(r for r in results if r.row.name == "all oracles").metrics
    assert best["SR"].mean() > 0.8 and best["questions"].sum() == 0
    verdicts = claims(results)
    assert len(verdicts) == len(ROWS) - 1 and {v["verdict"] for v in verdicts} <= {"holds", "reversed", "inconclusive"}
    text = markdown(results, seeds=2, episodes=len(eps), margin=0.05)
    assert all(f"| {r.name} |" in text for r in ROWS) and "modular > nearest rooms (SR)" in text
    json.dumps(to_json(results))


def test_rows_spread_over_processes_measure_what_one_process_does(world, seed_parts) -> None:
    """``jobs`` > 1 forks workers that inherit the loaded components: the same figures, in order."""
    from langnav.tasks.find.workers import fork_map

    synth, episodes = world
    rows = ROWS[:2] + ROWS[-1:]
    one = run_rows(synth.houses, episodes[:4], [seed_parts, seed_parts], success_distance_m=SUCCESS_M, margin=0.05, rows=rows)
    two = run_rows(synth.houses, episodes[:4], [seed_parts, seed_parts], success_distance_m=SUCCESS_M, margin=0.05, rows=rows, jobs=2)
    assert [r.row.name for r in two] == [r.name for r in rows]
    for a, b in zip(one, two):
        assert a.metrics.keys() == b.metrics.keys() and all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True) for k in a.metrics)
    held = {"offset": 10}  # a closure's state reaches the workers without pickling
    assert fork_map(lambda k: k + held["offset"], list(range(7)), 3) == list(range(10, 17)) == fork_map(lambda k: k + held["offset"], list(range(7)), 1)


def test_rows_without_their_component_are_not_run(world, seed_parts) -> None:
    synth, episodes = world
    partial = SeedParts(None, Components(listener=seed_parts.parts.listener))
    results = run_rows(synth.houses, episodes[:4], [partial], success_distance_m=SUCCESS_M, margin=0.05)
    ran = {r.row.name for r in results if r.metrics is not None}
    assert ran == {r.name for r in ROWS if set(needs(r.config)) <= {"listener"}} == {"all oracles"}
    assert all(r.missing for r in results if r.metrics is None)
    assert "Rows not run: they need" in markdown(results, seeds=1, episodes=4, margin=0.05)
    assert claims(results) == []  # no modular row to judge against


def test_the_margin_is_chosen_on_val_under_one_question_per_episode(world, seed_parts) -> None:
    synth, episodes = world
    margin, scores = choose_margin(synth.houses, episodes[:10], [seed_parts], success_distance_m=SUCCESS_M, margins=(0.0, 0.5, 3.0))
    ok = [m for m, (_, q) in scores.items() if q < 1.0]
    assert margin in (ok or [0.0]) and scores[margin][0] == max(scores[m][0] for m in (ok or [0.0]))
    assert scores[3.0][1] >= scores[0.0][1] and np.isfinite([v for pair in scores.values() for v in pair]).all()


def test_langnav_eval_find_prints_the_table_and_writes_it(runs, tmp_path, capsys) -> None:
    from langnav.cli.main import main

    flags = [x for name in ("prior", "roomnav", "search", "listener", "verifier") for x in (f"--{name}", str(runs[name]))]
    code = main(["eval", "find", *flags, "--episodes", "6", "--sessions", "2", "--margin", "0.05", "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "| modular | every stage trained |" in out and "| all oracles |" in out and "Lifelong sessions" in out
    saved = json.loads((tmp_path / "out" / "find_table.json").read_text())
    assert set(saved["rows"]) == {r.name for r in ROWS} and saved["margin"] == 0.05 and "memory" in saved
    assert (tmp_path / "out" / "find_table.md").read_text().strip() == out.strip()


def test_langnav_eval_find_refuses_runs_of_other_houses_and_missing_houses(runs, tmp_path, capsys) -> None:
    from langnav.cli.main import main
    from tests.helpers.tiny import PRIOR, sets

    assert main(["train", "prior", "--out", str(tmp_path / "prior"), *sets(*PRIOR), "--set", "train.stages=[{name: prior, iterations: 2}]"]) == 0
    capsys.readouterr()
    assert main(["eval", "find", "--search", str(runs["search"]), "--prior", str(tmp_path / "prior"), "--episodes", "2"]) != 0
    err = capsys.readouterr().err
    assert "--prior" in err and "trained on other houses than the find houses" in err, err
    assert main(["eval", "find", "--listener", str(runs["listener"])]) != 0
    assert "give --search RUN" in capsys.readouterr().err
    assert main(["eval", "find", "--search", str(tmp_path / "nothing")]) != 0
    assert "no such run folder" in capsys.readouterr().err


def test_langnav_train_find_trains_the_missing_components_then_evaluates(runs, tmp_path, capsys) -> None:
    """With the search policy, verifier and end-to-end baseline given, the plan trains the prior,
    navigator and listener on the find houses (two at a time), evaluates the agent beside the
    baseline, and a second call reuses every finished run."""
    from langnav.cli.main import main
    from tests.tasks.find.conftest import HOUSES, LISTENER

    world = dict(kv.split("=", 1) for kv in HOUSES)
    listener = [LISTENER[i + 1] for i in range(0, len(LISTENER), 2) if not LISTENER[i + 1].startswith("world.")]
    plan = tmp_path / "plan.yaml"
    plan.write_text(json.dumps({
        "world": {k[len("world."):]: v for k, v in world.items()}, "seeds": 1, "jobs": 2,
        "components": {"prior": {"set": ["train.stages=[{name: prior, iterations: 10}]", "train.eval_every=10"]},
                       "roomnav": {"set": [f"model.{k}={v}" for k, v in ROOMNAV_MODEL.items()] + ["data.train_episodes=20", "data.val_episodes=8", "train.stages=[{name: il, iterations: 2}]", "train.eval_every=2"]},
                       "listener": {"set": listener}},
        "evaluate": {"episodes": 4, "sessions": 1, "margin": 0.05}}))  # fmt: skip
    out = tmp_path / "find"
    flags = ["--search", str(runs["search"]), "--verifier", str(runs["verifier"]), "--e2e", str(runs["e2e"])]
    assert main(["train", "find", "--out", str(out), "--plan", str(plan), *flags]) == 0, capsys.readouterr().err
    record = json.loads((out / "find_train.json").read_text())
    assert set(record["components"]) == {"prior_seed0", "roomnav_seed0", "listener_seed0"} and not any(c["reused"] for c in record["components"].values())
    agent, baseline = record["agent"], record["baseline"]  # the agent trained and evaluated first, then the baseline's row
    assert agent["seconds"] >= agent["train_seconds"] > 0 and agent["eval_seconds"] > 0 and baseline["eval_seconds"] >= 0
    assert record["total_seconds"] >= agent["seconds"] + baseline["train_seconds"]
    table = (out / "find_table.md").read_text()
    assert "| modular |" in table and "| end-to-end |" in table and "modular > end-to-end (SR)" in table
    body = json.loads((out / "find_table.json").read_text())  # the protocol's record: chosen on val_unseen, test reported
    assert body["selection"] == ["val_unseen/SR"] and body["report"] == "test"
    assert {"claim", "a", "b", "difference", "seeds", "episodes", "verdict", "precondition"} <= set(body["claims"][0])
    assert main(["train", "find", "--out", str(out), "--plan", str(plan), *flags]) == 0
    assert all(c["reused"] for c in json.loads((out / "find_train.json").read_text())["components"].values())
    plan.write_text("components: {speaker: {}}\n")
    assert main(["train", "find", "--out", str(tmp_path / "bad"), "--plan", str(plan)]) != 0
    assert "unknown component 'speaker'" in capsys.readouterr().err
    plan.write_text("jobs: 0\n")
    assert main(["train", "find", "--out", str(tmp_path / "bad"), "--plan", str(plan)]) != 0
    assert "jobs must be a whole number from 1 to 64" in capsys.readouterr().err


@pytest.fixture(scope="module")
def good_record(world) -> dict:
    synth, episodes = world
    e = episodes[0]
    return {"episode_id": "mine", "scan": e.scan, "start": e.start, "request": e.text, "target": e.request.target}


def test_langnav_eval_find_reads_a_persons_requests(runs, good_record, tmp_path, capsys) -> None:
    from langnav.cli.main import main

    path = tmp_path / "requests.json"
    path.write_text(json.dumps([good_record, {**good_record, "episode_id": "odd words", "request": good_record["request"] + " pronto"}]))
    code = main(["eval", "find", "--search", str(runs["search"]), "--requests", str(path), "--margin", "0.05"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert f"the requests of {path}" in out and "pronto" in out and "| all oracles |" in out and "Lifelong" not in out


BAD_RECORDS = [
    (lambda r: {k: v for k, v in r.items() if k != "target"}, "missing key 'target'"),
    (lambda r: {**r, "colour": "red"}, "unknown key 'colour'"),
    (lambda r: {**r, "scan": "atlantis"}, "not a house of this world"),
    (lambda r: {**r, "start": 10**6}, "neither a viewpoint id"),
    (lambda r: {**r, "target": -1}, "not an object index"),
    (lambda r: {**r, "request": ""}, "request ''"),
    (lambda r: {**r, "request": "find the thing"}, "names no object"),
    (lambda r: {**r, "request": "the red cup that is blue"}, "request 'the red cup that is blue'"),
    (lambda r: {**r, "request": "find the toilet"}, "asks for a toilet"),
    (lambda r: {**r, "request": 7}, "must be a string"),
]


@pytest.mark.parametrize("change, fault", BAD_RECORDS, ids=[f for _, f in BAD_RECORDS])
def test_a_bad_request_record_is_a_clear_error_naming_file_and_record(world, good_record, change, fault, tmp_path) -> None:
    from langnav.errors import DataError
    from langnav.tasks.find.data import read_requests

    synth, _ = world
    path = tmp_path / "requests.json"
    path.write_text(json.dumps([good_record, change(dict(good_record))]))
    with pytest.raises(DataError) as info:
        read_requests(path, synth.houses, SUCCESS_M)
    text = str(info.value)
    assert str(path) in text and "record 1" in text and fault in text, text


@pytest.mark.parametrize("content, fault", [("{not json", "not JSON"), ("[]", "non-empty JSON list"), ("[3]", "must be an object")])
def test_a_requests_file_that_is_no_list_of_records_is_refused(world, content, fault, tmp_path) -> None:
    from langnav.errors import DataError
    from langnav.tasks.find.data import read_requests

    synth, _ = world
    path = tmp_path / "requests.json"
    path.write_text(content)
    with pytest.raises(DataError, match=fault):
        read_requests(path, synth.houses, SUCCESS_M)
