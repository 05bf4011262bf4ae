"""CLI flag values, huge sizes and options that need another: each is argparse's one-line usage
error naming the flag (exit 2) or one ``langnav: error:`` line saying which flag needs which,
before any work; nothing is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import assert_clear_error, assert_nothing_written, run_cli

FLAGS = "CLI flag values"
HUGE = "huge sizes"
NEEDS = "options needing another"


def _synth(tmp: Path, *flags: str) -> list:
    return ["data", "synth", "--out", tmp / "out", *flags]


def _augment(tmp: Path, *flags: str) -> list:
    return ["data", "augment", "--speaker", tmp / "speaker.pt", "--out", tmp / "aug.json", *flags]


def _eval_r2r(tmp: Path, *flags: str) -> list:
    return ["eval", "r2r", "--metrics", tmp / "m.json", *flags]


def _eval_speaker(tmp: Path, *flags: str) -> list:
    return ["eval", "speaker", "--checkpoint", tmp / "speaker.pt", "--metrics", tmp / "m.json", *flags]


def _eval_objectnav(tmp: Path, *flags: str) -> list:
    return ["eval", "objectnav", "--metrics", tmp / "m.json", *flags]


def _repl(tmp: Path, *flags: str) -> list:
    return ["repl", "--checkpoint", tmp / "follower.pt", *flags]


def _hzg(tmp: Path, *flags: str) -> list:
    return ["data", "hzg", "--out", tmp / "hzg.json", *flags]


# (command builder, flags, flag named, what it says)
BAD_VALUES = [
    (_synth, ["--houses", "0"], "--houses", "in [3, 1000], got 0"),
    (_synth, ["--houses", "-4"], "--houses", "got -4"),
    (_synth, ["--houses", "2"], "--houses", "got 2"),
    (_synth, ["--houses", "many"], "--houses", "expects an integer"),
    (_synth, ["--train-routes", "0"], "--train-routes", "got 0"),
    (_synth, ["--val-routes", "-5"], "--val-routes", "got -5"),
    (_synth, ["--seed", "-1"], "--seed", "in [0, 4294967295], got -1"),
    (_synth, ["--seed", str(2**40)], "--seed", f"in [0, 4294967295], got {2**40}"),
    (_augment, ["--routes", "-5"], "--routes", "got -5"),
    (_augment, ["--routes", "0"], "--routes", "got 0"),
    (_augment, ["--instructions", "0"], "--instructions", "got 0"),
    (_augment, ["--min-hops", "0"], "--min-hops", "in [1, 100], got 0"),
    (_augment, ["--max-hops", "1000000"], "--max-hops", "in [1, 100], got 1000000"),
    (_augment, ["--temperature", "nan"], "--temperature", "got nan"),
    (_augment, ["--temperature", "0"], "--temperature", "> 0"),
    (_augment, ["--temperature", "inf"], "--temperature", "got inf"),
    (_augment, ["--decode", "beam", "--beam", "0"], "--beam", "got 0"),
    (_augment, ["--env-dropout", "1"], "--env-dropout", "in [0, 1)"),
    (_augment, ["--env-dropout", "nan"], "--env-dropout", "got nan"),
    (_augment, ["--grounding", "-1"], "--grounding", ">= 0"),
    (_augment, ["--seed", "-2"], "--seed", "in [0, 4294967295], got -2"),
    (_eval_r2r, ["--agent", "stop", "--success-radius", "0"], "--success-radius", "> 0"),
    (_eval_r2r, ["--agent", "stop", "--success-radius", "nan"], "--success-radius", "got nan"),
    (_eval_r2r, ["--agent", "stop", "--success-radius", "inf"], "--success-radius", "got inf"),
    (_eval_r2r, ["--agent", "stop", "--gen-scans", "0"], "--gen-scans", "got 0"),
    (_eval_r2r, ["--agent", "stop", "--gen-episodes", "-5"], "--gen-episodes", "got -5"),
    (_eval_r2r, ["--agent", "stop", "--seed", "-3"], "--seed", "in [0, 4294967295], got -3"),
    (_eval_r2r, ["--agent", "stop", "--seed", str(2**64)], "--seed", f"got {2**64}"),
    (_eval_r2r, ["--pragmatic", "2", "--progress-weight", "nan"], "--progress-weight", "got nan"),
    (_eval_objectnav, ["--agent", "random", "--seed", "-3"], "--seed", "in [0, 4294967295], got -3"),
    (_eval_objectnav, ["--agent", "random", "--seed", str(2**40)], "--seed", f"got {2**40}"),
    (_eval_objectnav, ["--verifier", "ver.pt", "--gate-patience", "-1"], "--gate-patience", "in [0, 10000], got -1"),
    (_eval_objectnav, ["--verifier", "ver.pt", "--gate-threshold", "nan"], "--gate-threshold", "got nan"),
    (_eval_objectnav, ["--verifier", "ver.pt", "--gate-threshold", "1.5"], "--gate-threshold", "in (0, 1), got 1.5"),
    (_eval_objectnav, ["--verifier", "ver.pt", "--gate-threshold", "0"], "--gate-threshold", "in (0, 1), got 0"),
    (_repl, ["--house-seed", "-1"], "--house-seed", "in [0, 4294967295], got -1"),
    (_repl, ["--house-seed", str(2**40)], "--house-seed", f"got {2**40}"),
    (_hzg, ["--seed", "-1"], "--seed", "in [0, 4294967295], got -1"),
    (_hzg, ["--steps", "1000000000"], "--steps", "in [1, 9999], got 1000000000"),
    (_hzg, ["--walks", "1000000000"], "--walks", "in [1, 100000], got 1000000000"),
    (_eval_r2r, ["--pragmatic", "0"], "--pragmatic", "got 0"),
    (_eval_r2r, ["--lambda", "1.5"], "--lambda", "in [0, 1]"),
    (_eval_r2r, ["--lambda", "nan"], "--lambda", "got nan"),
    (_eval_speaker, ["--beam", "-1"], "--beam", "got -1"),
    (_eval_speaker, ["--grounding", "nan"], "--grounding", "got nan"),
]


def _ids(cases) -> list[str]:
    return [f"{builder.__name__[1:]}:{' '.join(flags)}" for builder, flags, *_ in cases]


@pytest.mark.fault(FLAGS, expect="error")
@pytest.mark.parametrize("builder, flags, flag, says", BAD_VALUES, ids=_ids(BAD_VALUES))
def test_bad_flag_value_is_a_usage_error_naming_the_flag(builder, flags, flag, says, tmp_path, capsys):
    code, _, err = run_cli(builder(tmp_path, *flags), capsys)
    assert code == 2
    assert_clear_error(code, err, f"argument {flag}: ", says)
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(FLAGS, expect="error")
@pytest.mark.parametrize("sweep, says", [("0,nan", "got nan"), ("0,1.5", "got 1.5"), ("0,x", "comma-separated numbers")])
def test_bad_lambda_sweep_fails_before_loading_anything(sweep, says, tmp_path, capsys):
    flags = ["--checkpoint", tmp_path / "f.pt", "--split", "val_unseen", "--pragmatic", "2", "--speaker", tmp_path / "s.pt", "--lambda-sweep", sweep]
    code, _, err = run_cli(_eval_r2r(tmp_path, *flags), capsys)
    assert_clear_error(code, err, "--lambda-sweep", says)
    assert_nothing_written(tmp_path, set())


HUGE_CASES = [
    (_synth, ["--houses", "1000000000"], "--houses", "in [3, 1000], got 1000000000"),
    (_synth, ["--train-routes", "1000000000"], "--train-routes", "in [1, 200000]"),
    (_synth, ["--val-routes", "1000000000"], "--val-routes", "in [1, 200000]"),
    (_augment, ["--routes", "1000000000"], "--routes", "in [1, 200000]"),
    (_augment, ["--instructions", "1000000"], "--instructions", "in [1, 100]"),
    (_augment, ["--decode", "beam", "--beam", "1000000"], "--beam", "in [1, 100]"),
    (_eval_r2r, ["--agent", "stop", "--gen-scans", "1000000000"], "--gen-scans", "in [1, 1000]"),
    (_eval_r2r, ["--agent", "stop", "--gen-episodes", "1000000000"], "--gen-episodes", "in [1, 200000]"),
    (_eval_r2r, ["--pragmatic", "1000000"], "--pragmatic", "in [1, 100]"),
    (_eval_speaker, ["--beam", "1000000"], "--beam", "in [0, 100]"),
]


@pytest.mark.fault(HUGE, expect="error")
@pytest.mark.parametrize("builder, flags, flag, says", HUGE_CASES, ids=_ids(HUGE_CASES))
def test_huge_flag_is_refused_before_any_work(builder, flags, flag, says, tmp_path, capsys):
    code, _, err = run_cli(builder(tmp_path, *flags), capsys)
    assert_clear_error(code, err, f"argument {flag}: ", says)
    assert_nothing_written(tmp_path, set())


HUGE_SET = [
    ("r2r", "world.houses=1000000000", "world.houses", "in [3, 1000]"),
    ("r2r", "data.train_routes=1000000000", "data.train_routes", "in [1, 200000]"),
    ("r2r", "data.instructions_per_route=100000", "data.instructions_per_route", "in [1, 100]"),
    ("r2r", "model.hidden=1000000000", "model.hidden", "in [1, 8192]"),
    ("speaker", "text.max_length=1000000", "text.max_length", "in [2, 1000]"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {num_envs: 1000000000}}]", "train.stages[0].ppo.num_envs", "in [1, 4096]"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {rollout_steps: 1000000000}}]", "train.stages[0].ppo.rollout_steps", "in [1, 4096]"),
]


@pytest.mark.fault(HUGE, expect="error")
@pytest.mark.parametrize("task, item, key, says", HUGE_SET, ids=[i for _, i, _, _ in HUGE_SET])
def test_huge_config_size_is_refused_before_any_work(task, item, key, says, tmp_path, capsys):
    code, _, err = run_cli(["train", task, "--out", tmp_path / "run", "--set", item], capsys)
    assert_clear_error(code, err, repr(key), says)
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(HUGE, expect="result")
def test_house_generation_shows_progress(tmp_path, capsys):
    code, out, err = run_cli(_synth(tmp_path, "--houses", "3", "--train-routes", "2", "--val-routes", "1"), capsys)
    assert code == 0, err
    assert "houses: 100%" in err and "train routes: 100%" in err
    assert (tmp_path / "out" / "R2R_train.json").is_file()


NEED_CASES = [
    (_augment, ["--beam", "3"], "--beam needs --decode beam"),
    (_augment, ["--decode", "greedy", "--temperature", "0.7"], "--temperature needs --decode sample"),
    (_augment, ["--decode", "beam", "--temperature", "0.7"], "--temperature needs --decode sample"),
    (_augment, ["--min-hops", "5", "--max-hops", "4"], "--max-hops 4 must be at least --min-hops 5"),
    (_eval_r2r, ["--agent", "stop", "--split", "val_seen"], "--split needs --checkpoint"),
    (_eval_r2r, ["--agent", "stop", "--r2r-dir", "."], "--r2r-dir needs --checkpoint"),
    (_eval_r2r, ["--agent", "stop", "--features", "f.tsv"], "--features needs --checkpoint"),
    (_eval_r2r, ["--agent", "stop", "--vocab", "v.txt"], "--vocab needs --checkpoint"),
    (_eval_r2r, ["--checkpoint", "f.pt", "--split", "val", "--pragmatic", "3"], "--pragmatic needs --speaker"),
    (_eval_r2r, ["--agent", "stop", "--speaker", "s.pt"], "--speaker needs --pragmatic K"),
    (_eval_r2r, ["--agent", "stop", "--lambda", "0.5"], "--lambda needs --pragmatic K"),
    (_eval_r2r, ["--agent", "stop", "--lambda-sweep", "0,1"], "--lambda-sweep needs --pragmatic K"),
    (_eval_r2r, ["--agent", "stop", "--skip-invalid"], "--skip-invalid needs --data"),
    (_eval_r2r, ["--agent", "stop", "--no-cache"], "--no-cache needs --connectivity"),
    (_eval_r2r, ["--agent", "stop", "--checkpoint", "f.pt", "--split", "val"], "--agent is not used with --checkpoint"),
    (_eval_r2r, ["--agent", "stop", "--allow-partial"], "--allow-partial is not used with --agent"),
    (_eval_r2r, ["--agent", "stop", "--connectivity", ".", "--data", "d.json", "--gen-scans", "3"], "--gen-scans is not used with --connectivity"),
    (_eval_r2r, ["--checkpoint", "f.pt", "--split", "val", "--data", "d.json"], "--data is not used with --checkpoint"),
]


@pytest.mark.fault(NEEDS, expect="error")
@pytest.mark.parametrize("builder, flags, says", NEED_CASES, ids=_ids(NEED_CASES))
def test_option_without_the_one_it_needs_is_an_error(builder, flags, says, tmp_path, capsys):
    code, _, err = run_cli(builder(tmp_path, *flags), capsys)
    assert code == 2
    assert_clear_error(code, err, says)
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(NEEDS, expect="error")
def test_env_steps_on_a_supervised_stage_is_an_error(tmp_path, capsys):
    code, _, err = run_cli(["train", "r2r", "--out", tmp_path / "run", "--set", "train.stages=[{name: t, iterations: 5, env_steps: 100}]"], capsys)
    assert_clear_error(code, err, "'train.stages[0].env_steps'", "'supervised' stage")
    assert_nothing_written(tmp_path, set())
