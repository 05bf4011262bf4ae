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
from tests.helpers.worlds import make_world

L = LowLevelAction
DEG = math.radians(1.0)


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


# ----- visited flags and per-agent restarts ------------------------------------------------------
def _starts_in_every_scan(world: World, n: int, rng: np.random.Generator) -> np.ndarray:
    """n start viewpoints with a neighbour, agent b in scan b % number of scans."""
    return np.array([rng.choice(np.flatnonzero((world.scan_of == b % len(world.scans)) & (world.degree > 0))) for b in range(n)])


def _random_moves(obs: dict, env: BatchNavEnv, rng: np.random.Generator) -> np.ndarray:
    """A random valid action other than STOP per agent (IGNORE for ended ones)."""
    m = obs["action_mask"].copy()
    m[:, STOP] = ~m[:, 1:].any(axis=1)
    act = np.array([rng.choice(np.flatnonzero(row)) for row in m])
    return np.where(env.done, IGNORE, act)


def _visited_brute_force(obs: dict, trajectories: list[np.ndarray]) -> np.ndarray:
    """cand_visited recomputed from scratch: the candidate is one of the viewpoints in the agent's trajectory."""
    return np.array([[c >= 0 and c in set(t.tolist()) for c in row] for row, t in zip(obs["cand_viewpoint"], trajectories)])


@pytest.mark.parametrize("space", ["panoramic", "low_level"])
def test_visited_flags_equal_brute_force_over_long_walk(gen_world: World, space: str) -> None:
    """After many revisits, in every scan, cand_visited equals a recomputation from the trajectory."""
    rng = np.random.default_rng(11)
    n = 16
    env = BatchNavEnv(gen_world, None, EnvConfig(action_space=space, panorama=False))
    obs = env.reset(_starts_in_every_scan(gen_world, n, rng), rng.uniform(0, 2 * math.pi, n))
    flagged = 0
    for _ in range(300):
        obs, _, _ = env.step(_random_moves(obs, env, rng))
        trajs = env.trajectory_indices()
        np.testing.assert_array_equal(obs["cand_visited"], _visited_brute_force(obs, trajs))
        flagged += int(obs["cand_visited"].sum())
    assert not (obs["cand_visited"] & ~obs["cand_mask"]).any()
    assert flagged > 0 and all(len(set(t.tolist())) < len(t) for t in trajs)  # revisits happened
    assert {gen_world.scan_name_of(int(t[0])) for t in trajs} == set(gen_world.scan_names)


@pytest.mark.parametrize("space", ["panoramic", "low_level"])
def test_reset_agents_restarts_only_those_agents(gen_world: World, space: str) -> None:
    rng = np.random.default_rng(3)
    n = 12
    env = BatchNavEnv(gen_world, None, EnvConfig(action_space=space, max_steps=60, panorama=False))
    obs = env.reset(_starts_in_every_scan(gen_world, n, rng), rng.uniform(0, 2 * math.pi, n))
    for t in range(8):
        act = _random_moves(obs, env, rng)
        if t == 3:
            act[[0, 1]] = STOP  # agents 0 and 1 end their episodes; only 0 is restarted
        obs, _, _ = env.step(act)
    before_obs = {k: v.copy() for k, v in obs.items()}
    before_trajs, before_steps, before_done = env.trajectories(), env.steps.copy(), env.done.copy()
    assert before_done[:2].all() and not before_done[2:].any()

    agents = np.array([0, 4, 7])
    others = np.setdiff1d(np.arange(n), agents)
    new_vp = _starts_in_every_scan(gen_world, 3, rng)[::-1]  # other scans than before
    new_head = rng.uniform(0, 2 * math.pi, 3)
    new = env.reset_agents(agents, new_vp, new_head)

    assert env.done[agents].tolist() == [False] * 3 and (env.done[others] == before_done[others]).all()
    assert env.steps[agents].tolist() == [0] * 3 and (env.steps[others] == before_steps[others]).all()
    trajs = env.trajectories()
    for i, a in enumerate(agents):
        assert trajs[a] == [[gen_world.viewpoint_id(int(new_vp[i])), pytest.approx(new_head[i]), 0.0]]
    assert [trajs[b] for b in others] == [before_trajs[b] for b in others]
    # visited flags cleared for the restarted agents only (a start is no candidate of itself)
    assert not new["cand_visited"][agents].any()
    np.testing.assert_array_equal(new["cand_visited"][others], before_obs["cand_visited"][others])
    # the returned observation is that of the whole batch; the one returned before is left as it was
    full = env.observe()
    assert list(new) == list(full)
    for key in full:
        np.testing.assert_array_equal(new[key], full[key], err_msg=key)
        np.testing.assert_array_equal(obs[key], before_obs[key], err_msg=key)
    # each restarted agent sees what an agent starting a fresh episode there sees
    for i, a in enumerate(agents):
        solo = BatchNavEnv(gen_world, None, EnvConfig(action_space=space, panorama=False)).reset(new_vp[i : i + 1], new_head[i : i + 1])
        _compare(solo, new, a)

    for _ in range(5):
        new, _, _ = env.step(_random_moves(new, env, rng))
    idx = env.trajectory_indices()
    for i, a in enumerate(agents):
        assert idx[a][0] == new_vp[i] and len(idx[a]) == 6  # fresh trajectory, start first, one entry per move
    for b in others:
        old = [gen_world.global_index(gen_world.scan_name_of(int(idx[b][0])), v) for v, _, _ in before_trajs[b]]
        assert idx[b][: len(old)].tolist() == old  # the others' trajectories carry on
    assert len(idx[1]) == len(before_trajs[1])  # agent 1 ended before and stays ended
    np.testing.assert_array_equal(new["cand_visited"], _visited_brute_force(new, idx))


