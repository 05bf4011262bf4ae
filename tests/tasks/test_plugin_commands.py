"""A task plugged in from this file alone: besides ``train`` / ``eval`` (the task registry) it declares
a ``langnav data`` command, a top-level command and a REPL session with a flag of its own
(:mod:`langnav.tasks.commands`), and ``langnav`` runs them all with no change to ``langnav/cli/``;
and the CLI's sources name no task."""

from __future__ import annotations

import argparse
import io
import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
import pytest
import torch
from torch import nn

from langnav.checkpoints import save_checkpoint
from langnav.cli.main import main
from langnav.config import Range, flag_type
from langnav.errors import LangnavError
from langnav.tasks import base
from langnav.tasks.base import Task, register_task
from langnav.tasks.commands import Command, register_command, register_session, sessions, unregister
from langnav.tasks.repl import Flag, Session, echo
from langnav.tasks.stages import OptimConfig, StageConfig, TrainConfig
from tests.helpers.paths import REPO


# ----- the plug-in ---------------------------------------------------------------------------------
@dataclass
class LineConfig:
    """Everything ``langnav train line`` reads."""

    train: TrainConfig = field(default_factory=lambda: TrainConfig(batch_size=32, stages=[StageConfig(name="fit", iterations=150)], eval_every=150, checkpoint_every=150, select_metric="val/neg_mse", optim=OptimConfig(lr=0.05)))
    slope: float = 2.0
    intercept: float = 1.0


class LineTask(Task):
    """Fit y = slope · x + intercept."""

    name = "line"
    description = "fit a line (a plug-in of tests/tasks/test_plugin_commands.py)"
    eval_help = "the squared error of a fitted line and its weights"
    config_class = LineConfig

    def setup(self, run_dir: Path | None) -> None:
        self.x = np.linspace(-1, 1, 64, dtype=np.float32)[:, None]

    def build_model(self) -> nn.Module:
        return nn.Linear(1, 1)

    def line(self, x: torch.Tensor) -> torch.Tensor:
        return self.config.slope * x + self.config.intercept

    def loss_names(self, stage: StageConfig) -> list[str]:
        return ["mse"]

    def losses(self, model, stage, rng):
        x = torch.from_numpy(rng.uniform(-1, 1, (self.train_config.batch_size, 1)).astype(np.float32))
        return {"mse": ((model(x) - self.line(x)) ** 2).mean()}, {"batch": float(len(x))}

    def eval_splits(self) -> list[str]:
        return ["val"]

    def evaluate(self, model, split, results_path=None):
        x = torch.from_numpy(self.x)
        mse = float(((model(x) - self.line(x)) ** 2).mean())
        return {"mse": mse, "neg_mse": -mse, "slope": float(model.weight[0, 0]), "intercept": float(model.bias[0])}


def add_points_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=flag_type(Annotated[int, Range(ge=1, le=1000)]), default=5, help="points to write")
    p.add_argument("--out", type=Path, required=True, help="CSV to write")


def run_points(args: argparse.Namespace) -> int:
    cfg = LineConfig()
    x = np.linspace(0, 1, args.n)
    args.out.write_text("x,y\n" + "".join(f"{a:g},{cfg.slope * a + cfg.intercept:g}\n" for a in x))
    print(f"wrote {args.n} points of the line to {args.out}")
    return 0


def add_say_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("x", type=float, help="where on the line")


def run_say(args: argparse.Namespace) -> int:
    cfg = LineConfig()
    print(f"y({args.x:g}) = {cfg.slope * args.x + cfg.intercept:g}")
    return 0


POINTS = Command("line-points", "write points of the default line as CSV", add_points_arguments, run_points, group="data")
SAY = Command("line-at", "the default line's y at x", add_say_arguments, run_say)
DIGITS = Flag("--digits", "decimals the line REPL prints", type=flag_type(Annotated[int, Range(ge=0, le=10)]), default=3)


