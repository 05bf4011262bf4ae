"""The modular find agent with its stages' implementations: every stage's oracle together finds
almost every target; the stages tell where an agent fails; a question is asked only when fitting
candidates tie and then finds the target; a named room is searched first."""

from __future__ import annotations

import pytest

from langnav.tasks.find.agent import AgentConfig, HouseView, NearestRooms, OracleRoom, PriorRooms, path_between, run_episode
from langnav.tasks.find.data import FindDataConfig, build_find_episodes
from langnav.tasks.find.evaluate import evaluate_agent, summary
from langnav.tasks.find.parse import Vocabulary, parse_request
from langnav.world.houses.synth import SynthConfig, build_houses

SUCCESS_M = 1.5


@pytest.fixture(scope="module")
def world():
    synth = build_houses(SynthConfig(houses=6, seed=4, priors="homes"))
    eps = build_find_episodes(synth, FindDataConfig(train_episodes=10, val_episodes=40, success_distance_m=SUCCESS_M))
    return synth, eps["val_unseen"] + eps["test"]


def _run(world, config: AgentConfig, rooms=None):
    synth, episodes = world
    return evaluate_agent(synth.houses, episodes, config, rooms or NearestRooms(), success_distance_m=SUCCESS_M)


def test_paths_follow_the_graph(world) -> None:
    synth, episodes = world
    h = synth.house(episodes[0].scan)
    p = path_between(h, 0, h.scan.num_viewpoints - 1)
    nb = h.scan.neighbours
    assert p[0] == 0 and p[-1] == h.scan.num_viewpoints - 1 and all(b in nb[a] for a, b in zip(p[:-1], p[1:]))


def test_every_oracle_together_finds_the_targets(world) -> None:
    _, m = _run(world, AgentConfig(rooms="oracle", chooser="oracle", verify="oracle"), OracleRoom())
    s = summary(m)
    assert s["SR"] > 0.9 and s["stage_room"] > 0.9 and s["questions"] == 0
    assert (m["SR"] <= m["stage_verified"]).all() and (m["SPL"] <= m["SR"]).all()


def test_the_stages_tell_where_an_agent_fails(world) -> None:
    """Choosing the first instance seen, unconfirmed, fails at the instance stage: it reaches the
    category as often as the listener does, and chooses the target less often."""
    _, first = _run(world, AgentConfig(chooser="first", verify="none", dialogue=False))
    _, listener = _run(world, AgentConfig(chooser="attributes", verify="none", dialogue=False))
    f, a = summary(first), summary(listener)
    assert f["stage_category"] == a["stage_category"] == 1.0
    assert f["stage_instance"] < a["stage_instance"] and f["SR"] < a["SR"]
    wrong = first["stage_instance"] == 0
    assert wrong.any() and (first["SR"][wrong] <= 1).all()


def test_dialogue_asks_only_when_fitting_candidates_tie_and_then_finds_the_target() -> None:
    synth = build_houses(SynthConfig(houses=6, seed=9, priors="homes"))  # houses where some candidates the attributes fit tie
    eps = build_find_episodes(synth, FindDataConfig(train_episodes=10, val_episodes=60, success_distance_m=SUCCESS_M, distractors_only=True))
    episodes = eps["val_unseen"] + eps["test"]
    run = lambda dialogue: evaluate_agent(synth.houses, episodes, AgentConfig(chooser="attributes", verify="none", dialogue=dialogue), NearestRooms(), success_distance_m=SUCCESS_M)[1]  # noqa: E731
    asked, silent = run(True), run(False)
    assert summary(asked)["questions"] < 1.0 and summary(silent)["questions"] == 0
    q = asked["questions"] > 0
    assert q.any(), "no request needed a question"
    assert (asked["SR"][~q] == silent["SR"][~q]).all()  # no question, no difference
    assert (asked["SR"][q] >= silent["SR"][q]).all() and (asked["SR"][q] == 1).all()


def test_a_named_room_goes_first_and_the_prior_orders_the_rest(world) -> None:
    synth, episodes = world
    e = next(e for e in episodes if e.request.room is not None) if any(e.request.room for e in episodes) else None
    if e is None:
        pytest.skip("no request in these episodes names a room")
    h = synth.house(e.scan)
    view = HouseView.of(h, SUCCESS_M)
    request = parse_request(e.text, Vocabulary.of(h.priors))
    first = NearestRooms().order(view, request, e.start, e.request.target)[0]
    assert h.rooms[first].type == e.request.room
    prior = PriorRooms(lambda category: {"kitchen": 0.9, "bathroom": 0.1})
    order = prior.order(view, request._replace(room=None) if hasattr(request, "_replace") else type(request)(request.category, request.colour, request.size, None, request.anchor, ()), e.start, e.request.target)
    kitchens = [r for r in order if h.rooms[r].type == "kitchen"]
    if kitchens:
        assert h.rooms[order[0]].type == "kitchen"
    out = run_episode(view, e, request, AgentConfig(), NearestRooms())
    assert out.rooms_tried[0] == first


def test_the_heading_follows_the_last_move(world) -> None:
    """The agent faces the way it last went (the learned navigator and search start from it)."""
    import math

    synth, episodes = world
    e = episodes[0]
    h = synth.house(e.scan)
    view = HouseView.of(h, SUCCESS_M)
    out = run_episode(view, e, parse_request(e.text, Vocabulary.of(h.priors)), AgentConfig(), NearestRooms())
    if len(out.path) < 2:
        pytest.skip("the target was in view from the start")
    a, b = h.scan.positions[out.path[-2]], h.scan.positions[out.path[-1]]
    assert out.heading == pytest.approx(math.atan2(b[0] - a[0], b[1] - a[1]), abs=1e-6)


def test_the_oracle_search_is_an_upper_bound_on_visiting_the_room(world) -> None:
    """Straight to the nearest instance not seen yet, a target already seen from afar included,
    finds as many targets as visiting every viewpoint of the room, on shorter paths."""
    oracles = dict(rooms="oracle", chooser="oracle", verify="oracle")
    _, visit = _run(world, AgentConfig(**oracles), OracleRoom())
    _, straight = _run(world, AgentConfig(**oracles, search="oracle"), OracleRoom())
    v, s = summary(visit), summary(straight)
    assert s["SR"] >= v["SR"] > 0.9 and s["SPL"] > v["SPL"]
