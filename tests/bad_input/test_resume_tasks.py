"""Exact resume of the tasks that carry state across iterations (issue 31, build 5): object search
(its episodes in flight, their recurrent state, coverage and detection bookkeeping), the
scene-graph policy, RoomNav (and its self-supervised imitation stage) and the success verifier.
Each run is killed (SIGKILL, or SIGINT for object search) mid-run after a checkpoint, resumed, and
compared bit for bit with an uninterrupted run, as point-goal navigation is in
:mod:`tests.bad_input.test_resume`."""

from __future__ import annotations

from pathlib import Path

import pytest

from langnav.checkpoints import read_checkpoint
from tests.bad_input.test_resume import assert_same_run, langnav, rows
from tests.helpers.tiny import sets


# Object search on six houses: 4 agents x 8 steps per collect, 2 epochs x 2 minibatches (4 optimiser
# steps per iteration); 8 iterations, checkpoints every 3, evaluations every 4. Episodes last up to
# 10 steps, so some are in flight at every checkpoint.
OBJECTNAV_TINY = ("world.houses=6", "world.seed=3", "data.train_houses=2", "data.train_episodes=60", "data.val_episodes=12", "model.hidden=16",
                  "task.max_steps=10", "train.threads=1", "train.eval_every=4", "train.checkpoint_every=3", "train.log_every=1")  # fmt: skip
PPO_STAGE = "train.stages=[{name: ppo, loop: on_policy, iterations: 8, ppo: {num_envs: 4, rollout_steps: 8, epochs: 2, minibatches: 2}}]"
OBJECTNAV = ["train", "objectnav", *sets(*OBJECTNAV_TINY, PPO_STAGE)]
STEPS_PER_ITERATION = 4


def kill_and_resume(args: list[str], tmp_path: Path, *, checkpoint: int, fault_at: int, signal: str = "SIGKILL", in_flight: bool = False) -> None:
    """Run ``args`` straight through; run them again killed by ``signal`` after optimiser step
    ``fault_at`` (last.pt then at iteration ``checkpoint``; with ``in_flight`` it holds episodes
    part-way through), resume, compare bit for bit."""
    straight = tmp_path / "straight"
    done = langnav(args, straight)
    assert done.returncode == 0, done.stderr[-3000:]
    run = tmp_path / "stopped"
    stopped = langnav(args, run, fault_at=fault_at, signal=signal)
    assert stopped.returncode == (-9 if signal == "SIGKILL" else 130), stopped.stderr[-3000:]
    saved = read_checkpoint(run / "checkpoints" / "last.pt")
    assert saved["state"]["iteration"] == checkpoint
    if in_flight:
        assert (saved["ranks"][0]["task_state"]["env"]["steps"] > 0).any(), "no episode in flight at the checkpoint"
    resumed = langnav([*args, "--resume"], run)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert_same_run(straight, run)


# THDA: 4 iterations on inserted objects, then 4 on the houses' own; last.pt at 3 holds THDA episodes.
THDA_STAGES = ("train.stages=[{name: thda, loop: on_policy, data: thda, iterations: 4, ppo: {num_envs: 4, rollout_steps: 8, epochs: 2, minibatches: 2}}, "
               "{name: ppo, loop: on_policy, iterations: 4, ppo: {num_envs: 4, rollout_steps: 8, epochs: 2, minibatches: 2}}]")  # fmt: skip
THDA = ["train", "objectnav", *sets(*OBJECTNAV_TINY, "thda.layouts_per_house=4", "thda.episodes=50", THDA_STAGES)]


@pytest.mark.fault("kill and resume", expect="result")
@pytest.mark.parametrize("args", [OBJECTNAV, THDA], ids=["goalseg", "thda"])
def test_objectnav_killed_mid_update_resumes_bit_for_bit(args: list[str], tmp_path: Path):
    kill_and_resume(args, tmp_path, checkpoint=3, fault_at=4 * STEPS_PER_ITERATION + 2, in_flight=True)  # mid-update of iteration 5


@pytest.mark.fault("kill and resume", expect="result")
def test_objectnav_sigint_resumes_bit_for_bit(tmp_path: Path):
    """SIGINT after iteration 5's update: last.pt is written at 5 with its episodes in flight."""
    kill_and_resume(OBJECTNAV, tmp_path, checkpoint=5, fault_at=5 * STEPS_PER_ITERATION - 1, signal="SIGINT", in_flight=True)


@pytest.fixture(scope="module")
def hzg(tmp_path_factory) -> Path:
    """A tiny heterogeneous zone graph of the object-search houses (``langnav data hzg``)."""
    from langnav.cli.main import main

    out = tmp_path_factory.mktemp("hzg") / "hzg.json"
    houses = [kv for kv in OBJECTNAV_TINY if kv.split("=")[0].split(".")[0] in ("world", "data", "model")]
    assert main(["data", "hzg", "--out", str(out), "--k", "2", "--walks", "4", "--steps", "10", *sets(*houses)]) == 0
    return out


