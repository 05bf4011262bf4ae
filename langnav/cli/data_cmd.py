"""``langnav data synth``, ``langnav data stats`` and ``langnav data augment``."""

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
    a = cmds.add_parser("augment", help="write speaker instructions for new routes in the training buildings (R2R format)")
    a.add_argument("--speaker", type=Path, required=True, help="speaker checkpoint (RUN/checkpoints/best.pt)")
    a.add_argument("--routes", type=int, default=2000, help="routes to sample (default 2000)")
    a.add_argument("--out", type=Path, required=True, help="R2R JSON to write")
    a.add_argument("--min-hops", type=int, default=3, help="fewest edges per route (default 3, as R2R)")
    a.add_argument("--max-hops", type=int, default=6, help="most edges per route (default 6, as R2R)")
    a.add_argument("--instructions", type=int, default=1, help="instructions per route")
    a.add_argument("--decode", choices=("greedy", "sample", "beam"), default="sample", help="how the speaker writes (default sample)")
    a.add_argument("--temperature", type=float, default=1.0, help="sampling temperature")
    a.add_argument("--beam", type=int, default=4, help="beam size for --decode beam")
    a.add_argument("--grounding", type=float, help="landmark bias weight of a speaker with a landmark head (default: its config's)")
    a.add_argument("--env-dropout", type=float, default=0.0, help="drop feature channels per building (Tan et al. 2019)")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--connectivity", type=Path, help="real R2R graphs (default: the speaker run's world)")
    a.add_argument("--r2r-dir", type=Path, help="real R2R files (default: the speaker run's)")
    a.set_defaults(func=run_augment)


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


def run_augment(args: argparse.Namespace) -> int:
    """Body of ``langnav data augment``."""
    from langnav.tasks.r2r.dataset import load_r2r
    from langnav.tasks.speaker.augment import AugmentConfig, augment, write_augmented

    if args.routes < 1:
        raise LangnavError(f"--routes must be at least 1, not {args.routes}")
    if not 0 <= args.env_dropout < 1:
        raise LangnavError(f"--env-dropout must be in [0, 1), not {args.env_dropout}")
    config = AugmentConfig(
        routes=args.routes, min_hops=args.min_hops, max_hops=args.max_hops, instructions=args.instructions,
        decode=args.decode, temperature=args.temperature, beam=args.beam, grounding=args.grounding, env_dropout=args.env_dropout, seed=args.seed,
    )
    t0 = time.perf_counter()
    items = augment(args.speaker, config, connectivity=str(args.connectivity) if args.connectivity else None, r2r_dir=str(args.r2r_dir) if args.r2r_dir else None)
    write_augmented(args.out, items)
    n = sum(len(it["instructions"]) for it in items)
    load_r2r(args.out)  # the file must read back as R2R
    print(f"wrote {len(items)} routes, {n} instructions to {args.out} in {time.perf_counter() - t0:.1f} s")
    print(f"example: {items[0]['instructions'][0]}")
    return 0
