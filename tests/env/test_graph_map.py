"""Tests for GraphMapEnv: the explored-graph map, its global action space and the walks it takes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from langnav.env import IGNORE, STOP, BatchNavEnv, EnvConfig
from langnav.env.graph_map import GraphMapEnv, two_hop_table
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.features import GeometryFeatures
from langnav.world import World
from langnav.world.generated import random_world
from langnav.world.geometry import view_index
from langnav.world.routes import sample_routes
from tests.helpers.worlds import make_world


@pytest.fixture(scope="module")
def line_world() -> World:
    """A corridor 0-1-2-3 (2 m apart, eastwards), 4 north of 0, and 5 joining 3 and 4 (a shortcut
    the agent cannot know before it stands at 4 or 5)."""
    return make_world(
        [[0, 0, 0], [2, 0, 0], [4, 0, 0], [6, 0, 0], [0, 2, 0], [3, 2, 0]],
        [(0, 1), (1, 2), (2, 3), (0, 4), (3, 5), (4, 5)],
        "line",
    )


@pytest.fixture(scope="module")
def u_world() -> World:
    """A U of 2 m hops 0-1-2-3-4-5-6 whose ends 0 and 6 share the neighbour 7."""
    return make_world(
        [[0, 0, 0], [0, 2, 0], [0, 4, 0], [2, 4, 0], [4, 4, 0], [4, 2, 0], [4, 0, 0], [2, 0, 0]],
        [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 7), (7, 0)],
        "u",
    )


@pytest.fixture(scope="module")
def gen_world() -> World:
    return random_world(4, seed=7, cells=50)


@pytest.fixture(scope="module")
def gen_features(gen_world: World) -> np.ndarray:
    return GeometryFeatures().table(gen_world)


def map_env(world: World, features=None, map_size: int = 32, **kw) -> GraphMapEnv:
    return GraphMapEnv(world, features, EnvConfig(panorama=features is not None, **kw), map_size=map_size)


def known_distances(world: World, walked: np.ndarray, source: int) -> np.ndarray:
    """Dijkstra from ``source`` over the edges with a visited end (the known graph), computed afresh."""
    visited = np.zeros(world.num_viewpoints, dtype=bool)
    visited[walked] = True
    src = np.repeat(np.arange(world.num_viewpoints), world.max_degree)
    dst = world.neighbours.ravel()
    ok = (dst >= 0) & (visited[src] | visited[np.maximum(dst, 0)])
    graph = csr_matrix((world.nbr_distance.ravel()[ok].astype(np.float64), (src[ok], dst[ok])), shape=(world.num_viewpoints,) * 2)
    return dijkstra(graph, directed=False, indices=source)


def seen_set(world: World, walked: np.ndarray) -> set[int]:
    """Visited viewpoints and their neighbours."""
    nb = world.neighbours[np.unique(walked)]
    return set(np.unique(walked).tolist()) | set(nb[nb >= 0].tolist())


def hop_lengths(world: World, path: np.ndarray) -> float:
    """Sum of the edge lengths along a path of adjacent viewpoints."""
    slots = world.candidate_slot(path[:-1], path[1:])
    assert (slots >= 0).all()
    return float(world.nbr_distance[path[:-1], slots].astype(np.float64).sum())


def random_map_actions(obs: dict, rng: np.random.Generator, done: np.ndarray, p_stop: float = 0.0) -> np.ndarray:
    m = obs["action_mask"].copy()
    m[:, 0] = rng.random(len(m)) < p_stop
    m[~m.any(axis=1), 0] = True
    act = np.array([rng.choice(np.flatnonzero(row)) for row in m])
    return np.where(done, IGNORE, act)


# ----- agreement with BatchNavEnv ---------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_neighbour_moves_match_batch_env(gen_world: World, gen_features: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, k = 10, gen_world.max_degree
    starts = rng.integers(gen_world.num_viewpoints, size=n)
    heads = rng.uniform(0, 2 * math.pi, n)
    elevs = rng.uniform(-0.5, 0.5, n)
    base = BatchNavEnv(gen_world, gen_features, EnvConfig(max_steps=12))
    env = GraphMapEnv(gen_world, gen_features, EnvConfig(max_steps=12), map_size=20)
    ob, om = base.reset(starts, heads, elevs), env.reset(starts, heads, elevs)
    checked = 0
    while not base.done.all():
        for key in ("viewpoint", "heading", "elevation", "view_index", "panorama"):
            np.testing.assert_array_equal(om[key], ob[key], err_msg=key)
        nbr = ob["cand_mask"]  # the first `degree` slots are the neighbours, exactly as in BatchNavEnv
        for key in ("cand_viewpoint", "cand_mask", "cand_features", "cand_view", "cand_visited"):
            np.testing.assert_array_equal(om[key][:, :k][nbr], ob[key][nbr], err_msg=key)
        np.testing.assert_array_equal(om["action_mask"][:, : k + 1][ob["action_mask"]], True)
        # the neighbours' view features are the panorama's views that cand_view picks
        b_idx, s_idx = np.nonzero(ob["cand_mask"])
        np.testing.assert_array_equal(
            om["cand_view_features"][b_idx, s_idx], ob["panorama"][b_idx, ob["cand_view"][b_idx, s_idx]]
        )
        assert (om["cand_adjacent"][:, :k] == ob["cand_mask"]).all() and not om["cand_adjacent"][:, k:].any()
        checked += len(b_idx)
        m = ob["action_mask"].copy()  # neighbour moves (and sometimes STOP) only
        m[:, 0] = rng.random(n) < 0.1
        m[~m.any(axis=1), 0] = True
        act = np.where(base.done, IGNORE, [rng.choice(np.flatnonzero(row)) for row in m])
        ob, term_b, trunc_b = base.step(act)
        om, term_m, trunc_m = env.step(act)
        np.testing.assert_array_equal(term_m, term_b)
        np.testing.assert_array_equal(trunc_m, trunc_b)
        np.testing.assert_array_equal(env.steps, base.steps)
    assert checked > 100
    assert env.trajectories() == base.trajectories()
    for b, path in enumerate(env.trajectory_indices()):
        assert env.walked[b] == pytest.approx(hop_lengths(gen_world, path) if len(path) > 1 else 0.0)


def test_observation_shapes(gen_world: World, gen_features: np.ndarray) -> None:
    env = GraphMapEnv(gen_world, gen_features, EnvConfig(), map_size=12)
    obs = env.reset(np.array([0, 60, 120]))
    assert env.num_actions == 13 and env.map_size == 12
    assert obs["cand_viewpoint"].shape == (3, 12) and obs["action_mask"].shape == (3, 13)
    assert obs["cand_features"].shape == (3, 12, 6)
    assert obs["cand_view_features"].shape == (3, 12, gen_features.shape[2])
    assert obs["cand_path_distance"].dtype == np.float32
    # at the start the map is the start and its neighbours: every candidate is a neighbour
    np.testing.assert_array_equal(obs["cand_adjacent"], obs["cand_mask"])
    np.testing.assert_array_equal(obs["cand_mask"].sum(axis=1), gen_world.degree[[0, 60, 120]])
    no_feat = GraphMapEnv(gen_world, None, EnvConfig(panorama=False), map_size=12).reset(np.array([0]))
    assert "cand_view_features" not in no_feat and "panorama" not in no_feat


# ----- jumps along known paths ------------------------------------------------------------------
def test_jump_walks_the_known_shortest_path(line_world: World) -> None:
    env = map_env(line_world)
    obs = env.reset(np.array([0]))
    assert obs["cand_viewpoint"][0, :2].tolist() == [4, 1]  # by heading: north, east
    for _ in range(3):  # east along the corridor to 3
        obs, _, _ = env.step(np.array([int(np.flatnonzero(obs["cand_viewpoint"][0] == env.viewpoint[0] + 1)[0]) + 1]))
    assert env.viewpoint[0] == 3 and env.walked[0] == pytest.approx(6.0)
    # neighbours of 3 (2 at 270°, 5 at 304°), then 1, 0, 4 by known distance
    n = int(obs["cand_mask"][0].sum())
    assert obs["cand_viewpoint"][0, :n].tolist() == [2, 5, 1, 0, 4]
    np.testing.assert_allclose(obs["cand_path_distance"][0, :n], [2, math.hypot(3, 2), 4, 6, 8], rtol=1e-6)
    assert obs["cand_adjacent"][0, :n].tolist() == [True, True, False, False, False]
    assert obs["cand_visited"][0, :n].tolist() == [True, False, True, True, False]
    assert obs["cand_view"][0, 2:n].tolist() == [-1, -1, -1]
    # 4 is 6.6 m away through 5, but the agent knows only the way back through 0
    assert line_world.distance(3, 4) == pytest.approx(math.hypot(3, 2) + 3)
    obs, term, trunc = env.step(np.array([5]))
    assert not term.any() and not trunc.any()
    assert env.trajectory_indices()[0].tolist() == [0, 1, 2, 3, 2, 1, 0, 4]
    assert env.steps[0] == 4  # one decision, however many hops
    assert env.walked[0] == pytest.approx(14.0)
    traj = env.trajectories()[0]
    np.testing.assert_allclose([h for _, h, _ in traj[4:]], [1.5 * math.pi] * 3 + [0.0], atol=1e-6)  # west thrice, then north
    assert all(e == 0.0 for _, _, e in traj[4:])
    assert obs["heading"][0] == pytest.approx(0.0) and obs["elevation"][0] == 0.0
    # at 4 the map gains 5; its shortest known path is now the direct edge
    i5 = int(np.flatnonzero(obs["cand_viewpoint"][0] == 5)[0])
    assert obs["cand_adjacent"][0, i5] and obs["cand_path_distance"][0, i5] == pytest.approx(3.0)


def test_jump_passes_through_a_seen_node(u_world: World) -> None:
    env = map_env(u_world)
    env.reset(np.array([0]))
    for nxt in range(1, 7):  # round the U to 6
        obs, _, _ = env.step(np.array([int(u_world.candidate_slot(env.viewpoint[0], nxt)) + 1]))
    assert 7 not in env.trajectory_indices()[0]
    i1 = int(np.flatnonzero(obs["cand_viewpoint"][0] == 1)[0])
    assert obs["cand_path_distance"][0, i1] == pytest.approx(6.0)  # 6 -> 7 -> 0 -> 1, not back round the U (10 m)
    assert obs["cand_visited"][0, i1] and not obs["cand_adjacent"][0, i1]
    env.step(np.array([i1 + 1]))
    assert env.trajectory_indices()[0].tolist() == [0, 1, 2, 3, 4, 5, 6, 7, 0, 1]
    assert env.walked[0] == pytest.approx(12.0 + 6.0)
    assert env.steps[0] == 7


def test_random_jumps_follow_known_paths(gen_world: World, gen_features: np.ndarray) -> None:
    """Every decision walks exactly the known distance of the chosen node, along edges, and the
    observed distances are Dijkstra's over the known graph."""
    rng = np.random.default_rng(3)
    n = 8
    env = GraphMapEnv(gen_world, gen_features, EnvConfig(max_steps=15), map_size=24)
    obs = env.reset(rng.integers(gen_world.num_viewpoints, size=n))
    far_jumps = 0
    while not env.done.all():
        paths = env.trajectory_indices()
        for b in range(n):
            if env.done[b]:
                continue
            cand, mask = obs["cand_viewpoint"][b], obs["cand_mask"][b]
            ref = known_distances(gen_world, paths[b], int(env.viewpoint[b]))
            np.testing.assert_allclose(obs["cand_path_distance"][b, mask], ref[cand[mask]], rtol=1e-5)
            far = mask & ~obs["cand_adjacent"][b]
            np.testing.assert_allclose(obs["cand_features"][b, far, 4], ref[cand[far]], rtol=1e-5)
            assert (np.diff(obs["cand_path_distance"][b, far]) >= 0).all()  # farther nodes by distance
        act = random_map_actions(obs, rng, env.done, p_stop=0.03)
        chosen = np.where(act > 0, obs["cand_path_distance"][np.arange(n), np.maximum(act - 1, 0)], 0.0)
        target = np.where(act > 0, obs["cand_viewpoint"][np.arange(n), np.maximum(act - 1, 0)], obs["viewpoint"])
        far_jumps += int(((act > 0) & ~obs["cand_adjacent"][np.arange(n), np.maximum(act - 1, 0)]).sum())
        before, steps = env.walked.copy(), env.steps.copy()
        obs, _, _ = env.step(act)
        np.testing.assert_allclose(env.walked - before, chosen, rtol=1e-5, atol=1e-9)
        assert ((env.steps - steps) == (act != IGNORE)).all()
        np.testing.assert_array_equal(obs["viewpoint"], target)
    assert far_jumps > 20
    for b, path in enumerate(env.trajectory_indices()):
        assert gen_world.first_jump(path) is None  # every hop is a navigable edge
        assert env.walked[b] == pytest.approx(hop_lengths(gen_world, path))
        assert len(path) > env.steps[b] - 1  # jumps add more than one entry


