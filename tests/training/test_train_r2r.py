"""The trainer with the R2R follower plug-in on a tiny procedural benchmark (CPU, a few seconds each).

Run folder, metrics and baseline, checkpoint round trip, --resume, vocabulary checks, stages and the
two ablation flags.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from langnav.checkpoints import read_checkpoint, save_checkpoint
from langnav.config import apply_overrides, load_yaml_overrides, to_dict
from langnav.errors import LangnavError
from langnav.tasks.r2r.baselines import run_baseline
from langnav.tasks.kit.evaluate import evaluate_results
from langnav.tasks.r2r.config import R2RFollowerConfig
from langnav.tasks.r2r.task import R2RFollowerTask, load_follower
from langnav.tasks.kit.results import load_results
from langnav.text.vocab import Tokenizer, VocabularyMismatch
from langnav.training import Trainer
from tests.helpers.runs import read_csv
from tests.helpers.tiny import r2r_config

R2R_KEYS = {"n", "NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS"}


class RecordingTask(R2RFollowerTask):
    """The R2R task that keeps the model the trainer built (best.pt weights after fit)."""

    def build_model(self):
        self.model = super().build_model()
        return self.model


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One 200-iteration teacher-forcing run (about 6 s); evaluated every 100 iterations."""
    run = tmp_path_factory.mktemp("r2r-run")
    cfg = r2r_config(stages=(("teacher", 200, "teacher"),), **{"train.eval_every": 100, "train.checkpoint_every": 100})
    task = RecordingTask(cfg)
    final = Trainer(task, run, command=["langnav", "train", "r2r", "--out", str(run)]).fit()
    return run, task, final


# ----- (a) the run folder -------------------------------------------------------------------------
def test_run_folder_has_every_file(trained):
    run, _, _ = trained
    for name in ["config.yaml", "command.txt", "meta.json", "log.csv", "eval.csv", "vocab.txt",
                 "checkpoints/best.pt", "checkpoints/last.pt", "metrics/val_seen.json", "metrics/val_unseen.json",
                 "metrics/val_seen_results.json", "metrics/val_unseen_results.json"]:
        assert (run / name).is_file(), name
    assert not list(run.glob("checkpoints/*.tmp"))
    assert (run / "command.txt").read_text() == f"langnav train r2r --out {run}\n"


def test_meta_json(trained):
    run, task, _ = trained
    meta = json.loads((run / "meta.json").read_text())
    assert meta["task"] == "r2r"
    assert isinstance(meta["git_sha"], str) and meta["git_sha"]
    assert meta["vocab_hash"] == task.tokenizer.hash == Tokenizer.load(run / "vocab.txt").hash
    assert meta["seed"] == 0 and meta["world_size"] == 1
    import numpy
    import scipy

    assert meta["versions"]["numpy"] == numpy.__version__ and meta["versions"]["scipy"] == scipy.__version__
    assert set(meta["versions"]) == {"python", "langnav", "torch", "numpy", "scipy", "scikit-learn", "gensim"}
    assert meta["feature_dim"] == task.features.shape[2]


def test_config_yaml_is_the_resolved_config(trained):
    run, task, _ = trained
    data = yaml.safe_load((run / "config.yaml").read_text())
    assert data["world"]["houses"] == 6 and data["data"]["train_routes"] == 150
    assert data["train"]["stages"][0]["iterations"] == 200
    back = apply_overrides(R2RFollowerConfig(), load_yaml_overrides(run / "config.yaml"))
    assert to_dict(back) == to_dict(task.config)


def test_log_and_eval_csv(trained):
    run, _, _ = trained
    log = read_csv(run / "log.csv")
    assert [int(r["iteration"]) for r in log] == [1, 50, 100, 150, 200]
    assert {r["stage"] for r in log} == {"teacher"}
    losses = [float(r["loss"]) for r in log]
    assert all(math.isfinite(x) and x > 0 for x in losses)
    assert losses[-1] < losses[0]
    assert all(float(r["lr"]) == pytest.approx(1e-3) for r in log)
    ev = read_csv(run / "eval.csv")
    assert [int(r["iteration"]) for r in ev] == [100, 200]
    for split in ("val_seen", "val_unseen"):
        assert {f"{split}/{k}" for k in R2R_KEYS} <= set(ev[0])


