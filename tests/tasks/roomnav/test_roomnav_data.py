"""RoomNav data: room labels, episodes that obey every rule of issue 12, difficulty terciles, the
metrics against hand-made trajectories, and the houses' next-room regularity."""

from __future__ import annotations

import itertools
import json
import re

import numpy as np
import pytest

from langnav.env import BatchNavEnv, EnvConfig
from langnav.tasks.roomnav import (
    NO_ROOM,
    SUMMARY_KEYS,
    Difficulty,
    RoomMap,
    RoomNavDataConfig,
    build_episodes,
    episode_metrics,
    layout_entropy,
    next_room_types,
    roomnav_metrics,
)
from langnav.tasks.roomnav.data import target_type_ids
from langnav.tasks.roomnav.difficulty import LEVELS
from langnav.tasks.roomnav.layout import transitions
from langnav.world.houses import load_priors
from langnav.world.houses.synth import SynthConfig, build_houses
from langnav.world.routes import shortest_path

CONFIG = RoomNavDataConfig(train_episodes=150, val_episodes=40, seed=3)


@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=6, seed=2))


@pytest.fixture(scope="module")
def data(synth):
    return build_episodes(synth, CONFIG)


def house_of(synth, data, episode):
    house = synth.house(episode.scan)
    off = int(data.rooms.world.offsets[data.rooms.world.scan_index(episode.scan)])
    return house, off


def all_episodes(data):
    return [e for eps in data.episodes.values() for e in eps]


# ----- room labels ---------------------------------------------------------------------------------
def test_doorways_and_stair_flights_are_in_no_room(synth, data):
    rooms, world = data.rooms, data.rooms.world
    for h in synth.houses:
        rows = rooms.scan_slice(world.scan_index(h.name))
        labels = rooms.vp_room[rows]
        border = np.isin(h.vp_kind, ["door", "stair"])
        assert (labels[border] == NO_ROOM).all()
        # every other viewpoint of a procedural house stands well inside its own room
        assert (labels[~border] >= 0).all()
        types = [rooms.types[t] for t in rooms.vp_type[rows][~border]]
        assert types == [h.room_type(v) for v in np.flatnonzero(~border)]


# ----- episodes ------------------------------------------------------------------------------------
def test_splits_use_their_houses(synth, data):
    assert {s: len(e) for s, e in data.episodes.items()} == {"train": 150, "val_seen": 40, "val_unseen": 40, "test": 40}
    for split, eps in data.episodes.items():
        assert {e.scan for e in eps} == set(synth.split_houses[split])
        assert all(e.split == split for e in eps)
    assert not set(synth.split_houses["train"]) & set(synth.split_houses["val_unseen"])
    keys = [(e.scan, e.start, e.target) for e in all_episodes(data)]
    assert len(set(keys)) == len(keys), "a (start, target) pair repeats across splits"
    ids = [e.episode_id for e in all_episodes(data)]
    assert len(set(ids)) == len(ids) and all(re.fullmatch(r"\d+_0", i) for i in ids)


def test_episodes_obey_the_rules(synth, data):
    world = data.rooms.world
    excluded = set(CONFIG.exclude_targets)
    for e in all_episodes(data):
        house, off = house_of(synth, data, e)
        s = e.start - off
        # start inside a room, target a type of the house other than the start room's
        assert house.vp_kind[s] == "room"
        assert e.target != house.room_type(s) and e.target not in excluded
        # targets: every viewpoint inside a room of the target type, and nothing else
        expected = [v + off for v in range(house.scan.num_viewpoints) if house.vp_kind[v] == "room" and house.room_type(v) == e.target]
        assert list(e.targets) == expected and expected
        # the goal is the nearest of them and lies on no border: not a doorway or stair, inside one room box only
        assert e.goal in e.targets and house.vp_kind[e.goal - off] == "room"
        x, y = house.scan.positions[e.goal - off, :2]
        boxes = [r for r in house.rooms if r.floor == house.vp_floor[e.goal - off] and r.contains(x, y)]  # any part: an L-shaped room's nook too
        assert len(boxes) == 1 and boxes[0].type == e.target
        d = world.distance(np.full(len(e.targets), e.start), np.array(e.targets))
        assert e.geodesic_m == pytest.approx(float(d.min())) == pytest.approx(float(world.distance(e.start, e.goal)))
        assert np.isfinite(e.geodesic_m) and e.geodesic_m > 0
        assert e.euclidean_m == pytest.approx(float(np.linalg.norm(world.positions[e.start] - world.positions[e.goal])))
        assert e.ratio >= 1 - 1e-6
        assert 0 <= e.heading < 2 * np.pi


