"""``langnav train TASK``: a registered task's config from defaults, presets, YAML and --set; then the trainer.

Every task in the registry (:mod:`langnav.tasks.base`) gets a subcommand with the common flags
below and its own (``Task.add_train_options``); nothing here names a task.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path



def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``train`` with one subcommand per registered task."""
    from langnav.cli.declared import add_command
    from langnav.tasks.base import get_task, task_names
    from langnav.tasks.commands import commands

    p = sub.add_parser("train", help="train a model of a registered task", description="Train a model of a registered task (TASK --help for its flags).")
    tasks = p.add_subparsers(dest="task", metavar="TASK", required=True)
    names = task_names()
    for name in names:
        cls = get_task(name)
        tp = tasks.add_parser(name, help=cls.description, description=cls.description)
        _common(tp)
        cls.add_train_options(tp)
        tp.set_defaults(func=run_train, task_class=cls)
    for command in commands("train"):  # training several tasks' runs (``langnav train find``)
        if command.name in names:
            raise TypeError(f"langnav train {command.name}: declared as a command and registered as a task; rename one")
        add_command(tasks, command)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="run folder (config, log, checkpoints, metrics)")
    p.add_argument("--preset", help="a preset config from configs/<task>/<preset>.yaml (e.g. fast)")
    p.add_argument("--config", type=Path, action="append", default=[], help="YAML config overrides (repeatable)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override one config key")
    p.add_argument("--resume", action="store_true", help="continue from RUN/checkpoints/last.pt")
    p.add_argument("--force", action="store_true", help="replace the run already in RUN (without it an existing run is never overwritten)")


def _resumed(cls, args: argparse.Namespace):
    cfg = cls.config_class()
    if args.resume and (args.out / "config.yaml").exists():
        # Resume from the run's own resolved config (in today's shape); flags given now override it.
        from langnav.config import apply_overrides, load_yaml_overrides
        from langnav.config_rules import saved_source

        path = args.out / "config.yaml"
        apply_overrides(cfg, cls.upgraded_config(load_yaml_overrides(path), str(path)), source=saved_source(path))
    return cfg


def resolve_config(task: str, cfg, args: argparse.Namespace):
    """Apply preset, YAML files and --set overrides (in that order) to a default config. The task's
    own flags come after (``Task.apply_train_options``, :func:`~langnav.config_rules.apply_flag`):
    they override the preset, and contradicting a --config or --set is an error naming both."""
    from langnav.config import apply_overrides, load_yaml_overrides, parse_set
    from langnav.config_rules import preset_source
    from langnav.resources import preset_path

    if args.preset:
        path = preset_path(task, args.preset)
        apply_overrides(cfg, load_yaml_overrides(path), source=preset_source(path))
    for path in args.config:
        apply_overrides(cfg, load_yaml_overrides(path), source=str(path))
    apply_overrides(cfg, parse_set(args.overrides), source="--set")
    return cfg


def run_train(args: argparse.Namespace) -> int:
    """Body of ``langnav train TASK``."""
    from langnav.training import Trainer

    cls = args.task_class
    cfg = resolve_config(cls.name, _resumed(cls, args), args)
    cls.apply_train_options(cfg, args)
    task = cls(cfg)
    results = Trainer(task, args.out, resume=args.resume, force=args.force, command=["langnav", *getattr(args, "argv", sys.argv[1:])]).fit()
    report = task.report(results, args.out)
    if report:
        print(report)
    return 0