def test_metrics_files_have_the_nine_keys(trained):
    run, task, final = trained
    for split in ("val_seen", "val_unseen"):
        metrics = json.loads((run / "metrics" / f"{split}.json").read_text())
        assert set(metrics) == R2R_KEYS
        assert metrics == pytest.approx(final[split])
        assert metrics["n"] == len(task.splits[split]) == 120
        for k in ("SR", "OSR", "SPL", "nDTW", "SDTW", "CLS"):
            assert 0.0 <= metrics[k] <= 1.0, k
        assert metrics["OSR"] >= metrics["SR"] >= metrics["SPL"] - 1e-9
        results = load_results(run / "metrics" / f"{split}_results.json")
        assert set(results) == {e.instr_id for e in task.splits[split].episodes}


def test_best_checkpoint_is_the_best_evaluation(trained):
    run, _, _ = trained
    ev = read_csv(run / "eval.csv")
    best_sr = max(float(r["val_unseen/SR"]) for r in ev)
    final = json.loads((run / "metrics" / "val_unseen.json").read_text())
    assert final["SR"] == pytest.approx(best_sr)
    best = read_checkpoint(run / "checkpoints" / "best.pt")
    last = read_checkpoint(run / "checkpoints" / "last.pt")
    assert best["state"]["best"] == pytest.approx(best_sr)
    assert last["state"]["iteration"] == 200
    assert len(last["state"]["history"]) == 2
    assert best["task"] == last["task"] == "r2r"


def test_follower_beats_the_random_walk(trained):
    run, task, _ = trained
    data = task.splits["val_unseen"]
    random_sr = []
    for seed in range(3):
        traj = run_baseline("random", task.world, data.episodes, task.config.task, seed=seed)
        random_sr.append(evaluate_results(task.world, data.episodes, traj, success_radius=task.config.task.success_radius).summary["SR"])
    sr = json.loads((run / "metrics" / "val_unseen.json").read_text())["SR"]
    assert sr > max(random_sr), (sr, random_sr)


# ----- (b) checkpoint round trip ------------------------------------------------------------------
def test_checkpoint_round_trip_gives_identical_trajectories(trained):
    run, task, _ = trained
    best = run / "checkpoints" / "best.pt"
    cfg, tokenizer, ckpt = load_follower(best)
    assert to_dict(cfg) == to_dict(task.config)
    assert tokenizer.tokens == task.tokenizer.tokens
    fresh = R2RFollowerTask(cfg)
    fresh.setup(None, splits=["val_unseen"], tokenizer=tokenizer)
    fresh.check_checkpoint(ckpt["extra"], str(best))
    model = fresh.build_model()
    model.load_state_dict(ckpt["model"])
    # the trainer left best.pt's weights in its model
    for (k, a), (_, b) in zip(task.model.state_dict().items(), model.state_dict().items()):
        assert torch.equal(a, b), k
    mine = fresh.predict(model, fresh.splits["val_unseen"])
    theirs = task.predict(task.model, task.splits["val_unseen"])
    assert mine == theirs
    assert mine == load_results(run / "metrics" / "val_unseen_results.json")


def test_predict_restores_training_mode(trained):
    _, task, _ = trained
    task.model.train()
    task.predict(task.model, task.splits["val_seen"])
    assert task.model.training
    task.model.eval()
    task.predict(task.model, task.splits["val_seen"])
    assert not task.model.training


