"""``langnav data synth``: the shared world's own data command (procedural houses exported in the real
formats), declared as the tasks declare theirs (:mod:`langnav.tasks.commands`)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from langnav.config import field_flag
from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command


def add_synth_arguments(s: argparse.ArgumentParser) -> None:
    """Flags of ``langnav data synth`` (its numbers accept what the ``SynthConfig`` fields they set accept)."""
    from langnav.world.houses.synth import MAX_HOUSES, MAX_ROUTES, SynthConfig

    s.add_argument("--houses", type=field_flag(SynthConfig, "houses"), default=60, help=f"number of houses, 3..{MAX_HOUSES} (split train / val_unseen / test)")
    s.add_argument("--seed", type=field_flag(SynthConfig, "seed"), default=0, help="seed of the whole dataset")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--train-routes", type=field_flag(SynthConfig, "train_routes"), default=None, help=f"routes in train (default 2000, at most {MAX_ROUTES})")
    s.add_argument("--val-routes", type=field_flag(SynthConfig, "val_routes"), default=None, help=f"routes in each evaluation split (default 300, at most {MAX_ROUTES})")
    s.add_argument("--features", choices=("tsv", "hdf5", "both"), default="tsv", help="view feature layout to write")
    s.add_argument("--priors", type=Path, default=None, help="room/object priors YAML (default: the shipped table)")


def run_synth(args: argparse.Namespace) -> int:
    """Body of ``langnav data synth``."""
    from langnav.config import validate
    from langnav.io import check_writable
    from langnav.outdir import Manifest, claim_folder
    from langnav.world.houses.synth import SynthConfig, build, export

    config = SynthConfig(houses=args.houses, seed=args.seed, priors=str(args.priors) if args.priors else None)
    if args.train_routes is not None:
        config.train_routes = args.train_routes
    if args.val_routes is not None:
        config.val_routes = args.val_routes
    validate(config, source="langnav data synth")
    check_writable(args.out, folder=True)  # before minutes of generation, not after
    claim_folder(args.out, "data", "--out")  # an earlier dataset's files go, a folder of other files is refused
    old = Manifest.read(args.out, "data") if args.out.is_dir() else None
    if args.priors and old is not None and old.owns(args.priors):
        raise LangnavError(f"{args.priors}: --priors is a file of the earlier dataset in --out {args.out}, which this one replaces; copy it elsewhere first")
    t0 = time.perf_counter()
    data = build(config, progress=True)
    if old is not None:
        old.clear(note="--out")
    manifest = Manifest(args.out, "data", "synth")
    before = manifest.snapshot()
    try:
        paths = export(data, args.out, features=args.features)
    finally:  # what was written is listed, also when the export failed (the next one clears it)
        if args.out.is_dir():
            manifest.record_changes(before)
            manifest.save()
    for split in data.items:
        print(f"{split:>10}: {len(data.split_houses[split])} houses, {len(data.items[split])} routes -> {paths[split]}")
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


SYNTH = register_command(Command("synth", "generate procedural houses and export them in the real formats", add_synth_arguments, run_synth, group="data"))
