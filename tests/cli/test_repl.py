"""``langnav repl``: driven through a pseudo-terminal like a person would, and Session.handle directly."""

from __future__ import annotations

import argparse
import io
import os
import pty
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from langnav.cli.repl import run_repl
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.r2r.repl import HELP, FollowerSession
from langnav.training import Trainer
from tests.helpers.tiny import r2r_config

LANGNAV = Path(sys.executable).with_name("langnav")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """best.pt of a 40-iteration run on six procedural houses."""
    run = tmp_path_factory.mktemp("repl-run")
    cfg = r2r_config(stages=(("teacher", 40, "teacher"),), **{"train.eval_every": 40, "train.checkpoint_every": 40})
    Trainer(R2RFollowerTask(cfg), run, command=["test"]).fit()
    return run / "checkpoints" / "best.pt"


def repl_args(checkpoint: Path, **kw) -> argparse.Namespace:
    args = dict(checkpoint=checkpoint, house_seed=1, connectivity=None, scan=None, start=None, features=None, features_missing="error")
    args.update(kw)
    return argparse.Namespace(**args)


# ----- through a pseudo-terminal -------------------------------------------------------------------
class Terminal:
    """A child process on a pty; ``expect`` reads until a pattern shows up or the timeout passes."""

    def __init__(self, argv: list[str], cwd: Path) -> None:
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, cwd=cwd, close_fds=True, env=os.environ.copy())
        os.close(slave)
        self.buffer = ""

    def expect(self, pattern: str, timeout: float = 60.0) -> str:
        """Text up to and including the first match of regex ``pattern`` after what was consumed."""
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while True:
            m = rx.search(self.buffer)
            if m:
                out, self.buffer = self.buffer[: m.end()], self.buffer[m.end():]
                return out
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"timed out waiting for {pattern!r}; got {self.buffer[-2000:]!r}")
            ready, _, _ = select.select([self.master], [], [], min(left, 0.5))
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:  # EIO: the child closed the terminal
                    data = b""
                if not data:
                    if self.proc.poll() is not None and not rx.search(self.buffer):
                        raise AssertionError(f"process exited ({self.proc.returncode}) before {pattern!r}; got {self.buffer[-2000:]!r}")
                    time.sleep(0.05)
                self.buffer += data.decode("utf8", "replace").replace("\r\n", "\n")

    def send(self, line: str) -> None:
        os.write(self.master, line.encode() + b"\n")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        os.close(self.master)


@pytest.fixture
def terminal(checkpoint: Path, tmp_path: Path):
    term = Terminal([str(LANGNAV), "repl", "--checkpoint", str(checkpoint), "--house-seed", "1"], tmp_path)
    yield term
    term.close()




def test_repl_session_in_a_terminal(terminal: Terminal, tmp_path: Path):
    t = terminal
    banner = t.expect(r"> ", timeout=120)
    assert "langnav repl" in banner and "at viewpoint" in banner
    assert re.search(r"1\. \d+\.\d m (ahead|left|right|behind)", banner)

    t.send("walk into the hallway and stop")
    out = t.expect(r"after \d+ moves\n> ")
    assert "stopped at" in out

    t.send(":where")
    out = t.expect(r"\n> ")
    assert "at viewpoint" in out
    assert re.search(r"\n  1\. \d+\.\d m ", out), out  # lists the neighbours

    t.send(":map OUT.png")
    out = t.expect(r"\n> ")
    assert "saved map to OUT.png" in out
    assert (tmp_path / "OUT.png").read_bytes()[:8] == PNG_MAGIC

    t.send(":frobnicate")
    assert "unknown command :frobnicate" in t.expect(r"\n> ")
    t.send("")  # an empty line just prompts again
    t.expect(r"> ")
    t.send(":map /no/such/dir/x.png")  # an error is printed, the prompt returns
    assert "error:" in t.expect(r"\n> ")
    t.send("!!! ??? 42")  # words the vocabulary lacks
    assert "stopped at" in t.expect(r"after \d+ moves\n> ")
    t.send(":help")
    assert ":quit" in t.expect(r"leave \(also Ctrl-D\)\n> ")

    t.send(":quit")
    assert t.proc.wait(60) == 0