def test_room_sequence_follows_the_shortest_path(synth, data):
    world = data.rooms.world
    for e in all_episodes(data):
        house, off = house_of(synth, data, e)
        seq = e.room_sequence
        assert seq[0] == house.room_type(e.start - off) and seq[-1] == e.target
        assert e.target not in seq[:-1], "a target room on the way would be nearer than the goal"
        assert all(a != b for a, b in itertools.pairwise(seq))
        path = shortest_path(world, e.start, e.goal)
        assert float(world.distance(path[:-1], path[1:]).sum()) == pytest.approx(e.geodesic_m, rel=1e-5)
        labels = [house.room_type(v - off) for v in path if house.vp_kind[v - off] == "room"]
        merged = [t for k, t in enumerate(labels) if k == 0 or t != labels[k - 1]]
        assert tuple(merged) == seq
    eps = data.episodes["train"]
    nxt = next_room_types(data.rooms, np.array([e.start for e in eps]), np.array([e.goal for e in eps]))
    assert [data.rooms.types[t] for t in nxt] == [e.room_sequence[1] for e in eps]


def test_instructions_name_only_the_room(data):
    priors = load_priors()
    words = set(priors.categories) | set(priors.room_sizes) | {"left", "right", "turn", "stairs", "past", "through"}
    for e in all_episodes(data):
        text = e.instruction.lower()
        assert e.target in text
        rest = text.replace(e.target, " ")
        named = [w for w in words if re.search(rf"\b{re.escape(w)}\b", rest)]
        assert not named, f"{e.instruction!r} names {named}"
    assert len({e.instruction.split(" the ")[0] for e in all_episodes(data)}) > 5, "paraphrases vary"


def test_same_config_same_episodes(synth, data):
    again = build_episodes(synth, CONFIG)
    assert again.episodes == data.episodes
    other = build_episodes(synth, RoomNavDataConfig(train_episodes=150, val_episodes=40, seed=4))
    assert other.episodes["train"] != data.episodes["train"]


def test_target_list_and_distance_range(synth):
    d = build_episodes(synth, RoomNavDataConfig(train_episodes=30, val_episodes=5, targets=["kitchen", "bedroom"], min_distance_m=4.0, max_distance_m=15.0))
    eps = all_episodes(d)
    assert {e.target for e in eps} <= {"kitchen", "bedroom"} and d.target_types == ("bedroom", "kitchen")
    assert all(4.0 <= e.geodesic_m <= 15.0 for e in eps)


def test_a_hidden_target_is_out_of_sight_from_the_start(synth):
    d = build_episodes(synth, RoomNavDataConfig(train_episodes=60, val_episodes=10, hidden_target=True))
    world = synth.world
    for e in all_episodes(d):
        s = world.scan_index(e.scan)
        lo = int(world.offsets[s])
        visible = world.scans[s].visible
        seen = set(visible[visible[:, 0] == e.start - lo, 1].tolist())
        assert not seen & {t - lo for t in e.targets}, e.episode_id
    every = build_episodes(synth, RoomNavDataConfig(train_episodes=60, val_episodes=10))
    assert np.mean([e.geodesic_m for e in all_episodes(d)]) > np.mean([e.geodesic_m for e in all_episodes(every)])


# ----- difficulty ----------------------------------------------------------------------------------
def test_difficulty_terciles_split_training_into_thirds(data, tmp_path):
    train = data.episodes["train"]
    diff = Difficulty.fit(train)
    assert 1.0 <= diff.easy_max <= diff.medium_max and diff.episodes == len(train)
    counts = np.bincount(diff.grade(train), minlength=3)
    assert counts.sum() == len(train)
    assert np.all(np.abs(counts - len(train) / 3) <= 1), counts
    path = diff.save(tmp_path / "difficulty.json")
    raw = json.loads(path.read_text())
    assert raw["easy_max"] == diff.easy_max and "geodesic" in raw["measure"]
    back = Difficulty.load(path)
    assert back == diff
    for split in ("val_seen", "val_unseen"):
        eps = data.episodes[split]
        np.testing.assert_array_equal(back.grade(eps), diff.grade(eps))
        assert set(back.levels(eps)) <= set(LEVELS)
    assert diff.codes(np.array([diff.easy_max, diff.medium_max, diff.medium_max + 1e-9])).tolist() == [0, 1, 2]


