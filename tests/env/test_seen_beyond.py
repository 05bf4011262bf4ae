"""What lies beyond each candidate among the viewpoints visible from where the agent stands."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from langnav.env import BatchNavEnv, EnvConfig
from langnav.env.graph_map import GraphMapEnv
from langnav.env.known_graph import BEYOND_DIM, PairTable, neighbour_beyond_table
from langnav.env.seen_beyond import SLACK_M, SeenPairTable
from langnav.tasks.kit.model_inputs import follower_inputs
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.world.generated import random_world
from tests.helpers.tiny import r2r_config


def test_seen_beyond_set_of_a_hall(hall):
    f = SeenPairTable(hall)(np.array([0, 0, 0]), np.array([1, 4, 2]))
    # from 0 towards 1: 2 and 3 lie behind it (6 and 9 m away); 5 lies off the ray; 6 is hidden
    assert 2 + math.sqrt(5) > math.sqrt(13) + SLACK_M
    assert f[0] == pytest.approx([math.log(3), 2 / 5, 0.9, math.log(2), 0.75], abs=1e-6)
    # towards 4 nothing visible lies behind; towards 2, 3 does (9 m: beyond NEAR_M)
    assert np.all(f[1] == 0)
    assert f[2] == pytest.approx([math.log(2), 1 / 5, 0.9, 0.0, 0.9], abs=1e-6)


def test_a_viewpoint_hidden_from_the_standpoint_never_counts(hall):
    pairs = SeenPairTable(hall)
    # from 1 (which sees 6) towards 2: 3 and 6 lie behind; from 0 (which does not) only 3 behind 2
    assert pairs(np.array([1]), np.array([2]))[0, 0] == pytest.approx(math.log(3))
    assert pairs(np.array([0]), np.array([2]))[0, 0] == pytest.approx(math.log(2))


def test_envs_carry_the_seen_beyond_features_after_the_known_graphs():
    w = random_world(2, seed=3, cells=40)
    starts = np.arange(0, w.num_viewpoints, 7)
    seen, graph = SeenPairTable(w), PairTable(w)
    obs = BatchNavEnv(w, None, EnvConfig(panorama=False, seen_beyond=True)).reset(starts)
    assert np.array_equal(obs["cand_beyond"], neighbour_beyond_table(w, seen)[starts])
    obs = BatchNavEnv(w, None, EnvConfig(panorama=False, known_graph=True, seen_beyond=True)).reset(starts)
    assert obs["cand_beyond"].shape[-1] == 2 * BEYOND_DIM
    assert np.allclose(obs["cand_beyond"][..., :BEYOND_DIM], neighbour_beyond_table(w)[starts], atol=1e-6)

    env = GraphMapEnv(w, None, EnvConfig(panorama=False, seen_beyond=True), map_size=20)
    obs = env.reset(starts)
    for _ in range(3):  # move so that farther map nodes appear
        obs, _, _ = env.step(np.ones(len(starts), dtype=np.int64))
    mask, cand = obs["cand_mask"], obs["cand_viewpoint"]
    here = np.broadcast_to(obs["viewpoint"][:, None], cand.shape)
    assert (mask & ~obs["cand_adjacent"]).any()
    want = np.zeros_like(obs["cand_beyond"])
    want[mask] = seen(here[mask], cand[mask])
    assert np.array_equal(obs["cand_beyond"], want)
    # a share of what is visible, never of the building
    assert np.all((want[..., 1] >= 0) & (want[..., 1] <= 1))


def test_follower_reads_the_seen_beyond_features():
    cfg = r2r_config(**{"model.seen_beyond": True, "model.graph_map": True, "model.map_size": 24})
    task = R2RFollowerTask(cfg)
    task.setup(None, splits=["train"])
    assert task.env.config.seen_beyond and not task.env.config.known_graph
    obs = task.env.reset(task.splits["train"].starts[:4], task.splits["train"].headings[:4])
    _, _, cand, _ = follower_inputs(obs, adjacent=True, beyond=True)
    assert cand.shape[-1] == task.features.shape[2] + 6 + 1 + 1 + BEYOND_DIM
    assert torch.equal(cand[..., -BEYOND_DIM:], torch.from_numpy(obs["cand_beyond"]))
    model = task.build_model()
    _, steps, _ = task.rollout(model, task.splits["train"], np.arange(8), feedback="student", rng=np.random.default_rng(0))
    assert steps > 0
