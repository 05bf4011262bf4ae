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
from langnav.tasks.r2r.follower_task import R2RFollowerConfig, R2RFollowerTask
from langnav.tasks.speaker.task import SpeakerTask, SpeakerTaskConfig
from langnav.training import StageConfig, Trainer
from langnav.world.houses.synth import SynthConfig

from .conftest import assert_clear_error, run_cli

TINY = {"data.synth": {"houses": 6, "train_routes": 60, "val_routes": 20}, "train.batch_size": 8, "train.threads": 1,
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
    code, _, err = run_cli(["train", "r2r", "--out", run, "--resume", "--set", "data.synth.houses=6"], capsys)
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
    code, _, err = run_cli(["train", "r2r", "--out", run, "--resume", "--set", "data.synth.houses=6"], capsys)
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
