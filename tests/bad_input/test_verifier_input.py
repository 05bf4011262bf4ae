"""The ObjectNav success verifier on bad input: an agent checkpoint of another task, a missing file, no
agent at all, a verifier checkpoint of other categories or another task, gate flags without a verifier
or with a baseline agent, and unknown head / input / gate-action names each give one clear error
naming the culprit (the valid names listed) and leave no run folder behind; the gate with a failure
report gives a correct result."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import HouseConfig
from tests.helpers.tiny import OBJECTNAV, sets

from .conftest import assert_clear_error, assert_nothing_written, run_cli

FAULT = "objectnav verifier"
STAGE = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 64, ppo: {num_envs: 4, rollout_steps: 16}}]"
VERIFIER = ["data.unseen_episodes=40", "train.stages=[{name: verifier, iterations: 100}]"]


@pytest.fixture(scope="module")
def agents(tmp_path_factory) -> dict[str, Path]:
    """Two tiny object-search agents: every category, and eight of them."""
    from langnav.cli.main import main

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("verifier-agents")
    out = {}
    for name, extra in (("all", []), ("eight", ["data.categories=[oven, vase, shelf, tv, fireplace, mirror, clock, bench]"])):
        assert main(["train", "objectnav", "--out", str(root / name), *sets(*OBJECTNAV, *extra), "--set", STAGE, "--set", "train.eval_every=1000"]) == 0
        out[name] = root / name / "checkpoints" / "best.pt"
    return out


@pytest.fixture(scope="module")
def verifier(agents: dict[str, Path], tmp_path_factory) -> Path:
    from langnav.cli.main import main

    run = tmp_path_factory.mktemp("verifier-run") / "run"
    assert main(["train", "verifier", "--agent", str(agents["all"]), "--out", str(run), *sets(*VERIFIER)]) == 0
    return run / "checkpoints" / "best.pt"


def train(args: list, tmp_path: Path, capsys) -> tuple[int, str, Path]:
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "verifier", "--out", run, *args], capsys)
    return code, err, run


# ----- langnav train verifier ---------------------------------------------------------------------------
@pytest.mark.fault(FAULT, expect="error")
def test_agent_checkpoint_of_another_task(verifier: Path, tmp_path: Path, capsys) -> None:
    code, err, run = train(["--agent", verifier, *sets(*VERIFIER)], tmp_path, capsys)
    assert_clear_error(code, err, str(verifier), "not an object-search agent ('objectnav') checkpoint", "task verifier")
    assert not run.exists()


@pytest.mark.fault(FAULT, expect="error")
def test_missing_agent_file(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nowhere" / "best.pt"
    code, err, run = train(["--agent", missing], tmp_path, capsys)
    assert_clear_error(code, err, str(missing), "checkpoint not found")
    assert not run.exists()


@pytest.mark.fault(FAULT, expect="error")
def test_no_agent_says_which_flag(tmp_path: Path, capsys) -> None:
    code, err, run = train([], tmp_path, capsys)
    assert_clear_error(code, err, "--agent AGENT_CKPT", "data.agent")
    assert not run.exists()


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(
    "flag, value, choices",
    [("--head", "linear", ("dot", "concat", "sge", "sge_single", "sge_depth")), ("--input", "softmax", ("argmax", "sampled", "weighted")), ("--view", "best", ("detected", "faced"))],
    ids=["unknown head", "unknown input", "unknown view"],
)
def test_unknown_names_list_the_valid_ones(agents, tmp_path: Path, capsys, flag: str, value: str, choices) -> None:
    code, err, run = train(["--agent", agents["all"], flag, value], tmp_path, capsys)
    assert code == 2
    line = assert_clear_error(code, err, flag, repr(value), *(repr(c) for c in choices))
    assert "invalid choice" in line and not run.exists()


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(
    "setting, culprits",
    [
        ("model.head=linear", ("'model.head'", "'dot', 'concat', 'sge', 'sge_single', 'sge_depth'", "'linear'")),
        ("data.input=softmax", ("'data.input'", "'argmax', 'sampled', 'weighted'", "'softmax'")),
        ("semantics.true_confidence=[0.9, 0.2]", ("semantics.true_confidence", "low <= high")),
        ("data.val_fraction=1", ("data.val_fraction",)),
    ],
    ids=["head in --set", "input in --set", "confidence range reversed", "nothing left to train on"],
)
def test_bad_settings_name_the_key(agents, tmp_path: Path, capsys, setting: str, culprits) -> None:
    code, err, run = train(["--agent", agents["all"], "--set", setting], tmp_path, capsys)
    assert_clear_error(code, err, *culprits)
    assert not run.exists()
    assert_nothing_written(tmp_path, set())


# ----- langnav eval objectnav --verifier -----------------------------------------------------------------
def evaluate(args: list, capsys) -> tuple[int, str]:
    code, _, err = run_cli(["eval", "objectnav", *args], capsys)
    return code, err


@pytest.mark.fault(FAULT, expect="error")
def test_verifier_of_other_categories(agents, verifier: Path, capsys) -> None:
    code, err = evaluate(["--checkpoint", agents["eight"], "--verifier", verifier], capsys)
    assert_clear_error(code, err, str(verifier), f"other goal categories ({len(load_priors(HouseConfig().priors).categories)}", "the agent's (8", "langnav train verifier --agent")


@pytest.mark.fault(FAULT, expect="error")
def test_verifier_checkpoint_of_another_task(agents, capsys) -> None:
    code, err = evaluate(["--checkpoint", agents["all"], "--verifier", agents["all"]], capsys)
    assert_clear_error(code, err, str(agents["all"]), "not a success-verifier ('verifier') checkpoint", "task objectnav")


@pytest.mark.fault(FAULT, expect="error")
def test_missing_verifier_file(agents, tmp_path: Path, capsys) -> None:
    code, err = evaluate(["--checkpoint", agents["all"], "--verifier", tmp_path / "ver.pt"], capsys)
    assert_clear_error(code, err, str(tmp_path / "ver.pt"), "checkpoint not found")


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(
    "args, culprits",
    [
        (["--gate-action", "explore"], ("--gate-action", "--verifier VER_CKPT")),
        (["--gate-patience", "2"], ("--gate-patience", "--verifier VER_CKPT")),
        (["--gate-threshold", "0.3"], ("--gate-threshold", "--verifier VER_CKPT")),
    ],
    ids=["gate action alone", "gate patience alone", "gate threshold alone"],
)
def test_gate_flags_without_a_verifier(agents, capsys, args, culprits) -> None:
    code, err = evaluate(["--checkpoint", agents["all"], *args], capsys)
    assert_clear_error(code, err, *culprits)


@pytest.mark.fault(FAULT, expect="error")
def test_gate_on_a_baseline_agent(verifier: Path, capsys) -> None:
    code, err = evaluate(["--agent", "random", "--verifier", verifier], capsys)
    assert_clear_error(code, err, "--verifier", "--checkpoint CKPT")


@pytest.mark.fault(FAULT, expect="error")
def test_unknown_gate_action_lists_them(agents, verifier: Path, capsys) -> None:
    code, err = evaluate(["--checkpoint", agents["all"], "--verifier", verifier, "--gate-action", "wander"], capsys)
    assert code == 2
    assert_clear_error(code, err, "--gate-action", "'wander'", "'next_best'", "'explore'")


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("flag, value", [("--gate-patience", "-1"), ("--gate-threshold", "1.5"), ("--gate-threshold", "0")], ids=["negative patience", "threshold above 1", "threshold 0"])
def test_gate_settings_out_of_range(agents, verifier: Path, capsys, flag: str, value: str) -> None:
    code, err = evaluate(["--checkpoint", agents["all"], "--verifier", verifier, flag, value], capsys)
    assert_clear_error(code, err, flag, value)


@pytest.mark.fault(FAULT, expect="result")
def test_gate_with_a_failure_report(agents, verifier: Path, tmp_path: Path, capsys) -> None:
    """The report describes the gated run; the metrics hold both runs."""
    report, metrics = tmp_path / "report", tmp_path / "m.json"
    code, err = evaluate(["--checkpoint", agents["all"], "--verifier", verifier, "--split", "val_unseen", "--failures", report, "--metrics", metrics], capsys)
    assert code == 0, err
    j = json.loads((report / "failures.json").read_text())
    m = json.loads(metrics.read_text())["val_unseen"]
    assert "gated by verifier" in j["source"] and j["splits"]["val_unseen"]["SR"] == pytest.approx(m["SR"])
    assert j["splits"]["val_unseen"]["modes"]["false_detection"]["count"] == m["false_detections"]
