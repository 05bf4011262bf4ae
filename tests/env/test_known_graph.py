"""The pre-explored setting: what lies beyond each candidate in a known navigation graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from langnav.env import BatchNavEnv, EnvConfig
from langnav.env.graph_map import GraphMapEnv
from langnav.env.known_graph import BEYOND_DIM, NEAR_M, PairTable, beyond_features, neighbour_beyond_table
from langnav.tasks.kit.model_inputs import follower_inputs
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.world import World
from langnav.world.generated import random_world
from tests.helpers.tiny import r2r_config
from tests.helpers.worlds import make_world


@pytest.fixture(scope="module")
def corridor() -> World:
    """0-1-2-3-4 eastwards, 2 m apart, plus 5 two metres north of 1 (a dead end) and 6, a lone
    viewpoint joined to nothing (unreachable)."""
    return make_world(
        [[0, 0, 0], [2, 0, 0], [4, 0, 0], [6, 0, 0], [8, 0, 0], [2, 2, 0], [20, 20, 0]],
        [(0, 1), (1, 2), (2, 3), (3, 4), (1, 5)],
        "corridor",
    )


def test_beyond_set_of_a_corridor(corridor):
    f = beyond_features(corridor, np.array([1, 1, 1, 0]), np.array([2, 5, 0, 1]))
    # from 1 towards 2: 3 and 4 lie beyond, 4 and 6 m from 1 (both within NEAR_M)
    assert f[0] == pytest.approx([math.log(3), 2 / 7, 0.6, math.log(3), 0.5], abs=1e-6)
    # the dead end 5 and the far end 0 have nothing beyond them
    assert np.all(f[1] == 0) and np.all(f[2] == 0)
    # from 0 towards 1: 2, 3, 4 and 5 (the unreachable 6 never counts); 2, 5 and 3 are within 6 m
    assert f[3][0] == pytest.approx(math.log(5))
    assert f[3][1] == pytest.approx(4 / 7)
    assert f[3][2] == pytest.approx(0.8)
    assert f[3][3] == pytest.approx(math.log1p(sum(d <= NEAR_M for d in (4, 6, 8, 4))))
    assert f[3][4] == pytest.approx((4 + 6 + 8 + 4) / 4 / 10)


def test_beyond_features_of_a_far_map_node(corridor):
    # from 0, the node 3 (three hops away) has 4 beyond it, 8 m from 0
    f = beyond_features(corridor, np.array([0]), np.array([3]))[0]
    assert f[0] == pytest.approx(math.log(2)) and f[2] == pytest.approx(0.8)


def test_beyond_features_refuse_pairs_of_two_scans():
    w = random_world(2, seed=1, cells=30)
    a, b = 0, int(w.offsets[1])
    with pytest.raises(ValueError, match="same scan"):
        beyond_features(w, np.array([a]), np.array([b]))
    with pytest.raises(ValueError, match="2 viewpoints but 1 candidates"):
        beyond_features(w, np.array([a, a]), np.array([a]))


def test_neighbour_table_matches_the_pairs_and_leaves_empty_slots_zero():
    w = random_world(3, seed=4, cells=40)
    table = neighbour_beyond_table(w)
    assert table.shape == (w.num_viewpoints, w.max_degree, BEYOND_DIM)
    vp, slot = np.nonzero(w.nbr_mask)
    assert np.array_equal(table[vp, slot], beyond_features(w, vp, w.neighbours[vp, slot]))
    assert np.all(table[~w.nbr_mask] == 0)
    # every neighbour's set is bounded by the scan: share in [0, 1], the largest distance <= the scan's
    assert np.all((table[..., 1] >= 0) & (table[..., 1] <= 1))
    assert table[..., 2].max() * 10 <= w.max_distance + 1e-4


def test_envs_carry_beyond_only_when_the_graph_is_known():
    w = random_world(2, seed=3, cells=40)
    starts = np.arange(0, w.num_viewpoints, 7)
    assert "cand_beyond" not in BatchNavEnv(w, None, EnvConfig(panorama=False)).reset(starts)
    obs = BatchNavEnv(w, None, EnvConfig(panorama=False, known_graph=True)).reset(starts)
    assert np.array_equal(obs["cand_beyond"], neighbour_beyond_table(w)[starts])

    env = GraphMapEnv(w, None, EnvConfig(panorama=False, known_graph=True), map_size=20)
    obs = env.reset(starts)
    for _ in range(3):  # move to a neighbour so that farther map nodes appear
        obs, _, _ = env.step(np.ones(len(starts), dtype=np.int64))
    mask, cand = obs["cand_mask"], obs["cand_viewpoint"]
    here = np.broadcast_to(obs["viewpoint"][:, None], cand.shape)
    assert (mask & ~obs["cand_adjacent"]).any(), "three moves should leave farther nodes on the map"
    want = np.zeros_like(obs["cand_beyond"])
    want[mask] = beyond_features(w, here[mask], cand[mask])
    assert np.allclose(obs["cand_beyond"], want, atol=1e-6)


def test_follower_reads_the_beyond_features():
    cfg = r2r_config(**{"model.known_graph": True, "model.graph_map": True, "model.map_size": 24})
    task = R2RFollowerTask(cfg)
    task.setup(None, splits=["train"])
    obs = task.env.reset(task.splits["train"].starts[:4], task.splits["train"].headings[:4])
    _, _, cand, _ = follower_inputs(obs, adjacent=True, beyond=True)
    d = task.features.shape[2]
    assert cand.shape == (4, 24, d + 6 + 1 + 1 + BEYOND_DIM)
    assert torch.equal(cand[..., -BEYOND_DIM:], torch.from_numpy(obs["cand_beyond"]))
    model = task.build_model()
    _, steps, _ = task.rollout(model, task.splits["train"], np.arange(8), feedback="student", rng=np.random.default_rng(0))
    assert steps > 0


def test_pair_table_agrees_with_the_direct_computation():
    w = random_world(3, seed=5, cells=40)
    pairs = PairTable(w)
    rng = np.random.default_rng(0)
    here = rng.integers(0, w.num_viewpoints, 500)
    s = w.scan_of[here]
    cand = w.offsets[s] + rng.integers(0, w.sizes[s])
    assert np.allclose(pairs(here, cand), beyond_features(w, here, cand), atol=1e-6)
    assert np.allclose(neighbour_beyond_table(w, pairs), neighbour_beyond_table(w), atol=1e-6)
