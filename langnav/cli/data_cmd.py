"""``langnav data NAME``: the data commands declared by the tasks and the shared world
(:mod:`langnav.tasks.commands`, group ``data``); nothing here names one."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``data`` with one subcommand per declared data command."""
    from langnav.cli.declared import add_command
    from langnav.tasks.commands import commands

    p = sub.add_parser("data", help="generate, export and inspect datasets")
    cmds = p.add_subparsers(dest="data_command", metavar="COMMAND", required=True)
    for command in commands("data"):
        add_command(cmds, command)
