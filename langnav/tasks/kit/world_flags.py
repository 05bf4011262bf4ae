"""The world flags of ``langnav train`` for the tasks on R2R routes (``--connectivity``,
``--r2r-dir``, ``--features``, ``--features-missing``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from langnav.errors import LangnavError


def add_world_flags(p: argparse.ArgumentParser) -> None:
    """``--connectivity``, ``--r2r-dir``, ``--features`` of ``langnav train r2r|speaker``."""
    p.add_argument("--connectivity", type=Path, help="real R2R: folder of <scan>_connectivity.json")
    p.add_argument("--r2r-dir", type=Path, help="real R2R: folder with R2R_train.json and R2R_val_seen.json")
    p.add_argument("--features", type=Path, help="TSV / HDF5 view features (default: geometry-only on real R2R)")
    p.add_argument("--features-missing", choices=("error", "zeros"), help="with --features: a viewpoint the file lacks is an error (default) or zero features (world.features_missing)")


def apply_world_flags(cfg, args: argparse.Namespace) -> None:
    """Point a config's ``world`` (and ``data.r2r_dir``) at real R2R when the world flags are given
    (:func:`~langnav.config_rules.apply_flag`: a ``--set`` of the same key with another value is an
    error naming both)."""
    from langnav.config_rules import apply_flag

    if args.connectivity or args.r2r_dir:
        if not (args.connectivity and args.r2r_dir):
            raise LangnavError("real R2R needs both --connectivity DIR and --r2r-dir DIR")
        apply_flag(cfg, "--connectivity", {"world.source": "real", "world.connectivity": str(args.connectivity)})
        apply_flag(cfg, "--r2r-dir", {"data.r2r_dir": str(args.r2r_dir)})
    if args.features:
        apply_flag(cfg, "--features", {"world.features": str(args.features)})
    if args.features_missing:
        apply_flag(cfg, "--features-missing", {"world.features_missing": args.features_missing})


class WorldFlags:
    """Mix-in for tasks on the R2R data (follower, speaker): the world flags of ``langnav train``."""

    @classmethod
    def add_train_options(cls, parser: argparse.ArgumentParser) -> None:
        """``--connectivity``, ``--r2r-dir``, ``--features`` (real R2R)."""
        add_world_flags(parser)

    @classmethod
    def apply_train_options(cls, config, args: argparse.Namespace) -> None:
        """Real R2R when the world flags are given."""
        apply_world_flags(config, args)
