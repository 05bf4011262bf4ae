"""Tests for langnav.tasks.metrics: hand-computed values on tiny graphs and a naive cross-check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from langnav.tasks.metrics import METRIC_KEYS, SUMMARY_KEYS, MetricTracker, episode_metrics, summarize
from langnav.world.scan import Scan
from langnav.world.world import World

RADIUS = 3.0


def make_scan(name: str, positions: np.ndarray, edges: list[tuple[int, int]]) -> Scan:
    positions = np.asarray(positions, dtype=np.float64)
    n = len(positions)
    return Scan(
        name=name,
        viewpoints=np.array([f"{name}_{i}" for i in range(n)]),
        positions=positions,
        heights=np.full(n, 1.5),
        edges=np.array(sorted((min(u, v), max(u, v)) for u, v in edges), dtype=np.int32).reshape(-1, 2),
        visible=np.zeros((0, 2), dtype=np.int32),
    )


def line_scan(name: str = "line", n: int = 6) -> Scan:
    """Viewpoints 0..n-1 on the x axis, 1 m apart, joined in order."""
    pos = np.zeros((n, 3))
    pos[:, 0] = np.arange(n)
    return make_scan(name, pos, [(i, i + 1) for i in range(n - 1)])


def grid_scan(name: str = "grid", size: int = 3) -> Scan:
    """size x size grid, 1 m spacing, 4-connected; node 3*y + x sits at (x, y)."""
    pos = np.array([[x, y, 0.0] for y in range(size) for x in range(size)])
    edges = []
    for y in range(size):
        for x in range(size):
            k = size * y + x
            if x + 1 < size:
                edges.append((k, k + 1))
            if y + 1 < size:
                edges.append((k, k + size))
    return make_scan(name, pos, edges)


@pytest.fixture(scope="module")
def world() -> World:
    # The grid comes second so its global indices are offset, as in a multi-scan batch.
    return World([line_scan(), grid_scan()])


def G(world: World, vps: list[int]) -> np.ndarray:
    """Global indices of grid-local viewpoints."""
    return np.asarray(vps, dtype=np.int64) + world.offsets[1]


def L(vps: list[int]) -> np.ndarray:
    """Global indices of line viewpoints (the line is scan 0, offset 0)."""
    return np.asarray(vps, dtype=np.int64)


def one(world: World, ref: np.ndarray, traj: np.ndarray, radius: float = RADIUS) -> dict[str, float]:
    out = episode_metrics(world, [ref], [traj], success_radius=radius)
    assert set(out) == set(METRIC_KEYS)
    assert all(v.shape == (1,) and v.dtype == np.float64 for v in out.values())
    return {k: float(v[0]) for k, v in out.items()}


def check(got: dict[str, float], expected: dict[str, float]) -> None:
    assert list(expected) == list(METRIC_KEYS)
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key


# ----- hand-computed episodes ---------------------------------------------------------------
def test_exact_path(world: World) -> None:
    got = one(world, L([0, 1, 2, 3]), L([0, 1, 2, 3]))
    check(got, dict(NE=0, SR=1, OSR=1, SPL=1, TL=3, nDTW=1, SDTW=1, CLS=1))


def test_stop_at_start(world: World) -> None:
    got = one(world, L([0, 1, 2, 3, 4]), L([0]))
    # One trajectory column: DTW = 0 + 1 + 2 + 3 + 4 = 10 over |R| = 5.
    pc = np.mean(np.exp(-np.arange(5) / RADIUS))
    # EPL = 4 PC, PL = 0, so LS = EPL / (EPL + EPL) = 1/2.
    check(got, dict(NE=4, SR=0, OSR=0, SPL=0, TL=0, nDTW=math.exp(-10 / (5 * RADIUS)), SDTW=0, CLS=pc / 2))


def test_overshoot(world: World) -> None:
    got = one(world, L([0, 1, 2, 3]), L([0, 1, 2, 3, 4, 5]))
    # Align diagonally to (3, 3) for free, then q=4 and q=5 against r=3: DTW = 1 + 2 = 3.
    ndtw = math.exp(-3 / (4 * RADIUS))
    # PC = 1, EPL = 3, PL = 5: LS = 3 / (3 + 2).
    check(got, dict(NE=2, SR=1, OSR=1, SPL=3 / 5, TL=5, nDTW=ndtw, SDTW=ndtw, CLS=0.6))


def test_detour_on_grid(world: World) -> None:
    # Reference along the bottom row 0-1-2; agent goes up, across the middle row and down.
    got = one(world, G(world, [0, 1, 2]), G(world, [0, 3, 4, 5, 2]))
    # Cost rows d(r, q): r0 [0 1 2 3 2], r1 [1 2 1 2 1], r2 [2 3 2 1 0]; the DP gives DTW = 3.
    ndtw = math.exp(-3 / (3 * RADIUS))
    pc = (1 + math.exp(-1 / RADIUS) + 1) / 3  # r1 is 1 m from the nearest visited node
    ls = (2 * pc) / (2 * pc + abs(2 * pc - 4))  # EPL = 2 PC, PL = 4
    check(got, dict(NE=0, SR=1, OSR=1, SPL=2 / 4, TL=4, nDTW=ndtw, SDTW=ndtw, CLS=pc * ls))
    assert got["CLS"] == pytest.approx(pc**2 / 2)


def test_parallel_off_path(world: World) -> None:
    # Reference 0-1-2 on the bottom row, agent walks the top row 6-7-8, always 2 m away.
    got = one(world, G(world, [0, 1, 2]), G(world, [6, 7, 8]))
    # Every cell costs 2 and a warping path has at least 3 cells: DTW = 6.
    ndtw = math.exp(-6 / (3 * RADIUS))
    pc = math.exp(-2 / RADIUS)
    ls = (2 * pc) / (2 * pc + abs(2 * pc - 2))  # EPL = 2 PC, PL = 2
    # The agent ends 2 m from the goal and walked as far as the shortest path: SPL = 1.
    check(got, dict(NE=2, SR=1, OSR=1, SPL=1, TL=2, nDTW=ndtw, SDTW=ndtw, CLS=pc * ls))
    assert got["CLS"] == pytest.approx(math.exp(-4 / RADIUS))

    tight = one(world, G(world, [0, 1, 2]), G(world, [6, 7, 8]), radius=1.5)
    assert tight["SR"] == 0 and tight["SDTW"] == 0 and tight["SPL"] == 0
    assert tight["nDTW"] == pytest.approx(math.exp(-6 / (3 * 1.5)))


def test_consecutive_repeats_are_ignored(world: World) -> None:
    ref = G(world, [0, 1, 2])
    plain = one(world, ref, G(world, [6, 7, 8]))
    repeated = one(world, ref, G(world, [6, 6, 7, 7, 7, 8, 8]))
    assert repeated == plain
    # Without the deduplication each repeat of a node 2 m off the path would add 2 to DTW.
    assert repeated["nDTW"] == pytest.approx(math.exp(-6 / (3 * RADIUS)))
    exact = one(world, L([0, 1, 2, 3]), L([0, 0, 1, 2, 2, 3, 3]))
    check(exact, dict(NE=0, SR=1, OSR=1, SPL=1, TL=3, nDTW=1, SDTW=1, CLS=1))


def test_single_node_reference_without_moving(world: World) -> None:
    # l = TL = 0 gives SPL = SR; EPL = PL = 0 gives LS = 1 by definition.
    got = one(world, L([4]), L([4, 4]))
    check(got, dict(NE=0, SR=1, OSR=1, SPL=1, TL=0, nDTW=1, SDTW=1, CLS=1))


def test_single_node_reference_with_moving(world: World) -> None:
    # Out and back: TL = 2 but l = 0, so SPL = 0; EPL = 0 < PL = 2, so LS = 0 and CLS = 0.
    got = one(world, L([2]), L([2, 3, 2]))
    ndtw = math.exp(-1 / (1 * RADIUS))  # single reference row: costs 0 + 1 + 0
    check(got, dict(NE=0, SR=1, OSR=1, SPL=0, TL=2, nDTW=ndtw, SDTW=ndtw, CLS=0))


def test_error_exactly_at_radius_is_success(world: World) -> None:
    ref, traj = L([0, 1, 2, 3, 4, 5]), L([0, 1, 2])
    got = one(world, ref, traj, radius=3.0)
    assert got["NE"] == 3.0
    assert got["SR"] == 1 and got["OSR"] == 1
    assert got["SPL"] == pytest.approx(5 / 5)  # l = 5 > TL = 2
    below = one(world, ref, traj, radius=float(np.nextafter(3.0, 0.0)))
    assert below["SR"] == 0 and below["OSR"] == 0 and below["SPL"] == 0 and below["SDTW"] == 0


def test_oracle_success_when_passing_the_goal(world: World) -> None:
    got = one(world, L([0, 1, 2]), L([0, 1, 2, 3, 4, 5]), radius=1.5)
    assert got["NE"] == 3.0
    assert got["SR"] == 0 and got["SPL"] == 0 and got["SDTW"] == 0
    assert got["OSR"] == 1
    # Passing within the radius without touching the goal also counts for OSR.
    near = one(world, L([0, 1, 2, 3, 4]), L([0, 1, 2, 3, 2, 1]), radius=1.0)
    assert near["NE"] == 3.0 and near["SR"] == 0 and near["OSR"] == 1


def test_goal_unreachable_gives_zeros_not_nan() -> None:
    pos = np.array([[0, 0, 0], [1, 0, 0], [10, 0, 0], [11, 0, 0]], dtype=float)
    w = World([make_scan("split", pos, [(0, 1), (2, 3)])])
    got = one(w, np.array([0, 1]), np.array([2, 3]))
    assert got["NE"] == math.inf
    check(got, dict(NE=math.inf, SR=0, OSR=0, SPL=0, TL=1, nDTW=0, SDTW=0, CLS=0))


def test_batch_matches_single_episodes(world: World) -> None:
    refs = [L([0, 1, 2, 3]), G(world, [0, 1, 2]), L([4]), L([0, 1, 2, 3, 4])]
    trajs = [L([0, 1, 2, 3, 4, 5]), G(world, [0, 3, 4, 5, 2]), L([4]), L([0])]
    batch = episode_metrics(world, refs, trajs, success_radius=RADIUS)
    for i, (r, t) in enumerate(zip(refs, trajs)):
        single = one(world, r, t)
        for key in METRIC_KEYS:
            assert batch[key][i] == single[key], (i, key)
    assert list(batch) == list(METRIC_KEYS)


def test_plain_lists_are_accepted(world: World) -> None:
    got = episode_metrics(world, [[0, 1, 2, 3]], [[0, 1, 2]], success_radius=RADIUS)
    assert got["NE"][0] == 1.0 and got["TL"][0] == 2.0


# ----- input errors ---------------------------------------------------------------------------
def test_input_errors(world: World) -> None:
    with pytest.raises(ValueError, match="references"):
        episode_metrics(world, [L([0])], [], success_radius=RADIUS)
    with pytest.raises(ValueError, match="empty"):
        episode_metrics(world, [L([0])], [L([])], success_radius=RADIUS)
    with pytest.raises(ValueError, match="outside"):
        episode_metrics(world, [L([0])], [L([0, world.num_viewpoints])], success_radius=RADIUS)
    with pytest.raises(ValueError, match="leaves scan line"):
        episode_metrics(world, [L([0, 1])], [np.array([0, int(world.offsets[1])])], success_radius=RADIUS)
    with pytest.raises(ValueError, match="integers"):
        episode_metrics(world, [np.array([0.0, 1.0])], [L([0])], success_radius=RADIUS)
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="success_radius"):
            episode_metrics(world, [L([0])], [L([0])], success_radius=bad)
    with pytest.raises(TypeError):
        episode_metrics(world, [L([0])], [L([0])])  # type: ignore[call-arg]  # radius is required


def test_empty_batch(world: World) -> None:
    out = episode_metrics(world, [], [], success_radius=RADIUS)
    assert list(out) == list(METRIC_KEYS) and all(v.shape == (0,) for v in out.values())
    summary = summarize(out)
    assert summary["n"] == 0 and all(math.isnan(summary[k]) for k in METRIC_KEYS)


# ----- summary and tracker --------------------------------------------------------------------
def test_summarize_keys_and_means(world: World) -> None:
    assert SUMMARY_KEYS == ("n", "NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS")
    assert METRIC_KEYS == SUMMARY_KEYS[1:]
    per = episode_metrics(
        world, [L([0, 1, 2, 3]), L([0, 1, 2, 3, 4])], [L([0, 1, 2, 3]), L([0])], success_radius=RADIUS
    )
    summary = summarize(per)
    assert list(summary) == list(SUMMARY_KEYS)
    assert summary["n"] == 2 and isinstance(summary["n"], int)
    assert all(type(summary[k]) is float for k in METRIC_KEYS)
    assert summary["NE"] == pytest.approx(2.0)
    assert summary["SR"] == pytest.approx(0.5)
    assert summary["TL"] == pytest.approx(1.5)
    assert summary["nDTW"] == pytest.approx((1 + math.exp(-10 / 15)) / 2)
    # Key order survives a dict built in another order.
    shuffled = {k: per[k] for k in reversed(METRIC_KEYS)}
    assert list(summarize(shuffled)) == list(SUMMARY_KEYS)
    with pytest.raises(KeyError, match="CLS"):
        summarize({k: per[k] for k in METRIC_KEYS[:-1]})


def test_tracker_two_batches_equal_one(world: World) -> None:
    refs = [L([0, 1, 2, 3]), G(world, [0, 1, 2]), L([4]), L([0, 1, 2, 3, 4]), G(world, [0, 1, 2])]
    trajs = [L([0, 1, 2, 3, 4, 5]), G(world, [0, 3, 4, 5, 2]), L([4, 3]), L([0]), G(world, [6, 6, 7, 8])]
    whole = MetricTracker(success_radius=RADIUS)
    whole.update(world, refs, trajs)
    split = MetricTracker(success_radius=RADIUS)
    split.update(world, refs[:2], trajs[:2])
    split.update(world, refs[2:], trajs[2:])
    assert len(split) == len(whole) == 5
    a, b = whole.compute(), split.compute()
    assert list(a) == list(b) == list(SUMMARY_KEYS)
    assert a["n"] == b["n"] == 5
    for key in METRIC_KEYS:
        assert b[key] == pytest.approx(a[key], rel=1e-12), key
    assert a == summarize(episode_metrics(world, refs, trajs, success_radius=RADIUS))

    split.reset()
    assert len(split) == 0 and split.compute()["n"] == 0
    split.update(world, refs[:1], trajs[:1])
    assert split.compute()["SPL"] == pytest.approx(0.6)


# ----- cross-check against a naive per-episode implementation ---------------------------------
def naive_metrics(world: World, ref: np.ndarray, traj: np.ndarray, radius: float) -> dict[str, float]:
    """Straightforward loops over one episode, written independently of the vectorised code."""

    def d(a: int, b: int) -> float:
        return float(world.distance(np.array([a]), np.array([b]))[0])

    q = [int(traj[0])]
    for v in traj[1:]:
        if int(v) != q[-1]:
            q.append(int(v))
    r = [int(v) for v in ref]
    goal = r[-1]
    ne = d(q[-1], goal)
    sr = float(ne <= radius)
    osr = float(min(d(v, goal) for v in q) <= radius)
    tl = sum(d(q[t], q[t + 1]) for t in range(len(q) - 1))
    ell = d(r[0], goal)
    if sr == 0:
        spl = 0.0
    elif max(tl, ell) == 0:
        spl = sr
    else:
        spl = sr * ell / max(tl, ell)
    n, m = len(r), len(q)
    table = [[math.inf] * (m + 1) for _ in range(n + 1)]
    table[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            table[i][j] = d(r[i - 1], q[j - 1]) + min(table[i - 1][j], table[i][j - 1], table[i - 1][j - 1])
    ndtw = math.exp(-table[n][m] / (n * radius))
    pc = sum(math.exp(-min(d(a, b) for b in q) / radius) for a in r) / n
    epl = pc * sum(d(r[i], r[i + 1]) for i in range(n - 1))
    denom = epl + abs(epl - tl)
    ls = 1.0 if denom == 0 else epl / denom
    return dict(NE=ne, SR=sr, OSR=osr, SPL=spl, TL=tl, nDTW=ndtw, SDTW=sr * ndtw, CLS=pc * ls)


def random_scan(rng: np.random.Generator, name: str, n: int) -> Scan:
    pos = np.column_stack([rng.uniform(0, 15, n), rng.uniform(0, 15, n), rng.uniform(0, 0.3, n)])
    # A random spanning tree keeps the scan connected; extra edges add cycles and shortcuts.
    edges = {(int(rng.integers(0, k)), k) for k in range(1, n)}
    for _ in range(n):
        u, v = rng.choice(n, size=2, replace=False)
        edges.add((int(min(u, v)), int(max(u, v))))
    return make_scan(name, pos, sorted(edges))


def random_walk(rng: np.random.Generator, scan: Scan, start: int, steps: int, stay: float) -> list[int]:
    path = [start]
    for _ in range(steps):
        nb = scan.neighbours[path[-1]]
        nb = nb[nb >= 0]
        path.append(path[-1] if rng.random() < stay else int(rng.choice(nb)))
    return path


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_matches_naive_on_random_graphs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scans = [random_scan(rng, f"rand{k}", int(rng.integers(8, 30))) for k in range(3)]
    w = World(scans)
    refs, trajs = [], []
    for _ in range(60):
        s = int(rng.integers(len(scans)))
        scan, off = scans[s], int(w.offsets[s])
        start = int(rng.integers(scan.num_viewpoints))
        ref = random_walk(rng, scan, start, int(rng.integers(0, 7)), stay=0.0)
        traj = random_walk(rng, scan, start, int(rng.integers(0, 30)), stay=0.3)
        refs.append(np.array(ref) + off)
        trajs.append(np.array(traj) + off)
    radius = float(rng.uniform(1.0, 4.0))
    got = episode_metrics(w, refs, trajs, success_radius=radius)
    expected = [naive_metrics(w, r, t, radius) for r, t in zip(refs, trajs)]
    for key in METRIC_KEYS:
        np.testing.assert_allclose(got[key], [e[key] for e in expected], rtol=1e-10, atol=1e-12, err_msg=key)
    # The random set must exercise both outcomes, or the comparison proves little.
    assert 0 < got["SR"].sum() < len(refs)
    assert np.ptp(got["nDTW"]) > 0.1


def test_one_spl_convention_for_every_task():
    from langnav.tasks.measures import path_weight, soft_spl, spl

    shortest = np.array([4.0, 4.0, 0.0, 0.0, 4.0])
    walked = np.array([8.0, 2.0, 0.0, 3.0, 8.0])
    success = np.array([True, True, True, True, False])
    np.testing.assert_array_equal(path_weight(shortest, walked), [0.5, 1.0, 1.0, 0.0, 0.5])  # l = L = 0 weighs 1
    np.testing.assert_array_equal(spl(success, shortest, walked), [0.5, 1.0, 1.0, 0.0, 0.0])  # a failure is 0
    remaining = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(soft_spl(success, shortest, walked, remaining), [0.5, 1.0, 1.0, 1.0, 0.375])  # l = 0: success
    assert spl(np.array([False]), np.array([np.inf]), np.array([5.0]))[0] == 0.0  # an unreachable goal, no NaN
