"""The find agent's trained components, loaded from their run folders: the prior's room order is
its P(room | category); the listener chooser goes to the candidate the listener scores highest,
ties the candidates within its margin (asking which, with dialogue, and then finding the target);
a folder that is no run of the kind is a clear error."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.errors import LangnavError
from langnav.tasks.find.agent import AgentConfig, Components, HouseView, NearestRooms, OracleRoom, path_between
from langnav.tasks.find.components import LearnedListener, LearnedRoomNav, LearnedSearch, LearnedVerifier, load_prior, run_checkpoint
from langnav.tasks.find.evaluate import evaluate_agent, summary
from langnav.tasks.prior.task import PriorTask
from langnav.world.houses.synth import SynthConfig, build_houses
from tests.tasks.find.conftest import SUCCESS_M


def test_the_prior_orders_rooms_by_its_probabilities(runs) -> None:
    rooms = load_prior(runs["prior"])
    task, model = PriorTask.for_ranking(runs["prior"] / "checkpoints" / "best.pt")
    p = task.rank(model, ["toothbrush"])
    assert rooms.rank("toothbrush") == pytest.approx(dict(zip(task.rooms, p.tolist())))
    assert rooms.rank("no such thing") == {}


def test_the_listener_chooser_follows_the_listener_and_asks_within_its_margin(runs, world) -> None:
    synth, episodes = world
    listener = LearnedListener(runs["listener"])
    h = synth.house(episodes[0].scan)
    view = HouseView.of(h, SUCCESS_M)
    objs = [i for i, o in enumerate(h.objects) if o.category == episodes[0].request.category]
    looked = sorted({v for i in objs for v in view.success[i].tolist()} | set(range(h.scan.num_viewpoints)))
    seen = [i for i in objs if any(i in view.seen[v] for v in looked)]
    cos = listener.scores(view, episodes[0].text, seen, looked)
    assert cos.shape == (len(seen),) and np.isfinite(cos).all() and (np.abs(cos) <= 1 + 1e-6).all()

    def run(**kw):
        return summary(evaluate_agent(synth.houses, episodes, AgentConfig(chooser="listener", verify="none", **kw), NearestRooms(),
                                      success_distance_m=SUCCESS_M, parts=Components(listener=listener))[1])  # fmt: skip

    silent, asking, never = run(dialogue=False), run(margin=2.0), run(margin=-1.0)
    assert never["questions"] == 0 and silent["questions"] == 0 and never["SR"] == silent["SR"]
    assert asking["questions"] > 0.5 and asking["stage_instance"] >= silent["stage_instance"]
    assert asking["SR"] > silent["SR"]  # the candidates seen tie: the user names the target, or says neither and the search goes on
    with pytest.raises(ValueError, match="needs a listener"):
        evaluate_agent(synth.houses, episodes[:1], AgentConfig(chooser="listener"), NearestRooms(), success_distance_m=SUCCESS_M)


def test_a_folder_that_is_no_run_is_a_clear_error(runs, tmp_path) -> None:
    with pytest.raises(LangnavError, match="no checkpoints/best.pt"):
        run_checkpoint(tmp_path, "a listener")
    with pytest.raises(LangnavError, match="no such run folder"):
        run_checkpoint(tmp_path / "absent", "a listener")
    with pytest.raises(LangnavError, match="listener"):
        LearnedListener(runs["prior"])


class GraphNav:
    """A navigator that walks the graph to the nearest viewpoint of a room of the type (or, with
    ``lost``, stays where it is)."""

    def __init__(self, lost: bool = False) -> None:
        self.lost, self.calls = lost, 0

    def go(self, house, start, heading, room_type):
        self.calls += 1
        if self.lost:
            return [start], heading
        vps = [v for v in range(house.scan.num_viewpoints) if house.vp_kind[v] == "room" and house.rooms[int(house.vp_room[v])].type == room_type]
        goal = min(vps, key=lambda v: house.scan.distances[start, v])
        return path_between(house, start, goal), heading


def test_a_navigator_takes_the_agent_to_each_room_and_a_lost_one_finds_nothing(world) -> None:
    synth, episodes = world
    config = AgentConfig(rooms="oracle", chooser="oracle", navigator="learned")
    by_graph = evaluate_agent(synth.houses, episodes, AgentConfig(rooms="oracle", chooser="oracle"), OracleRoom(), success_distance_m=SUCCESS_M)[1]
    nav = GraphNav()
    walked = evaluate_agent(synth.houses, episodes, config, OracleRoom(), success_distance_m=SUCCESS_M, parts=Components(navigator=nav))[1]
    # a navigator goes to the nearest room of a type: where the target's room is the house's only one of its type, it gets there
    houses = {h.name: h for h in synth.houses}
    only = np.array([sum(r.type == houses[e.scan].rooms[houses[e.scan].objects[e.request.target].room].type for r in houses[e.scan].rooms) == 1 for e in episodes])
    assert nav.calls > 0 and only.mean() > 0.5 and (walked["SR"][only] == by_graph["SR"][only]).all() and walked["SR"].mean() > 0.8
    lost = GraphNav(lost=True)
    _, stuck = evaluate_agent(synth.houses, episodes, config, OracleRoom(), success_distance_m=SUCCESS_M, parts=Components(navigator=lost))
    # it searches only the room it starts in: found where the target is seen from there
    assert stuck["SR"].mean() < walked["SR"].mean() / 2 and stuck["rooms"].mean() >= walked["rooms"].mean()
    with pytest.raises(ValueError, match="needs a navigator"):
        evaluate_agent(synth.houses, episodes[:1], config, OracleRoom(), success_distance_m=SUCCESS_M)


def test_the_trained_roomnav_navigator_walks_the_graph(runs, world) -> None:
    synth, episodes = world
    nav = LearnedRoomNav(runs["roomnav"])
    h = synth.house(episodes[0].scan)
    path, heading = nav.go(h, episodes[0].start, episodes[0].heading, h.rooms[h.objects[episodes[0].request.target].room].type)
    nb = h.scan.neighbours
    assert path[0] == episodes[0].start and all(b in nb[a] for a, b in zip(path[:-1], path[1:])) and np.isfinite(heading)
    ids, m = evaluate_agent(synth.houses, episodes[:6], AgentConfig(navigator="learned"), NearestRooms(), success_distance_m=SUCCESS_M, parts=Components(navigator=nav))
    assert len(ids) == 6 and set(m["SR"].tolist()) <= {0.0, 1.0}


def test_the_trained_search_policy_searches_the_rooms_in_the_find_houses(runs, world) -> None:
    """The policy runs in the houses of its own run, which are the find houses of the same world
    settings; whatever it walks past is seen, and the agent chooses among that."""
    synth, episodes = world
    searcher = LearnedSearch(runs["search"])
    e = episodes[0]
    h = synth.house(e.scan)
    path, heading, stopped = searcher.search(h, e.start, e.heading, e.request.category)
    nb = h.scan.neighbours
    assert path[0] == e.start and all(b in nb[a] for a, b in zip(path[:-1], path[1:])) and isinstance(stopped, bool)
    config = AgentConfig(search="learned", chooser="oracle")
    ids, m = evaluate_agent(synth.houses, episodes[:8], config, NearestRooms(), success_distance_m=SUCCESS_M, parts=Components(searcher=searcher))
    assert len(ids) == 8 and (m["SR"] <= m["stage_category"]).all()
    with pytest.raises(ValueError, match="needs a search policy"):
        evaluate_agent(synth.houses, episodes[:1], config, NearestRooms(), success_distance_m=SUCCESS_M)
    other = build_houses(SynthConfig(houses=6, seed=9, priors="homes")).houses[0]
    with pytest.raises(LangnavError, match="not one of this policy's houses|another graph"):
        searcher.search(other, 0, 0.0, e.request.category)
    with pytest.raises(LangnavError, match="never searched for 'unicorn'"):
        searcher.goal("unicorn")


def test_the_trained_verifier_confirms_where_the_agent_stops(runs, world) -> None:
    """It judges the category in the view the agent faces: accepting the target's category from a
    viewpoint that sees it nearby far more often than from one that sees none of its category."""
    synth, episodes = world
    searcher = LearnedSearch(runs["search"])
    verifier = LearnedVerifier(runs["verifier"], searcher)
    near, far = [], []
    for e in episodes[:20]:
        h = synth.house(e.scan)
        view = HouseView.of(h, SUCCESS_M)
        t = e.request.target
        near.append(verifier.accepts(view, e.success[0], t))
        blind = [v for v in range(h.scan.num_viewpoints) if not any(h.objects[o].category == h.objects[t].category for o in view.seen[v])]
        far.append(verifier.accepts(view, blind[0], t))
    assert np.mean(near) >= np.mean(far)
    config = AgentConfig(chooser="oracle", verify="learned")
    ids, m = evaluate_agent(synth.houses, episodes[:8], config, NearestRooms(), success_distance_m=SUCCESS_M, parts=Components(verifier=verifier))
    assert len(ids) == 8 and (m["SR"] <= m["stage_verified"]).all()
    with pytest.raises(ValueError, match="needs a verifier"):
        evaluate_agent(synth.houses, episodes[:1], config, NearestRooms(), success_distance_m=SUCCESS_M)