def test_map_holds_only_seen_nodes(gen_world: World) -> None:
    rng = np.random.default_rng(4)
    n = 6
    env = map_env(gen_world, map_size=16, max_steps=12)
    obs = env.reset(rng.integers(gen_world.num_viewpoints, size=n))
    while not env.done.all():
        paths = env.trajectory_indices()
        for b in range(n):
            expected = seen_set(gen_world, paths[b])
            assert set(env.map_nodes(b).tolist()) == expected
            cands = obs["cand_viewpoint"][b][obs["cand_mask"][b]]
            assert set(cands.tolist()) <= expected - {int(env.viewpoint[b])}
            assert len(set(cands.tolist())) == len(cands)  # no node twice
            assert len(cands) == min(16, len(expected) - 1)
            visited = set(paths[b].tolist())
            assert obs["cand_visited"][b][obs["cand_mask"][b]].tolist() == [c in visited for c in cands]
        obs, _, _ = env.step(random_map_actions(obs, rng, env.done))


def test_map_size_truncation_and_masks(gen_world: World) -> None:
    k = gen_world.max_degree
    rng = np.random.default_rng(5)
    env = map_env(gen_world, map_size=k)
    obs = env.reset(rng.integers(gen_world.num_viewpoints, size=6))
    for _ in range(8):
        obs, _, _ = env.step(random_map_actions(obs, rng, env.done))
    assert obs["cand_viewpoint"].shape == (6, k) and obs["action_mask"].shape == (6, k + 1)
    mask = obs["cand_mask"]
    assert obs["action_mask"][:, 0].all()
    np.testing.assert_array_equal(obs["action_mask"][:, 1:], mask)
    np.testing.assert_array_equal(mask, obs["cand_viewpoint"] >= 0)
    assert (mask.sum(axis=1) == np.minimum(k, [len(env.map_nodes(b)) - 1 for b in range(6)])).all()
    assert all(mask[b, : mask[b].sum()].all() for b in range(6))  # filled slots come first
    assert (obs["cand_features"][~mask] == 0).all() and (obs["cand_view"][~mask] == -1).all()
    assert (obs["cand_path_distance"][~mask] == 0).all() and not obs["cand_visited"][~mask].any()
    paths = env.trajectory_indices()
    truncated = 0
    for b in range(6):  # the nodes kept are the nearest ones
        far = mask[b] & ~obs["cand_adjacent"][b]
        left_out = set(env.map_nodes(b).tolist()) - set(obs["cand_viewpoint"][b][mask[b]].tolist()) - {int(env.viewpoint[b])}
        truncated += len(left_out)
        if far.any() and left_out:
            ref = known_distances(gen_world, paths[b], int(env.viewpoint[b]))
            assert obs["cand_path_distance"][b, far].max() <= ref[list(left_out)].min() + 1e-5
    assert truncated > 0


