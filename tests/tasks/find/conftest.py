"""Shared fixtures of the find tests: tiny trained components on one world (the find houses of
:data:`WORLD`), trained once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from langnav.cli.main import main
from langnav.tasks.find.data import FindDataConfig, build_find_episodes
from langnav.world.houses.synth import SynthConfig, build_houses
from tests.helpers.tiny import ROOMNAV, ROOMNAV_MODEL, sets

SUCCESS_M = 1.5
WORLD = SynthConfig(houses=6, seed=4, priors="homes")
"""The houses of the find episodes and of the object-search run (its ``world`` settings)."""

HOUSES = (f"world.houses={WORLD.houses}", f"world.seed={WORLD.seed}", f"world.priors={WORLD.priors}")
"""The find houses as ``world`` settings: every component is trained on them."""
LISTENER = sets(*HOUSES, "scenes.scenes_per_house=12", "train.stages=[{name: listener, iterations: 20}]", "train.eval_every=10",
                "train.checkpoint_every=10", "train.batch_size=16", "model.word_dim=8", "model.lstm_dim=16", "model.joint_dim=16")  # fmt: skip

E2E = (*HOUSES, "find.train_episodes=80", "find.val_episodes=12", "find.success_distance_m=1.5", "model.hidden=16", "text.min_count=1",
       "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 16}}]", "train.eval_every=1000")  # fmt: skip
"""A tiny end-to-end baseline (``langnav train find_policy``) on the find houses."""


@pytest.fixture(scope="session")
def runs(tmp_path_factory) -> dict[str, Path]:
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("find-components")
    assert main(["train", "refexp", "--out", str(root / "listener"), *LISTENER]) == 0
    assert main(["train", "prior", "--out", str(root / "prior"), *sets(*HOUSES), "--set", "train.stages=[{name: prior, iterations: 40}]", "--set", "train.eval_every=20"]) == 0
    roomnav = [*[kv for kv in ROOMNAV if not kv.startswith("world.")], *HOUSES, *(f"model.{k}={v}" for k, v in ROOMNAV_MODEL.items()), "train.stages=[{name: il, iterations: 4}]", "train.eval_every=4"]
    assert main(["train", "roomnav", "--out", str(root / "roomnav"), *sets(*roomnav)]) == 0
    search = [*HOUSES, "data.train_episodes=60", "data.val_episodes=20", "model.hidden=16",
              "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 16}}]", "train.eval_every=1000"]  # fmt: skip
    assert main(["train", "objectnav", "--out", str(root / "search"), *sets(*search)]) == 0
    verifier = ["data.unseen_episodes=40", "train.stages=[{name: verifier, iterations: 50}]"]
    assert main(["train", "verifier", "--agent", str(root / "search" / "checkpoints" / "best.pt"), "--out", str(root / "verifier"), *sets(*verifier)]) == 0
    assert main(["train", "find_policy", "--out", str(root / "e2e"), *sets(*E2E)]) == 0
    return {"listener": root / "listener", "prior": root / "prior", "roomnav": root / "roomnav", "search": root / "search", "verifier": root / "verifier", "e2e": root / "e2e"}


@pytest.fixture(scope="session")
def world():
    synth = build_houses(WORLD)
    eps = build_find_episodes(synth, FindDataConfig(train_episodes=10, val_episodes=40, success_distance_m=SUCCESS_M, distractors_only=True))
    return synth, eps["val_unseen"] + eps["test"]


