"""Checkpoints cannot run code, and damage is detected: every command that reads a checkpoint
refuses a malicious one before anything in it runs, and names a damaged one."""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import pytest
import torch

from langnav.checkpoints import CheckpointError, read_checkpoint, save_checkpoint
from langnav.config import apply_overrides
from langnav.tasks.r2r.config import R2RFollowerConfig
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.speaker.config import SpeakerTaskConfig
from langnav.tasks.speaker.task import SpeakerTask
from langnav.training import StageConfig, Trainer
from tests.helpers.tiny import OBJECTNAV, PRIOR, REFEXP, ROOMNAV, sets

from .conftest import assert_clear_error, run_cli

TINY = {"world.houses": 6, "data.train_routes": 60, "data.val_routes": 20, "train.batch_size": 8, "train.threads": 1,
        "train.eval_every": 4, "train.checkpoint_every": 4}


class _Payload:
    """Unpickling this calls os.system (the attack: a checkpoint whose pickle runs a command)."""

    def __init__(self, sentinel: Path) -> None:
        self.cmd = f"touch {sentinel}"

    def __reduce__(self):
        return (os.system, (self.cmd,))


def malicious(folder: Path, *, wrapped: bool = False) -> tuple[Path, Path]:
    """A .pt whose pickle runs ``touch SENTINEL``; ``wrapped``: hidden in a well-formed langnav wrapper."""
    sentinel = folder / "PWNED"
    path = folder / ("wrapped.pt" if wrapped else "evil.pt")
    body = {"task": "r2r", "model": _Payload(sentinel), "config": {}, "extra": {}}
    if wrapped:
        buf = io.BytesIO()
        torch.save(body, buf)
        data = buf.getvalue()
        wrapper = {"format": "langnav-checkpoint", "version": 1, "sha256": hashlib.sha256(data).hexdigest(), "payload": torch.frombuffer(bytearray(data), dtype=torch.uint8)}
        torch.save(wrapper, path)
    else:
        torch.save(body, path)
    return path, sentinel


@pytest.fixture(scope="module")
def follower_ckpt(tmp_path_factory) -> Path:
    cfg = R2RFollowerConfig()
    apply_overrides(cfg, {**TINY, "model.hidden": 16, "model.view_dim": 8, "model.word_dim": 8}, source="test")
    cfg.train.stages = [StageConfig(name="teacher", iterations=4, feedback="teacher")]
    run = tmp_path_factory.mktemp("follower")
    Trainer(R2RFollowerTask(cfg), run).fit()
    return run / "checkpoints" / "best.pt"


@pytest.fixture(scope="module")
def speaker_ckpt(tmp_path_factory) -> Path:
    cfg = SpeakerTaskConfig()
    apply_overrides(cfg, {**TINY, "model.hidden": 16, "model.word_dim": 8, "model.step_dim": 8}, source="test")
    cfg.train.stages = [StageConfig(name="speaker", iterations=4)]
    run = tmp_path_factory.mktemp("speaker")
    Trainer(SpeakerTask(cfg), run).fit()
    return run / "checkpoints" / "best.pt"


COMMANDS = {
    "eval r2r --checkpoint": lambda evil, ok: ["eval", "r2r", "--checkpoint", evil, "--split", "val_unseen"],
    "eval speaker --checkpoint": lambda evil, ok: ["eval", "speaker", "--checkpoint", evil],
    "eval pointnav --checkpoint": lambda evil, ok: ["eval", "pointnav", "--checkpoint", evil],
    "repl --checkpoint": lambda evil, ok: ["repl", "--checkpoint", evil],
    "data augment --speaker": lambda evil, ok: ["data", "augment", "--speaker", evil, "--routes", "2", "--out", evil.parent / "aug.json"],
    "eval r2r --speaker (pragmatic)": lambda evil, ok: ["eval", "r2r", "--checkpoint", ok["follower"], "--split", "val_unseen", "--pragmatic", "2", "--speaker", evil],
    "eval speaker --follower (round trip)": lambda evil, ok: ["eval", "speaker", "--checkpoint", ok["speaker"], "--follower", evil],
}


