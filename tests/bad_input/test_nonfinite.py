"""A loss or gradient that becomes NaN or infinite stops training with one line naming the iteration
and the loss terms, before the optimiser step, so no checkpoint ever holds non-finite weights; with
``train.nonfinite=skip`` the step is skipped, counted in the log, and training goes on."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from langnav.checkpoints import read_checkpoint
from tests.bad_input.conftest import assert_clear_error, run_cli
from tests.plugins import toy_task  # noqa: F401  (registers "toy")

TOY = ["train", "toy", "--set", "train.stages=[{name: fit, iterations: 30}]", "--set", "train.eval_every=10",
       "--set", "train.checkpoint_every=10", "--set", "train.log_every=1", "--set", "train.threads=1"]


def finite_weights(path: Path) -> bool:
    return all(bool(torch.isfinite(v).all()) for v in read_checkpoint(path)["model"].values())


def log_rows(run: Path) -> list[dict[str, str]]:
    with open(run / "log.csv") as f:
        return list(csv.DictReader(f))


@pytest.mark.fault("non-finite loss", expect="error")
def test_nan_loss_stops_naming_the_iteration_and_terms(tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli([*TOY, "--set", "nan_at=15", "--out", run], capsys)
    line = assert_clear_error(code, err, "iteration 15", "stage fit", "loss", "mse_loss=nan", "train.nonfinite=skip")
    assert "not finite" in line
    last = read_checkpoint(run / "checkpoints" / "last.pt")
    assert last["state"]["iteration"] == 10  # the last good checkpoint is kept, nothing written after
    assert finite_weights(run / "checkpoints" / "last.pt") and finite_weights(run / "checkpoints" / "best.pt")
    assert not (run / "metrics" / "val.json").exists()  # no final metrics from a broken run
    assert max(int(r["iteration"]) for r in log_rows(run)) == 14


@pytest.mark.fault("non-finite loss", expect="error")
def test_diverging_learning_rate_stops_before_non_finite_weights_are_saved(tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli([*TOY, "--set", "train.optim.lr=1e30", "--out", run], capsys)
    assert_clear_error(code, err, "iteration", "not finite")
    for ckpt in (run / "checkpoints").glob("*.pt"):
        assert finite_weights(ckpt), ckpt.name


@pytest.mark.fault("non-finite loss", expect="result")
def test_skip_setting_skips_the_step_and_logs_it(tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli([*TOY, "--set", "nan_at=15", "--set", "train.nonfinite=skip", "--out", run], capsys)
    assert code == 0, err
    assert "iteration 15 (stage fit): non-finite loss" in err and "optimiser step skipped" in err
    rows = log_rows(run)
    assert [int(r["nonfinite_skipped"]) for r in rows if int(r["iteration"]) in (14, 15, 30)] == [0, 1, 1]
    assert finite_weights(run / "checkpoints" / "best.pt") and finite_weights(run / "checkpoints" / "last.pt")
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["nonfinite_skipped"] == 1


@pytest.mark.fault("non-finite loss", expect="result")
def test_default_runs_log_no_new_column(tmp_path, capsys):
    """A run that meets no NaN writes the same log as before the check existed (no new column)."""
    run = tmp_path / "run"
    code, _, err = run_cli([*TOY, "--out", run], capsys)
    assert code == 0, err
    assert "nonfinite_skipped" not in log_rows(run)[0]


@pytest.mark.fault("non-finite loss", expect="error")
def test_on_policy_nan_policy_term_stops(tmp_path, capsys, monkeypatch):
    """A PPO update whose policy term is NaN (point-goal navigation) stops naming the term."""
    from langnav.training import onpolicy

    real = onpolicy.ppo_terms
    calls = {"n": 0}

    def nan_at_third(*args, **kwargs):
        terms, diag = real(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 3:
            terms = {**terms, "policy": terms["policy"] * math.nan}
        return terms, diag

    monkeypatch.setattr(onpolicy, "ppo_terms", nan_at_third)
    run = tmp_path / "run"
    args = ["train", "pointnav", "--set", "world.houses=4", "--set", "data.val_routes=8", "--set", "train.threads=1",
            "--set", "train.stages=[{name: ppo, loop: on_policy, iterations: 4, ppo: {num_envs: 4, rollout_steps: 8, epochs: 1, minibatches: 2}}]",
            "--set", "train.eval_every=4", "--set", "train.checkpoint_every=1", "--out", run]
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, "iteration 2 (stage ppo)", "policy_loss=nan")
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["iteration"] == 1
    assert finite_weights(run / "checkpoints" / "last.pt")
