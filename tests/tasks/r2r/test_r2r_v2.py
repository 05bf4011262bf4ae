"""The second-generation R2R follower's parts: imitation + reinforcement (``il_rl`` stages), the
progress monitor (loss term and re-ranking), and the share of augmented episodes per batch."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.env import STOP
from langnav.errors import LangnavError
from langnav.tasks.r2r.task import R2RFollowerTask, load_follower
from langnav.tasks.r2r.reinforce import ProgressTargets, discounted_returns, step_rewards, walked_metres
from langnav.tasks.speaker.pragmatic import choose
from langnav.training import StageConfig, Trainer
from tests.helpers.paths import REPO
from tests.helpers.runs import read_csv
from tests.helpers.tiny import r2r_config


class _Line:
    """A 4-viewpoint line world stand-in: distance |a − b| metres."""

    def distance(self, a, b):
        return np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


# ----- rewards and returns -----------------------------------------------------------------------
def test_step_rewards_sign_and_distance():
    # one agent walks 0 -> 1 -> 2 -> 1 and stops at 1 (goal 3, radius 1.5); another stops at once at 3
    vp = np.array([[0, 3], [1, 3], [2, 3], [1, 3], [1, 3]])
    act = np.array([[1, STOP], [1, -1], [2, -1], [STOP, -1]])
    active = np.array([[True, True], [True, False], [True, False], [True, False]])
    goals = np.array([3, 3])
    r = step_rewards(_Line(), vp, act, active, goals, radius=1.5, kind="sign", success=3.0, failure=2.0)
    assert r[:, 0].tolist() == [1.0, 1.0, -1.0, -2.0]  # closer, closer, away, STOP 2 m off
    assert r[:, 1].tolist() == [3.0, 0.0, 0.0, 0.0]  # STOP at the goal; nothing once ended
    vp2 = np.array([[0, 3], [2, 3], [2, 3]])
    r = step_rewards(_Line(), vp2, np.array([[1, STOP], [STOP, -1]]), np.array([[True, True], [True, False]]), goals, radius=1.5, kind="distance", success=3.0, failure=2.0)
    assert r[:, 0].tolist() == [2.0, 3.0]  # 2 m closer, then a STOP within the radius


def test_walk_penalty_charges_every_metre_of_a_jump():
    # one decision walks 1 m (0 -> 1), the next jumps 1 -> 3 over a known path of 4 m, then STOP at 3
    vp = np.array([[0], [1], [3], [3]])
    act = np.array([[1], [2], [STOP]])
    active = np.ones((3, 1), bool)
    walked = walked_metres(_Line(), vp, [np.array([0.0]), np.array([1.0]), np.array([5.0]), np.array([5.0])])
    assert walked[:, 0].tolist() == [1.0, 4.0, 0.0]
    r = step_rewards(_Line(), vp, act, active, np.array([3]), radius=0.5, kind="sign", success=3.0, failure=3.0, walked=walked, walk_penalty=0.25)
    assert r[:, 0].tolist() == pytest.approx([1 - 0.25, 1 - 1.0, 3.0])
    # without the env's count, a move walks the distance between its viewpoints
    assert walked_metres(_Line(), vp, None)[:, 0].tolist() == [1.0, 2.0, 0.0]


def test_discounted_returns_bootstrap_and_masks():
    rewards = torch.tensor([[1.0, 1.0], [1.0, 0.0], [3.0, 0.0]])
    active = torch.tensor([[True, True], [True, False], [True, False]])
    boot = torch.tensor([0.0, 10.0])  # agent 1 was truncated after its first step
    g = discounted_returns(rewards, active, boot, 0.5)
    assert g[:, 0].tolist() == pytest.approx([1 + 0.5 * (1 + 0.5 * 3), 1 + 0.5 * 3, 3.0])
    assert float(g[0, 1]) == pytest.approx(1 + 0.5 * 10)


def test_progress_targets_run_from_zero_to_one():
    p = ProgressTargets(_Line(), np.array([0, 0]), np.array([4, 2]))
    assert p.targets(np.array([0, 0])).tolist() == [0.0, 0.0]
    assert p.targets(np.array([2, 2])).tolist() == [0.5, 1.0]
    assert p.targets(np.array([4, 0])).tolist() == [1.0, 0.0]
    far = ProgressTargets(_Line(), np.array([3]), np.array([2]))
    assert far.targets(np.array([0])).tolist() == [-1.0]  # clipped: three times as far as at the start


# ----- IL + RL training ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def il_rl_run(tmp_path_factory):
    """Teacher forcing, then IL + RL with the progress monitor (a few seconds)."""
    run = tmp_path_factory.mktemp("il-rl")
    cfg = r2r_config(stages=(("teacher", 30, "teacher"), ("il_rl", 30, "il_rl")), **{"train.eval_every": 30, "train.checkpoint_every": 30, "train.log_every": 10, "model.progress_monitor": True, "data.env_dropout": 0.2})
    cfg.train.stages[1].loss_weights = {"imitation": 0.2}
    task = R2RFollowerTask(cfg)
    Trainer(task, run, command=["test"]).fit()
    return run, task


def test_il_rl_logs_every_term(il_rl_run):
    run, _ = il_rl_run
    rows = read_csv(run / "log.csv")
    rl = [r for r in rows if r["stage"] == "il_rl"]
    assert rl, "no il_rl rows in log.csv"
    for key in ("imitation_loss", "policy_loss", "value_loss", "entropy_loss", "progress_loss", "train_SR_sampled"):
        assert rl[-1][key] not in ("", None), key
        assert np.isfinite(float(rl[-1][key])), key
    assert float(rl[-1]["entropy_loss"]) < 0  # a bonus: minus the entropy
    teacher = [r for r in rows if r["stage"] == "teacher"]
    assert teacher and teacher[0].get("policy_loss", "") in ("", None)


def test_il_rl_checkpoint_has_a_critic_and_reloads(il_rl_run):
    run, task = il_rl_run
    cfg, tok, ckpt = load_follower(run / "checkpoints" / "best.pt")
    assert any(k.startswith("critic.") for k in ckpt["model"])
    assert any(k.startswith("progress.") for k in ckpt["model"])
    again = R2RFollowerTask(cfg)
    again.setup(None, splits=["val_seen"], tokenizer=tok)
    model = again.build_model()
    model.load_state_dict(ckpt["model"])
    metrics = again.evaluate(model, "val_seen")
    assert 0.0 <= metrics["SR"] <= 1.0


def test_progress_monitor_learns(tmp_path: Path):
    cfg = r2r_config(stages=(("teacher", 120, "teacher"),), **{"train.log_every": 10, "train.eval_every": 120, "model.progress_monitor": True})
    Trainer(R2RFollowerTask(cfg), tmp_path, command=["test"]).fit()
    rows = read_csv(tmp_path / "log.csv")
    first, last = float(rows[0]["progress_loss"]), np.mean([float(r["progress_loss"]) for r in rows[-3:]])
    assert last < 0.5 * first


def test_rl_terms_only_in_il_rl_stages(tmp_path: Path):
    cfg = r2r_config(stages=(("teacher", 5, "teacher"),))
    cfg.train.stages[0].loss_weights = {"policy": 1.0}
    with pytest.raises(LangnavError, match="unknown loss term 'policy'"):
        Trainer(R2RFollowerTask(cfg), tmp_path, command=["test"]).fit()
    cfg = r2r_config(stages=(("teacher", 5, "teacher"),))
    cfg.train.stages[0].loss_weights = {"progress": 1.0}  # no progress monitor
    with pytest.raises(LangnavError, match="unknown loss term 'progress'"):
        Trainer(R2RFollowerTask(cfg), tmp_path / "b", command=["test"]).fit()


def test_critic_only_when_a_stage_reinforces():
    plain = R2RFollowerTask(r2r_config())
    assert not plain.reinforced
    assert R2RFollowerTask(r2r_config(stages=(("a", 1, "teacher"), ("b", 1, "il_rl")))).reinforced


# ----- augmented share per batch -------------------------------------------------------------------
def test_augmented_share_of_each_batch():
    cfg = r2r_config(**{"train.batch_size": 40})
    cfg.data.augmented_share = 0.25  # read with augmented data, which this test builds by hand
    task = R2RFollowerTask(cfg)
    task.setup(None, splits=["train"])
    train = task.splits["train"]
    task.splits["train+augmented"] = task.episode_set(train.episodes + train.episodes[:30])
    rng = np.random.default_rng(0)
    idx = task.batch_index(task.splits["train+augmented"], rng)
    assert len(idx) == 40
    assert int((idx >= len(train)).sum()) == 10
    assert task.batch_index(train, rng).max() < len(train)  # other splits: uniform over themselves


# ----- progress re-ranking -------------------------------------------------------------------------
def test_choose_with_progress_weight():
    f = np.log(np.array([[0.6, 0.4]]))
    s = np.zeros((1, 2))
    progress = np.array([[0.1, 0.9]])
    assert choose(f, s, 0.0).tolist() == [0]
    assert choose(f, s, 0.0, progress=progress, mu=1.0).tolist() == [1]
    with pytest.raises(ValueError, match="progress monitor"):
        choose(f, s, 0.0, mu=1.0)


# ----- the graph map ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def graph_map_task():
    cfg = r2r_config(**{"model.graph_map": True, "model.map_size": 24})
    task = R2RFollowerTask(cfg)
    task.setup(None, splits=["train", "val_seen"])
    return task


def test_graph_map_follower_walks_every_metre(graph_map_task):
    from langnav.env.graph_map import GraphMapEnv

    task = graph_map_task
    assert isinstance(task.env, GraphMapEnv) and task.env.num_actions == 25
    torch.manual_seed(0)
    model = task.build_model()
    data = task.splits["val_seen"]
    index = np.arange(32)
    _, _, env = task.rollout(model, data, index, feedback="student", rng=np.random.default_rng(0))
    w = task.world
    walked = []
    for path in env.trajectory_indices():
        hops = [(int(a), int(b)) for a, b in zip(path[:-1], path[1:]) if a != b]
        assert all(w.adjacent(np.array([a]), np.array([b]))[0] for a, b in hops)  # every metre is walked
        walked.append(sum(float(w.distance(np.array([a]), np.array([b]))[0]) for a, b in hops))
    assert np.allclose(walked, env.walked, atol=1e-4)
    assert int(env.steps.max()) <= task.config.task.max_steps
    jumped = [len(p) - 1 > s for p, s in zip(env.trajectory_indices(), env.steps)]
    assert any(jumped), "an untrained sampling policy should pick some far map node in 32 episodes"


def test_graph_map_inputs_use_the_view_a_node_was_seen_in(graph_map_task):
    from langnav.tasks.kit.model_inputs import follower_inputs

    task = graph_map_task
    obs = task.env.reset(task.splits["train"].starts[:4], task.splits["train"].headings[:4])
    _, _, cand, _ = follower_inputs(obs, adjacent=True)
    d = task.features.shape[2]
    assert cand.shape == (4, 24, d + 6 + 1 + 1)
    assert torch.equal(cand[..., :d], torch.from_numpy(obs["cand_view_features"]))
    assert torch.equal(cand[..., -1], torch.from_numpy(obs["cand_adjacent"].astype(np.float32)))


def test_graph_map_settings_are_checked():
    task = R2RFollowerTask(r2r_config(**{"model.graph_map": True, "model.map_size": 2}))
    with pytest.raises(LangnavError, match="map_size 2 is below the largest degree"):
        task.setup(None, splits=["val_seen"])
    task = R2RFollowerTask(r2r_config(**{"model.graph_map": True, "model.action_space": "low_level"}))
    with pytest.raises(LangnavError, match="graph_map needs model.action_space: panoramic"):
        task.setup(None, splits=["val_seen"])


# ----- rollouts on the acting agents only ---------------------------------------------------------
@pytest.mark.parametrize("graph_map", [False, True])
def test_active_only_rollouts_decide_as_full_ones(il_rl_run, graph_map):
    """Without dropout, running the model on the acting agents only gives the same decisions and
    the same logits for them; ended agents get STOP-only logits."""
    from langnav.tasks import runner

    run, _ = il_rl_run
    cfg, tok, ckpt = load_follower(run / "checkpoints" / "best.pt")
    cfg.model.graph_map = graph_map
    cfg.task.max_steps = 8
    results = {}
    for active_only in (False, True):
        cfg.task.active_only = active_only
        task = R2RFollowerTask(cfg)
        task.setup(None, splits=["val_seen"], tokenizer=tok)
        torch.manual_seed(0)
        model = task.build_model()
        if not graph_map:  # the map adds a candidate flag, so the trained weights do not fit; same random ones
            model.load_state_dict(ckpt["model"])
        model.eval()
        data = task.splits["val_seen"]
        index = np.arange(min(24, len(data)))
        steps = []

        def record(out, act, obs, env, steps=steps):
            steps.append((out.logits.detach().clone(), (~env.done).copy()))

        with torch.no_grad():
            # the random map model seldom stops; the teacher's episodes end at different steps
            choose = runner.Teacher(data.goals[index]) if graph_map else runner.argmax
            env = runner.run_episodes(task.env, task.agent(model, data.tokens[index], data.lengths[index]), choose, data.starts[index], data.headings[index], on_step=record)
        results[active_only] = (env.trajectories(), steps)
    (full_traj, full_steps), (sub_traj, sub_steps) = results[False], results[True]
    assert [[p[0] for p in t] for t in full_traj] == [[p[0] for p in t] for t in sub_traj]
    assert len(full_steps) == len(sub_steps) > 1
    ended_seen = False
    for (a, active), (b, active_b) in zip(full_steps, sub_steps):
        assert (active == active_b).all()
        torch.testing.assert_close(a[active], b[active], rtol=1e-4, atol=1e-5)
        if (~active).any():
            ended_seen = True
            assert (b[~active, 0] == 0).all() and torch.isinf(b[~active, 1:]).all()
    assert ended_seen, "every agent acted to the last step; the test needs episodes that end early"


def test_repeated_instructions_are_encoded_once(il_rl_run):
    """``repeat=2`` drives 2N agents from N instructions; agent i + N reads instruction i."""
    run, _ = il_rl_run
    cfg, tok, ckpt = load_follower(run / "checkpoints" / "best.pt")
    task = R2RFollowerTask(cfg)
    task.setup(None, splits=["val_seen"], tokenizer=tok)
    model = task.build_model()
    model.load_state_dict(ckpt["model"])
    model.eval()
    data = task.splits["val_seen"]
    index = np.arange(5)
    with torch.no_grad():
        once = task.agent(model, data.tokens[index], data.lengths[index], repeat=2)
        both = np.concatenate([index, index])
        twice = task.agent(model, data.tokens[both], data.lengths[both])
    assert once.ctx.shape == twice.ctx.shape and once.state[0].shape == (10, cfg.model.hidden)
    torch.testing.assert_close(once.ctx, twice.ctx)
    torch.testing.assert_close(once.state[0], twice.state[0])


# ----- repeatability -------------------------------------------------------------------------------
_REPEAT_RUN = """
import hashlib, sys
from langnav.training import Trainer
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.checkpoints import read_checkpoint
from tests.helpers.tiny import r2r_config
cfg = r2r_config(stages=(("teacher", 20, "teacher"), ("il_rl", 20, "il_rl")), **{
    "train.eval_every": 20, "train.checkpoint_every": 20, "train.log_every": 5, "train.optim.ema": 0.9,
    "model.progress_monitor": True, "model.graph_map": True, "model.map_size": 24,
    "data.env_dropout": 0.2, "task.active_only": True, "task.walk_penalty": 0.2})
cfg.train.stages[1].loss_weights = {"imitation": 0.2}
Trainer(R2RFollowerTask(cfg), sys.argv[1], command=["test"]).fit()
state = read_checkpoint(sys.argv[1] + "/checkpoints/last.pt")["model"]
print(hashlib.sha256(b"".join(v.numpy().tobytes() for _, v in sorted(state.items()))).hexdigest())
"""


def test_same_seed_repeats_bit_for_bit_across_hash_seeds(tmp_path: Path):
    """Two runs of the v2 recipe's parts with one seed, in processes with different
    ``PYTHONHASHSEED`` (set and dict orders), write the same log and the same weights."""
    out = []
    for hash_seed in ("1", "2"):
        run = tmp_path / f"run{hash_seed}"
        env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        done = subprocess.run([sys.executable, "-c", _REPEAT_RUN, str(run)], env=env, cwd=REPO, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        out.append((done.stdout.split()[-1], read_csv(run / "log.csv")))
    assert len(out[0][1]) >= 8 and any(r["stage"] == "il_rl" for r in out[0][1])
    assert out[0][1] == out[1][1]
    assert out[0][0] == out[1][0]
