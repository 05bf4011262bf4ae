"""The trainer's after-iteration work is callbacks: its own four, in order, then a caller's."""

from __future__ import annotations

from langnav.checkpoints import read_checkpoint
from langnav.config import apply_overrides, parse_set
from langnav.training import Trainer
from langnav.training.callbacks import DEFAULT_CALLBACKS, Callback, Evaluate, LastCheckpoint, LogRow, StageCheckpoint, Step
from tests.helpers.tiny import PRIOR


def _prior_task(iterations: int):
    from langnav.tasks.prior.config import PriorConfig
    from langnav.tasks.prior.task import PriorTask

    items = [*PRIOR, f"train.stages=[{{name: prior, iterations: {iterations}}}]", "train.eval_every=2", "train.checkpoint_every=100",
             "train.log_every=1", "train.threads=1"]
    return PriorTask(apply_overrides(PriorConfig(), parse_set(items), source="test"))


class StopAt(Callback):
    """Records what it sees and stops the run after iteration ``at``."""

    def __init__(self, at: int) -> None:
        self.at, self.seen = at, []

    def on_iteration(self, step: Step) -> None:
        self.seen.append(("iteration", step.iteration, step.stage.name, "loss" in step.row))
        if step.iteration == self.at:
            step.stop = True

    def on_agreed(self, step: Step) -> None:
        self.seen.append(("agreed", step.iteration, step.stop, step.interrupted))


def test_the_trainers_own_callbacks_run_first_in_order(tmp_path):
    trainer = Trainer(_prior_task(4), tmp_path / "run", callbacks=[StopAt(99)])
    assert DEFAULT_CALLBACKS == (LogRow, Evaluate, StageCheckpoint, LastCheckpoint)
    assert [type(cb) for cb in trainer.callbacks] == [*DEFAULT_CALLBACKS, StopAt]


def test_a_callers_callback_sees_every_iteration_and_can_stop_the_run(tmp_path):
    stop = StopAt(3)
    run = tmp_path / "run"
    Trainer(_prior_task(10), run, callbacks=[stop]).fit()
    assert stop.seen == [
        ("iteration", 1, "prior", True), ("agreed", 1, False, False),
        ("iteration", 2, "prior", True), ("agreed", 2, False, False),
        ("iteration", 3, "prior", True), ("agreed", 3, True, False),
    ]
    # the stop is agreed before last.pt is written, so the checkpoint holds iteration 3 and resumes from there
    assert read_checkpoint(run / "checkpoints" / "last.pt")["state"]["iteration"] == 3
    rows = (run / "log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2", "3"]
    assert (run / "eval.csv").read_text().count("\n") == 2  # the header and the evaluation at iteration 2
