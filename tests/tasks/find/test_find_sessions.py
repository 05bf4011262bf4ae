"""Lifelong find sessions: requests for distinct instances of one house, each starting where the
last stopped; with memory, a request for something already seen goes straight there, and SPL after
the first request is higher than without memory (paired interval); the first request is the same
either way."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.errors import DataError
from langnav.stats import paired_interval
from langnav.tasks.find.agent import AgentConfig, HouseView, NearestRooms
from langnav.tasks.find.data import FindDataConfig
from langnav.tasks.find.parse import Vocabulary
from langnav.tasks.find.sessions import Memory, build_find_sessions, evaluate_sessions, run_session
from langnav.world.houses.house import priors_of
from langnav.world.houses.synth import SynthConfig, build_houses

SUCCESS_M = 1.5
DATA = FindDataConfig(success_distance_m=SUCCESS_M)


@pytest.fixture(scope="module")
def world():
    synth = build_houses(SynthConfig(houses=6, seed=4, priors="homes"))
    sessions = build_find_sessions(synth, DATA, sessions=16)
    return synth, sessions["val_unseen"] + sessions["test"]


def test_sessions_ask_for_distinct_instances_of_one_house(world) -> None:
    synth, sessions = world
    assert len(sessions) == 32
    for s in sessions:
        targets = [r.target for r in s.requests]
        assert len(set(targets)) == len(targets) and 2 <= len(targets) <= 10
        h = synth.house(s.scan)
        assert all(h.objects[r.target].category == r.category for r in s.requests)
        d = h.scan.distances[s.start, list(s.success[0])].min()
        assert DATA.min_distance_m <= d <= DATA.max_distance_m
    assert np.mean([len(s.requests) >= 5 for s in sessions]) > 0.8


def test_memory_makes_later_requests_shorter_and_leaves_the_first_alone(world) -> None:
    synth, sessions = world
    config = AgentConfig()
    _, pos, with_ = evaluate_sessions(synth.houses, sessions, config, NearestRooms(), success_distance_m=SUCCESS_M, memory=True)
    _, pos2, without = evaluate_sessions(synth.houses, sessions, config, NearestRooms(), success_distance_m=SUCCESS_M, memory=False)
    assert (pos == pos2).all() and (pos == 0).sum() == len(sessions)
    first = pos == 0
    for k in with_:
        assert np.array_equal(with_[k][first], without[k][first]), k
    diff = paired_interval(with_["SPL"][~first], without["SPL"][~first])
    assert diff.low > 0.2, diff
    assert with_["rooms"][~first].mean() < without["rooms"][~first].mean()


def test_a_request_for_something_already_seen_goes_straight_there(world) -> None:
    synth, sessions = world
    config = AgentConfig(chooser="oracle")
    straight = 0
    for s in sessions[:8]:
        h = synth.house(s.scan)
        view = HouseView.of(h, SUCCESS_M)
        vocab = Vocabulary.of(priors_of(h))
        results = run_session(view, s, config, NearestRooms(), vocab, memory=True)
        memory = Memory()
        for (metrics, path), request in zip(results, s.requests):
            if request.target in memory.objects and len(view.success[request.target]):
                assert metrics["SR"] == 1.0 and metrics["SPL"] == pytest.approx(1.0) and metrics["rooms"] == 0
                straight += 1
            for v in path:
                memory.remember(view, v)
    assert straight >= 5


@pytest.mark.parametrize("kwargs, fault", [({"length": (1, 4)}, "2 <= min <= max"), ({"length": (6, 5)}, "2 <= min <= max"), ({"sessions": 0}, ">= 1")])
def test_bad_session_settings_are_refused(world, kwargs, fault) -> None:
    synth, _ = world
    with pytest.raises(DataError, match=fault):
        build_find_sessions(synth, DATA, **kwargs)
