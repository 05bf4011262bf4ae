"""The task platform: a task registered from outside the package trains and evaluates through the
CLI; loss terms are data; bad stage configs fail before anything is written."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from langnav.cli.main import main
from langnav.tasks.base import get_task, task_names
from tests.plugins import toy_task  # noqa: F401  (registers "toy")


def rows(path: Path) -> list[dict[str, str]]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_registry_lists_builtin_and_plugged_in_tasks():
    names = task_names()
    assert {"r2r", "speaker", "pointnav", "toy"} <= set(names)
    assert get_task("toy") is toy_task.ToyTask


def test_train_help_lists_every_task_with_its_description(capsys):
    with pytest.raises(SystemExit) as info:
        main(["train", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in task_names():
        assert name in out
        assert get_task(name).description[:30] in " ".join(out.split())


def test_unknown_task_lists_the_registered_ones(capsys):
    with pytest.raises(SystemExit) as info:
        main(["train", "nosuch", "--out", "x"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "nosuch" in err and "toy" in err and "r2r" in err
    from langnav.errors import LangnavError

    with pytest.raises(LangnavError, match="registered: .*toy"):
        get_task("nosuch")


def test_toy_task_trains_and_evaluates_through_the_cli(tmp_path: Path, capsys):
    run = tmp_path / "run"
    assert main(["train", "toy", "--out", str(run), "--set", "train.log_every=10"]) == 0
    final = json.loads((run / "metrics" / "val.json").read_text())
    assert final["mse"] < 0.01  # learned y = 2x + 1
    log = rows(run / "log.csv")
    assert {"mse_loss", "l1_loss", "loss", "batch"} <= set(log[0])
    assert float(log[-1]["mse_loss"]) < float(log[0]["mse_loss"])
    # with every weight 1, the logged loss is the sum of the terms
    assert float(log[-1]["loss"]) == pytest.approx(float(log[-1]["mse_loss"]) + float(log[-1]["l1_loss"]), rel=1e-5)
    assert (run / "curves.png").is_file()
    capsys.readouterr()
    metrics = tmp_path / "m.json"
    assert main(["eval", "toy", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--metrics", str(metrics)]) == 0
    assert json.loads(metrics.read_text())["val"]["mse"] == pytest.approx(final["mse"], rel=1e-6)


def test_loss_weights_weight_the_named_terms(tmp_path: Path):
    run = tmp_path / "run"
    stages = "train.stages=[{name: fit, iterations: 20, loss_weights: {l1: 0.0, mse: 3.0}}]"
    assert main(["train", "toy", "--out", str(run), "--set", stages, "--set", "train.log_every=1"]) == 0
    for r in rows(run / "log.csv"):
        assert float(r["loss"]) == pytest.approx(3.0 * float(r["mse_loss"]), rel=1e-5)


def test_unknown_loss_term_fails_before_anything_is_written(tmp_path: Path, capsys):
    run = tmp_path / "run"
    stages = "train.stages=[{name: fit, iterations: 5, loss_weights: {mae: 1.0}}]"
    assert main(["train", "toy", "--out", str(run), "--set", stages]) == 2
    err = capsys.readouterr().err
    assert "unknown loss term 'mae'" in err and "mse, l1" in err
    assert not run.exists()


def test_feedback_a_task_does_not_read_is_an_error_naming_the_stage(tmp_path: Path, capsys):
    run = tmp_path / "run"
    assert main(["train", "toy", "--out", str(run), "--set", "train.stages=[{name: fit, iterations: 5, feedback: mix, teacher_prob: 0.3}]"]) == 2
    err = capsys.readouterr().err
    assert "--set: train.stages[0] (fit): feedback 'mix' is not read: task 'toy' reads no feedback" in err
    assert not run.exists()
    assert main(["train", "toy", "--out", str(run), "--set", "train.stages=[{name: fit, iterations: 5, feedback: teacher}]", "--set", "train.log_every=5"]) == 0  # the default, spelled out


def test_on_policy_stage_on_a_task_without_collect_names_the_task(tmp_path: Path, capsys):
    run = tmp_path / "run"
    assert main(["train", "toy", "--out", str(run), "--set", "train.stages=[{name: rl, loop: on_policy, iterations: 5}]"]) == 2
    err = capsys.readouterr().err
    assert "'toy' has no collect()" in err and "rl" in err
    assert not run.exists()
    assert main(["train", "toy", "--out", str(run), "--set", "train.stages=[{name: x, loop: offline}]"]) == 2
    err = capsys.readouterr().err
    assert "'train.stages[0].loop' must be one of 'supervised', 'on_policy', 'mixed', got 'offline'" in err


def test_speaker_landmark_weight_comes_from_loss_weights():
    from langnav.tasks.speaker.task import _upgrade_config

    old = {"model": {"landmark_weight": 0.5, "hidden": 8}, "train": {"stages": [{"name": "speaker", "loss_weights": {}}]}}
    new = _upgrade_config(old)
    assert new["model"] == {"hidden": 8, "landmark_head": True}
    assert new["train"]["stages"][0]["loss_weights"] == {"landmark": 0.5}
    off = _upgrade_config({"model": {"landmark_weight": 0.0}, "train": {"stages": [{"name": "s"}]}})
    assert off["model"]["landmark_head"] is False and off["train"]["stages"][0]["loss_weights"] == {}


# ----- the on-policy and mixed loops (a bandit registered from tests/plugins) -------------------------
from tests.plugins import toy_bandit  # noqa: E402,F401  (registers "bandit")

BANDIT_STAGE = "{{name: {name}, loop: {loop}, iterations: {iterations}, env_steps: {env_steps}{ppo}}}"
BANDIT_PPO = ", ppo: {{algo: {algo}, num_envs: 16, rollout_steps: 8}}"
"""The PPO settings of an on-policy or mixed stage (a supervised one reads none: an error)."""


def bandit(tmp_path: Path, *stages: dict, extra: tuple[str, ...] = ()) -> Path:
    run = tmp_path / "run"
    stages = tuple({"name": "rl", "loop": "on_policy", "iterations": 40, "env_steps": 0, "algo": "ppo", **s} for s in stages)
    spec = ", ".join(BANDIT_STAGE.format(**s, ppo="" if s["loop"] == "supervised" else BANDIT_PPO.format(**s)) for s in stages)
    assert main(["train", "bandit", "--out", str(run), "--set", f"train.stages=[{spec}]", "--set", "train.log_every=1", *extra]) == 0
    return run


@pytest.mark.parametrize("algo", ["ppo", "a2c"])
def test_on_policy_loop_learns_the_best_arm(tmp_path: Path, algo: str):
    run = bandit(tmp_path, {"algo": algo})
    assert json.loads((run / "metrics" / "val.json").read_text())["best_arm"] > 0.9
    log = rows(run / "log.csv")
    assert {"policy_loss", "value_loss", "entropy_loss", "approx_kl", "clip_fraction", "env_steps", "train/reward"} <= set(log[0])
    assert [int(r["env_steps"]) for r in log[:3]] == [128, 256, 384]  # 16 envs x 8 steps per collect
    assert float(log[-1]["train/reward"]) > float(log[0]["train/reward"])


def test_on_policy_stage_sized_in_env_steps(tmp_path: Path):
    run = bandit(tmp_path, {"iterations": 0, "env_steps": 1000})
    log = rows(run / "log.csv")
    assert int(log[-1]["iteration"]) == 8 and int(log[-1]["env_steps"]) == 1024  # ceil(1000 / 128) collects


def test_mixed_stage_sums_imitation_and_on_policy_terms(tmp_path: Path):
    run = bandit(tmp_path, {"name": "mix", "loop": "mixed", "iterations": 5, "algo": "a2c"})
    for r in rows(run / "log.csv"):
        total = sum(float(r[k]) for k in ("policy_loss", "value_loss", "entropy_loss", "imitation_loss"))
        assert float(r["loss"]) == pytest.approx(total, rel=1e-4, abs=1e-6)
    # an on-policy stage has no imitation term: weighting it is an error listing the valid terms
    with pytest.raises(AssertionError):
        bandit(tmp_path / "x", {"name": "rl"}, extra=("--set", "train.stages=[{name: rl, loop: on_policy, loss_weights: {imitation: 1}}]"))


def test_supervised_then_on_policy_curriculum(tmp_path: Path):
    run = bandit(tmp_path, {"name": "warm", "loop": "supervised", "iterations": 3}, {"name": "rl", "iterations": 4})
    log = rows(run / "log.csv")
    assert [r["stage"] for r in log] == ["warm"] * 3 + ["rl"] * 4
    assert not log[0]["env_steps"] and int(log[-1]["env_steps"]) == 4 * 128