@pytest.mark.fault("kill and resume", expect="result")
@pytest.mark.parametrize("graph", ["rtnet", "gcn"])
def test_scene_graph_policy_killed_mid_update_resumes_bit_for_bit(graph: str, hzg: Path, tmp_path: Path):
    """The scene-graph policy (RTNet with its relation loss in a mixed stage, and the GCN): its
    graph inputs come from the viewpoint and the HZG, so the episodes in flight are all it carries."""
    stage = ("train.stages=[{name: ppo, loop: mixed, iterations: 8, loss_weights: {relation: 0.1}, "
             "ppo: {num_envs: 4, rollout_steps: 8, epochs: 2, minibatches: 2}}]")  # fmt: skip
    extra = ["--reward", "rtnet", "--set", "model.layers=1-1-4"] if graph == "rtnet" else []
    args = ["train", "objectnav", *sets(*OBJECTNAV_TINY, stage, "train.batch_size=4", "model.graph_dim=16", f"model.graph={graph}", f"model.hzg={hzg}"), *extra]
    kill_and_resume(args, tmp_path, checkpoint=3, fault_at=4 * STEPS_PER_ITERATION + 2, in_flight=True)


# RoomNav, every head on (the passed-room questions and the mix feedback draw from the trainer's
# generator, student feedback from torch's), teacher -> mix -> student; evaluations every 4
# iterations adapt to each house by self-supervised imitation first (sil.steps > 0).
ROOMNAV = ["train", "roomnav", *sets(
    "world.houses=6", "world.seed=2", "data.train_episodes=40", "data.val_episodes=8", "train.batch_size=8", "train.threads=1",
    "train.stages=[{name: teacher, iterations: 4, feedback: teacher}, {name: mix, iterations: 3, feedback: mix}, {name: student, iterations: 3, feedback: student}]",
    "train.eval_every=4", "train.checkpoint_every=4", "train.log_every=1", "task.max_steps=12",
    "model.word_dim=8", "model.instruction_dim=8", "model.visual_dim=8", "model.prev_action_dim=4", "model.cand_dim=8", "model.hidden=16",
    "model.re_hidden=16", "model.room_dim=4", "model.rs_hidden=8", "model.question_hidden=8", "model.max_rooms=4",
    "model.cp_next=true", "model.cp_rs=true", "model.re=true", "model.sg_crd=true", "model.sg_pn=true",
    "sil.steps=3", "sil.updates=2",
)]  # fmt: skip


@pytest.mark.fault("kill and resume", expect="result")
def test_roomnav_with_sil_evaluations_killed_mid_run_resumes_bit_for_bit(tmp_path: Path):
    """RoomNav carries nothing across iterations (its batches come from the trainer's generators,
    SIL's draws from generators seeded per house): killed in the mix stage, it resumes exactly."""
    kill_and_resume(ROOMNAV, tmp_path, checkpoint=4, fault_at=6)
    assert {r["val_unseen/sil_steps"] for r in rows(tmp_path / "stopped" / "eval.csv")} == {"3"}  # the evaluations ran SIL


@pytest.fixture(scope="module")
def agent(tmp_path_factory) -> Path:
    """A tiny object-search checkpoint for the verifier to roll out (2 iterations)."""
    run = tmp_path_factory.mktemp("verifier-agent") / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 2, ppo: {num_envs: 4, rollout_steps: 16}}]"
    done = langnav(["train", "objectnav", *sets(*OBJECTNAV_TINY, stage)], run)
    assert done.returncode == 0, done.stderr[-3000:]
    return run / "checkpoints" / "best.pt"


@pytest.mark.fault("kill and resume", expect="result")
def test_verifier_killed_mid_run_resumes_bit_for_bit(agent: Path, tmp_path: Path):
    """The verifier's batches come from the trainer's generator and its examples from the agent's
    rollouts; the runs share an example cache, so the resumed run reads the examples the
    uninterrupted one built. (An SGE head trains in one fitting iteration: nothing to resume.)"""
    args = ["train", "verifier", "--agent", str(agent), *sets("data.unseen_episodes=40", "train.stages=[{name: verifier, iterations: 12}]", "train.batch_size=16",
            "train.eval_every=4", "train.checkpoint_every=4", "train.log_every=1", "train.patience=0", "train.threads=1", f"data.cache={tmp_path / 'cache'}")]  # fmt: skip
    kill_and_resume(args, tmp_path, checkpoint=4, fault_at=6)