def test_reset_agents_takes_a_mask_or_nobody(gen_world: World) -> None:
    rng = np.random.default_rng(4)
    env = pano_env(gen_world)
    obs = env.reset(_starts_in_every_scan(gen_world, 6, rng))
    obs, _, _ = env.step(_random_moves(obs, env, rng))
    trajs = env.trajectories()
    same = env.reset_agents(np.zeros(6, dtype=bool), np.array([], dtype=np.int64))
    assert env.trajectories() == trajs and env.steps.tolist() == [1] * 6
    np.testing.assert_array_equal(same["cand_features"], obs["cand_features"])
    mask = np.array([False, True, False, False, True, False])
    starts = _starts_in_every_scan(gen_world, 2, rng)
    env.reset_agents(mask, starts)
    assert [len(t) for t in env.trajectory_indices()] == [2, 1, 2, 2, 1, 2]
    assert env.viewpoint[mask].tolist() == starts.tolist() and env.steps.tolist() == [1, 0, 1, 1, 0, 1]


def test_reset_agents_validation(tri_world: World) -> None:
    env = pano_env(tri_world)
    with pytest.raises(ValueError, match="call reset first"):
        env.reset_agents(np.array([0]), np.array([0]))
    env.reset(np.array([0, 1, 2]))
    cases = [
        (np.array([3]), [0], "agent 3 is not in the batch"),
        (np.array([-1]), [0], "agent -1 is not in the batch"),
        (np.array([1, 1]), [0, 2], "agent 1 is given more than once"),
        (np.array([True, False]), [0], r"mask needs shape \(3,\)"),
        (np.array([0.5]), [0], "integer indices or a bool mask"),
        (np.array([0, 2]), [0], "1 viewpoints for 2 agents"),
        (np.array([0, 2]), [0, tri_world.num_viewpoints], f"agent 2: viewpoint index {tri_world.num_viewpoints} is not in"),
    ]
    for agents, viewpoints, match in cases:
        with pytest.raises(ValueError, match=match):
            env.reset_agents(agents, np.array(viewpoints))
    with pytest.raises(ValueError, match="one value per agent"):
        env.reset_agents(np.array([0, 1]), np.array([0, 1]), np.array([0.0]))
    with pytest.raises(ValueError, match="one value per agent"):
        env.reset_agents(np.array([0]), np.array([0]), None, np.array([0.0, 0.1]))
    # rejected calls change nothing
    assert env.viewpoint.tolist() == [0, 1, 2] and [len(t) for t in env.trajectory_indices()] == [1, 1, 1]


def test_reset_agents_memory_stays_bounded(gen_world: World) -> None:
    """Thousands of steps with restarts every few steps: memory does not grow with the steps taken."""
    import tracemalloc

    rng = np.random.default_rng(5)
    n = 32
    env = pano_env(gen_world)
    obs = env.reset(_starts_in_every_scan(gen_world, n, rng))
    budget = rng.integers(2, 10, n)
    pool = np.flatnonzero(gen_world.degree > 0)
    tracemalloc.start()
    try:
        for t in range(2000):
            act = (rng.random(n) * gen_world.degree[obs["viewpoint"]]).astype(np.int64) + 1
            obs, _, _ = env.step(act)
            ended = np.flatnonzero(env.steps >= budget)
            obs = env.reset_agents(ended, rng.choice(pool, len(ended)))
            budget[ended] = rng.integers(2, 10, len(ended))
            if t == 500:
                early = tracemalloc.get_traced_memory()[0]
        late = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert late - early < 64 * 1024, f"memory grew by {(late - early) / 1024:.0f} KiB over 1,500 steps"
    assert [len(t) for t in env.trajectory_indices()] == (env.steps + 1).tolist()  # every agent moved every step


@pytest.mark.parametrize("space", ["panoramic", "low_level"])
def test_step_without_observation_then_one_observe_matches_the_plain_loop(space):
    """step(observe=False) + reset_agents(observe=False) + observe() equals stepping with observations."""
    world = random_world(3, seed=7)
    rng = np.random.default_rng(0)
    envs = [BatchNavEnv(world, None, EnvConfig(action_space=space, panorama=False)) for _ in range(2)]
    starts = rng.choice(np.flatnonzero(world.degree > 0), 6)
    obs = [e.reset(starts, np.zeros(6)) for e in envs]
    for t in range(40):
        act = np.array([rng.choice(np.flatnonzero(m[1:])) + 1 if m[1:].any() else 0 for m in obs[0]["action_mask"]])
        restart = np.flatnonzero(rng.random(6) < 0.2)
        new = rng.choice(np.flatnonzero(world.degree > 0), len(restart))
        a, *_ = envs[0].step(act)
        if len(restart):
            a = envs[0].reset_agents(restart, new)
        assert envs[1].step(act, observe=False)[0] is None
        if len(restart):
            assert envs[1].reset_agents(restart, new, observe=False) is None
        b = envs[1].observe()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{k} at step {t}")
        obs = [a, b]
    assert envs[0].trajectories() == envs[1].trajectories()