class LineSession(Session):
    """Type x, read the fitted y."""

    task_name = "line"
    what = "a fitted line"
    example = '"0.5"'
    flags = (DIGITS,)
    help_text = "commands (line):\n  <x>        the fitted y at x\n  :weights   the fitted slope and intercept\n  :help, :quit"
    navigates = False
    no_pose = "a line has no pose"

    def load(self, args: argparse.Namespace) -> None:
        self.task, self.model = LineTask.from_checkpoint(args.checkpoint)
        self.digits = getattr(args, "digits", DIGITS.default)

    def begin(self, args: argparse.Namespace) -> None:
        pass

    def status(self) -> str:
        return "a line fitted in [-1, 1]; type x"

    def plain_commands(self) -> dict[str, Callable[[], str]]:
        return {**super().plain_commands(), ":weights": self.weights}

    def weights(self) -> str:
        w, b = float(self.model.weight.detach()[0, 0]), float(self.model.bias.detach()[0])
        return f"slope {w:.{self.digits}f}, intercept {b:.{self.digits}f}"

    def follow(self, text: str) -> str:
        try:
            x = float(text)
        except ValueError:
            raise LangnavError(f"{echo(text)} is not a number") from None
        with torch.no_grad():
            y = float(self.model(torch.tensor([[x]])))
        return f"y({x:g}) = {y:.{self.digits}f}"


@pytest.fixture(scope="module")
def plugin():
    """The plug-in registered for this module's tests, withdrawn after them."""
    register_task(LineTask)
    register_command(POINTS)
    register_command(SAY)
    register_session(LineSession)
    yield
    for declaration in (POINTS, SAY, LineSession):
        unregister(declaration)
    base._TASKS.pop(LineTask.name, None)  # the task registry has no withdrawal: the test's own task goes


