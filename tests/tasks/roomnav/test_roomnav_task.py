"""RoomNav as a task plug-in: a tiny ``langnav train roomnav`` through the CLI in both action spaces
(difficulty.json, metrics with exactly the RoomNav keys, a decreasing imitation loss), ``langnav eval
roomnav`` of its best checkpoint giving the same metrics, the nearest-target teacher, and the
sector pooling of the base navigator."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.models.roomnav import RoomNavigator, RoomNavigatorConfig, sector_pool
from langnav.tasks.roomnav import SUMMARY_KEYS, Difficulty
from langnav.tasks.roomnav.config import RoomNavConfig
from langnav.tasks.roomnav.task import RoomNavTask

TINY = [
    "--set", "world.houses=6", "--set", "world.seed=2",
    "--set", "data.train_episodes=60", "--set", "data.val_episodes=16",
    "--set", "train.batch_size=16", "--set", "train.threads=1",
    "--set", "train.stages=[{name: teacher, iterations: 30, feedback: teacher}, {name: mix, iterations: 10, feedback: mix}]",
    "--set", "train.eval_every=20", "--set", "train.log_every=5", "--set", "train.optim.lr=0.003",
    "--set", "model.hidden=32", "--set", "model.visual_dim=16", "--set", "model.instruction_dim=16", "--set", "model.word_dim=16",
]
LOW_LEVEL = ["--set", "task.action_space=low_level", "--set", "task.max_steps=30"]


def rows(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def panoramic_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("roomnav") / "run"
    assert main(["train", "roomnav", "--out", str(run), *TINY]) == 0
    return run


def check_run(run: Path) -> None:
    diff = Difficulty.load(run / "difficulty.json")
    assert diff.episodes == 60 and diff.easy_max <= diff.medium_max
    for split in ("val_seen", "val_unseen"):
        m = json.loads((run / "metrics" / f"{split}.json").read_text())
        assert list(m) == list(SUMMARY_KEYS)
        assert m["n"] == 16
        assert 0 <= m["SR_stop"] <= m["SR"] <= 1 and 0 <= m["SPL"] <= m["SR_stop"] + 1e-9 and 0 <= m["nonstop_SPL"] <= m["SR"] + 1e-9
        results = json.loads((run / "metrics" / f"{split}_results.json").read_text())
        assert len(results) == 16 and {"instr_id", "trajectory"} <= set(results[0])
    log = rows(run / "log.csv")
    assert {"action_loss", "train_SR", "loss"} <= set(log[0])
    teacher = [float(r["action_loss"]) for r in log if r["stage"] == "teacher"]
    assert teacher[-1] < teacher[0], teacher  # imitation learns under teacher forcing
    assert (run / "vocab.txt").is_file() and (run / "checkpoints" / "best.pt").is_file()


def test_tiny_panoramic_run_through_the_cli(panoramic_run: Path):
    check_run(panoramic_run)


def test_eval_of_the_best_checkpoint_gives_the_training_metrics(panoramic_run: Path, tmp_path: Path):
    out = tmp_path / "m.json"
    ckpt = panoramic_run / "checkpoints" / "best.pt"
    assert main(["eval", "roomnav", "--checkpoint", str(ckpt), "--split", "val_unseen", "--metrics", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got == {"val_unseen": json.loads((panoramic_run / "metrics" / "val_unseen.json").read_text())}


def test_tiny_low_level_run_through_the_cli(tmp_path: Path):
    run = tmp_path / "run"
    assert main(["train", "roomnav", "--out", str(run), *TINY, *LOW_LEVEL]) == 0
    check_run(run)
    m = json.loads((run / "metrics" / "val_unseen.json").read_text())
    assert m["steps"] > 0


@pytest.fixture(scope="module")
def task() -> RoomNavTask:
    cfg = RoomNavConfig()
    cfg.world.houses, cfg.world.seed = 6, 2
    cfg.data.train_episodes, cfg.data.val_episodes = 60, 16
    t = RoomNavTask(cfg)
    t.setup(None)
    return t


def test_teacher_walks_every_episode_into_its_target_room(task: RoomNavTask):
    """Teacher forcing enters and stops inside the target room along a shortest path: SR = SR_stop = SPL = 1."""
    from langnav.tasks import runner
    from langnav.tasks.roomnav import roomnav_metrics

    data = task.splits["val_unseen"]
    index = np.arange(len(data))
    # the nearest-target goal from the start is the episode's goal
    assert (task.nearest[data.starts, data.targets] == [e.goal for e in data.episodes]).all()
    env = runner.run_episodes(task.env, None, runner.Teacher(task.teacher_goals(data.targets[index])), data.starts, data.headings)
    m = roomnav_metrics(task.rooms, data.episodes, env.trajectory_indices(), task.difficulty)
    assert m["SR"] == m["SR_stop"] == 1.0 and math.isclose(m["SPL"], 1.0, rel_tol=1e-6) and math.isclose(m["nonstop_SPL"], 1.0, rel_tol=1e-6)  # float32 distances


def test_nearest_target_of_a_viewpoint_inside_the_room_is_itself(task: RoomNavTask):
    rooms = task.rooms
    inside = np.flatnonzero(rooms.vp_type >= 0)
    assert (task.nearest[inside, rooms.vp_type[inside]] == inside).all()
    # elsewhere: a viewpoint of that type, in the same house
    near = task.nearest[:, rooms.types.index("kitchen")]
    ok = near >= 0
    assert (rooms.vp_type[near[ok]] == rooms.types.index("kitchen")).all()
    assert (rooms.world.scan_of[near[ok]] == rooms.world.scan_of[np.flatnonzero(ok)]).all()


def test_sectors_pool_left_front_right_relative_to_the_heading():
    pano = torch.zeros(1, 36, 12)
    pano[0, torch.arange(36), torch.arange(36) % 12] = 1.0  # view feature = one-hot of its heading index
    heading = math.radians(90.0)  # facing heading index 3
    rel = torch.from_numpy(((np.arange(36) % 12) * math.radians(30) - heading + math.pi) % (2 * math.pi) - math.pi).float()[None]
    s = sector_pool(pano, rel)[0]
    # left: relative -90..-30 -> heading indices 0, 1; front: -30..30 -> 2, 3; right: 30..90 -> 4, 5
    assert torch.allclose(s[0, :2], torch.full((2,), 0.5)) and s[0, 2:].sum() == 0
    assert torch.allclose(s[1, 2:4], torch.full((2,), 0.5)) and s[1].sum() == 1
    assert torch.allclose(s[2, 4:6], torch.full((2,), 0.5)) and s[2].sum() == 1


def test_navigator_scores_candidates_and_masks_invalid_actions():
    model = RoomNavigator(RoomNavigatorConfig(hidden=8, visual_dim=8, instruction_dim=8, word_dim=8, cand_dim=8), 20, 5, 7)
    instr = model.encode(torch.tensor([[4, 5, 2, 0]]).repeat(2, 1), torch.tensor([3, 3]))
    mask = torch.tensor([[True, True, False], [True, False, False]])
    out = model.step(instr, model.initial_state(2), model.start_action(2), torch.randn(2, 36, 5), torch.zeros(2, 36), torch.randn(2, 2, 12), mask)
    assert out.logits.shape == (2, 3) and torch.isinf(out.logits[~mask]).all() and torch.isfinite(out.logits[mask]).all()
    assert out.extras["options"].shape == (2, 3, 8) and out.extras["state"].shape == (2, 8)
