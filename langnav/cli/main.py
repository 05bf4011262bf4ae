"""``langnav`` entry point: builds the parser on demand and maps errors to exit codes."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from langnav import __version__
from langnav.errors import LangnavError


def build_parser() -> argparse.ArgumentParser:
    """The ``langnav`` argument parser with every subcommand: ``data``, ``eval``, ``train``, ``repl``
    and the top-level commands the tasks declare (:mod:`langnav.tasks.commands`)."""
    from langnav.cli import data_cmd, eval_cmd, repl, train_cmd
    from langnav.cli.declared import add_command
    from langnav.tasks.commands import commands

    parser = argparse.ArgumentParser(prog="langnav", description="Language-conditioned navigation on navigation graphs.")
    parser.add_argument("--version", action="version", version=f"langnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    data_cmd.add_parser(sub)
    eval_cmd.add_parser(sub)
    train_cmd.add_parser(sub)
    repl.add_parser(sub)
    for command in commands(None):
        add_command(sub, command)
    return parser


def os_error_line(err: OSError) -> str:
    """``<path>: <reason>`` of an ``OSError`` (both paths of a rename or copy)."""
    reason = err.strerror or str(err)
    if isinstance(err, IsADirectoryError):
        reason = "is a folder, not a file"
    paths = [str(p) for p in (err.filename, err.filename2) if p is not None]
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code (0 ok, 2 bad input or usage)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = [str(a) for a in (sys.argv[1:] if argv is None else argv)]  # the command line as given (run folders record it)
    try:
        return int(args.func(args) or 0)
    except LangnavError as err:
        print(f"langnav: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a user path that is a folder, missing or unwritable, met by any command
        print(f"langnav: error: {os_error_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("langnav: interrupted", file=sys.stderr)
        return 130
    except MemoryError as err:  # an input far larger than it should be (an endless device file, say): one line
        detail = f" ({err})" if str(err) else ""
        print(f"langnav: error: out of memory{detail}; is an input file much larger than it should be?", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