def test_load_follower_errors(tmp_path: Path):
    with pytest.raises(LangnavError, match="checkpoint not found"):
        load_follower(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(LangnavError, match="not a langnav checkpoint"):
        load_follower(junk)
    other = tmp_path / "other.pt"
    save_checkpoint(other, {"task": "roomnav"})
    with pytest.raises(LangnavError, match="not an R2R follower checkpoint"):
        load_follower(other)


# ----- (c) --resume -------------------------------------------------------------------------------
def test_resume_continues_the_log(tmp_path: Path):
    run = tmp_path / "run"
    over = {"train.log_every": 10, "train.eval_every": 15, "train.checkpoint_every": 15}
    Trainer(R2RFollowerTask(r2r_config(stages=(("teacher", 30, "teacher"),), **over)), run, command=["first"]).fit()
    assert [int(r["iteration"]) for r in read_csv(run / "log.csv")] == [1, 10, 20, 30]
    first_best = read_checkpoint(run / "checkpoints" / "best.pt")["state"]["best"]

    final = Trainer(R2RFollowerTask(r2r_config(stages=(("teacher", 60, "teacher"),), **over)), run, resume=True, command=["second"]).fit()
    assert set(final) == {"val_seen", "val_unseen", "test"}  # test: the report split, evaluated once at the end
    assert [int(r["iteration"]) for r in read_csv(run / "log.csv")] == [1, 10, 20, 30, 40, 50, 60]
    assert [int(r["iteration"]) for r in read_csv(run / "eval.csv")] == [15, 30, 45, 60]
    last = read_checkpoint(run / "checkpoints" / "last.pt")
    assert last["state"]["iteration"] == 60
    assert len(last["state"]["history"]) == 4
    assert last["state"]["best"] >= first_best
    # the optimiser state came along: Adam has taken 60 steps, not 30
    assert int(last["optim"]["state"][0]["step"]) == 60
    assert (run / "command.txt").read_text() == "first\nsecond\n"
    assert set(json.loads((run / "metrics" / "val_unseen.json").read_text())) == R2R_KEYS


def test_weight_average_is_what_is_evaluated_and_saved(tmp_path: Path):
    run = tmp_path / "run"
    over = {"train.eval_every": 20, "train.checkpoint_every": 20, "train.optim.ema": 0.9}
    Trainer(R2RFollowerTask(r2r_config(stages=(("teacher", 20, "teacher"),), **over)), run).fit()
    last = read_checkpoint(run / "checkpoints" / "last.pt")
    best = read_checkpoint(run / "checkpoints" / "best.pt")
    assert "train_model" in last and "train_model" not in best
    key = next(k for k in last["model"] if k.endswith("weight"))
    assert not torch.equal(last["model"][key], last["train_model"][key])  # the average differs from the raw weights
    assert torch.equal(best["model"][key], last["model"][key])  # best (the only evaluation) holds the average
    # resuming restores the raw weights for training and the average for evaluation
    Trainer(R2RFollowerTask(r2r_config(stages=(("teacher", 30, "teacher"),), **over)), run, resume=True).fit()
    again = read_checkpoint(run / "checkpoints" / "last.pt")
    assert again["state"]["iteration"] == 30 and "train_model" in again


def test_resume_without_checkpoint_fails(tmp_path: Path):
    with pytest.raises(LangnavError, match="--resume: no checkpoint"):
        Trainer(R2RFollowerTask(r2r_config()), tmp_path / "empty", resume=True).fit()


# ----- (d) another vocabulary ---------------------------------------------------------------------
def test_checkpoint_with_another_vocabulary(trained):
    run, task, _ = trained
    ckpt = read_checkpoint(run / "checkpoints" / "best.pt")
    task.check_checkpoint(ckpt["extra"], "best.pt")  # its own vocabulary passes
    extra = dict(ckpt["extra"], vocab_hash="0123456789abcdef")
    with pytest.raises(VocabularyMismatch, match="other.pt"):
        task.check_checkpoint(extra, "other.pt")
    with pytest.raises(VocabularyMismatch):
        task.check_checkpoint({k: v for k, v in ckpt["extra"].items() if k != "vocab_hash"}, "nohash.pt")
    with pytest.raises(LangnavError, match="features"):
        task.check_checkpoint(dict(ckpt["extra"], feature_dim=7), "feat.pt")


def test_load_follower_with_tampered_vocabulary(trained, tmp_path: Path):
    run, _, _ = trained
    ckpt = read_checkpoint(run / "checkpoints" / "best.pt")
    ckpt["extra"] = dict(ckpt["extra"], vocab=ckpt["extra"]["vocab"] + ["zebra"])
    bad = tmp_path / "bad.pt"
    save_checkpoint(bad, ckpt)
    with pytest.raises(VocabularyMismatch, match="bad.pt"):
        load_follower(bad)


def test_resume_with_another_vocabulary_fails(trained, tmp_path: Path):
    run, _, _ = trained
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    last = copy / "checkpoints" / "last.pt"
    ckpt = read_checkpoint(last)
    ckpt["extra"]["vocab_hash"] = "0123456789abcdef"
    save_checkpoint(last, ckpt)
    cfg = r2r_config(stages=(("teacher", 210, "teacher"),))
    with pytest.raises(VocabularyMismatch, match="last.pt"):
        Trainer(R2RFollowerTask(cfg), copy, resume=True).fit()


# ----- (e) stages ---------------------------------------------------------------------------------
def test_teacher_then_student_stages(tmp_path: Path):
    cfg = r2r_config(stages=(("teacher", 20, "teacher"), ("student", 20, "student")), **{"train.log_every": 10, "train.eval_every": 40})
    cfg.train.stages[1].lr_scale = 0.5
    Trainer(R2RFollowerTask(cfg), tmp_path, command=["x"]).fit()
    log = read_csv(tmp_path / "log.csv")
    assert [(int(r["iteration"]), r["stage"]) for r in log] == [(1, "teacher"), (10, "teacher"), (20, "teacher"), (30, "student"), (40, "student")]
    assert [float(r["lr"]) for r in log] == pytest.approx([1e-3, 1e-3, 1e-3, 5e-4, 5e-4])
    ev = read_csv(tmp_path / "eval.csv")
    assert [(int(r["iteration"]), r["stage"]) for r in ev] == [(20, "teacher"), (40, "student")]  # every stage's end is evaluated
    for name, it in (("stage_0_teacher.pt", 20), ("stage_1_student.pt", 40)):  # and kept
        assert read_checkpoint(tmp_path / "checkpoints" / name)["state"]["iteration"] == it


def test_unknown_feedback_fails(tmp_path: Path):
    cfg = r2r_config(stages=(("odd", 5, "sideways"),))
    with pytest.raises(LangnavError, match=r"'train\.stages\[0\]\.feedback' must be one of 'teacher', 'student', 'mix', 'il_rl', got 'sideways'"):
        Trainer(R2RFollowerTask(cfg), tmp_path, command=["x"]).fit()  # the task constructor validates its config


# ----- (f) ablations ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def base_task():
    task = R2RFollowerTask(r2r_config())
    task.setup(None)
    return task


def test_unk_instructions_ablation(base_task):
    cfg = r2r_config(**{"data.unk_instructions": True})
    task = R2RFollowerTask(cfg)
    task.setup(None)
    tok = task.tokenizer
    assert tok.tokens == base_task.tokenizer.tokens  # vocabulary still built from the real words
    for split, data in task.splits.items():
        base = base_task.splits[split]
        np.testing.assert_array_equal(data.lengths, base.lengths)
        for row, n in zip(data.tokens, data.lengths):
            assert (row[: n - 1] == tok.unk_id).all(), split
            assert row[n - 1] == tok.eos_id
            assert (row[n:] == tok.pad_id).all()
        assert (base.tokens > tok.eos_id).any()  # the real instructions do have words
    np.testing.assert_array_equal(task.features, base_task.features)


def test_zero_features_ablation(base_task):
    task = R2RFollowerTask(r2r_config(**{"data.zero_features": True}))
    task.setup(None)
    assert task.features.shape == base_task.features.shape
    assert not task.features.any()
    assert base_task.features.any()
    data = task.splits["val_seen"]
    obs = task.env.reset(data.starts[:4], data.headings[:4])
    assert not obs["panorama"].any()
    np.testing.assert_array_equal(data.tokens, base_task.splits["val_seen"].tokens)  # language untouched
