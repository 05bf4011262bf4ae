"""REPL commands whose argument cannot be honoured: one clear line, and the prompt returns.

The loop (:func:`langnav.cli.repl.run_repl`) is driven with scripted input, as ``tests/cli/test_repl.py``
does; a hypothesis fuzz of random command lines checks that nothing stops it.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from langnav.cli.repl import MAX_LINE_CHARS, make_session, run_repl
from langnav.tasks.repl import Session
from langnav.tasks.r2r.config import R2RFollowerConfig
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.training import StageConfig, Trainer
from tests.helpers.repl_recorder import Recorder

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """best.pt of a 2-iteration run on three small procedural houses (only the loop matters here)."""
    run = tmp_path_factory.mktemp("repl-input-run")
    cfg = R2RFollowerConfig()
    cfg.world.houses, cfg.data.train_routes, cfg.data.val_routes = 3, 20, 5
    cfg.model.hidden, cfg.model.view_dim, cfg.model.word_dim = 16, 8, 8
    cfg.train.batch_size = 4
    cfg.train.stages = [StageConfig(name="teacher", iterations=2)]
    cfg.train.eval_every = cfg.train.checkpoint_every = 2
    cfg.train.threads = 1
    Trainer(R2RFollowerTask(cfg), run, command=["test"]).fit()
    return run / "checkpoints" / "best.pt"


def repl_args(checkpoint: Path) -> argparse.Namespace:
    return argparse.Namespace(checkpoint=checkpoint, house_seed=1, connectivity=None, scan=None, start=None, features=None, features_missing="error")


@pytest.fixture(scope="module")
def session(checkpoint: Path) -> Session:
    return make_session(repl_args(checkpoint), out=io.StringIO())


def drive(checkpoint: Path, lines: list[str] | bytes) -> list[str]:
    """Run the REPL loop on scripted input; returns the reply to each line (between prompts)."""
    out = Recorder()
    data = lines if isinstance(lines, bytes) else "".join(f"{line}\n" for line in lines).encode("utf-8", "surrogateescape")
    stdin = io.TextIOWrapper(io.BytesIO(data), encoding="utf-8")
    assert run_repl(repl_args(checkpoint), stdin=stdin, out=out) == 0
    return out.replies


def reply_to(session: Session, line: str) -> str:
    """What the loop prints for one line (``handle`` plus the loop's error line)."""
    out = Recorder()
    script = io.TextIOWrapper(io.BytesIO(f"{line}\n:quit\n".encode("utf-8", "surrogateescape")), encoding="utf-8")
    # the loop around an existing session: patch it in rather than building a new one
    import langnav.cli.repl as repl

    real = repl.make_session
    repl.make_session = lambda args, out: session  # type: ignore[assignment]
    try:
        assert run_repl(argparse.Namespace(), stdin=script, out=out) == 0
    finally:
        repl.make_session = real  # type: ignore[assignment]
    return out.replies[0]


BAD_COMMANDS = [
    (":go", ":go K: give a number in 1.."),
    (":go x", ":go K: 'x' is not a whole number"),
    (":go 1.5", "'1.5' is not a whole number"),
    (":go 0", "neighbour 0 is not in 1.."),
    (":go 99", "neighbour 99 is not in 1.."),
    (":go -1", "neighbour -1 is not in 1.."),
    (":go 99999999999999999999999", "is not in 1.."),
    (":goto", ":goto needs a VIEWPOINT id"),
    (":goto no-such-viewpoint", "no viewpoint id starts with 'no-such-viewpoint'"),
    (":goto 0", "viewpoint ids start with '0'"),
    (":turn", ":turn needs DEGREES"),
    (":turn left", "'left' is not a finite number of degrees"),
    (":turn nan", "'nan' is not a finite number"),
    (":turn inf", "'inf' is not a finite number"),
    (":turn 1e999", "'1e999' is not a finite number"),
    (":where now", ":where takes no argument (got 'now')"),
    (":reset please", ":reset takes no argument"),
    (":help me", ":help takes no argument"),
    (":quit now", ":quit takes no argument"),
    (":map x.gif", "must end in .png, .jpg, .jpeg, .bmp"),
    (":map nosuffix", "must end in"),
    (":map /no/such/folder/m.png", "/no/such/folder/m.png: cannot write"),
    (":map .", "must end in"),
    (":map x\x00y.png", "cannot contain a NUL character"),
    (":nope", "unknown command :nope; type :help"),
    (":" + "x" * 5000, "unknown command :xxxxxxxx"),
    ("walk " * 200, "the follower reads at most"),
    ("x" * (MAX_LINE_CHARS + 10), "at most"),
]


@pytest.mark.fault("REPL commands")
@pytest.mark.parametrize("line, message", BAD_COMMANDS, ids=[c[0][:20].replace("\x00", "NUL") + f"-{i}" for i, c in enumerate(BAD_COMMANDS)])
def test_bad_command_prints_one_line(session: Session, line: str, message: str) -> None:
    session.reset()
    before = (session.viewpoint, session.heading, list(session.trajectory))
    reply = reply_to(session, line)
    assert "\n" not in reply, reply
    assert message in reply, reply
    assert len(reply) < 700
    assert "Traceback" not in reply
    assert (session.viewpoint, session.heading, list(session.trajectory)) == before, "a refused command moved the agent"


@pytest.mark.fault("REPL commands", expect="result")
@pytest.mark.parametrize("line", ["", "   ", "\t", ".", " , ; ", "ü日本語 🚶 geh in die küche", "\u200b\u202e", "!!! ??? 42"], ids=["empty", "spaces", "tab", "dot", "punctuation", "unicode", "invisible", "symbols"])
def test_odd_instructions_still_run(session: Session, line: str) -> None:
    session.reset()
    reply = reply_to(session, line)
    if line.strip():
        assert reply.splitlines()[-1].startswith("stopped at "), reply
    else:
        assert reply == ""


@pytest.mark.fault("REPL commands", expect="result")
def test_moving_commands_work(session: Session, tmp_path: Path) -> None:
    session.reset()
    scan = session.world.scans[0]
    start = session.viewpoint
    reply = session.handle(":go 1")
    assert session.viewpoint == int(session.world.neighbours[start, 0]) and session.trajectory == [start, session.viewpoint]
    assert reply.startswith(f"at viewpoint {scan.viewpoints[session.viewpoint]}")
    target = str(scan.viewpoints[3])
    session.handle(f":goto {target[:12]}")  # a unique start of an id is enough
    assert session.viewpoint == 3 and session.trajectory == [3]
    heading = session.heading
    session.handle(":turn -90")
    assert session.heading == pytest.approx((heading - 1.5707963267948966) % 6.283185307179586)
    assert session.handle(f":map {tmp_path / 'm.jpg'}").startswith("saved map")
    assert (tmp_path / "m.jpg").read_bytes()[:2] == b"\xff\xd8"


@pytest.mark.fault("REPL commands", expect="result")
def test_scripted_session_survives_everything(checkpoint: Path, tmp_path: Path) -> None:
    lines = [":go", ":go 1", ":turn abc", ":goto zzz", ":where x", ":map y.txt", "walk to the kitchen", f":map {tmp_path / 'a.png'}", "", ":frob", ":where"]
    replies = drive(checkpoint, [*lines, ":quit", "never read"])
    assert len(replies) == len(lines) + 1  # one reply (or an empty one) per line, then :quit
    errors = [r for r in replies if r.startswith("error:")]
    assert len(errors) == 5 and all("\n" not in e for e in errors)
    assert (tmp_path / "a.png").read_bytes()[:8] == PNG_MAGIC
    assert replies[-2].startswith("at viewpoint")


@pytest.mark.fault("REPL commands", expect="result")
def test_undecodable_bytes_and_no_final_newline(checkpoint: Path) -> None:
    replies = drive(checkpoint, b":where\n\xff\xfe\xfd walk\n:go \xc3\n:where")
    assert replies[0].startswith("at viewpoint")
    assert replies[1].splitlines()[-1].startswith("stopped at")  # U+FFFD words are unknown words
    assert replies[2].startswith("error: :go K:")
    assert replies[3].startswith("at viewpoint")  # a last line without a newline is still read


@pytest.mark.fault("REPL commands", expect="result")
def test_ctrl_c_and_broken_input_do_not_stop_it(session: Session) -> None:
    import langnav.cli.repl as repl

    class Keyboard(io.StringIO):
        calls = 0

        def readline(self, *a):  # type: ignore[override]
            Keyboard.calls += 1
            if Keyboard.calls == 1:
                raise KeyboardInterrupt
            if Keyboard.calls == 2:
                return ":where\n"
            raise ValueError("I/O operation on closed file")

    out = io.StringIO()
    real = repl.make_session
    repl.make_session = lambda args, out: session  # type: ignore[assignment]
    try:
        assert run_repl(argparse.Namespace(), stdin=Keyboard(), out=out) == 0
    finally:
        repl.make_session = real  # type: ignore[assignment]
    text = out.getvalue()
    assert "(interrupted; :quit or Ctrl-D leaves)" in text and text.count("at viewpoint") == 2  # the banner, then :where


@pytest.mark.fault("REPL commands", expect="result")
def test_an_ascii_terminal_gets_escapes(session: Session) -> None:
    """Printing a reply with characters the output cannot encode does not stop the loop."""
    import langnav.cli.repl as repl

    raw = io.BytesIO()
    out = io.TextIOWrapper(raw, encoding="ascii")
    real = repl.make_session
    repl.make_session = lambda args, out: session  # type: ignore[assignment]
    try:
        assert run_repl(argparse.Namespace(), stdin=io.StringIO(":ü\n:where\n"), out=out) == 0
    finally:
        repl.make_session = real  # type: ignore[assignment]
    out.flush()
    text = raw.getvalue().decode("ascii")
    assert "unknown command :\\xfc" in text and "at viewpoint" in text


COMMAND_WORDS = [":go", ":goto", ":turn", ":where", ":reset", ":map", ":help", ":q", ":exit", ":", "::", ":go:", ":GO"]


@st.composite
def command_lines(draw) -> str:
    head = draw(st.sampled_from([*COMMAND_WORDS, ""]))
    arg = draw(
        st.one_of(
            st.text(max_size=30),
            st.integers(-(10**30), 10**30).map(str),
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.sampled_from(["", " ", "1", "0", "-1", "1e9", "nan", "x.png", "/", "..", "~", "%s", "{}", "\\", "\x00"]),
        )
    )
    if head == ":map":  # keep the fuzz from writing image files into the working folder
        arg = "/no/such/folder/" + arg
    return f"{head} {arg}" if head else arg


@pytest.mark.fault("REPL commands", expect="result")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(lines=st.lists(command_lines(), min_size=1, max_size=4))
def test_fuzz_command_lines_never_stop_the_repl(session: Session, lines: list[str]) -> None:
    """Random command lines: the loop answers each with a reply (an error is one line) and never
    raises, reports an internal error, or leaves before :quit."""
    import langnav.cli.repl as repl

    lines = [line.replace("\n", " ").replace("\r", " ") for line in lines]
    lines = [line for line in lines if line.strip() not in (":q", ":quit", ":exit")]  # leaving is an answer too
    script = io.TextIOWrapper(io.BytesIO(("".join(f"{line}\n" for line in lines) + ":quit\n").encode("utf-8", "surrogatepass")), encoding="utf-8")
    out = Recorder()
    real = repl.make_session
    repl.make_session = lambda args, out: session  # type: ignore[assignment]
    try:
        assert run_repl(argparse.Namespace(), stdin=script, out=out) == 0
    finally:
        repl.make_session = real  # type: ignore[assignment]
        session.reset()
    text = out.getvalue()
    assert "internal error" not in text and "Traceback" not in text
    replies = out.replies
    assert len(replies) == len(lines) + 1
    for reply in replies:
        if reply.startswith("error:"):
            assert "\n" not in reply, reply