@pytest.fixture(scope="module")
def checkpoint(plugin, tmp_path_factory) -> Path:
    """best.pt of ``langnav train line``."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("line") / "run"
    assert main(["train", "line", "--out", str(run)]) == 0
    return run / "checkpoints" / "best.pt"


def cli(argv: list[str], capsys, stdin: str | None = None, monkeypatch=None) -> tuple[int, str, str]:
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ----- every command of the plug-in through the CLI ------------------------------------------------
def test_eval_command(checkpoint: Path, tmp_path: Path, capsys):
    metrics = tmp_path / "m.json"
    code, out, err = cli(["eval", "line", "--checkpoint", str(checkpoint), "--metrics", str(metrics)], capsys)
    assert code == 0, err
    m = json.loads(metrics.read_text())["val"]
    assert m["mse"] < 0.01 and abs(m["slope"] - 2) < 0.1 and abs(m["intercept"] - 1) < 0.1
    assert out.startswith("val: {")


def test_data_command(plugin, tmp_path: Path, capsys):
    out_file = tmp_path / "points.csv"
    code, out, err = cli(["data", "line-points", "--n", "3", "--out", str(out_file)], capsys)
    assert code == 0, err
    assert out == f"wrote 3 points of the line to {out_file}\n"
    assert out_file.read_text() == "x,y\n0,1\n0.5,2\n1,3\n"
    with pytest.raises(SystemExit) as info:  # its flags are checked as the built-in ones are
        main(["data", "line-points", "--n", "0", "--out", str(out_file)])
    assert info.value.code == 2
    assert "--n" in capsys.readouterr().err


def test_top_level_command(plugin, capsys):
    assert cli(["line-at", "0.25"], capsys) == (0, "y(0.25) = 1.5\n", "")


def test_help_lists_what_the_plugin_declares(plugin, capsys):
    for argv, needles in (
        ([], ["line-at", "the default line's y at x"]),
        (["data"], ["line-points", "write points of the default line as CSV"]),
        (["eval"], ["line", "the squared error of a fitted line and its weights"]),
        (["repl"], ["--task {find,line,objectnav,r2r,refexp,roomnav}", "line: a fitted line (type \"0.5\")", "--digits", "decimals the line REPL prints (--task line)"]),
    ):
        with pytest.raises(SystemExit) as info:
            main([*argv, "--help"])
        assert info.value.code == 0
        text = " ".join(capsys.readouterr().out.split())
        for needle in needles:
            assert " ".join(needle.split()) in text, (argv, needle)


def test_repl_session(checkpoint: Path, capsys, monkeypatch):
    lines = "0.5\n:weights\nhalf\n:go 1\n:where\n:quit\nnever read\n"
    code, out, err = cli(["repl", "--checkpoint", str(checkpoint), "--digits", "2"], capsys, stdin=lines, monkeypatch=monkeypatch)
    assert code == 0, err
    chunks = out.split("> ")
    assert chunks[0] == "langnav repl — type an instruction, or :help\na line fitted in [-1, 1]; type x\n"
    y = re.fullmatch(r"y\(0\.5\) = (\d\.\d\d)\n", chunks[1])
    assert y and abs(float(y.group(1)) - 2.0) < 0.1, chunks[1]
    assert re.fullmatch(r"slope \d\.\d\d, intercept \d\.\d\d\n", chunks[2]), chunks[2]
    assert chunks[3] == "error: 'half' is not a number\n"
    assert chunks[4] == ":go is not available here: a line has no pose (see :help)\n"
    assert chunks[5] == "a line fitted in [-1, 1]; type x\n"
    assert len(chunks) == 7 and chunks[6] == ""  # :quit left; "never read" was not
    assert sys.stdin.read() == "never read\n"
    # the session is picked by the checkpoint's task, or named by --task
    code, _, err = cli(["repl", "--task", "line", "--checkpoint", str(checkpoint)], capsys, stdin=":quit\n", monkeypatch=monkeypatch)
    assert code == 0, err


def test_repl_flags_and_tasks_are_checked_against_the_declarations(checkpoint: Path, tmp_path: Path, capsys, monkeypatch):
    code, _, err = cli(["repl", "--checkpoint", str(checkpoint), "--house-seed", "3"], capsys, stdin="", monkeypatch=monkeypatch)
    assert code == 2
    assert err.startswith("langnav: error: --house-seed is read with ") and err.endswith("; this is a fitted line checkpoint (--task line), which does not read it\n")
    follower = tmp_path / "follower.pt"
    save_checkpoint(follower, {"task": "r2r", "model": {}, "config": {}, "extra": {}})
    code, _, err = cli(["repl", "--checkpoint", str(follower), "--digits", "1"], capsys, stdin="", monkeypatch=monkeypatch)
    assert code == 2
    assert err == f"langnav: error: --digits is read with a fitted line checkpoint (--task line); this is {sessions()['r2r'].what} checkpoint (--task r2r), which does not read it\n"
    code, _, err = cli(["repl", "--task", "line", "--checkpoint", str(follower)], capsys, stdin="", monkeypatch=monkeypatch)
    assert (code, err) == (2, f"langnav: error: {follower}: not a fitted line checkpoint: it holds a 'r2r' model; run it with --task r2r\n")
    code, _, err = cli(["repl", "--task", "r2r", "--checkpoint", str(checkpoint)], capsys, stdin="", monkeypatch=monkeypatch)
    assert code == 2 and err.endswith("it holds a 'line' model; run it with --task line\n")


def test_withdrawn_declarations_are_gone(plugin, capsys):
    unregister(SAY)
    try:
        with pytest.raises(SystemExit):
            main(["line-at", "1"])
        assert "invalid choice: 'line-at'" in capsys.readouterr().err
    finally:
        register_command(SAY)


def test_declarations_are_checked():
    with pytest.raises(TypeError, match="group 'stats'"):
        register_command(Command("x", "y", add_points_arguments, run_points, group="stats"))
    with pytest.raises(TypeError, match="needs a name and a one-line help"):
        register_command(Command("x", "", add_points_arguments, run_points))

    class Nameless(LineSession):
        task_name = ""

    with pytest.raises(TypeError, match="needs a 'task_name'"):
        register_session(Nameless)
    with pytest.raises(TypeError, match="Session subclass"):
        register_session(LineTask)


# ----- the CLI names no task -----------------------------------------------------------------------
def test_the_cli_sources_name_no_task():
    from langnav.tasks.base import task_names

    words = {*(set(task_names()) - {LineTask.name}), "r2r", "speaker", "roomnav", "refexp", "objectnav", "pointnav", "prior", "verifier", "hzg", "follower"}
    found = []
    for path in sorted((REPO / "langnav" / "cli").rglob("*.py")):
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            hits = [w for w in words if w in line.lower()]
            if hits:
                found.append(f"{path.relative_to(REPO)}:{number}: {', '.join(sorted(hits))}")
    assert not found, "task names in langnav/cli/ (declare the command beside the task, langnav.tasks.commands):\n" + "\n".join(found)
