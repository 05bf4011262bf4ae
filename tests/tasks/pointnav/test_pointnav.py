"""Point-goal navigation trained on-policy: the task's one success measure, rewards as named terms,
a tiny PPO run through the CLI, and DD-PPO (two gloo ranks with straggler preemption) under torchrun."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from langnav.cli.main import main
from langnav.errors import LangnavError
from langnav.tasks.measures import GOAL_TERMS, REWARD_TERMS, StepMeasures, StopWithin, rewards
from langnav.tasks.pointnav.config import PointNavConfig
from langnav.tasks.pointnav.task import PointNavTask
from tests.helpers.tiny import POINTNAV, sets

TORCHRUN = str(Path(sys.executable).with_name("torchrun"))
TINY = sets(*POINTNAV)


def rows(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_success_measure_needs_stop_when_asked():
    m = StopWithin(3.0)
    assert m.within(np.array([2.9, 3.0, 3.1])).tolist() == [True, True, False]  # the boundary counts
    with pytest.raises(LangnavError, match="positive"):
        StopWithin(0.0)


def test_reward_terms_are_named_weighted_and_checked():
    ms = StepMeasures(np.array([5.0, 2.0]), np.array([4.0, 2.0]), np.array([False, True]), np.array([False, True]), np.array([True, True]))
    total, terms = rewards({"distance_progress": 1.0, "success": 2.5, "slack": -0.01}, ms)
    np.testing.assert_allclose(terms["distance_progress"], [1.0, 0.0])
    np.testing.assert_allclose(total, [1.0 - 0.01, 2.5 - 0.01])
    with pytest.raises(LangnavError) as info:
        rewards({"progress": 1.0}, ms)
    assert "unknown reward term 'progress'" in str(info.value) and all(k in str(info.value) for k in GOAL_TERMS)  # the terms a goal task offers
    assert set(GOAL_TERMS) < set(REWARD_TERMS)  # one registry: object search's and the follower's terms are in it too
    np.testing.assert_allclose(rewards({"progress": 1.0}, ms, terms=("progress",))[0], [1.0, 0.0])


def test_unknown_reward_term_fails_before_anything_is_written(tmp_path: Path, capsys):
    run = tmp_path / "run"
    assert main(["train", "pointnav", "--out", str(run), *TINY, "--set", "task.rewards={arrival: 1.0}"]) == 2
    assert "unknown reward term 'arrival'" in capsys.readouterr().err
    assert not run.exists()


def test_gym_env_uses_the_task_success_radius():
    env = gym.make("langnav/GraphNav-v0").unwrapped
    assert env.success_radius == PointNavConfig().task.success_radius
    assert isinstance(env.success, StopWithin)


def test_tiny_ppo_run_through_the_cli(tmp_path: Path):
    run = tmp_path / "run"
    assert main(["train", "pointnav", "--out", str(run), *TINY]) == 0
    for split in ("val_seen", "val_unseen"):
        m = json.loads((run / "metrics" / f"{split}.json").read_text())
        assert {"SR", "SPL", "NE", "stopped"} <= set(m) and 0 <= m["SR"] <= m["stopped"] + 1e-9
    log = rows(run / "log.csv")
    assert {"reward/distance_progress", "reward/success", "reward/slack", "train/SR", "policy_loss", "env_steps"} <= set(log[0])
    assert int(log[-1]["env_steps"]) >= 3000
    assert (run / "curves.png").is_file()


def test_trained_policy_beats_the_untrained_one(tmp_path: Path):
    """A few thousand PPO steps already lift unseen-house SR well above the initial policy's."""
    cfg = PointNavConfig()
    cfg.world.houses, cfg.data.val_routes = 12, 60
    task = PointNavTask(cfg)
    task.setup(None)
    import torch

    torch.manual_seed(0)
    before = task.evaluate(task.build_model(), "val_unseen")["SR"]
    run = tmp_path / "run"
    stages = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 40000}]"
    assert main(["train", "pointnav", "--out", str(run), "--set", "world.houses=12", "--set", "data.val_routes=60", "--set", stages, "--set", "train.eval_every=20"]) == 0
    after = json.loads((run / "metrics" / "val_unseen.json").read_text())["SR"]
    assert after > before + 0.2, (before, after)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dd_ppo_two_ranks_with_preemption(tmp_path: Path):
    run = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [TORCHRUN, "--nproc_per_node", "2", "--master_port", str(_free_port()), "-m", "langnav", "train", "pointnav", "--out", str(run), *TINY]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((run / "meta.json").read_text())["world_size"] == 2
    log = rows(run / "log.csv")
    # env steps are summed over both ranks; a preempted rank collects fewer than 8 x 16 per collect
    per_collect = np.diff([0] + [int(r["env_steps"]) for r in log])
    assert per_collect.max() <= 2 * 8 * 16 and per_collect.min() >= 2 * 4  # at least min_collect of each rank
    assert json.loads((run / "metrics" / "val_unseen.json").read_text())["n"] == 40


def test_ddp_preset_splits_the_global_batch_over_two_ranks():
    from langnav.config import apply_overrides
    from langnav.resources import preset_names, read_preset

    assert "ddp" in preset_names("pointnav")
    cfg = apply_overrides(PointNavConfig(), read_preset("pointnav", "ddp"))
    single = PointNavConfig().train.stages[0].ppo
    ppo = cfg.train.stages[0].ppo
    assert ppo.preempt and ppo.num_envs * 2 == single.num_envs and ppo.rollout_steps == single.rollout_steps
    assert cfg.train.stages[0].env_steps == PointNavConfig().train.stages[0].env_steps
