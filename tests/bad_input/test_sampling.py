"""Impossible sampling requests: one clear error naming the request, never a traceback or a loop."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import langnav  # noqa: F401  (registers the environments)
from langnav.errors import InvalidArgumentError, LangnavError
from langnav.registration import POINTNAV_ENV_IDS
from langnav.world.generated import random_world
from langnav.world.routes import check_route_request, sample_routes


@pytest.fixture(scope="module")
def world():
    return random_world(3, seed=4, cells=20)


def longest(world) -> int:
    return max(int(s.hops.max()) for s in world.scans)


@pytest.mark.fault("sampling requests")
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"min_hops": 5, "max_hops": 3}, "min_hops 5 > max_hops 3"),
        ({"min_hops": "longest+1", "max_hops": "longest+5"}, "no route of"),
        ({"min_hops": -2, "max_hops": 3}, "min_hops must be a whole number of edges >= 0, not -2"),
        ({"min_hops": 1.5, "max_hops": 3}, "min_hops must be a whole number"),
        ({"scans": []}, "no scans to sample routes in"),
        ({"scans": [7]}, "scan index 7 is not in 0..2"),
        ({"num": -1}, "must be a whole number >= 0, not -1"),
        ({"num": 2.5}, "not 2.5"),
    ],
    ids=["min above max", "longer than any graph", "negative hops", "fractional hops", "no scans", "scan out of range", "negative count", "fractional count"],
)
def test_impossible_route_requests(world, kwargs: dict, message: str) -> None:
    kw = {k: (longest(world) + int(v.split("+")[1]) if isinstance(v, str) else v) for k, v in kwargs.items()}
    num = kw.pop("num", 5)
    if "scans" in kw:
        kw["scans"] = np.array(kw["scans"], dtype=np.int64)
    with pytest.raises(InvalidArgumentError) as info:
        sample_routes(world, num, np.random.default_rng(0), **kw)
    assert message in str(info.value) and "\n" not in str(info.value)
    if message == "no route of":
        assert f"longest shortest path has {longest(world)} edges" in str(info.value)


@pytest.mark.fault("sampling requests", expect="result")
def test_possible_requests_at_the_edge(world) -> None:
    top = longest(world)
    routes = sample_routes(world, 4, np.random.default_rng(0), min_hops=top, max_hops=top)
    assert [len(r) - 1 for r in routes] == [top] * 4
    assert sample_routes(world, 0, np.random.default_rng(0)) == []


@pytest.mark.fault("sampling requests")
def test_route_length_no_pair_reaches(world) -> None:
    with pytest.raises(InvalidArgumentError, match=r"at least 100000 m long exists .* farthest pair is"):
        check_route_request(world, min_hops=1, max_hops=3, min_distance_m=1e5, what="data augment")


@pytest.mark.fault("sampling requests")
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"min_hops": 4, "max_hops": 2}, "min_hops 4 > max_hops 2"),
        ({"min_hops": 999, "max_hops": 1000}, "no route of 999..1000 edges in this world"),
        ({"min_hops": -1, "max_hops": 2}, "min_hops must be a whole number of edges >= 0"),
    ],
    ids=["min above max", "longer than any graph", "negative"],
)
def test_gym_env_impossible_hops(kwargs: dict, message: str) -> None:
    with pytest.raises(InvalidArgumentError) as info:
        gym.make(POINTNAV_ENV_IDS[0], world=random_world(2, seed=5, cells=20), **kwargs)
    assert message in str(info.value)


@pytest.mark.fault("sampling requests", expect="result")
def test_gym_env_rare_routes_still_found() -> None:
    """Only the longest routes qualify: the sampler still finds them (no RuntimeError after 1000 tries)."""
    world = random_world(2, seed=5, cells=20)
    top = longest(world)
    env = gym.make(POINTNAV_ENV_IDS[0], world=world, min_hops=top, max_hops=top).unwrapped
    for seed in range(5):
        env.reset(seed=seed)
        assert int(world.hops(env._env.viewpoint, np.array([env._goal]))[0]) == top


@pytest.mark.fault("sampling requests")
def test_synth_more_distinct_routes_than_exist() -> None:
    """Asking for more distinct routes than a house has is refused, not silently duplicated."""
    from langnav.world.houses.synth import SynthConfig, build

    config = SynthConfig(houses=3, train_routes=200_000, val_routes=1, min_hops=6, max_hops=6, min_distance_m=0.0, instructions_per_route=1)
    with pytest.raises(LangnavError) as info:
        build(config)
    assert "distinct routes" in str(info.value) and "all taken" in str(info.value)


@pytest.mark.fault("sampling requests", expect="result")
def test_synth_routes_are_distinct_until_exhausted() -> None:
    from langnav.world.houses.synth import SynthConfig, build

    data = build(SynthConfig(houses=3, train_routes=30, val_routes=5, instructions_per_route=1))
    seen = [(it["scan"], it["path"][0], it["path"][-1]) for split in ("train", "val_seen") for it in data.items[split]]
    assert len(seen) == len(set(seen))