def test_cand_view_features_of_far_nodes_come_from_their_observer(line_world: World) -> None:
    feats = np.random.default_rng(0).normal(size=(line_world.num_viewpoints, 36, 5)).astype(np.float32)
    env = GraphMapEnv(line_world, feats, EnvConfig(), map_size=8)
    env.reset(np.array([0]))
    for nxt in (1, 2, 3):
        obs, _, _ = env.step(np.array([int(line_world.candidate_slot(env.viewpoint[0], nxt)) + 1]))
    cand = obs["cand_viewpoint"][0].tolist()

    def seen_view(observer: int, node: int) -> np.ndarray:
        slot = int(line_world.candidate_slot(observer, node))
        return feats[observer, view_index(line_world.nbr_heading[observer, slot], line_world.nbr_elevation[observer, slot])]

    np.testing.assert_array_equal(obs["cand_view_features"][0, cand.index(4)], seen_view(0, 4))  # seen from 0 only
    np.testing.assert_array_equal(obs["cand_view_features"][0, cand.index(1)], seen_view(2, 1))  # 2 saw it after 0 did
    np.testing.assert_array_equal(obs["cand_view_features"][0, cand.index(5)], seen_view(3, 5))
    assert (obs["cand_view_features"][0, len(cand) - cand.count(-1) :] == 0).all()
    # features of a far node: the straight line from 3 to 4 relative to the heading (east)
    rel = math.atan2(-6, 2) - math.pi / 2
    np.testing.assert_allclose(
        obs["cand_features"][0, cand.index(4)], [math.cos(rel), math.sin(rel), 1, 0, 8, 0.2], rtol=1e-5, atol=1e-6
    )


