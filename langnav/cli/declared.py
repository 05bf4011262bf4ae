"""Declared commands (:class:`langnav.tasks.commands.Command`) as argparse subcommands."""

from __future__ import annotations

import argparse


def add_command(sub: argparse._SubParsersAction, command) -> argparse.ArgumentParser:
    """Add a declared command to a list of subcommands: its help, flags and body."""
    p = sub.add_parser(command.name, help=command.help, description=command.description or command.help)
    command.add_arguments(p)
    p.set_defaults(func=command.run)
    return p