# ----- metrics on hand-made trajectories ----------------------------------------------------------------
def _pick(data, synth):
    """An episode whose goal has a neighbour inside the target room and whose start has a neighbour outside it."""
    world, rooms = data.rooms.world, data.rooms
    for e in data.episodes["train"]:
        t = rooms.type_id(e.target)
        inner = [int(n) for n in world.neighbours[e.goal] if n >= 0 and rooms.vp_type[n] == t]
        outer = [int(n) for n in world.neighbours[e.start] if n >= 0 and rooms.vp_type[n] != t]
        if inner and outer and len(e.room_sequence) >= 2:
            return e, inner[0], outer[0]
    raise AssertionError("no suitable episode")


def test_metrics_on_hand_made_trajectories(data, synth):
    world, rooms = data.rooms.world, data.rooms
    e, inner, outer = _pick(data, synth)
    path = list(shortest_path(world, e.start, e.goal))
    l = e.geodesic_m
    d = lambda a, b: float(world.distance(a, b))
    detour = 2 * d(e.start, outer)
    trajectories = {
        "enters and stops inside": path,
        "passes through and stops elsewhere": path + [path[-2]],
        "never enters": [e.start, outer, e.start],
        "detour, enters, walks on inside": [e.start, outer, e.start] + path[1:] + [inner],
    }
    per = episode_metrics(rooms, [e] * 4, list(trajectories.values()))
    got = {name: {k: float(v[i]) for k, v in per.items()} for i, name in enumerate(trajectories)}
    assert got["enters and stops inside"] == pytest.approx({"SR": 1, "SR_stop": 1, "SPL": 1, "nonstop_SPL": 1, "steps": len(path) - 1}, rel=1e-5)
    through = got["passes through and stops elsewhere"]
    assert through == pytest.approx({"SR": 1, "SR_stop": 0, "SPL": 0, "nonstop_SPL": 1, "steps": len(path)}, rel=1e-5)
    assert got["never enters"] == {"SR": 0, "SR_stop": 0, "SPL": 0, "nonstop_SPL": 0, "steps": 2}
    walk = got["detour, enters, walks on inside"]
    # non-stop SPL cuts the path at the first entry; SPL counts the whole walk
    assert walk["nonstop_SPL"] == pytest.approx(l / (l + detour), rel=1e-5)
    assert walk["SPL"] == pytest.approx(l / (l + detour + d(e.goal, inner)), rel=1e-5)
    assert walk["SR"] == walk["SR_stop"] == 1 and walk["steps"] == len(path) + 2
    # cut by the step limit inside the room: entered, but no STOP
    cut = episode_metrics(rooms, [e], [path], stopped=[False])
    assert (cut["SR"][0], cut["SR_stop"][0], cut["SPL"][0], cut["nonstop_SPL"][0]) == pytest.approx((1, 0, 0, 1), rel=1e-5)


def test_summary_keys_and_difficulty_split(data, synth):
    world, rooms = data.rooms.world, data.rooms
    eps = data.episodes["val_seen"][:12]
    diff = Difficulty.fit(data.episodes["train"])
    # odd episodes walk the shortest path, even ones stay at the start
    trajs = [shortest_path(world, e.start, e.goal) if k % 2 else np.array([e.start]) for k, e in enumerate(eps)]
    m = roomnav_metrics(rooms, eps, trajs, diff)
    assert tuple(m) == SUMMARY_KEYS == ("n", "SR", "SR_stop", "SPL", "nonstop_SPL", "steps", "SR_easy", "SR_medium", "SR_hard")
    sr = np.arange(len(eps)) % 2
    assert m["n"] == 12 and m["SR"] == pytest.approx(sr.mean()) and m["SR_stop"] == pytest.approx(sr.mean())
    codes = diff.grade(eps)
    for k, level in enumerate(LEVELS):
        expected = sr[codes == k].mean() if (codes == k).any() else np.nan
        assert m[f"SR_{level}"] == pytest.approx(expected, nan_ok=True)
    steps = np.mean([len(t) - 1 for t in trajs])
    assert m["steps"] == pytest.approx(steps)
    empty = roomnav_metrics(rooms, [], [], diff)
    assert empty["n"] == 0 and all(np.isnan(empty[k]) for k in SUMMARY_KEYS[1:])


