"""``langnav train TASK``: build a task's config from defaults, presets, YAML and --set; run the trainer."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from langnav.errors import LangnavError

REPO_CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``train``."""
    p = sub.add_parser("train", help="train a model (r2r follower, ...)")
    tasks = p.add_subparsers(dest="task", metavar="TASK", required=True)
    r2r = tasks.add_parser(
        "r2r",
        help="train the R2R instruction follower",
        description="Train the follower on the procedural houses (default) or on real R2R (--connectivity, --r2r-dir).",
    )
    _common(r2r)
    _world_flags(r2r)
    r2r.set_defaults(func=run_train_r2r)
    speaker = tasks.add_parser(
        "speaker",
        help="train the speaker (route -> instruction)",
        description="Train the speaker on the procedural houses (default) or on real R2R (--connectivity, --r2r-dir).",
    )
    _common(speaker)
    _world_flags(speaker)
    speaker.set_defaults(func=run_train_speaker)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="run folder (config, log, checkpoints, metrics)")
    p.add_argument("--preset", help="a preset config from configs/<task>/<preset>.yaml (e.g. fast)")
    p.add_argument("--config", type=Path, action="append", default=[], help="YAML config overrides (repeatable)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override one config key")
    p.add_argument("--resume", action="store_true", help="continue from RUN/checkpoints/last.pt")


def _world_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connectivity", type=Path, help="real R2R: folder of <scan>_connectivity.json")
    p.add_argument("--r2r-dir", type=Path, help="real R2R: folder with R2R_train.json and R2R_val_seen.json")
    p.add_argument("--features", type=Path, help="TSV / HDF5 view features (default: geometry-only on real R2R)")


def _apply_world_flags(cfg, args: argparse.Namespace) -> None:
    if args.connectivity or args.r2r_dir:
        if not (args.connectivity and args.r2r_dir):
            raise LangnavError("real R2R needs both --connectivity DIR and --r2r-dir DIR")
        cfg.data.world = "real"
        cfg.data.connectivity = str(args.connectivity)
        cfg.data.r2r_dir = str(args.r2r_dir)
    if args.features:
        cfg.data.features = str(args.features)


def _resumed(cfg, args: argparse.Namespace):
    if args.resume and (args.out / "config.yaml").exists():
        # Resume from the run's own resolved config; flags given now override it.
        from langnav.config import apply_overrides, load_yaml_overrides

        apply_overrides(cfg, load_yaml_overrides(args.out / "config.yaml"), source=str(args.out / "config.yaml"))
    return cfg


def resolve_config(task: str, cfg, args: argparse.Namespace):
    """Apply preset, YAML files and --set overrides (in that order) to a default config."""
    from langnav.config import apply_overrides, load_yaml_overrides, parse_set

    if args.preset:
        path = REPO_CONFIGS / task / f"{args.preset}.yaml"
        if not path.exists():
            known = sorted(p.stem for p in (REPO_CONFIGS / task).glob("*.yaml"))
            raise LangnavError(f"unknown preset {args.preset!r} for {task}; known: {', '.join(known) or 'none'}")
        apply_overrides(cfg, load_yaml_overrides(path), source=str(path))
    for path in args.config:
        apply_overrides(cfg, load_yaml_overrides(path), source=str(path))
    apply_overrides(cfg, parse_set(args.overrides), source="--set")
    return cfg


def run_train_r2r(args: argparse.Namespace) -> int:
    """Body of ``langnav train r2r``."""
    from langnav.tasks.r2r.evaluate import format_table
    from langnav.tasks.r2r.follower_task import R2RFollowerConfig, R2RFollowerTask
    from langnav.training import Trainer

    cfg = resolve_config("r2r", _resumed(R2RFollowerConfig(), args), args)
    _apply_world_flags(cfg, args)
    results = Trainer(R2RFollowerTask(cfg), args.out, resume=args.resume, command=["langnav", *sys.argv[1:]]).fit()
    for split, metrics in results.items():
        print(format_table(metrics, f"{split} (best checkpoint) -> {args.out / 'metrics' / (split + '.json')}"))
    return 0


def run_train_speaker(args: argparse.Namespace) -> int:
    """Body of ``langnav train speaker``."""
    import json

    from langnav.tasks.speaker.task import SpeakerTask, SpeakerTaskConfig
    from langnav.training import Trainer

    cfg = resolve_config("speaker", _resumed(SpeakerTaskConfig(), args), args)
    _apply_world_flags(cfg, args)
    results = Trainer(SpeakerTask(cfg), args.out, resume=args.resume, command=["langnav", *sys.argv[1:]]).fit()
    for split, metrics in results.items():
        print(f"{split} (best checkpoint): {json.dumps(metrics)} -> {args.out / 'metrics' / (split + '.json')}")
    return 0
