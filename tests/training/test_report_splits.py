"""Report splits: evaluated once at the end of training with best.pt, never during it (not in
eval.csv), written like the evaluation splits and listed in the run's marker; a checkpoint chosen on
a report split is refused before anything is written."""

from __future__ import annotations

import csv
import json

from tests.helpers.cli import run_cli
from tests.helpers.tiny import PRIOR, sets

ITERATIONS = ["--set", "train.stages=[{name: prior, iterations: 40}]", "--set", "train.eval_every=20"]


def test_the_report_split_is_evaluated_once_at_the_end(tmp_path, capsys) -> None:
    run = tmp_path / "prior"
    code, out, err = run_cli(["train", "prior", "--out", run, *sets(*PRIOR), *ITERATIONS], capsys)
    assert code == 0, err
    with open(run / "eval.csv") as f:
        columns = next(csv.reader(f))
    assert any(c.startswith("val/") for c in columns) and not any(c.startswith("test/") for c in columns)
    test = json.loads((run / "metrics" / "test.json").read_text())
    episodes = json.loads((run / "metrics" / "test.episodes.json").read_text())["splits"]["test"]
    assert test["n"] == len(episodes["ids"]) and abs(sum(episodes["metrics"]["accuracy"]) / test["n"] - test["accuracy"]) < 1e-9
    marker = json.loads((run / ".langnav-run.json").read_text())
    listed = json.dumps(marker)
    assert "metrics/test.json" in listed and "metrics/test.episodes.json" in listed
    # the default `langnav eval` evaluates the report split too
    code, out, _ = run_cli(["eval", "prior", "--checkpoint", run / "checkpoints" / "best.pt"], capsys, fresh=True)
    assert code == 0 and "test:" in out and "val:" in out


def test_choosing_the_checkpoint_on_the_report_split_is_refused(tmp_path, capsys) -> None:
    run = tmp_path / "prior"
    code, _, err = run_cli(["train", "prior", "--out", run, *sets(*PRIOR), *ITERATIONS, "--set", "train.select_metric=test/accuracy"], capsys)
    assert code != 0
    assert "train.select_metric 'test/accuracy' chooses the checkpoint on 'test', the split task 'prior' reports" in err
    assert "Traceback" not in err and not (run / "checkpoints" / "best.pt").exists()


def test_a_checkpoint_evaluated_on_other_episodes_says_so(tmp_path, capsys, monkeypatch) -> None:
    """The checkpoint records what defines each evaluated split's episodes; set up again by code that
    builds other episodes, the evaluation warns that the two are not comparable."""
    from langnav.checkpoints import read_checkpoint
    from langnav.tasks.prior.task import PriorTask

    run = tmp_path / "prior"
    assert run_cli(["train", "prior", "--out", run, *sets(*PRIOR), *ITERATIONS], capsys)[0] == 0
    ckpt = read_checkpoint(run / "checkpoints" / "best.pt")
    recorded = ckpt["extra"]["split_definitions"]
    assert set(recorded) == {"train", "val", "test"}
    PriorTask.from_checkpoint(run / "checkpoints" / "best.pt")
    assert "differ from the ones its run was evaluated on" not in capsys.readouterr().err
    monkeypatch.setattr(PriorTask, "split_definition", lambda self, split: "other" if split == "test" else recorded[split])
    PriorTask.from_checkpoint(run / "checkpoints" / "best.pt")
    err = capsys.readouterr().err
    assert "the episodes of test differ from the ones its run was evaluated on (built by other code or settings)" in err