def test_repl_ctrl_d_exits_0(terminal: Terminal):
    terminal.expect(r"> ", timeout=120)
    os.write(terminal.master, b"\x04")
    assert terminal.proc.wait(60) == 0


def test_repl_missing_checkpoint_exits_2(tmp_path: Path):
    proc = subprocess.run([str(LANGNAV), "repl", "--checkpoint", str(tmp_path / "none.pt")], capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2
    assert "none.pt" in proc.stderr and "Traceback" not in proc.stderr


# ----- Session.handle --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def session(checkpoint: Path) -> FollowerSession:
    return FollowerSession(repl_args(checkpoint), out=io.StringIO())


def test_handle_commands(session: FollowerSession):
    session.reset()
    assert session.handle("") == ""
    assert session.handle("   \n") == ""
    assert session.handle(":help") == HELP
    assert session.handle(":quit") is None
    assert session.handle(":q") is None
    assert session.handle(":exit") is None
    assert session.handle(":nope") == "unknown command :nope; type :help"


def test_handle_where_lists_every_neighbour(session: FollowerSession):
    session.reset()
    text = session.handle(":where")
    lines = text.splitlines()
    scan = session.world.scans[0]
    assert lines[0].startswith(f"at viewpoint {scan.viewpoints[session.start]} in the ")
    degree = int(session.world.degree[session.viewpoint])
    assert degree > 0
    assert len(lines) == 1 + degree
    for k, line in enumerate(lines[1:], 1):
        assert re.match(rf"  {k}\. \d+\.\d m (ahead|left|right|behind) \([+-]\d+°, [a-z ]+\)$", line), line


def test_handle_instruction_moves_the_agent(session: FollowerSession):
    session.reset()
    out = session.handle("walk out of the room and go down the hallway, then stop.")
    assert out.splitlines()[-1].startswith("stopped at ")
    steps = [line for line in out.splitlines() if line.startswith("  step ")]
    assert len(steps) == len(session.trajectory) - 1
    assert session.trajectory[0] == session.start
    assert session.viewpoint == session.trajectory[-1]
    scan = session.world.scans[0]
    assert f"stopped at {scan.viewpoints[session.viewpoint]}" in out
    # consecutive viewpoints are neighbours
    for a, b in zip(session.trajectory, session.trajectory[1:]):
        assert b in set(session.world.neighbours[a, : session.world.degree[a]].tolist())
    # deterministic: the same instruction from the same pose goes the same way
    first = list(session.trajectory)
    session.reset()
    session.handle("walk out of the room and go down the hallway, then stop.")
    assert session.trajectory == first


def test_handle_reset_and_map(session: FollowerSession, tmp_path: Path):
    session.handle("turn left and walk into the kitchen")
    reply = session.handle(":reset")
    assert reply.startswith("back at the start\nat viewpoint")
    assert session.viewpoint == session.start and session.trajectory == [session.start]
    path = tmp_path / "map.png"
    assert session.handle(f":map {path}") == f"saved map to {path}"
    assert path.read_bytes()[:8] == PNG_MAGIC


def test_run_repl_with_a_script(checkpoint: Path, tmp_path: Path):
    out = io.StringIO()
    script = io.StringIO(f"walk to the hallway\n:where\n:oops\n\n:map {tmp_path / 'm.png'}\n:quit\nnever read\n")
    assert run_repl(repl_args(checkpoint), stdin=script, out=out) == 0
    text = out.getvalue()
    assert text.startswith("langnav repl")
    assert "stopped at" in text and "unknown command :oops" in text and "saved map to" in text
    assert script.read() == "never read\n"  # stopped at :quit
    # end of input also leaves with 0
    assert run_repl(repl_args(checkpoint), stdin=io.StringIO("stop\n"), out=io.StringIO()) == 0
