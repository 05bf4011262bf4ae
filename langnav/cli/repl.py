"""``langnav repl``: type to a trained agent, watch what it does.

The checkpoint's task picks the session (``--task`` may name it too, and then must match); the
sessions, their ``--task`` names and the flags each reads are the tasks' declarations
(:func:`langnav.tasks.commands.sessions`, :class:`langnav.tasks.repl.Session`), and what a line
means is the session's. This module is the loop: it reads lines, hands each to the session and
prints the reply. No input crashes it: a command whose argument cannot be honoured (a missing or
extra argument, a bad number, an index out of range, an unknown viewpoint, an unwritable map file),
undecodable bytes, Ctrl-C, and even a bug each print one line and the prompt returns; only
``:quit`` and the end of input (Ctrl-D) leave.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from langnav.errors import LangnavError
from langnav.tasks.repl import MAX_LINE_CHARS

__all__ = ["MAX_LINE_CHARS", "add_parser", "make_session", "run_repl"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``repl`` with the declared sessions' ``--task`` names and flags."""
    from langnav.tasks.commands import repl_flags, sessions

    known = sessions()
    kinds = "; ".join(f"{task}: {cls.what} (type {cls.example})" for task, cls in known.items())
    p = sub.add_parser("repl", help="type to a trained agent and watch it act (" + ", ".join(known) + ")", description="Type to a trained agent and watch it act; the checkpoint's task picks the session.")
    p.add_argument("--task", choices=tuple(known), default=None, help=f"the session to run (default: the one of the checkpoint's task; another is an error): {kinds}")
    p.add_argument("--checkpoint", type=Path, required=True, help="checkpoint of a trained agent (RUN/checkpoints/best.pt); its task picks the session")
    for flag, readers in repl_flags():
        only = "" if len(readers) == len(known) else f" (--task {', '.join(readers)})"
        p.add_argument(flag.option, type=flag.type, default=flag.default, help=flag.help + only)
    p.set_defaults(func=run_repl)


def make_session(args: argparse.Namespace, out: TextIO | None = None):
    """The session of the checkpoint's task (of ``args.task`` when given, which must be the
    checkpoint's): one clear error names the ``--task`` that runs a checkpoint of another task."""
    from langnav.checkpoints import check_payload, read_checkpoint
    from langnav.tasks.commands import sessions

    path = Path(args.checkpoint)
    ckpt = read_checkpoint(path)
    held = ckpt.get("task")
    if not isinstance(held, str):
        check_payload(ckpt, path)  # says what the checkpoint holds instead of a task name
    known = sessions()
    wanted = getattr(args, "task", None)
    if wanted is None:
        if held not in known:
            raise LangnavError(f"{path}: a {held!r} checkpoint: langnav repl has no session for it (sessions: {', '.join(known)})")
        wanted = held
    cls = known[wanted]
    if held != (cls.checkpoint_task or wanted):
        raise LangnavError(cls.wrong_checkpoint(path, held))
    return cls(args, sys.stdout if out is None else out)




def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 500 else text[:497] + "..."


def _print(text: str, out: TextIO, **kw) -> None:
    """print, falling back to escapes when ``out`` cannot encode some character (e.g. an ASCII terminal)."""
    try:
        print(text, file=out, **kw)
    except UnicodeEncodeError:
        print(text.encode("ascii", "backslashreplace").decode("ascii"), file=out, **kw)


def run_repl(args: argparse.Namespace, stdin: TextIO | None = None, out: TextIO | None = None) -> int:
    """Body of ``langnav repl`` (reading ``stdin``, writing ``out``: default the process's, as they are when it runs)."""
    stdin = sys.stdin if stdin is None else stdin
    out = sys.stdout if out is None else out
    session = make_session(args, out)
    reconfigure = getattr(stdin, "reconfigure", None)
    if reconfigure is not None:
        try:  # bytes that are not UTF-8 become U+FFFD instead of stopping the loop
            reconfigure(errors="replace")
        except (ValueError, OSError):
            pass
    _print("langnav repl — type an instruction, or :help", out)
    _print(session.status(), out)
    while True:
        _print("> ", out, end="", flush=True)
        try:
            line = stdin.readline(MAX_LINE_CHARS + 2)
            if len(line) > MAX_LINE_CHARS and not line.endswith("\n"):
                while line and not line.endswith("\n"):  # drop the rest of an over-long line
                    line = stdin.readline(1 << 16)
                reply = f"error: input line longer than {MAX_LINE_CHARS} characters: at most {MAX_LINE_CHARS} are read; not run"
                _print(reply, out, flush=True)
                continue
        except KeyboardInterrupt:
            _print("\n(interrupted; :quit or Ctrl-D leaves)", out, flush=True)
            continue
        except UnicodeDecodeError:
            _print("error: the input is not UTF-8 text", out, flush=True)
            continue
        except (OSError, ValueError):  # a closed or broken input stream: as at its end
            line = ""
        if not line:
            _print("", out)
            return 0
        try:
            reply = session.handle(line)
        except KeyboardInterrupt:
            reply = "(interrupted)"
        except (LangnavError, OSError, ValueError) as err:
            reply = f"error: {_one_line(err)}"
        except Exception as err:  # noqa: BLE001  (the promise: no input stops the REPL; a bug says so in one line)
            reply = f"error: internal error ({type(err).__name__}: {_one_line(err)}); please report it"
        if reply is None:
            return 0
        if reply:
            _print(reply, out, flush=True)
