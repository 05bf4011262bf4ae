"""RoomNav data on bad input: houses without room labels, unknown or impossible requests, broken
trajectories and difficulty files each give one clear error naming the culprit."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from langnav.config import ConfigError, validate
from langnav.errors import DataError, InvalidArgumentError, LangnavError
from langnav.tasks.roomnav import (
    Difficulty,
    RoomMap,
    RoomNavDataConfig,
    build_episodes,
    episode_metrics,
    sample_episodes,
)
from langnav.tasks.roomnav.data import candidate_pairs, target_type_ids
from langnav.world import World
from langnav.world.generated import random_world
from langnav.world.houses.synth import SynthConfig, build_houses
from langnav.world.routes import shortest_path
from tests.helpers.tiny import ROOMNAV, roomnav_config, sets

from .conftest import assert_clear_error, run_cli


@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=4, seed=5))


@pytest.fixture(scope="module")
def rooms(synth):
    return RoomMap.from_houses(synth.world, synth.houses)


def one_line(err: pytest.ExceptionInfo, *culprits: str) -> None:
    text = str(err.value)
    assert "\n" not in text, text
    for c in culprits:
        assert c in text, f"{c!r} not in {text!r}"


# ----- room labels ---------------------------------------------------------------------------------
@pytest.mark.fault("roomnav episodes")
def test_world_without_room_labels() -> None:
    world = random_world(2, seed=1, cells=20)
    with pytest.raises(DataError) as err:
        RoomMap.from_houses(world, [])
    one_line(err, world.scan_names[0], "no room labels", "real Matterport scan")


@pytest.mark.fault("roomnav episodes")
def test_mixed_world_names_the_unlabelled_scan(synth) -> None:
    fixture = random_world(1, seed=2, cells=20).scans[0]
    world = World([synth.houses[0].scan, fixture])
    with pytest.raises(DataError) as err:
        RoomMap.from_houses(world, synth.houses)
    one_line(err, fixture.name, "no room labels")


@pytest.mark.fault("roomnav episodes")
def test_house_of_another_graph(synth) -> None:
    a, b = synth.houses[0], synth.houses[1]
    impostor = dataclasses.replace(b, name=a.name)
    with pytest.raises(DataError) as err:
        RoomMap.from_houses(World([a.scan]), [impostor])
    one_line(err, a.name, "not those of the world's scan")


@pytest.mark.fault("roomnav episodes")
def test_room_type_outside_the_vocabulary(synth) -> None:
    with pytest.raises(DataError) as err:
        RoomMap.from_houses(synth.world, synth.houses, types=["kitchen", "bedroom"])
    one_line(err, synth.houses[0].name, "not among the 2 room types")


# ----- requests ------------------------------------------------------------------------------------
@pytest.mark.fault("roomnav episodes")
@pytest.mark.parametrize(
    "field, value, message",
    [("targets", ["kitchn"], "unknown room type 'kitchn' (did you mean 'kitchen'?)"), ("exclude_targets", ["hall"], "unknown room type 'hall'")],
    ids=["misspelt target", "unknown excluded type"],
)
def test_unknown_room_type(rooms, field: str, value: list[str], message: str) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        target_type_ids(rooms, RoomNavDataConfig(**{field: value}))
    one_line(err, message, "room types: bathroom, bedroom")


@pytest.mark.fault("roomnav episodes")
def test_every_type_excluded(rooms) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        target_type_ids(rooms, RoomNavDataConfig(exclude_targets=list(rooms.types)))
    one_line(err, "no room type is left")


@pytest.mark.fault("roomnav episodes")
def test_house_with_one_room_type(synth) -> None:
    house = synth.houses[0]
    plan = dataclasses.replace(house.plan, rooms=[dataclasses.replace(r, type="bedroom") for r in house.rooms])
    flat = dataclasses.replace(house, plan=plan)
    rooms = RoomMap.from_houses(World([house.scan]), [flat])
    with pytest.raises(DataError) as err:
        sample_episodes(rooms, [house.name], 5, np.random.default_rng(0), RoomNavDataConfig(), split="train")
    one_line(err, house.name, "only target type 'bedroom'", "at least two types")


@pytest.mark.fault("roomnav episodes")
def test_house_without_a_target_type(synth, rooms) -> None:
    name = synth.houses[0].name
    absent = [t for t in rooms.types if t not in rooms.type_names_in(0)]
    with pytest.raises(DataError) as err:
        sample_episodes(rooms, [name], 5, np.random.default_rng(0), RoomNavDataConfig(targets=absent), split="train")
    one_line(err, name, "has no room of a target type", f"targets: {absent[0]}")


@pytest.mark.fault("roomnav episodes")
def test_distance_range_no_pair_meets(synth, rooms) -> None:
    name = synth.houses[1].name
    with pytest.raises(DataError) as err:
        sample_episodes(rooms, [name], 5, np.random.default_rng(0), RoomNavDataConfig(min_distance_m=1e4), split="val_unseen")
    one_line(err, name, ">= 10000 m")


@pytest.mark.fault("roomnav episodes")
def test_more_episodes_than_pairs(synth) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, RoomNavDataConfig(train_episodes=100_000, val_episodes=5))
    one_line(err, "roomnav train", synth.split_houses["train"][0], "ask for fewer roomnav episodes or more houses")


@pytest.mark.fault("roomnav episodes")
@pytest.mark.parametrize("count", [-1, 2.5, True], ids=["negative", "fractional", "bool"])
def test_bad_episode_count(rooms, synth, count) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        sample_episodes(rooms, [synth.houses[0].name], count, np.random.default_rng(0), RoomNavDataConfig(), split="train")
    one_line(err, "whole number >= 0")


@pytest.mark.fault("roomnav episodes")
def test_empty_distance_range_in_config() -> None:
    with pytest.raises(ConfigError) as err:
        validate(RoomNavDataConfig(min_distance_m=10.0, max_distance_m=5.0))
    one_line(err, "max_distance_m", "min_distance_m (10)")


@pytest.mark.fault("roomnav episodes", expect="result")
def test_every_pair_of_a_house_at_the_edge(synth, rooms) -> None:
    """Asking for exactly as many episodes as a house has pairs gives them all, once each."""
    config = RoomNavDataConfig(targets=["kitchen"])
    pairs = candidate_pairs(rooms, 0, target_type_ids(rooms, config), config)
    eps = sample_episodes(rooms, [synth.houses[0].name], len(pairs.starts), np.random.default_rng(0), config, split="train")
    assert sorted(e.start for e in eps) == sorted(pairs.starts.tolist())
    assert sample_episodes(rooms, [synth.houses[0].name], 0, np.random.default_rng(0), config, split="train") == []


# ----- trajectories --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def episode(synth):
    data = build_episodes(synth, RoomNavDataConfig(train_episodes=8, val_episodes=2))
    return data.rooms, data.episodes["train"][0]


@pytest.mark.fault("roomnav trajectories")
@pytest.mark.parametrize("case", ["jump", "wrong start", "other house", "empty", "out of range", "not integers", "count mismatch"])
def test_broken_trajectory(episode, case: str) -> None:
    rooms, e = episode
    world = rooms.world
    path = list(shortest_path(world, e.start, e.goal))
    other = int(world.offsets[1])
    own = np.arange(world.offsets[0], world.offsets[0] + world.sizes[0])
    far = int(own[np.argmax(world.hops(np.full(len(own), e.start), own) >= 2)])
    assert world.scan_of[e.start] == 0 and not world.adjacent(e.start, far)
    trajs = {
        "jump": [[e.start, e.start, far]],
        "wrong start": [path[1:]],
        "other house": [[e.start, other]],
        "empty": [[]],
        "out of range": [[e.start, world.num_viewpoints + 3]],
        "not integers": [[float(e.start), 0.5]],
        "count mismatch": [path, path],
    }[case]
    message = {
        "jump": "not neighbours", "wrong start": "not at the episode's start", "other house": "leaves house",
        "empty": "empty trajectory", "out of range": "outside [0,", "not integers": "global viewpoint indices", "count mismatch": "1 episodes but 2 trajectories",
    }[case]
    with pytest.raises(DataError) as err:
        episode_metrics(rooms, [e], trajs)
    one_line(err, message)
    if case not in ("not integers", "count mismatch"):
        assert f"episode {e.episode_id}" in str(err.value)


@pytest.mark.fault("roomnav trajectories")
def test_stopped_flags_of_another_length(episode) -> None:
    rooms, e = episode
    with pytest.raises(DataError) as err:
        episode_metrics(rooms, [e], [[e.start]], stopped=[True, False])
    one_line(err, "stopped has 2 values for 1 episodes")


# ----- difficulty files ----------------------------------------------------------------------------
@pytest.mark.fault("roomnav difficulty file")
@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "not valid JSON"),
        ("[1.2, 1.5]", "expected a JSON object"),
        ('{"medium_max": 1.5}', "'easy_max' must be a finite number, got None"),
        ('{"easy_max": "1.2", "medium_max": 1.5}', "'easy_max' must be a finite number, got '1.2'"),
        ('{"easy_max": NaN, "medium_max": 1.5}', "'easy_max' must be a finite number"),
        ('{"easy_max": 1.6, "medium_max": 1.5}', "easy_max 1.6 > medium_max 1.5"),
        ('{"easy_max": 1.2, "medium_max": 1.5, "episodes": -3}', "'episodes' must be a whole number >= 0"),
    ],
    ids=["not json", "a list", "missing key", "string", "nan", "thresholds swapped", "negative count"],
)
def test_bad_difficulty_file(tmp_path, content: str, message: str) -> None:
    path = tmp_path / "difficulty.json"
    path.write_text(content)
    with pytest.raises(DataError) as err:
        Difficulty.load(path)
    one_line(err, str(path), message)


@pytest.mark.fault("roomnav difficulty file")
def test_missing_difficulty_file(tmp_path) -> None:
    with pytest.raises(DataError) as err:
        Difficulty.load(tmp_path / "nope.json")
    one_line(err, "nope.json", "cannot read")


@pytest.mark.fault("roomnav difficulty file")
@pytest.mark.parametrize("kwargs", [{"easy_max": 2.0, "medium_max": 1.0}, {"easy_max": float("nan"), "medium_max": 1.0}], ids=["swapped", "nan"])
def test_bad_thresholds_in_code(kwargs) -> None:
    with pytest.raises(InvalidArgumentError):
        Difficulty(**kwargs)


@pytest.mark.fault("roomnav difficulty file", expect="result")
def test_difficulty_round_trip_with_extra_keys(tmp_path) -> None:
    path = tmp_path / "difficulty.json"
    path.write_text(json.dumps({"measure": "anything", "easy_max": 1, "medium_max": 1, "note": "ties"}))
    d = Difficulty.load(path)
    assert (d.easy_max, d.medium_max, d.episodes) == (1.0, 1.0, 0)
    assert d.codes(np.array([1.0, 1.0 + 1e-12])).tolist() == [0, 2]
    with pytest.raises(LangnavError):
        Difficulty.fit([])


# ----- the task: checkpoints and config values -------------------------------------------------------
TINY_TASK = sets(*ROOMNAV)


@pytest.mark.fault("roomnav checkpoint")
def test_eval_with_a_checkpoint_of_another_task(tmp_path, capsys) -> None:
    from langnav.checkpoints import save_checkpoint

    ckpt = tmp_path / "pointnav.pt"
    save_checkpoint(ckpt, {"task": "pointnav", "model": {}, "config": {}, "extra": {}})
    code, _, err = run_cli(["eval", "roomnav", "--checkpoint", ckpt, "--split", "val_unseen", "--metrics", tmp_path / "m.json"], capsys)
    assert_clear_error(code, err, str(ckpt), "not a 'roomnav' checkpoint", "pointnav")
    assert not (tmp_path / "m.json").exists()


@pytest.mark.fault("roomnav config values")
@pytest.mark.parametrize(
    "overrides, culprit",
    [
        (["task.max_steps=0"], "task.max_steps"),
        (["task.action_space=diagonal"], "task.action_space"),
        (["model.dropout=1.0"], "model.dropout"),
        (["model.hidden=-4"], "model.hidden"),
        (["data.min_distance_m=5", "data.max_distance_m=2"], "max_distance_m"),
        (["text.max_lenght=10"], "text.max_length"),
    ],
    ids=["max_steps", "action_space", "dropout", "hidden", "distance_range", "typo"],
)
def test_train_refuses_invalid_config_values(tmp_path, capsys, overrides, culprit) -> None:
    run = tmp_path / "run"
    flags = [a for o in overrides for a in ("--set", o)]
    code, _, err = run_cli(["train", "roomnav", "--out", run, *TINY_TASK, *flags], capsys)
    assert_clear_error(code, err, culprit)
    assert not run.exists()


@pytest.mark.fault("roomnav config values")
def test_unknown_loss_term_lists_the_task_terms(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    stages = "train.stages=[{name: teacher, iterations: 1, loss_weights: {cp_nxt: 0.5}}]"
    code, _, err = run_cli(["train", "roomnav", "--out", run, *TINY_TASK, "--set", stages], capsys)
    assert_clear_error(code, err, "unknown loss term 'cp_nxt'", "action")
    assert not run.exists()


@pytest.mark.fault("roomnav config values")
def test_python_api_task_constructor_validates() -> None:
    from langnav.tasks.roomnav.config import RoomNavConfig
    from langnav.tasks.roomnav.task import RoomNavTask

    cfg = RoomNavConfig()
    cfg.task.max_steps = 0
    with pytest.raises(ConfigError) as err:
        RoomNavTask(cfg)
    one_line(err, "'task.max_steps'")


@pytest.mark.fault("roomnav checkpoint")
@pytest.mark.parametrize("change, culprit", [({"vocab_hash": "deadbeef"}, "vocabulary deadbeef"), ({"feature_dim": 7}, "7-d features")], ids=["vocabulary", "features"])
def test_eval_with_a_checkpoint_that_does_not_fit(tmp_path, capsys, change, culprit) -> None:
    from langnav.checkpoints import save_checkpoint
    from langnav.config import to_dict
    from langnav.tasks.roomnav.task import RoomNavTask

    task = RoomNavTask(roomnav_config())
    task.setup(None)
    ckpt = tmp_path / "other.pt"
    payload = {"task": "roomnav", "model": task.build_model().state_dict(), "config": to_dict(task.config), "extra": {**task.checkpoint_extra(), **change}}
    save_checkpoint(ckpt, payload)
    code, _, err = run_cli(["eval", "roomnav", "--checkpoint", ckpt, "--split", "val_unseen"], capsys)
    assert_clear_error(code, err, str(ckpt), culprit)


# ----- self-supervised imitation at evaluation (--sil-*) ------------------------------------------------
def _saved_roomnav_checkpoint(tmp_path, name: str, **heads: bool):
    """A roomnav checkpoint of a fresh tiny model with exactly the given heads on."""
    from langnav.checkpoints import save_checkpoint
    from langnav.config import to_dict
    from langnav.tasks.roomnav.task import RoomNavTask

    switches = [f"model.{h}={str(heads.get(h, False)).lower()}" for h in ("cp_next", "cp_rs", "re", "sg_crd", "sg_pn")]
    sizes = ["model.hidden=16", *(["model.re_hidden=16"] if heads.get("re") else [])]  # the recognizer's width means nothing without it
    task = RoomNavTask(roomnav_config(*sizes, *switches))
    task.setup(None)
    assert task.config.model.heads == [h for h in ("cp_next", "cp_rs", "re", "sg_crd", "sg_pn") if heads.get(h)]
    ckpt = tmp_path / name
    save_checkpoint(ckpt, {"task": "roomnav", "model": task.build_model().state_dict(), "config": to_dict(task.config), "extra": task.checkpoint_extra()})
    return ckpt


@pytest.mark.fault("roomnav config values")
@pytest.mark.parametrize(
    "flag, value, message",
    [
        ("--sil-steps", "-1", "must be an integer in [0, 500], got -1"),
        ("--sil-steps", "abc", "expects an integer, got 'abc'"),
        ("--sil-steps", "2.5", "expects an integer"),
        ("--sil-steps", "501", "got 501"),
        ("--sil-updates", "0", "must be an integer in [1, 1000], got 0"),
        ("--sil-noise", "-0.1", "must be a finite number >= 0, got -0.1"),
        ("--sil-noise", "nan", "finite"),
    ],
    ids=["negative steps", "steps not a number", "fractional steps", "too many steps", "no updates", "negative noise", "nan noise"],
)
def test_eval_refuses_bad_sil_flags(tmp_path, capsys, flag: str, value: str, message: str) -> None:
    metrics = tmp_path / "out" / "m.json"
    code, out, err = run_cli(["eval", "roomnav", "--checkpoint", tmp_path / "missing.pt", flag, value, "--metrics", metrics], capsys)
    assert code == 2, (code, err)
    line = assert_clear_error(code, err, f"argument {flag}", message)
    assert "missing.pt" not in line  # the flag is refused before the checkpoint is read
    assert not (tmp_path / "out").exists()


@pytest.mark.fault("roomnav checkpoint")
@pytest.mark.parametrize(
    "heads, culprits",
    [
        ({}, ("room recognizer",)),
        ({"cp_next": True, "cp_rs": True, "sg_crd": True, "sg_pn": True}, ("room recognizer", "model.re")),
        ({"re": True, "cp_next": True}, ("model.sg_crd", "model.sg_pn")),
    ],
    ids=["baseline", "without RE", "RE without a grounding head"],
)
def test_sil_on_a_checkpoint_it_cannot_adapt(tmp_path, capsys, heads: dict, culprits: tuple[str, ...]) -> None:
    from .conftest import assert_nothing_written

    ckpt = _saved_roomnav_checkpoint(tmp_path, "no_re.pt", **heads)
    out_dir = tmp_path / "out"
    metrics = out_dir / "m.json"
    code, out, err = run_cli(["eval", "roomnav", "--checkpoint", ckpt, "--split", "val_unseen", "--sil-steps", "20", "--metrics", metrics], capsys)
    assert code == 2
    line = assert_clear_error(code, err, str(ckpt), *culprits)
    assert len([x for x in err.strip().splitlines() if x.strip()]) == 1, err
    assert line.startswith("langnav: error: ")
    assert not metrics.exists()
    assert_nothing_written(out_dir, set())
    assert "val_unseen:" not in out


@pytest.mark.fault("roomnav checkpoint", expect="result")
def test_sil_steps_zero_is_no_sil_even_without_the_recognizer(tmp_path, capsys) -> None:
    """``--sil-steps 0`` (the documented "none") evaluates a baseline checkpoint as without the flag."""
    ckpt = _saved_roomnav_checkpoint(tmp_path, "base.pt")
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    code, _, err = run_cli(["eval", "roomnav", "--checkpoint", ckpt, "--split", "val_unseen", "--sil-steps", "0", "--metrics", a], capsys)
    assert code == 0, err
    code, _, err = run_cli(["eval", "roomnav", "--checkpoint", ckpt, "--split", "val_unseen", "--metrics", b], capsys)
    assert code == 0, err
    got = json.loads(a.read_text())
    assert got == json.loads(b.read_text()) and "sil_steps" not in got["val_unseen"]


@pytest.mark.fault("roomnav config values")
def test_training_with_sil_on_a_model_without_the_recognizer_is_refused_before_anything_runs(tmp_path, capsys) -> None:
    """``sil.steps`` on a run whose model cannot be adapted fails at once, not at the first evaluation."""
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "roomnav", "--preset", "baseline", "--out", run, *TINY_TASK, "--set", "sil.steps=5"], capsys)
    assert_clear_error(code, err, "sil.steps", "model.re")
    assert not run.exists() or not any(run.iterdir())