# ----- teacher, limits, errors ------------------------------------------------------------------
def test_teacher_reaches_goals(gen_world: World) -> None:
    routes = sample_routes(gen_world, 40, np.random.default_rng(6))
    starts = np.array([r[0] for r in routes])
    goals = np.array([r[-1] for r in routes])
    env = map_env(gen_world, map_size=16, max_steps=30)
    env.reset(starts)
    stopped = np.zeros(len(routes), dtype=bool)
    while not env.done.all():
        _, term, trunc = env.step(env.shortest_path_actions(goals))
        assert not trunc.any()
        stopped |= term
    assert stopped.all()
    np.testing.assert_array_equal(env.viewpoint, goals)
    for r, t in zip(routes, env.trajectory_indices()):
        np.testing.assert_array_equal(t, r)
    np.testing.assert_allclose(env.walked, gen_world.distance(starts, goals), rtol=1e-5)


def test_max_steps_truncates_a_jump(line_world: World) -> None:
    env = map_env(line_world, max_steps=4)
    env.reset(np.array([0, 0]))
    for _ in range(3):
        env.step(np.array([int(line_world.candidate_slot(env.viewpoint[0], env.viewpoint[0] + 1)) + 1, 1]))
    _, term, trunc = env.step(np.array([5, STOP]))  # agent 0 jumps back to 4 on its last step
    assert trunc.tolist() == [True, False] and term.tolist() == [False, True]
    assert env.done.all()
    assert env.trajectory_indices()[0].tolist() == [0, 1, 2, 3, 2, 1, 0, 4]
    with pytest.raises(InvalidActionError, match="agent 0"):
        env.step(np.array([1, STOP]))


