"""``langnav eval TASK``: one subcommand per registered task, its flags and body from the task's hooks."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``eval`` with one subcommand per registered task."""
    from langnav.tasks.base import get_task, task_names

    p = sub.add_parser("eval", help="evaluate agents, checkpoints or results files", description="Evaluate a registered task (TASK --help for its flags).")
    tasks = p.add_subparsers(dest="task", metavar="TASK", required=True)
    for name in task_names():
        cls = get_task(name)
        help_ = cls.eval_help or f"evaluate a {name} checkpoint"
        tp = tasks.add_parser(name, help=help_, description=help_)
        cls.add_eval_options(tp)
        tp.set_defaults(func=cls.run_eval)
