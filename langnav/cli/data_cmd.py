"""``langnav data synth`` and ``langnav data stats``."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from langnav.errors import LangnavError


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``data`` and its commands."""
    p = sub.add_parser("data", help="generate, export and inspect datasets")
    cmds = p.add_subparsers(dest="data_command", metavar="COMMAND", required=True)
    s = cmds.add_parser("synth", help="generate procedural houses and export them in the real formats")
    s.add_argument("--houses", type=int, default=60, help="number of houses (split train / val_unseen / test)")
    s.add_argument("--seed", type=int, default=0, help="seed of the whole dataset")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--train-routes", type=int, default=None, help="routes in train (default 2000)")
    s.add_argument("--val-routes", type=int, default=None, help="routes in each evaluation split (default 300)")
    s.add_argument("--features", choices=("tsv", "hdf5", "both"), default="tsv", help="view feature layout to write")
    s.add_argument("--priors", type=Path, default=None, help="room/object priors YAML (default: the shipped table)")
    s.set_defaults(func=run_synth)
    st = cmds.add_parser("stats", help="print houses, graph sizes, route and instruction statistics")
    st.add_argument("dir", type=Path, help="folder with connectivity/ and R2R_*.json (or r2r/R2R_*.json)")
    st.add_argument("--json", type=Path, default=None, help="also write the statistics as JSON")
    st.set_defaults(func=run_stats)


def run_synth(args: argparse.Namespace) -> int:
    """Body of ``langnav data synth``."""
    from langnav.world.houses.synth import SynthConfig, build, export

    config = SynthConfig(houses=args.houses, seed=args.seed, priors=str(args.priors) if args.priors else None)
    if args.train_routes is not None:
        config.train_routes = args.train_routes
    if args.val_routes is not None:
        config.val_routes = args.val_routes
    t0 = time.perf_counter()
    data = build(config)
    paths = export(data, args.out, features=args.features)
    for split in data.items:
        print(f"{split:>10}: {len(data.split_houses[split])} houses, {len(data.items[split])} routes -> {paths[split]}")
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


def run_stats(args: argparse.Namespace) -> int:
    """Body of ``langnav data stats``."""
    from langnav.tasks.r2r.stats import format_stats, r2r_files, split_stats, world_stats
    from langnav.world import load_world

    conn = args.dir / "connectivity"
    if not conn.is_dir():
        raise LangnavError(f"{args.dir}: no connectivity/ folder")
    world = load_world(conn)
    out = {"world": world_stats(world)}
    print(format_stats(f"graphs in {conn}", out["world"]))
    for file in r2r_files(args.dir):
        split = file.stem[len("R2R_") :]
        out[split] = split_stats(world, file)
        print(format_stats(f"{file.name}", out[split]))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0
