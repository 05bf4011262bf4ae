"""``langnav eval TASK``: one subcommand per registered task, its flags and body from the task's
hooks, and one per declared evaluation of several tasks' runs (:mod:`langnav.tasks.commands`,
group ``eval``: ``langnav eval find``)."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``eval`` with one subcommand per registered task and declared evaluation."""
    from langnav.cli.declared import add_command
    from langnav.tasks.base import get_task, task_names
    from langnav.tasks.commands import commands

    p = sub.add_parser("eval", help="evaluate agents, checkpoints or results files", description="Evaluate a registered task (TASK --help for its flags).")
    tasks = p.add_subparsers(dest="task", metavar="TASK", required=True)
    names = task_names()
    for name in names:
        cls = get_task(name)
        help_ = cls.eval_help or f"evaluate a {name} checkpoint"
        tp = tasks.add_parser(name, help=help_, description=help_)
        cls.add_eval_options(tp)
        tp.set_defaults(func=cls.run_eval)
    for command in commands("eval"):
        if command.name in names:
            raise TypeError(f"langnav eval {command.name}: declared as an evaluation and registered as a task; rename one")
        add_command(tasks, command)