def test_invalid_actions(line_world: World) -> None:
    env = map_env(line_world, map_size=4)
    obs = env.reset(np.array([0, 3]))
    assert obs["cand_mask"].sum(axis=1).tolist() == [2, 2]
    with pytest.raises(InvalidActionError, match=r"agent 1 .*map action 3 .*\(1\.\.2; map_size 4\)"):
        env.step(np.array([1, 3]))  # a masked slot
    with pytest.raises(InvalidActionError, match=r"agent 0 .*map action 5"):
        env.step(np.array([5, 1]))  # beyond the map size
    with pytest.raises(InvalidActionError, match=r"agent 0 .*map action -1"):
        env.step(np.array([IGNORE, 1]))  # IGNORE is only for ended agents
    with pytest.raises(InvalidActionError, match="expected 2 actions"):
        env.step(np.array([1]))
    assert env.steps.tolist() == [0, 0] and env.viewpoint.tolist() == [0, 3]  # nothing moved
    obs, _, _ = env.step(np.array([2, 1]))  # both legal: 0 -> 1, 3 -> 2
    assert obs["viewpoint"].tolist() == [1, 2]


def test_constructor_errors(line_world: World, gen_world: World) -> None:
    with pytest.raises(InvalidArgumentError, match=f"map_size 3 .*largest degree {gen_world.max_degree}"):
        GraphMapEnv(gen_world, None, EnvConfig(), map_size=3)
    with pytest.raises(InvalidArgumentError, match="panoramic"):
        GraphMapEnv(line_world, None, EnvConfig(action_space="low_level"))
    with pytest.raises(InvalidArgumentError, match="whole number"):
        GraphMapEnv(line_world, None, EnvConfig(), map_size=4.5)
    assert GraphMapEnv(gen_world, None, EnvConfig(), map_size=gen_world.max_degree).num_actions == gen_world.max_degree + 1
    env = map_env(line_world)
    with pytest.raises(InvalidArgumentError, match="reset"):
        env.observe()
    env.reset(np.array([0]))
    with pytest.raises(InvalidArgumentError, match="agent must be an index in 0..0"):
        env.map_nodes(1)


