"""The shared world's own data commands, declared as the tasks declare theirs
(:mod:`langnav.tasks.commands`): ``langnav data synth`` (procedural houses exported in the real
formats) and ``langnav data features`` (real views encoded into a feature file,
:mod:`langnav.features.images`)."""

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
    s.add_argument("--priors", type=Path, default=None, help="room/object priors YAML, or a shipped table's name: homes (the default, houses with real structure) or shipped (the first table)")


def run_synth(args: argparse.Namespace) -> int:
    """Body of ``langnav data synth``."""
    from langnav.config import validate
    from langnav.io import check_writable
    from langnav.outdir import Manifest, claim_folder
    from langnav.world.houses.synth import SynthConfig, build, export

    config = SynthConfig(houses=args.houses, seed=args.seed, **({"priors": str(args.priors)} if args.priors else {}))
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


def add_features_arguments(s: argparse.ArgumentParser) -> None:
    """Flags of ``langnav data features`` (each number bounded: a bad one is argparse's usage error naming the flag)."""
    from typing import Annotated

    from langnav.config import Range, Threads, flag_type

    s.add_argument("--views", type=Path, required=True, help="folder of views: SCAN/VIEWPOINT[_rgb]/0.jpg … 35.jpg")
    s.add_argument("--out", type=Path, required=True, help="feature file to write: .tsv (the R2R layout) or .h5 / .hdf5")
    s.add_argument("--batch-size", type=flag_type(Annotated[int, Range(ge=1, le=1024)]), default=36, help="images per CNN forward, 1..1024 (default 36: one viewpoint)")
    s.add_argument("--threads", type=flag_type(Threads), default=0, help="torch threads (default 0: torch's own choice)")
    s.add_argument("--height", type=flag_type(Annotated[int, Range(ge=32, le=2048)]), default=224, help="rows each image is resized to before encoding, 32..2048 (its width follows its aspect ratio)")
    s.add_argument("--vfov", type=flag_type(Annotated[float, Range(gt=0, le=180)]), default=60.0, help="vertical field of view written in the TSV (degrees; Matterport's views: 60)")


def run_features(args: argparse.Namespace) -> int:
    """Body of ``langnav data features``."""
    import torch

    from langnav.features import write_hdf5, write_tsv
    from langnav.features.images import EncodeStats, encode_views, find_view_folders
    from langnav.io import check_writable

    suffix = args.out.suffix.lower()
    if suffix not in (".tsv", ".h5", ".hdf5"):
        raise LangnavError(f"--out {args.out}: the feature file must end in .tsv, .h5 or .hdf5, not {suffix or 'no suffix'!r}")
    folders = find_view_folders(args.views)  # every folder checked before minutes of encoding
    check_writable(args.out)
    if args.threads:
        torch.set_num_threads(args.threads)
    stats = EncodeStats()
    rows = encode_views(folders, height=args.height, batch_size=args.batch_size, stats=stats)
    if suffix == ".tsv":
        # the TSV columns image_w / image_h are the views' own size, which the first row reads
        first = next(rows)
        size = stats.image_size or (640, 480)
        count = write_tsv(args.out, _chain(first, rows), image_w=size[0], image_h=size[1], vfov=args.vfov)
    else:
        count = write_hdf5(args.out, rows)
    print(f"wrote {count} viewpoints × 36 views × 1280 features to {args.out}: {stats.views} views in {stats.seconds:.1f} s of CNN, {stats.views_per_s:.1f} views/s ({torch.get_num_threads()} thread{'' if torch.get_num_threads() == 1 else 's'}, batch {args.batch_size}, {args.height} rows)")
    return 0


def _chain(first, rest):
    yield first
    yield from rest


FEATURES = register_command(Command("features", "encode the 36 views of real viewpoints with a CNN into a TSV / HDF5 feature file", add_features_arguments, run_features, group="data"))