def test_metrics_read_env_trajectories(data):
    """Agents of :class:`BatchNavEnv` that follow the next hops enter the target room and stop."""
    world, rooms = data.rooms.world, data.rooms
    eps = data.episodes["val_unseen"][:8]
    env = BatchNavEnv(world, None, EnvConfig(max_steps=60, panorama=False))
    env.reset(np.array([e.start for e in eps]), np.array([e.heading for e in eps]))
    goals = np.array([e.goal for e in eps])
    while not env.done.all():
        here = env.viewpoint
        slot = world.candidate_slot(here, world.next_hop(here, goals))
        actions = np.where(env.done | (here == goals), 0, slot + 1)
        env.step(actions, observe=False)
    m = roomnav_metrics(rooms, eps, env.trajectory_indices(), Difficulty(1.1, 1.3))
    assert m["SR"] == m["SR_stop"] == 1.0 and m["SPL"] == pytest.approx(1.0, rel=1e-5)
    assert m["steps"] == pytest.approx(np.mean([len(shortest_path(world, e.start, e.goal)) - 1 for e in eps]))


# ----- layout regularities ----------------------------------------------------------------------------
def test_next_room_is_far_more_predictable_than_chance():
    """The issue's check on a dozen houses (``scripts/roomnav_layout_entropy.py`` runs it on the default 60)."""
    synth = build_houses(SynthConfig(houses=12, seed=2))
    rooms = RoomMap.from_houses(synth.world, synth.houses)
    train, unseen = synth.split_houses["train"], synth.split_houses["val_unseen"] + synth.split_houses["test"]
    targets = target_type_ids(rooms, CONFIG)
    ent = layout_entropy(rooms, train, heldout=unseen, targets=targets)
    assert ent.pairs > 1000 and ent.houses == len(train) and ent.heldout_houses == len(unseen)
    assert ent.conditional_bits <= ent.next_given_current_bits + 1e-9 <= ent.marginal_bits + 2e-9
    # type level: far below uniform over the types that follow the current type anywhere
    assert ent.conditional_bits < 0.6 * ent.uniform_global_bits, ent
    assert ent.heldout_cross_entropy_bits < 0.7 * ent.heldout_uniform_global_bits, ent
    # among the room types this very room opens onto: below picking one of them uniformly
    assert ent.options_conditional_bits < 0.7 * ent.uniform_bits, ent
    assert ent.heldout_options_cross_entropy_bits < ent.heldout_uniform_bits, ent
    tr = transitions(rooms, train, targets)
    assert set(tr["target"].tolist()) <= set(targets.tolist())
    assert (tr["next"] != tr["current"]).all() and (tr["next"] != NO_ROOM).all()
    assert json.loads(json.dumps(ent.to_dict()))["pairs"] == ent.pairs


def test_layout_entropy_of_a_hand_made_count():
    """Closed forms on one house: H(N | C, T) from the transitions themselves."""
    synth = build_houses(SynthConfig(houses=3, seed=7))
    rooms = RoomMap.from_houses(synth.world, synth.houses)
    name = synth.split_houses["train"][0]
    tr = transitions(rooms, [name])
    ent = layout_entropy(rooms, [name])
    cells: dict = {}
    for c, t, n in zip(tr["current"], tr["target"], tr["next"]):
        cells.setdefault((c, t), []).append(n)
    expected = 0.0
    for nxt in cells.values():
        _, counts = np.unique(nxt, return_counts=True)
        p = counts / counts.sum()
        expected += len(nxt) * float(-(p * np.log2(p)).sum())
    assert ent.conditional_bits == pytest.approx(expected / len(tr["next"]))
    assert ent.pairs == len(tr["next"]) and np.isnan(ent.heldout_cross_entropy_bits)
