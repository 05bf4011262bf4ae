"""Object search as the reference measures it (issue 34 item 4): the goal-seen reward from the
ground-truth goal segmentation, and coverage of what the camera faces."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.tasks.objectnav.search.coverage import Coverage, visibility
from langnav.world.geometry import heading_of, wrap_angle
from langnav.world.houses import generate_house
from tests.helpers.tiny import OBJECTNAV, objectnav_task, sets


def test_frustum_coverage_sees_what_the_camera_faces() -> None:
    h = generate_house("x", 3)
    full, fr = visibility(h), visibility(h, frustum=True)
    n = h.scan.num_viewpoints
    assert fr.shape == (n, 12, n) and (fr.any(axis=1) == full).all()
    pos = h.scan.positions
    i, j = np.nonzero(full & ~np.eye(n, dtype=bool))
    b = heading_of(pos[j] - pos[i])
    for k in (0, 5):
        inside = np.abs(wrap_angle(b - k * math.pi / 6)) <= math.pi / 6 + 1e-9
        assert (fr[i, k, j] == inside).all()


def test_frustum_coverage_grows_as_the_agent_turns() -> None:
    h = generate_house("x", 3)
    table = visibility(h, frustum=True)
    cov = Coverage([table], np.array([0]), np.zeros(h.scan.num_viewpoints, np.int64))
    cov.reset(np.array([0]), np.array([4]), batch=1, headings=np.array([0.0]))
    first = cov.share()[0]
    gains = [cov.step(np.array([4]), np.array([k * math.pi / 6]))[0] for k in range(1, 12)]
    assert cov.share()[0] == pytest.approx(table[4].any(axis=0).mean()) and cov.share()[0] > first
    assert sum(gains) == pytest.approx(cov.share()[0] - first)
    with pytest.raises(ValueError, match="frustum coverage needs the agents' headings"):
        cov.step(np.array([4]))


def test_the_goal_seen_reward_reads_the_ground_truth() -> None:
    det, tru = objectnav_task("task.goal_seen_from=detector"), objectnav_task()  # the reference's is the default
    assert tru.config.task.goal_seen_from == "truth"
    assert det.seen_goals is det.goals and tru.seen_goals is not tru.goals
    # the truth table is the noise-free one: where the detector misses the goal or sees it falsely, they differ
    assert np.abs(tru.seen_goals.share - tru.goals.share).max() > 0
    live = tru.episode_state(4)
    starts, goals, heads = tru.episode_arrays(tru.splits["train"][:4])
    tru.begin_episodes(live, np.arange(4), starts, goals, heads)
    tru.step_rewards(live, starts, starts, np.zeros(4, bool), heads)
    truth_seen = (tru.seen_goals.goal_share(starts, goals) ** 2).max(1) > tru.config.task.seen_share
    detector_seen = tru.goal_shares(starts, goals).max(1) > tru.config.task.seen_share
    assert (live["reward_seen"] == truth_seen).all() and (live["seen"] == detector_seen).all()


@pytest.mark.parametrize(("key", "culprit"), [("task.goal_seen_from=detector", "task.goal_seen_from"), ("task.coverage=frustum", "task.coverage")])
def test_a_setting_no_term_reads_is_refused(key: str, culprit: str, tmp_path: Path, capsys) -> None:
    assert main(["train", "objectnav", "--out", str(tmp_path / "r"), "--reward", "dense", *sets(*OBJECTNAV, key)]) == 2
    assert f"'{culprit}' is only read when" in capsys.readouterr().err


def test_low_level_search_on_the_lattice_trains(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    ppo = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 32}}]"
    extra = ("world.graph=lattice", "task.action_space=low_level", "task.max_steps=200", "task.coverage=frustum", "task.goal_seen_from=truth", ppo,
             "train.eval_every=1000", "train.checkpoint_every=1000", "train.threads=1")
    out = tmp_path / "run"
    assert main(["train", "objectnav", "--out", str(out), *sets(*OBJECTNAV, *extra)]) == 0
    assert any((out / "metrics").glob("*.json"))


def test_goals_fixed_per_house() -> None:
    task = objectnav_task("data.goals_per_house=2", "data.train_episodes=40", "data.val_episodes=10")
    again = objectnav_task("data.goals_per_house=2", "data.train_episodes=40", "data.val_episodes=10")
    every = objectnav_task()
    for split, episodes in task.splits.items():
        by_house: dict[str, set[str]] = {}
        for e in episodes:
            by_house.setdefault(e.scan, set()).add(e.category)
        assert all(len(c) <= 2 for c in by_house.values()), (split, by_house)
    assert [(e.scan, e.category, e.start) for e in task.splits["train"]] == [(e.scan, e.category, e.start) for e in again.splits["train"]]
    # val_seen seeks the training houses' own goals: the goals stay, the starts vary
    train_goals = {(e.scan, e.category) for e in task.splits["train"]}
    assert {(e.scan, e.category) for e in task.splits["val_seen"]} <= train_goals
    assert len({e.category for e in every.splits["train"]}) > len({e.category for e in task.splits["train"]})


def test_training_with_fixed_goals_deals_a_house_s_pairs_again_but_never_val_seen_s() -> None:
    task = objectnav_task("data.goals_per_house=1", "data.train_episodes=600", "data.val_episodes=10")
    train = [(e.scan, e.start, e.category) for e in task.splits["train"]]
    seen = {(e.scan, e.start, e.category) for e in task.splits["val_seen"]}
    assert len(train) == 600 and len(set(train)) < len(train)  # pairs dealt again, with fresh headings
    assert not seen & set(train) and len(seen) == 10
    assert len({(e.start, e.heading) for e in task.splits["train"]}) > len(set(train))


def test_the_baselines_walk_in_the_low_level_action_space_too() -> None:
    task = objectnav_task("task.action_space=low_level", "task.max_steps=120")
    rng = np.random.default_rng(0)
    sr = {agent: task.score("val_unseen", *task.baseline("val_unseen", agent, rng), None)["SR"] for agent in ("random", "random_near", "oracle")}
    assert sr["oracle"] == 1.0 and sr["random"] < 0.5 and sr["random_near"] < 0.5, sr


def test_a_run_saved_before_the_goal_seen_setting_resumes_as_it_was_trained() -> None:
    """A saved config without ``task.goal_seen_from`` (every run before 2026-12-25) rewarded the
    detector's "seen": it loads with ``detector``, not today's default; a saved value wins."""
    from langnav.config_moves import upgrade_config
    from langnav.tasks.objectnav.search.config import ObjectNavConfig

    old = {"task": {"inputs": "goalseg", "reward": "explore_till_seen"}}
    assert upgrade_config(old, ObjectNavConfig.moved_keys)["task"]["goal_seen_from"] == "detector"
    assert upgrade_config({"task": {"goal_seen_from": "truth"}}, ObjectNavConfig.moved_keys)["task"]["goal_seen_from"] == "truth"
    assert upgrade_config({}, ObjectNavConfig.moved_keys)["task"] == {"goal_seen_from": "detector"}
