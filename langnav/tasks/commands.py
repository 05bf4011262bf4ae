"""What a task adds to the ``langnav`` command line, declared beside the task, found by the CLI.

A task's ``langnav train TASK`` and ``langnav eval TASK`` come from its :class:`~langnav.tasks.base.Task`
(the registry of :mod:`langnav.tasks.base`). Everything else it offers is declared here:

* a :class:`Command`: ``langnav data NAME`` (``group="data"``), ``langnav eval NAME`` (``group="eval"``:
  an evaluation that is not one task's checkpoint, e.g. ``find`` composing several runs), ``langnav
  train NAME`` (``group="train"``: training several tasks' runs) or a top-level ``langnav NAME``
  (``group=None``), with its one-line help, a function adding its flags and its body — registered
  with :func:`register_command`;
* a REPL session: a :class:`~langnav.tasks.repl.Session` subclass naming the task whose checkpoints
  it runs (``Session.task_name``), what such a checkpoint is, an example of what to type and the
  ``langnav repl`` flags it reads — registered with :func:`register_session`.

Declarations are made when their module is imported, as tasks register themselves: the built-in
ones in the modules of :data:`BUILTIN_COMMANDS` (imported on the first lookup, after the tasks);
another package's where its task registers (the module of its ``langnav.tasks`` entry point, or one
it imports), and a test's plug-in from its own file. :mod:`langnav.cli` builds its parsers from
:func:`commands`, :func:`sessions` and :func:`repl_flags` when it runs, and names no task.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

GROUPS = ("data", "eval", "train")
"""Command groups a declaration may join (``langnav data NAME``, ``langnav eval NAME`` beside the
tasks' own: an evaluation of runs of other tasks, as ``find`` composes them; ``langnav train NAME``
likewise); ``None`` is the top level."""

BUILTIN_COMMANDS = (
    "langnav.tasks.world_commands",
    "langnav.tasks.report_command",
    "langnav.tasks.r2r.stats",
    "langnav.tasks.r2r.repl",
    "langnav.tasks.speaker.commands",
    "langnav.tasks.roomnav.repl",
    "langnav.tasks.refexp.repl",
    "langnav.tasks.objectnav.repl",
    "langnav.tasks.objectnav.hzg_command",
    "langnav.tasks.prior.commands",
    "langnav.tasks.find.commands",
    "langnav.tasks.find.train",
    "langnav.tasks.find.repl",
)
"""Modules that declare the built-in commands and sessions (imported on the first lookup)."""


@dataclass(frozen=True)
class Command:
    """One command a task adds: ``langnav NAME`` or ``langnav GROUP NAME``."""

    name: str
    """What the user types after ``langnav`` (and the group)."""
    help: str
    """One line for the parent command's list (also the description unless ``description`` is set)."""
    add_arguments: Callable[[argparse.ArgumentParser], None]
    """Adds the command's flags to its parser."""
    run: Callable[[argparse.Namespace], int]
    """The body: the parsed flags in, the exit code out (bad input raises a LangnavError)."""
    group: str | None = None
    """``"data"`` for ``langnav data NAME``, ``"eval"`` / ``"train"`` for ``langnav eval|train NAME``; ``None`` for a top-level command."""
    description: str = ""
    """The ``--help`` text of the command itself (default: ``help``)."""


_COMMANDS: dict[tuple[str | None, str], Command] = {}
_SESSIONS: dict[str, type] = {}
"""Task name → its session class (a :class:`~langnav.tasks.repl.Session` subclass; this module
reads only its declaration, so that module may import this one)."""
_loaded = False


def register_command(command: Command) -> Command:
    """Declare a command (replacing an earlier one of the same group and name); returns it."""
    if not isinstance(command, Command):
        raise TypeError("register_command takes a Command")
    if not command.name or not command.help:
        raise TypeError(f"command {command.name!r} needs a name and a one-line help")
    if command.group is not None and command.group not in GROUPS:
        raise TypeError(f"command {command.name!r}: group {command.group!r} is not one of {', '.join(GROUPS)} (or None: top level)")
    _COMMANDS[(command.group, command.name)] = command
    return command


def register_session(cls: type) -> type:
    """Class decorator: declare a REPL session (a :class:`~langnav.tasks.repl.Session` subclass)
    for the checkpoints of ``cls.task_name``."""
    if not (isinstance(cls, type) and callable(getattr(cls, "handle", None)) and isinstance(getattr(cls, "flags", None), tuple)):
        raise TypeError("register_session decorates a langnav.tasks.repl.Session subclass")
    for attr in ("task_name", "what", "example"):
        if not getattr(cls, attr, ""):
            raise TypeError(f"REPL session {cls.__name__} needs a {attr!r} (see langnav.tasks.repl.Session)")
    _SESSIONS[cls.task_name] = cls
    return cls


def unregister(declaration: Command | type) -> None:
    """Withdraw a command or a session (a test's plug-in, after the test)."""
    if isinstance(declaration, Command):
        if _COMMANDS.get((declaration.group, declaration.name)) is declaration:
            del _COMMANDS[(declaration.group, declaration.name)]
    elif _SESSIONS.get(getattr(declaration, "task_name", "")) is declaration:
        del _SESSIONS[declaration.task_name]


def load_commands() -> None:
    """Import the tasks (and so the plug-ins' declarations) and the built-in declarations (once)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    from langnav.tasks.base import load_tasks

    load_tasks()
    for module in BUILTIN_COMMANDS:
        importlib.import_module(module)


def commands(group: str | None) -> list[Command]:
    """The commands of ``group`` (``None``: the top level), by name."""
    load_commands()
    return sorted((c for (g, _), c in _COMMANDS.items() if g == group), key=lambda c: c.name)


def sessions() -> dict[str, type]:
    """Task name → its REPL session, by task name."""
    load_commands()
    return dict(sorted(_SESSIONS.items()))


def repl_flags() -> list[tuple[Any, list[str]]]:
    """Every ``langnav repl`` flag a session reads (a :class:`~langnav.tasks.repl.Flag`), once, in
    the order the sessions declare them, with the tasks whose sessions read it. Two different
    flags of one name are an error."""
    seen: dict[str, tuple[Any, list[str]]] = {}
    for task, cls in sessions().items():
        for flag in cls.flags:
            if flag.option in seen and seen[flag.option][0] is not flag:
                raise TypeError(f"REPL session of {task!r} declares its own {flag.option}; share the one of {', '.join(seen[flag.option][1])}")
            seen.setdefault(flag.option, (flag, []))[1].append(task)
    return list(seen.values())