def test_reset_agents_clears_a_map(line_world: World) -> None:
    env = map_env(line_world)
    env.reset(np.array([0, 0]))
    for _ in range(3):
        env.step(np.array([int(line_world.candidate_slot(env.viewpoint[b], env.viewpoint[b] + 1)) + 1 for b in range(2)]))
    walked0 = env.walked.copy()
    assert walked0.tolist() == pytest.approx([6.0, 6.0])
    map0 = env.map_nodes(0).tolist()
    assert env.reset_agents(np.array([1]), np.array([2]), observe=False) is None
    assert env.map_nodes(1).tolist() == [1, 2, 3]  # the new start and its neighbours only
    assert env.map_nodes(0).tolist() == map0 == [0, 1, 2, 3, 4, 5]
    assert env.walked.tolist() == [6.0, 0.0] and walked0[1] == pytest.approx(6.0)  # the old array kept its value
    assert env.trajectory_indices()[1].tolist() == [2]
    # a step right after the restart uses the new candidates (slot 2 of agent 1 is 1, its west neighbour)
    obs, _, _ = env.step(np.array([STOP, 2]))
    assert obs["viewpoint"].tolist() == [3, 1]
    assert obs["cand_viewpoint"][1][obs["cand_mask"][1]].tolist() == [2, 0, 3]  # neighbours east, west; then 3
    assert obs["cand_visited"][1][obs["cand_mask"][1]].tolist() == [True, False, False]
    assert set(env.map_nodes(1).tolist()) == {0, 1, 2, 3}
    with pytest.raises(InvalidActionError, match="agent 1"):
        env.step(np.array([STOP, 4]))  # 1's map has 3 candidates: 2, 0 and 3
    env.reset(np.array([4, 4]))
    assert env.map_nodes(0).tolist() == env.map_nodes(1).tolist() == [0, 4, 5]
    assert env.walked.tolist() == [0.0, 0.0]


def test_state_dict_round_trip(gen_world: World) -> None:
    rng = np.random.default_rng(8)
    env = map_env(gen_world, map_size=16)
    obs = env.reset(rng.integers(gen_world.num_viewpoints, size=5))
    for _ in range(5):
        obs, _, _ = env.step(random_map_actions(obs, rng, env.done))
    state = env.state_dict()
    assert "_hop2_node" not in state and "_dvv" in state
    actions = []
    for _ in range(5):
        act = random_map_actions(obs, rng, env.done)
        actions.append(act)
        obs, _, _ = env.step(act)
    other = map_env(gen_world, map_size=16)
    other.load_state_dict(state)
    for act in actions:
        o2, _, _ = other.step(act)
    for key in obs:
        np.testing.assert_array_equal(o2[key], obs[key], err_msg=key)
    assert other.trajectories() == env.trajectories()
    np.testing.assert_array_equal(other.walked, env.walked)


def test_two_hop_table(u_world: World) -> None:
    node, dist, via = two_hop_table(u_world)
    row = {int(n): (float(d), int(v)) for n, d, v in zip(node[0], dist[0], via[0]) if n >= 0}
    assert row == {1: (2.0, -1), 7: (2.0, -1), 2: (4.0, 1), 6: (4.0, 7)}
    assert (node[node >= 0] != np.repeat(np.arange(8), node.shape[1])[node.ravel() >= 0]).all()


def test_long_exploration_grows_the_distance_table(gen_world: World) -> None:
    """Episodes visiting more viewpoints than the table first holds keep exact known distances."""
    rng = np.random.default_rng(9)
    starts = np.array([0, int(gen_world.offsets[1])])
    env = map_env(gen_world, map_size=40)
    obs = env.reset(starts)
    for _ in range(45):
        far = obs["cand_mask"] & ~obs["cand_visited"]  # prefer unvisited nodes, to explore
        act = np.array([rng.choice(np.flatnonzero(f)) + 1 if f.any() else 1 for f in far])
        obs, _, _ = env.step(act)
    paths = env.trajectory_indices()
    assert min(len(np.unique(p)) for p in paths) > 40  # beyond the first capacity of 32
    for b in range(2):
        mask = obs["cand_mask"][b]
        ref = known_distances(gen_world, paths[b], int(env.viewpoint[b]))
        np.testing.assert_allclose(obs["cand_path_distance"][b, mask], ref[obs["cand_viewpoint"][b, mask]], rtol=1e-5)
        assert env.walked[b] == pytest.approx(hop_lengths(gen_world, paths[b]))
