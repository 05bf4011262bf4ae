"""Tests for the batched environment: panoramic and low-level action spaces over one world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from langnav.env import IGNORE, STOP, BatchNavEnv, EnvConfig, LowLevelAction
from langnav.errors import InvalidActionError
from langnav.features import GeometryFeatures
from langnav.world import World
from langnav.world.generated import random_world
from langnav.world.geometry import view_index
from langnav.world.routes import sample_routes
from langnav.world.scan import Scan

L = LowLevelAction
DEG = math.radians(1.0)


def make_world(positions, edges, name: str = "hand") -> World:
    pos = np.asarray(positions, dtype=np.float64)
    n = len(pos)
    e = np.array(sorted((min(u, v), max(u, v)) for u, v in edges), dtype=np.int32).reshape(-1, 2)
    scan = Scan(name, np.array([f"{name}_{i}" for i in range(n)]), pos, np.full(n, 1.5), e, np.zeros((0, 2), np.int32))
    return World([scan])


@pytest.fixture(scope="module")
def tri_world() -> World:
    """o=0 at the origin; A=1 east (+x, heading 90°), B=2 north (+y, heading 0°), C=3 south and 1 m up."""
    return make_world([[0, 0, 0], [2, 0, 0], [0, 3, 0], [0, -1, 1]], [(0, 1), (0, 2), (0, 3), (1, 2)])


@pytest.fixture(scope="module")
def fwd_world() -> World:
    """Hand-made graph for FORWARD: from o, N at 0°, D at 25°, E at 90°, S-up (steep, 45° up) at 180°."""
    d25 = math.radians(25)
    return make_world(
        [[0, 0, 0], [0, 2, 0], [2 * math.sin(d25), 2 * math.cos(d25), 0], [2, 0, 0], [0, -1, 1]],
        [(0, 1), (0, 2), (0, 3), (0, 4)],
    )


@pytest.fixture(scope="module")
def gen_world() -> World:
    return random_world(4, seed=7, cells=50)


@pytest.fixture(scope="module")
def gen_routes(gen_world: World) -> list[np.ndarray]:
    return sample_routes(gen_world, 200, np.random.default_rng(7))


def pano_env(world: World, **kw) -> BatchNavEnv:
    return BatchNavEnv(world, None, EnvConfig(action_space="panoramic", panorama=False, **kw))


def low_env(world: World, **kw) -> BatchNavEnv:
    return BatchNavEnv(world, None, EnvConfig(action_space="low_level", panorama=False, **kw))


# ----- panoramic ------------------------------------------------------------------------------
def test_panoramic_reset_step_stop(tri_world: World) -> None:
    env = pano_env(tri_world)
    obs = env.reset(np.array([0, 0, 1]))
    assert env.num_actions == tri_world.max_degree + 1 == 4
    assert obs["viewpoint"].tolist() == [0, 0, 1]
    # neighbours of o sorted by heading: B (0°), A (90°), C (180°)
    assert obs["cand_viewpoint"][0].tolist() == [2, 1, 3]
    assert obs["cand_mask"][2].tolist() == [True, True, False]
    assert obs["action_mask"].tolist() == [[True] * 4, [True] * 4, [True, True, True, False]]
    obs, term, trunc = env.step(np.array([2, STOP, 1]))  # agent 0 -> A, agent 1 stops, agent 2 (at A) -> first nbr
    assert term.tolist() == [False, True, False] and not trunc.any()
    assert env.done.tolist() == [False, True, False]
    assert obs["viewpoint"][0] == 1 and obs["viewpoint"][1] == 0
    # an ended agent may be given STOP or IGNORE
    obs, term, trunc = env.step(np.array([STOP, IGNORE, STOP]))
    assert term.tolist() == [True, False, True]
    assert env.done.all()
    assert env.steps.tolist() == [2, 1, 2]


def test_heading_faces_neighbour_after_move(tri_world: World) -> None:
    env = pano_env(tri_world)
    env.reset(np.array([0, 0, 0]), np.array([1.0, 2.0, 3.0]), np.array([0.3, -0.2, 0.1]))
    obs, _, _ = env.step(np.array([1, 2, 3]))  # to B, A, C
    assert obs["viewpoint"].tolist() == [2, 1, 3]
    np.testing.assert_allclose(obs["heading"], [0.0, math.pi / 2, math.pi], atol=1e-6)
    np.testing.assert_allclose(obs["elevation"], 0.0)
    assert obs["view_index"].tolist() == [12, 15, 18]


def test_candidates_visited_this_episode(tri_world: World) -> None:
    env = pano_env(tri_world)
    obs = env.reset(np.array([0, 1]))
    assert not obs["cand_visited"].any()  # nothing visited yet but the start, which is no candidate of itself
    obs, _, _ = env.step(np.array([2, 1]))  # agent 0: o -> A; agent 1: A -> its first neighbour (o)
    # at A (candidates o, B by heading) agent 0 has been at o; at o agent 1 has been at A
    assert obs["cand_viewpoint"][0][obs["cand_visited"][0]].tolist() == [0]
    assert obs["cand_viewpoint"][1][obs["cand_visited"][1]].tolist() == [1]
    assert not (obs["cand_visited"] & ~obs["cand_mask"]).any()
    obs = env.reset(np.array([0, 1]))
    assert not obs["cand_visited"].any()  # a new episode forgets


def test_max_steps_truncates(tri_world: World) -> None:
    env = pano_env(tri_world, max_steps=3)
    env.reset(np.array([0, 0]))
    for t in range(2):
        _, term, trunc = env.step(np.array([1, 1]))
        assert not term.any() and not trunc.any()
        assert not env.done.any()
    _, term, trunc = env.step(np.array([1, STOP]))
    assert term.tolist() == [False, True]  # STOP on the last allowed step terminates, not truncates
    assert trunc.tolist() == [True, False]
    assert env.done.all()
    with pytest.raises(InvalidActionError, match="agent 0"):
        env.step(np.array([1, STOP]))


def test_panoramic_candidate_features(tri_world: World) -> None:
    env = pano_env(tri_world)
    obs = env.reset(np.array([0, 0]), np.array([math.pi / 2, 0.0]), np.array([0.0, math.pi / 6]))
    f = obs["cand_features"]
    assert f.shape == (2, 3, 6)
    # layout (see CANDIDATE_DIM): cos, sin of relative heading; cos, sin of relative elevation;
    # distance; degree / 10. Relative heading is candidate minus agent, clockwise positive.
    # agent 0 looks east: B (north) is 90° to the left, A straight ahead, C (south) 90° to the right
    np.testing.assert_allclose(f[0, :, 0], [0, 1, 0], atol=1e-6)  # cos of relative heading
    np.testing.assert_allclose(f[0, :, 1], [-1, 0, 1], atol=1e-6)  # sin of relative heading
    np.testing.assert_allclose(f[0, :, 2], [1, 1, math.cos(math.pi / 4)], atol=1e-6)
    np.testing.assert_allclose(f[0, :, 3], [0, 0, math.sin(math.pi / 4)], atol=1e-6)
    np.testing.assert_allclose(f[0, :, 4], [3, 2, math.sqrt(2)], atol=1e-6)
    np.testing.assert_allclose(f[0, :, 5], [0.2, 0.2, 0.1], atol=1e-6)  # degree of B, A, C / 10
    # agent 1 looks north and 30° up: B ahead, A 90° right, C behind; elevations relative to +30°
    np.testing.assert_allclose(f[1, :, 0], [1, 0, -1], atol=1e-6)
    np.testing.assert_allclose(f[1, :, 1], [0, 1, 0], atol=1e-6)
    rel = np.array([-30, -30, 15]) * DEG
    np.testing.assert_allclose(f[1, :, 2], np.cos(rel), atol=1e-6)
    np.testing.assert_allclose(f[1, :, 3], np.sin(rel), atol=1e-6)
    # the observation does not alias the env's tables: a second reset gives the same values
    again = env.reset(np.array([0, 0]), np.array([math.pi / 2, 0.0]), np.array([0.0, math.pi / 6]))["cand_features"]
    np.testing.assert_array_equal(again, f)
    # candidate view indices: B in view 12 (0°, level), A 15, C in the upper row at 180° -> 24 + 6
    assert obs["cand_view"][0].tolist() == [12, 15, 30]
    # padded slots are zero
    obs = env.reset(np.array([3]))
    assert obs["cand_mask"][0].tolist() == [True, False, False]
    np.testing.assert_array_equal(obs["cand_features"][0, 1:], 0)
    assert obs["cand_view"][0, 1:].tolist() == [-1, -1]


@pytest.mark.parametrize("bad,agent,match", [(5, 1, "action 5"), (-2, 1, "action -2"), (3, 0, "action 3")])
def test_panoramic_invalid_actions(tri_world: World, bad: int, agent: int, match: str) -> None:
    env = pano_env(tri_world)
    env.reset(np.array([0, 0, 1]))  # degrees 3, 3, 2
    acts = np.array([1, 1, 1])
    acts[agent] = bad
    if agent == 0:
        env.reset(np.array([1, 0, 0]))  # agent 0 at A has degree 2
    with pytest.raises(InvalidActionError, match=f"agent {agent}") as info:
        env.step(acts)
    assert match in str(info.value)
    assert "hand" in str(info.value)  # names the scan and viewpoint
    # a negative action other than IGNORE for an active agent is invalid too, IGNORE included
    env.reset(np.array([0, 0]))
    with pytest.raises(InvalidActionError, match="agent 1"):
        env.step(np.array([STOP, IGNORE]))


def test_invalid_moving_ended_agent_and_shape(tri_world: World) -> None:
    env = pano_env(tri_world)
    env.reset(np.array([0, 0, 0]))
    env.step(np.array([1, 1, STOP]))
    with pytest.raises(InvalidActionError, match="agent 2: episode already ended"):
        env.step(np.array([1, 1, 2]))
    with pytest.raises(InvalidActionError, match="expected 3 actions"):
        env.step(np.array([1, 1]))
    with pytest.raises(InvalidActionError, match="expected 3 actions"):
        env.step(np.array([[1, 1, 0]]))
    # state untouched by the rejected steps
    assert env.viewpoint.tolist() == [2, 2, 0]


def test_reset_validation(tri_world: World) -> None:
    env = pano_env(tri_world)
    with pytest.raises(ValueError):
        env.reset(np.array([], dtype=np.int64))
    with pytest.raises(ValueError):
        env.reset(np.array([tri_world.num_viewpoints]))
    with pytest.raises(ValueError):
        env.reset(np.array([0, 1]), np.array([0.0]))
    with pytest.raises(ValueError):
        BatchNavEnv(tri_world, np.zeros((2, 36, 3), np.float32))
    with pytest.raises(ValueError):
        EnvConfig(action_space="teleport")


def test_trajectories_start_at_start_and_follow_edges(gen_world: World) -> None:
    rng = np.random.default_rng(0)
    starts = rng.integers(gen_world.num_viewpoints, size=64)
    env = pano_env(gen_world, max_steps=12)
    obs = env.reset(starts, rng.uniform(0, 2 * math.pi, 64))
    stopped = np.zeros(64, dtype=bool)
    while not env.done.all():
        m = obs["action_mask"].copy()
        m[:, 0] = rng.random(64) < 0.1
        m[~m.any(axis=1), 0] = True
        act = np.array([rng.choice(np.flatnonzero(row)) for row in m])
        obs, term, _ = env.step(np.where(env.done, IGNORE, act))
        stopped |= term
    idx = env.trajectory_indices()
    trajs = env.trajectories()
    for b in range(64):
        assert idx[b][0] == starts[b]
        assert trajs[b][0][0] == gen_world.viewpoint_id(int(starts[b]))
        assert [t[0] for t in trajs[b]] == gen_world.viewpoint_ids(idx[b])
        assert len(idx[b]) == 1 + env.steps[b] - int(stopped[b])  # one entry per move; STOP is not a move
        if len(idx[b]) > 1:
            assert gen_world.adjacent(idx[b][:-1], idx[b][1:]).all()
        for vp, h, e in trajs[b]:
            assert isinstance(vp, str) and isinstance(h, float) and isinstance(e, float)
    assert max(len(i) for i in idx) == 13  # someone walked to the step limit


def test_shortest_path_actions_panoramic(gen_world: World, gen_routes: list[np.ndarray]) -> None:
    starts = np.array([r[0] for r in gen_routes])
    goals = np.array([r[-1] for r in gen_routes])
    env = pano_env(gen_world, max_steps=30)
    env.reset(starts, np.random.default_rng(1).uniform(0, 2 * math.pi, len(starts)))
    stopped = np.zeros(len(starts), dtype=bool)
    while not env.done.all():
        act = env.shortest_path_actions(goals)
        assert (act[env.done] == IGNORE).all()
        _, term, trunc = env.step(act)
        assert not trunc.any()
        stopped |= term
    assert stopped.all()
    np.testing.assert_array_equal(env.viewpoint, goals)
    for r, t in zip(gen_routes, env.trajectory_indices()):
        np.testing.assert_array_equal(t, r)  # the teacher walks the shortest path itself
    # at the goal the teacher says STOP
    env.reset(goals[:5])
    assert (env.shortest_path_actions(goals[:5]) == STOP).all()


def test_shortest_path_actions_unreachable_goal() -> None:
    w = make_world([[0, 0, 0], [1, 0, 0], [5, 0, 0], [6, 0, 0]], [(0, 1), (2, 3)])
    env = pano_env(w)
    env.reset(np.array([0, 1]))
    with pytest.raises(InvalidActionError, match="agent 1 .*unreachable"):
        env.shortest_path_actions(np.array([1, 3]))


# ----- low-level --------------------------------------------------------------------------------
def test_low_level_turns_and_looks(fwd_world: World) -> None:
    env = low_env(fwd_world)
    obs = env.reset(np.array([0]))
    assert env.num_actions == 6
    obs, _, _ = env.step(np.array([L.RIGHT]))
    assert obs["heading"][0] == pytest.approx(30 * DEG)
    obs, _, _ = env.step(np.array([L.LEFT]))
    obs, _, _ = env.step(np.array([L.LEFT]))
    assert obs["heading"][0] == pytest.approx(330 * DEG)  # wraps to [0, 2π)
    assert obs["view_index"][0] == 12 + 11
    obs, _, _ = env.step(np.array([L.UP]))
    assert obs["elevation"][0] == pytest.approx(30 * DEG)
    assert obs["view_index"][0] == 24 + 11
    assert not obs["action_mask"][0, L.UP] and obs["action_mask"][0, L.DOWN]
    with pytest.raises(InvalidActionError, match="agent 0 .*UP"):
        env.step(np.array([L.UP]))
    env.step(np.array([L.DOWN]))
    obs, _, _ = env.step(np.array([L.DOWN]))
    assert obs["elevation"][0] == pytest.approx(-30 * DEG)
    assert not obs["action_mask"][0, L.DOWN] and obs["action_mask"][0, L.UP]
    with pytest.raises(InvalidActionError, match="DOWN"):
        env.step(np.array([L.DOWN]))
    assert obs["viewpoint"][0] == 0  # turning never moves
    traj = env.trajectories()[0]
    assert [t[0] for t in traj] == ["hand_0"] * len(traj)  # repeats record turning in place
    assert len(traj) == 7


def test_low_level_forward(fwd_world: World) -> None:
    env = low_env(fwd_world)
    # heading 0: N (0°) and D (25°) in view, N nearer the centre
    obs = env.reset(np.array([0, 0, 0, 0, 0]), np.radians([0, 30, 90, 270, 180]))
    m = obs["action_mask"]
    assert m[:, L.FORWARD].tolist() == [True, True, True, False, False]
    with pytest.raises(InvalidActionError, match="agent 3 .*FORWARD"):
        env.step(np.array([L.FORWARD, L.FORWARD, L.FORWARD, L.FORWARD, L.UP]))
    obs, _, _ = env.step(np.array([L.FORWARD, L.FORWARD, L.FORWARD, STOP, L.UP]))
    assert obs["viewpoint"][:3].tolist() == [1, 2, 3]  # N; D is nearer 30° than N; E
    np.testing.assert_allclose(obs["heading"][:3], np.radians([0, 30, 90]))  # heading kept
    # agent 4 looked up 30°: C, 45° up behind, is now inside the vertical field of view
    assert obs["action_mask"][4, L.FORWARD]
    obs, _, _ = env.step(np.array([L.LEFT, L.LEFT, L.LEFT, IGNORE, L.FORWARD]))
    assert obs["viewpoint"][4] == 4
    assert obs["elevation"][4] == pytest.approx(30 * DEG)
    assert not obs["action_mask"][4, L.FORWARD]  # o is behind it now
    traj = env.trajectory_indices()
    assert traj[4].tolist() == [0, 0, 4]
    assert traj[0].tolist() == [0, 1, 1]  # moved, then turned in place


def test_low_level_invalid(fwd_world: World) -> None:
    env = low_env(fwd_world)
    env.reset(np.array([0, 0]))
    with pytest.raises(InvalidActionError, match="agent 1 .*low-level action 6"):
        env.step(np.array([L.LEFT, 6]))
    with pytest.raises(InvalidActionError, match="agent 0 .*low-level action -3"):
        env.step(np.array([-3, L.LEFT]))


def _low_level_success(world: World, routes: list[np.ndarray], seed: int) -> np.ndarray:
    starts = np.array([r[0] for r in routes])
    goals = np.array([r[-1] for r in routes])
    env = low_env(world, max_steps=120)
    env.reset(starts, np.random.default_rng(seed).uniform(0, 2 * math.pi, len(starts)))
    stopped = np.zeros(len(starts), dtype=bool)
    while not env.done.all():
        act = env.shortest_path_actions(goals)
        _, term, _ = env.step(act)
        stopped |= term
    for t in env.trajectory_indices():
        moved = t[1:] != t[:-1]
        assert world.adjacent(t[:-1][moved], t[1:][moved]).all()
    return stopped & (env.viewpoint == goals)


def test_low_level_shortest_path_reaches_goal(gen_world: World, gen_routes: list[np.ndarray]) -> None:
    ok = _low_level_success(gen_world, gen_routes, seed=3)
    assert ok.mean() >= 0.95, f"low-level teacher reached the goal in only {ok.mean():.1%} of episodes"


def test_low_level_shortest_path_multi_floor() -> None:
    """Generated 2-floor houses: the low-level teacher must cross the stair edge too.

    FORWARD only reaches candidates within vfov/2 = 30° of the view centre and the view is capped
    at ±30° elevation, so a candidate more than 60° up or down can never be reached. The generated
    stair edge joins a viewpoint to the one almost straight above it (elevation 80°+), so every
    route over it fails in the low-level space while the same routes succeed on one floor.
    """
    world = random_world(6, seed=0, cells=60, floors=2)
    routes = sample_routes(world, 300, np.random.default_rng(0))
    ok = _low_level_success(world, routes, seed=0)
    steep = np.array([_steepest(world, r) > 60 for r in routes])
    assert ok[~steep].all(), "routes without a steep edge must all succeed"
    assert ok.mean() >= 0.9, (
        f"low-level teacher reached the goal in only {ok.mean():.1%} of 2-floor episodes; all "
        f"{int((~ok).sum())} failures cross an edge steeper than 60° (steepest "
        f"{max(_steepest(world, r) for r in routes):.1f}°), which FORWARD can never reach"
    )


def _steepest(world: World, route: np.ndarray) -> float:
    d = world.positions[route[1:]] - world.positions[route[:-1]]
    return float(np.degrees(np.arctan2(np.abs(d[:, 2]), np.hypot(d[:, 0], d[:, 1]))).max())


# ----- observations --------------------------------------------------------------------------------
@pytest.mark.parametrize("space", ["panoramic", "low_level"])
def test_panorama_equals_feature_rows(gen_world: World, space: str) -> None:
    table = GeometryFeatures().table(gen_world)
    env = BatchNavEnv(gen_world, table, EnvConfig(action_space=space))
    rng = np.random.default_rng(0)
    vp = rng.integers(gen_world.num_viewpoints, size=16)
    obs = env.reset(vp)
    np.testing.assert_array_equal(obs["panorama"], table[vp])
    if space == "panoramic":
        obs, _, _ = env.step(np.ones(16, dtype=np.int64))
    else:
        obs, _, _ = env.step(np.full(16, L.RIGHT))
    np.testing.assert_array_equal(obs["panorama"], table[obs["viewpoint"]])
    no_pano = BatchNavEnv(gen_world, table, EnvConfig(action_space=space, panorama=False))
    assert "panorama" not in no_pano.reset(vp)


@pytest.mark.parametrize("space", ["panoramic", "low_level"])
def test_batch_of_one_matches_batch_of_n(gen_world: World, space: str) -> None:
    """Property check: each agent of a batch evolves exactly as it would alone."""
    rng = np.random.default_rng(42 if space == "panoramic" else 43)
    n, steps = 12, 15
    starts = rng.integers(gen_world.num_viewpoints, size=n)
    heads = rng.uniform(0, 2 * math.pi, n)
    env = BatchNavEnv(gen_world, None, EnvConfig(action_space=space, max_steps=steps, panorama=False))
    obs = env.reset(starts, heads)
    actions, states = [], [_state(obs)]
    while not env.done.all():
        m = obs["action_mask"].copy()
        m[:, 0] &= rng.random(n) < 0.08
        m[~m.any(axis=1), 0] = True
        act = np.array([rng.choice(np.flatnonzero(row)) for row in m])
        act = np.where(env.done, IGNORE, act)
        actions.append(act)
        obs, _, _ = env.step(act)
        states.append(_state(obs))
    batch_trajs = env.trajectories()
    for b in range(n):
        solo = BatchNavEnv(gen_world, None, EnvConfig(action_space=space, max_steps=steps, panorama=False))
        o = solo.reset(starts[b : b + 1], heads[b : b + 1])
        _compare(o, states[0], b)
        for t, act in enumerate(actions):
            if solo.done[0]:
                assert act[b] == IGNORE
                continue
            o, _, _ = solo.step(act[b : b + 1])
            _compare(o, states[t + 1], b)
        assert solo.trajectories()[0] == batch_trajs[b]


def _state(obs: dict) -> dict:
    return {k: np.array(v, copy=True) for k, v in obs.items()}


def _compare(solo: dict, batch: dict, b: int) -> None:
    for key, value in solo.items():
        np.testing.assert_allclose(value[0], batch[key][b], atol=1e-6, err_msg=key)


def test_view_index_observation(tri_world: World) -> None:
    env = low_env(tri_world)
    obs = env.reset(np.array([0, 0]), np.radians([0.0, 90.0]), np.radians([-30.0, 0.0]))
    assert obs["view_index"].tolist() == [view_index(0, -30 * DEG), 15] == [0, 15]