@pytest.mark.fault("malicious checkpoint")
@pytest.mark.parametrize("wrapped", [False, True], ids=["bare", "in-wrapper"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_malicious_checkpoint_never_runs(command: str, wrapped: bool, tmp_path: Path, capsys, follower_ckpt: Path, speaker_ckpt: Path):
    evil, sentinel = malicious(tmp_path, wrapped=wrapped)
    code, _, err = run_cli(COMMANDS[command](evil, {"follower": follower_ckpt, "speaker": speaker_ckpt}), capsys)
    line = assert_clear_error(code, err, str(evil), "refused")
    assert "posix.system" in line or "system" in line
    assert not sentinel.exists(), "the checkpoint's code ran"


@pytest.mark.fault("malicious checkpoint")
def test_malicious_last_checkpoint_on_resume(tmp_path: Path, capsys, follower_ckpt: Path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    evil, sentinel = malicious(run / "checkpoints")
    evil.rename(run / "checkpoints" / "last.pt")
    code, _, err = run_cli(["train", "r2r", "--out", run, "--resume", "--set", "world.houses=6"], capsys)
    assert_clear_error(code, err, "last.pt", "refused")
    assert not sentinel.exists()


def _damaged(good: Path, folder: Path, how: str) -> Path:
    data = bytearray(good.read_bytes())
    bad = folder / f"{how}.pt"
    if how == "flipped weight byte":
        # a byte inside the payload: the zip structure stays valid, only the digest can tell
        payload = torch.load(good, weights_only=True)["payload"].numpy().tobytes()
        at = bytes(data).find(payload[-4000:-3900])
        assert at > 0
        data[at + 50] ^= 0xFF
    elif how == "truncated":
        data = data[: len(data) // 2]
    elif how == "empty":
        data = bytearray()
    elif how == "random bytes":
        data = bytearray(os.urandom(4096))
    elif how == "text file":
        data = bytearray(b"model: weights\n")
    bad.write_bytes(bytes(data))
    return bad


DAMAGE = ["flipped weight byte", "truncated", "empty", "random bytes", "text file"]


@pytest.mark.fault("damaged checkpoint")
@pytest.mark.parametrize("how", DAMAGE)
def test_damaged_checkpoint_is_named(how: str, tmp_path: Path, capsys, follower_ckpt: Path):
    bad = _damaged(follower_ckpt, tmp_path, how)
    with pytest.raises(CheckpointError, match=str(bad)):
        read_checkpoint(bad)
    code, _, err = run_cli(["eval", "r2r", "--checkpoint", bad, "--split", "val_unseen"], capsys)
    assert_clear_error(code, err, str(bad))


@pytest.mark.fault("damaged checkpoint")
@pytest.mark.parametrize("how", ["flipped weight byte", "truncated", "empty"])
def test_damaged_last_checkpoint_on_resume(how: str, tmp_path: Path, capsys, follower_ckpt: Path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    _damaged(follower_ckpt, tmp_path, how).rename(run / "checkpoints" / "last.pt")
    before = sorted(p.name for p in run.rglob("*"))
    code, _, err = run_cli(["train", "r2r", "--out", run, "--resume", "--set", "world.houses=6"], capsys)
    assert_clear_error(code, err, "last.pt")
    assert sorted(p.name for p in run.rglob("*")) == before  # nothing written, nothing lost


@pytest.mark.fault("damaged checkpoint")
@pytest.mark.parametrize("what", ["missing", "folder", "other task"])
def test_wrong_checkpoint_path(what: str, tmp_path: Path, capsys, speaker_ckpt: Path):
    path = {"missing": tmp_path / "nope.pt", "folder": tmp_path, "other task": speaker_ckpt}[what]
    code, _, err = run_cli(["eval", "r2r", "--checkpoint", path, "--split", "val_unseen"], capsys)
    assert_clear_error(code, err, str(path))


@pytest.mark.fault("damaged checkpoint", expect="result")
def test_round_trip_keeps_every_value(tmp_path: Path):
    import numpy as np

    payload = {"task": "t", "model": {"w": torch.arange(6.0).view(2, 3)}, "state": {"best": float("-inf"), "history": [{"SR": np.float64(0.5)}]},
               "generators": {"numpy": np.random.default_rng(3).bit_generator.state, "python": (3, tuple(range(5)), None)},
               "array": np.arange(7, dtype=np.int16).reshape(7, 1)}
    save_checkpoint(tmp_path / "c.pt", payload)
    back = read_checkpoint(tmp_path / "c.pt")
    assert torch.equal(back["model"]["w"], payload["model"]["w"])
    assert back["state"]["history"][0]["SR"] == 0.5 and back["state"]["best"] == float("-inf")
    assert back["generators"]["numpy"] == payload["generators"]["numpy"]
    assert back["array"].dtype == np.int16 and (back["array"] == payload["array"]).all()
    with pytest.raises(TypeError, match="checkpoint.model"):
        save_checkpoint(tmp_path / "d.pt", {"model": object()})
    assert not (tmp_path / "d.pt").exists()


# ----- checkpoint structure: a valid digest over a payload of the wrong shape ---------------------------
STRUCTURE = "checkpoint structure"


TASK_RUNS = {  # one tiny run per task besides the follower and the speaker (fixtures above)
    "pointnav": sets("world.houses=8", "data.val_routes=20", "train.threads=1", "train.eval_every=1000",
                     "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 128, ppo: {num_envs: 4, rollout_steps: 16}}]"),
    "roomnav": sets(*ROOMNAV, "train.threads=1", "train.stages=[{name: teacher, iterations: 2}]", "train.eval_every=2", "train.checkpoint_every=2"),
    "prior": sets(*PRIOR, "train.stages=[{name: prior, iterations: 4}]", "train.eval_every=4"),
    "refexp": sets(*REFEXP, "train.stages=[{name: listener, iterations: 2}]", "train.eval_every=2", "train.checkpoint_every=2"),
    "objectnav": sets(*OBJECTNAV, "train.threads=1", "train.eval_every=1000",
                      "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 64, ppo: {num_envs: 4, rollout_steps: 16}}]"),
    "verifier": sets("data.unseen_episodes=40", "train.threads=1", "train.stages=[{name: verifier, iterations: 4}]"),
}
EVAL_ARGS = {"r2r": ["--split", "val_unseen"], "roomnav": ["--split", "val_unseen"]}
REPL_ARGS = {"r2r": [], "roomnav": ["--task", "roomnav"], "refexp": ["--task", "refexp"], "objectnav": ["--task", "objectnav"]}


@pytest.fixture(scope="module")
def task_ckpts(tmp_path_factory, follower_ckpt: Path, speaker_ckpt: Path) -> dict[str, Path]:
    """best.pt of a tiny run of every built-in task."""
    from langnav.cli.main import main

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("task-runs")
    out = {"r2r": follower_ckpt, "speaker": speaker_ckpt}
    for name, args in TASK_RUNS.items():
        agent = ["--agent", str(out["objectnav"])] if name == "verifier" else []
        assert main(["train", name, *agent, "--out", str(root / name), *args]) == 0, name
        out[name] = root / name / "checkpoints" / "best.pt"
    return out


def _edited(good: Path, path: Path, edit) -> Path:
    """``good``'s payload changed by ``edit`` and saved with a valid digest at ``path``."""
    ckpt = read_checkpoint(good)
    edit(ckpt)
    save_checkpoint(path, ckpt)
    return path


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def edit(ckpt):
        d = ckpt
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return edit


def _drop(*keys):
    def edit(ckpt):
        d = ckpt
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]

    return edit


COMMON_FAULTS = {
    "no model": (_drop("model"), "'model' is missing, expected a mapping of parameter names to tensors"),
    "model a string": (_set("model", "weights"), "'model' is a str, expected a mapping of parameter names to tensors"),
    "config a string": (_set("config", "cfg"), "'config' is a str, expected a mapping of settings"),
    "extra a list": (_set("extra", [1, 2]), "'extra' is a list, expected a mapping"),
    "task a number": (_set("task", 3), "'task' is an int, expected the task's name"),
}
ALL_TASKS = ["r2r", "speaker", "pointnav", "roomnav", "prior", "refexp", "objectnav", "verifier"]


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("fault", list(COMMON_FAULTS))
@pytest.mark.parametrize("task", ALL_TASKS)
def test_eval_names_the_structural_fault(task: str, fault: str, tmp_path: Path, capsys, task_ckpts):
    edit, culprit = COMMON_FAULTS[fault]
    bad = _edited(task_ckpts[task], tmp_path / "bad.pt", edit)
    code, _, err = run_cli(["eval", task, "--checkpoint", bad, *EVAL_ARGS.get(task, [])], capsys)
    assert_clear_error(code, err, str(bad), "damaged checkpoint", culprit)


TASK_FAULTS = {  # (task, fault): (edit, culprit)
    ("r2r", "a weight that is not a tensor"): (lambda c: c["model"].__setitem__(next(iter(c["model"])), [0.5]), "is a list, expected a tensor"),
    ("r2r", "no extra"): (_drop("extra"), "'extra' lacks 'vocab' and 'vocab_hash'"),
    ("r2r", "no vocabulary"): (_drop("extra", "vocab"), "'extra' lacks 'vocab'"),
    ("r2r", "vocabulary a number"): (_set("extra", "vocab", 7), "'extra'.vocab is an int, expected a list of tokens"),
    ("r2r", "vocabulary a mapping"): (_set("extra", "vocab", {"a": 1}), "'extra'.vocab is a dict"),
    ("r2r", "vocabulary without its special tokens"): (_set("extra", "vocab", ["go", "left"]), "its vocabulary: a vocabulary must start with <PAD>"),
    ("r2r", "vocabulary hash a number"): (_set("extra", "vocab_hash", 12), "'extra'.vocab_hash is an int"),
    ("r2r", "feature size a string"): (_set("extra", "feature_dim", "96"), "'extra'.feature_dim is a str, expected a positive int"),
    ("r2r", "config key of no version"): (_set("config", "zzz_setting", 1), "unknown config key 'zzz_setting'"),
    ("r2r", "config value of the wrong type"): (_set("config", "train", "seed", "seven"), "'train.seed' expects an integer"),
    ("speaker", "config section a string"): (_set("config", "model", "lstm"), "'config'.model is a str, expected a mapping (the 'model' section)"),
    ("speaker", "no vocabulary hash"): (_drop("extra", "vocab_hash"), "'extra' lacks 'vocab_hash'"),
    ("roomnav", "config section a string"): (_set("config", "model", "lstm"), "'config'.model is a str, expected a mapping"),
    ("roomnav", "nested config section a list"): (_set("config", "train", "optim", [1]), "'config'.train.optim is a list"),
    ("prior", "categories a number"): (_set("extra", "categories", 5), "'extra'.categories is an int, expected a list of category names"),
    ("prior", "rooms a string"): (_set("extra", "rooms", "kitchen"), "'extra'.rooms is a str"),
    ("refexp", "feature size negative"): (_set("extra", "visual_dim", -1), "'extra'.visual_dim is an int, expected a positive int"),
    ("objectnav", "categories a number"): (_set("extra", "categories", 5), "'extra'.categories is an int"),
    ("objectnav", "zone graph a string"): (_set("extra", "hzg", "hzg.json"), "'extra'.hzg is a str, expected a zone graph"),
    ("verifier", "categories of numbers"): (_set("extra", "categories", [1, 2]), "'extra'.categories is a list, expected a list of category names"),
}


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize(("task", "fault"), list(TASK_FAULTS), ids=[f"{t}-{f}" for t, f in TASK_FAULTS])
def test_eval_names_the_key_a_task_reads(task: str, fault: str, tmp_path: Path, capsys, task_ckpts):
    edit, culprit = TASK_FAULTS[task, fault]
    bad = _edited(task_ckpts[task], tmp_path / "bad.pt", edit)
    code, _, err = run_cli(["eval", task, "--checkpoint", bad, *EVAL_ARGS.get(task, [])], capsys)
    assert_clear_error(code, err, str(bad), culprit)


REPL_FAULTS = {
    "model a string": (_set("model", "weights"), "'model' is a str"),
    "config a string": (_set("config", "cfg"), "'config' is a str"),
    "config section a string": (_set("config", "model", "lstm"), "'config'.model is a str"),
}


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("fault", list(REPL_FAULTS))
@pytest.mark.parametrize("task", list(REPL_ARGS))
def test_repl_names_the_structural_fault(task: str, fault: str, tmp_path: Path, capsys, monkeypatch, task_ckpts):
    edit, culprit = REPL_FAULTS[fault]
    bad = _edited(task_ckpts[task], tmp_path / "bad.pt", edit)
    monkeypatch.setattr("sys.stdin", io.StringIO(":quit\n"))
    code, _, err = run_cli(["repl", "--checkpoint", bad, *REPL_ARGS[task]], capsys)
    assert_clear_error(code, err, str(bad), "damaged checkpoint", culprit)


def _generators(ckpt):
    return ckpt["ranks"][0]["generators"]


RESUME_FAULTS = {
    "state a string": (_set("state", "s"), "'state' is a str, expected the trainer's state"),
    "iteration negative": (_set("state", "iteration", -4), "'state'.iteration is -4, expected a non-negative int"),
    "iteration a string": (_set("state", "iteration", "4"), "'state'.iteration is '4'"),
    "stage progress not pairs": (_set("state", "stage_progress", [[4]]), "'state'.stage_progress[0] is [4], expected [iterations, env steps]"),
    "history a string": (_set("state", "history", "none"), "'state'.history is not a list of mappings"),
    "best a string": (_set("state", "best", "high"), "'state'.best is 'high', expected a number"),
    "optimiser a string": (_set("optim", "adam"), "'optim' is a str, expected an optimiser state"),
    "optimiser groups a string": (_set("optim", "param_groups", "all"), "'optim'.param_groups is a str"),
    "optimiser learning rate a string": (lambda c: c["optim"]["param_groups"][0].__setitem__("lr", "fast"), "'optim'.param_groups[0].lr is a str, expected a number"),
    "ranks a string": (_set("ranks", "0"), "'ranks' is a str, expected a list with one mapping per rank"),
    "rank without generators": (lambda c: c["ranks"][0].pop("generators"), "'ranks'[0].generators is missing"),
    "task state a list": (lambda c: c["ranks"][0].__setitem__("task_state", []), "'ranks'[0].task_state is a list"),
    "python state too short": (lambda c: _generators(c).__setitem__("python", (3, (1, 2, 3), None)), "'ranks'[0].generators.python is not a valid generator state"),
    "python state a string": (lambda c: _generators(c).__setitem__("python", "mt"), "'ranks'[0].generators.python is not a Python random state"),
    "numpy state of another bit generator": (lambda c: _generators(c).__setitem__("numpy", {"bit_generator": "MT19937", "state": {"key": [1], "pos": 0}}),
                                             "'ranks'[0].generators.numpy is not a valid generator state"),
    "numpy global state a string": (lambda c: _generators(c).__setitem__("numpy_global", "seed"), "'ranks'[0].generators.numpy_global is not a valid generator state"),
    "torch state too short": (lambda c: _generators(c).__setitem__("torch", torch.zeros(3, dtype=torch.uint8)), "'ranks'[0].generators.torch is not a valid generator state"),
    "torch state of floats": (lambda c: _generators(c).__setitem__("torch", torch.zeros(5056)), "'ranks'[0].generators.torch is a float32 tensor, expected a uint8 tensor"),
}


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("fault", list(RESUME_FAULTS))
def test_resume_names_the_structural_fault(fault: str, tmp_path: Path, capsys, follower_ckpt: Path):
    """A malformed generator state was a traceback in random.setstate / numpy / torch; now the
    last.pt is refused before anything is written."""
    edit, culprit = RESUME_FAULTS[fault]
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    last = _edited(follower_ckpt.with_name("last.pt"), run / "checkpoints" / "last.pt", edit)
    before = sorted(p.name for p in run.rglob("*"))
    code, _, err = run_cli(["train", "r2r", "--out", run, "--resume", "--set", "world.houses=6"], capsys)
    assert_clear_error(code, err, str(last), "damaged checkpoint", culprit)
    assert sorted(p.name for p in run.rglob("*")) == before


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("key", ["state", "optim"])
def test_resume_requires_the_trainer_state(key: str, tmp_path: Path, follower_ckpt: Path):
    """What --resume reads must be there (``load_checkpoint(..., resume=True)``); evaluation does not need it."""
    from langnav.tasks.base import load_checkpoint

    bad = _edited(follower_ckpt.with_name("last.pt"), tmp_path / "last.pt", _drop(key))
    with pytest.raises(CheckpointError, match=rf"{bad}: damaged checkpoint: '{key}' is missing"):
        load_checkpoint(bad, "r2r", resume=True)
    assert "model" in load_checkpoint(bad, "r2r")


@pytest.mark.fault(STRUCTURE, expect="result")
@pytest.mark.parametrize("task", ALL_TASKS)
def test_every_task_checkpoint_passes_the_structure_check(task: str, task_ckpts):
    """No legitimate checkpoint is refused: best.pt and last.pt (with ranks) of every task."""
    from langnav.checkpoints import check_payload
    from langnav.tasks.base import get_task, load_checkpoint

    for name in ("best.pt", "last.pt"):
        path = task_ckpts[task].with_name(name)
        ckpt = load_checkpoint(path, task, resume=True)
        check_payload(ckpt, path, resume=True, config=get_task(task).config_class())
    assert read_checkpoint(task_ckpts[task].with_name("last.pt"))["ranks"], "last.pt carries the generators"


# Which task's checkpoint each command above reads in the role it is given.
COMMAND_READS = {"eval r2r --checkpoint": "r2r", "eval speaker --checkpoint": "speaker", "eval pointnav --checkpoint": "pointnav", "repl --checkpoint": "r2r",
                 "data augment --speaker": "speaker", "eval r2r --speaker (pragmatic)": "speaker", "eval speaker --follower (round trip)": "r2r"}  # fmt: skip


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("fault", ["no model", "config a string"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_checkpoint_reader_names_the_structural_fault(command: str, fault: str, tmp_path: Path, capsys, task_ckpts):
    """Second checkpoints (the pragmatic speaker, the round-trip follower, augment's speaker) go
    through the same check as the first."""
    edit, culprit = COMMON_FAULTS[fault]
    bad = _edited(task_ckpts[COMMAND_READS[command]], tmp_path / "bad.pt", edit)
    code, _, err = run_cli(COMMANDS[command](bad, {"follower": task_ckpts["r2r"], "speaker": task_ckpts["speaker"]}), capsys)
    assert_clear_error(code, err, str(bad), "damaged checkpoint", culprit)


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("fault", ["no model", "config a string"])
def test_verifier_gate_names_the_structural_fault(fault: str, tmp_path: Path, capsys, task_ckpts):
    edit, culprit = COMMON_FAULTS[fault]
    bad = _edited(task_ckpts["verifier"], tmp_path / "bad.pt", edit)
    code, _, err = run_cli(["eval", "objectnav", "--checkpoint", task_ckpts["objectnav"], "--verifier", bad], capsys)
    assert_clear_error(code, err, str(bad), "damaged checkpoint", culprit)


@pytest.mark.fault(STRUCTURE)
@pytest.mark.parametrize("fault", ["no model", "config a string"])
def test_verifier_training_agent_names_the_structural_fault(fault: str, tmp_path: Path, capsys, task_ckpts):
    edit, culprit = COMMON_FAULTS[fault]
    bad = _edited(task_ckpts["objectnav"], tmp_path / "agent.pt", edit)
    code, _, err = run_cli(["train", "verifier", "--agent", bad, "--out", tmp_path / "run", *TASK_RUNS["verifier"]], capsys)
    assert_clear_error(code, err, str(bad), "damaged checkpoint", culprit)
    assert not (tmp_path / "run").exists()
