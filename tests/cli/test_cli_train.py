"""``langnav train r2r`` and ``langnav eval r2r --checkpoint``: errors exit 2 with a message; a tiny run end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from langnav.cli.main import main
from langnav.text.vocab import SPECIALS, Tokenizer
from tests.helpers.paths import REPO
from tests.helpers.tiny import R2R, sets

LANGNAV = Path(sys.executable).with_name("langnav")
R2R_KEYS = {"n", "NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS"}


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """The installed ``langnav`` console script (a real process and exit code)."""
    return subprocess.run([str(LANGNAV), *args], capture_output=True, text=True, timeout=timeout, env=os.environ.copy())


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 60-iteration run trained through the CLI; returns (run folder, process)."""
    run = tmp_path_factory.mktemp("cli-run") / "run"
    proc = run_cli("train", "r2r", "--out", str(run), *sets(*R2R))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run, proc


# ----- train: errors --------------------------------------------------------------------------------
def test_misspelled_set_key_exits_2_naming_the_key(tmp_path: Path):
    proc = run_cli("train", "r2r", "--out", str(tmp_path / "run"), "--set", "train.batch_sise=4")
    assert proc.returncode == 2
    assert "train.batch_size" in proc.stderr
    assert "train.batch_sise" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()  # nothing written for a bad config


def test_bad_set_value_exits_2(tmp_path: Path, capsys):
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--set", "train.batch_size=many"]) == 2
    err = capsys.readouterr().err
    assert "'train.batch_size' expects an integer" in err
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--set", "nokeyvalue"]) == 2
    assert "key=value" in capsys.readouterr().err


def test_unknown_preset_exits_2_listing_presets(tmp_path: Path, capsys):
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--preset", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "unknown preset 'nosuch' for r2r" in err
    presets = sorted(p.stem for p in (REPO / "configs" / "r2r").glob("*.yaml"))
    assert f"known: {', '.join(presets) or 'none'}" in err


def test_missing_config_file_exits_2_naming_it(tmp_path: Path, capsys):
    missing = tmp_path / "nope.yaml"
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--config", str(missing)]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "cannot read config" in err


def test_bad_config_file_exits_2_naming_it(tmp_path: Path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("train:\n  batch_sise: 4\n")
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "train.batch_size" in err


def test_half_of_real_data_flags_exits_2(tmp_path: Path, capsys):
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--connectivity", str(tmp_path)]) == 2
    assert "--r2r-dir" in capsys.readouterr().err


def test_resume_without_checkpoint_exits_2(tmp_path: Path, capsys):
    assert main(["train", "r2r", "--out", str(tmp_path / "run"), "--resume", *sets(*R2R)]) == 2
    assert "--resume: no checkpoint" in capsys.readouterr().err


# ----- train: a tiny run ----------------------------------------------------------------------------
def test_tiny_cli_run_writes_the_run_folder(tiny_run):
    run, proc = tiny_run
    for name in ["config.yaml", "command.txt", "meta.json", "log.csv", "eval.csv", "vocab.txt", "checkpoints/best.pt", "checkpoints/last.pt"]:
        assert (run / name).is_file(), name
    for split in ("val_seen", "val_unseen"):
        assert set(json.loads((run / "metrics" / f"{split}.json").read_text())) == R2R_KEYS
        assert f"{split} (best checkpoint)" in proc.stdout
    command = (run / "command.txt").read_text()
    assert command.startswith("langnav train r2r --out ") and "world.houses=6" in command
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["world"]["houses"] == 6 and cfg["train"]["stages"][0]["iterations"] == 60


def test_progress_bar_is_quiet_when_not_a_terminal(tiny_run):
    # BUG (langnav/training/trainer.py, Trainer.fit): the bar is built with mininterval=60 s when stderr
    # is not a terminal (log files, CI), but bar.set_postfix(...) is called with its default
    # refresh=True every iteration, which redraws the bar each step: a 60-iteration run writes 60+
    # frames, a 3000-iteration run 3000+. Suggested fix: set_postfix(..., refresh=False).
    _, proc = tiny_run
    frames = proc.stderr.count("it/s")
    assert frames < 20, f"{frames} progress-bar frames in {len(proc.stderr)} characters of stderr"


# ----- eval --checkpoint ----------------------------------------------------------------------------
def test_eval_missing_checkpoint_exits_2(tmp_path: Path):
    missing = tmp_path / "missing.pt"
    proc = run_cli("eval", "r2r", "--checkpoint", str(missing), "--split", "val_unseen")
    assert proc.returncode == 2
    assert str(missing) in proc.stderr and "not found" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_eval_checkpoint_without_split_exits_2(tiny_run, capsys):
    run, _ = tiny_run
    assert main(["eval", "r2r", "--checkpoint", str(run / "checkpoints" / "best.pt")]) == 2
    assert "--split" in capsys.readouterr().err


def test_eval_unknown_split_exits_2(tiny_run, capsys):
    run, _ = tiny_run
    assert main(["eval", "r2r", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "no split 'nosuch'" in err and "val_unseen" in err


def test_eval_corrupt_checkpoint_exits_2(tmp_path: Path, capsys):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00garbage")
    assert main(["eval", "r2r", "--checkpoint", str(junk), "--split", "val_unseen"]) == 2
    assert "not a langnav checkpoint" in capsys.readouterr().err


def test_eval_checkpoint_writes_metrics_and_results(tiny_run, tmp_path: Path):
    run, _ = tiny_run
    metrics, results = tmp_path / "out" / "m.json", tmp_path / "r.json"
    proc = run_cli("eval", "r2r", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_unseen",
                   "--metrics", str(metrics), "--results", str(results))
    assert proc.returncode == 0, proc.stderr[-3000:]
    m = json.loads(metrics.read_text())
    assert set(m) == R2R_KEYS
    assert m["n"] == 120
    # the same checkpoint on the same split: exactly what training reported
    assert m == pytest.approx(json.loads((run / "metrics" / "val_unseen.json").read_text()))
    assert json.loads(results.read_text()) == json.loads((run / "metrics" / "val_unseen_results.json").read_text())
    assert "R2R evaluation" in proc.stdout and "procedural perception" in proc.stdout


def test_eval_with_the_run_vocabulary_passes(tiny_run, tmp_path: Path, capsys):
    run, _ = tiny_run
    assert main(["eval", "r2r", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_seen",
                 "--vocab", str(run / "vocab.txt"), "--metrics", str(tmp_path / "m.json")]) == 0
    assert set(json.loads((tmp_path / "m.json").read_text())) == R2R_KEYS


def test_eval_with_another_vocabulary_exits_2(tiny_run, tmp_path: Path):
    run, _ = tiny_run
    other = tmp_path / "other.txt"
    Tokenizer(list(SPECIALS) + ["walk", "stop", "left"]).save(other)
    proc = run_cli("eval", "r2r", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_unseen",
                   "--vocab", str(other), "--metrics", str(tmp_path / "m.json"))
    assert proc.returncode == 2
    assert "vocabulary" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "m.json").exists()


def test_eval_with_malformed_vocabulary_exits_2(tiny_run, tmp_path: Path, capsys):
    run, _ = tiny_run
    bad = tmp_path / "bad.txt"
    bad.write_text("walk\nstop\n")
    assert main(["eval", "r2r", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_unseen", "--vocab", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err
