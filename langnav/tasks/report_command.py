"""``langnav report``: a self-contained HTML page of one or more run folders, or of a folder of
study tables (:mod:`langnav.report`), declared as the tasks declare their commands
(:mod:`langnav.tasks.commands`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command


def add_report_arguments(s: argparse.ArgumentParser) -> None:
    """Flags of ``langnav report``."""
    s.add_argument("runs", nargs="*", type=Path, help="run folders of any task (several: a comparison; seeds of one config: intervals)")
    s.add_argument("--tables", type=Path, default=None, help="a folder of study tables (docs/tables) to render instead of runs")
    s.add_argument("--out", type=Path, required=True, help="folder to write index.html to")
    s.add_argument("--title", default=None, help="the page's title")
    s.add_argument("--no-maps", action="store_true", help="skip the episode maps (no houses are rebuilt)")


def run_report(args: argparse.Namespace) -> int:
    """Body of ``langnav report``."""
    from langnav.io import check_writable, make_parents, write_text
    from langnav.report import read_run, render, tables_page
    from langnav.tasks.base import load_tasks, task_names

    if bool(args.runs) == bool(args.tables):
        raise LangnavError("langnav report takes run folders or --tables FOLDER (one of the two)")
    check_writable(args.out, folder=True)
    if args.tables:
        text = tables_page(args.tables)
    else:
        load_tasks()
        runs = [read_run(p, tasks=task_names()) for p in args.runs]
        text = render(runs, title=args.title or f"langnav report: {', '.join(r.name for r in runs)}", maps=not args.no_maps)
    out = args.out / "index.html"
    make_parents(out)
    write_text(out, text)
    print(f"wrote {out} ({len(text) / 1e6:.1f} MB)")
    return 0


REPORT = register_command(Command("report", "write a self-contained HTML page of run folders (or of --tables DIR)", add_report_arguments, run_report))
