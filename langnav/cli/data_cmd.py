"""``langnav data synth``, ``langnav data stats``, ``langnav data augment`` and ``langnav data hzg``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from langnav.config import field_flag
from langnav.errors import LangnavError


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``data`` and its commands (their numbers accept what the config fields they set
    accept: ``--houses`` as ``SynthConfig.houses``, ``--routes`` as ``AugmentConfig.routes``)."""
    from langnav.tasks.speaker.augment import AugmentConfig
    from langnav.world.houses.synth import MAX_HOUSES, MAX_ROUTES, SynthConfig

    p = sub.add_parser("data", help="generate, export and inspect datasets")
    cmds = p.add_subparsers(dest="data_command", metavar="COMMAND", required=True)
    s = cmds.add_parser("synth", help="generate procedural houses and export them in the real formats")
    s.add_argument("--houses", type=field_flag(SynthConfig, "houses"), default=60, help=f"number of houses, 3..{MAX_HOUSES} (split train / val_unseen / test)")
    s.add_argument("--seed", type=field_flag(SynthConfig, "seed"), default=0, help="seed of the whole dataset")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--train-routes", type=field_flag(SynthConfig, "train_routes"), default=None, help=f"routes in train (default 2000, at most {MAX_ROUTES})")
    s.add_argument("--val-routes", type=field_flag(SynthConfig, "val_routes"), default=None, help=f"routes in each evaluation split (default 300, at most {MAX_ROUTES})")
    s.add_argument("--features", choices=("tsv", "hdf5", "both"), default="tsv", help="view feature layout to write")
    s.add_argument("--priors", type=Path, default=None, help="room/object priors YAML (default: the shipped table)")
    s.set_defaults(func=run_synth)
    st = cmds.add_parser("stats", help="print houses, graph sizes, route and instruction statistics")
    st.add_argument("dir", type=Path, help="folder with connectivity/ and R2R_*.json (or r2r/R2R_*.json)")
    st.add_argument("--json", type=Path, default=None, help="also write the statistics as JSON")
    st.set_defaults(func=run_stats)
    a = cmds.add_parser("augment", help="write speaker instructions for new routes in the training buildings (R2R format)")
    a.add_argument("--speaker", type=Path, required=True, help="speaker checkpoint (RUN/checkpoints/best.pt)")
    flag = lambda name: field_flag(AugmentConfig, name)
    a.add_argument("--routes", type=flag("routes"), default=2000, help=f"routes to sample (default 2000, at most {MAX_ROUTES})")
    a.add_argument("--out", type=Path, required=True, help="R2R JSON to write")
    a.add_argument("--min-hops", type=flag("min_hops"), default=3, help="fewest edges per route (default 3, as R2R)")
    a.add_argument("--max-hops", type=flag("max_hops"), default=6, help="most edges per route (default 6, as R2R)")
    a.add_argument("--instructions", type=flag("instructions"), default=1, help="instructions per route")
    a.add_argument("--decode", choices=("greedy", "sample", "beam"), default="sample", help="how the speaker writes (default sample)")
    a.add_argument("--temperature", type=flag("temperature"), default=None, help="sampling temperature of --decode sample (default 1)")
    a.add_argument("--beam", type=flag("beam"), default=None, help="beam size of --decode beam (default 4)")
    a.add_argument("--grounding", type=flag("grounding"), help="landmark bias weight of a speaker with a landmark head (default: its config's)")
    a.add_argument("--env-dropout", type=flag("env_dropout"), default=0.0, help="drop feature channels per building, in [0, 1) (Tan et al. 2019)")
    a.add_argument("--seed", type=flag("seed"), default=0)
    a.add_argument("--connectivity", type=Path, help="real R2R graphs (default: the speaker run's world)")
    a.add_argument("--r2r-dir", type=Path, help="real R2R files (default: the speaker run's)")
    a.set_defaults(func=run_augment)
    from langnav.tasks.objectnav.hzg import HZGConfig

    hz = cmds.add_parser("hzg", help="build the heterogeneous zone graph of object search from exploration of its training houses")
    hflag = lambda name: field_flag(HZGConfig, name)
    hz.add_argument("--out", type=Path, required=True, help="HZG JSON to write (a picture of one room type's graph goes beside it, .png)")
    hz.add_argument("--k", type=hflag("k"), default=HZGConfig.k, help=f"zones per room type (default {HZGConfig.k})")
    hz.add_argument("--walks", type=hflag("walks_per_house"), default=HZGConfig.walks_per_house, help=f"random walks per training house (default {HZGConfig.walks_per_house})")
    hz.add_argument("--steps", type=hflag("walk_steps"), default=HZGConfig.walk_steps, help=f"panoramic steps per walk (default {HZGConfig.walk_steps})")
    hz.add_argument("--min-count", type=hflag("min_count"), default=HZGConfig.min_count, help=f"keep relations seen at least this often (default {HZGConfig.min_count})")
    hz.add_argument("--seed", type=hflag("seed"), default=0, help="seed of the walks and of k-means")
    hz.add_argument("--room", default=None, help="room type of the picture (default: kitchen, or the most connected room type observed when no kitchen was)")
    hz.add_argument("--agent", type=Path, help="explore with this object-search checkpoint's greedy episodes (--walks of them per training house) instead of random walks; its run's houses and detector are used")
    hz.add_argument("--preset", help="an objectnav preset whose houses and detector to use (default: the objectnav defaults)")
    hz.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="objectnav config override (e.g. task.detector=gt)")
    hz.set_defaults(func=run_hzg)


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


def run_stats(args: argparse.Namespace) -> int:
    """Body of ``langnav data stats``."""
    from langnav.io import check_distinct, check_writable, make_parents, write_json
    from langnav.tasks.r2r.stats import format_stats, r2r_files, split_stats, world_stats
    from langnav.world import load_world

    if args.json:
        check_writable(args.json)
        if args.dir.is_dir():
            check_distinct({"DIR": [*r2r_files(args.dir), *(args.dir / "connectivity").glob("*_connectivity.json")]}, {"--json": args.json})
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
        write_json(make_parents(args.json), out, indent=2)
    return 0


def run_augment(args: argparse.Namespace) -> int:
    """Body of ``langnav data augment``."""
    from langnav.config import validate
    from langnav.io import check_distinct, check_writable
    from langnav.tasks.r2r.dataset import load_r2r
    from langnav.tasks.speaker.augment import AugmentConfig, augment, write_augmented

    if args.beam is not None and args.decode != "beam":
        raise LangnavError(f"--beam needs --decode beam (the speaker decodes with --decode {args.decode})")
    if args.temperature is not None and args.decode != "sample":
        raise LangnavError(f"--temperature needs --decode sample (--decode {args.decode} does not sample)")
    if args.max_hops < args.min_hops:
        raise LangnavError(f"--max-hops {args.max_hops} must be at least --min-hops {args.min_hops}")
    config = AugmentConfig(
        routes=args.routes, min_hops=args.min_hops, max_hops=args.max_hops, instructions=args.instructions, decode=args.decode,
        temperature=1.0 if args.temperature is None else args.temperature, beam=4 if args.beam is None else args.beam,
        grounding=args.grounding, env_dropout=args.env_dropout, seed=args.seed,
    )
    validate(config, source="langnav data augment")
    check_writable(args.out)  # before the speaker runs, not after
    world = lambda conn, r2r: {"--connectivity": _files(conn, "*_connectivity.json"), "--r2r-dir": _files(r2r, "R2R_train.json") + _files(r2r, "R2R_val_seen.json")}  # noqa: E731
    check_distinct({"--speaker": args.speaker, **world(args.connectivity, args.r2r_dir)}, {"--out": args.out})
    if args.connectivity is None or args.r2r_dir is None:  # the speaker run's own world files are read too
        from langnav.tasks.speaker.task import load_speaker

        data = load_speaker(args.speaker)[0].data
        if data.world == "real":
            own = world(None if args.connectivity else data.connectivity and Path(data.connectivity), None if args.r2r_dir else data.r2r_dir and Path(data.r2r_dir))
            check_distinct({f"{flag} of the speaker run": files for flag, files in own.items()}, {"--out": args.out})
    t0 = time.perf_counter()
    items = augment(args.speaker, config, connectivity=str(args.connectivity) if args.connectivity else None, r2r_dir=str(args.r2r_dir) if args.r2r_dir else None, progress=True)
    write_augmented(args.out, items)
    n = sum(len(it["instructions"]) for it in items)
    load_r2r(args.out)  # the file must read back as R2R
    print(f"wrote {len(items)} routes, {n} instructions to {args.out} in {time.perf_counter() - t0:.1f} s")
    print(f"example: {items[0]['instructions'][0]}")
    return 0


def run_hzg(args: argparse.Namespace) -> int:
    """Body of ``langnav data hzg``."""
    import numpy as np
    import torch

    from langnav.config import apply_overrides, load_yaml_overrides, parse_set, validate
    from langnav.io import check_distinct, check_writable
    from langnav.resources import preset_path
    from langnav.tasks.objectnav.hzg import HZGConfig, build_hzg, draw_room_graph, load_hzg, save_hzg
    from langnav.tasks.objectnav.task import ObjectNavConfig, ObjectNavTask

    config = HZGConfig(k=args.k, walks_per_house=args.walks, walk_steps=args.steps, min_count=args.min_count, seed=args.seed)
    validate(config, source="langnav data hzg")
    if args.agent and (args.preset or args.overrides):
        raise LangnavError("--agent explores the houses of the agent's own run: give either --agent or --preset / --set")
    picture = args.out.with_suffix(".png")
    if picture.name == args.out.name:
        raise LangnavError(f"{args.out}: --out names the graph's JSON, and its picture goes beside it as {picture.name}: give --out another suffix (e.g. .json)")
    check_writable(args.out)
    check_writable(picture)
    check_distinct({"--agent": args.agent}, {"--out": args.out, f"the picture beside --out ({picture.name})": picture})
    t0 = time.perf_counter()
    walks = None
    if args.agent:
        task, model = ObjectNavTask.from_checkpoint(args.agent)
        train = task.splits["train"]
        n = min(len(train), config.walks_per_house * len(task.data.split_houses["train"]))
        picked = [train[i] for i in np.random.default_rng(config.seed).choice(len(train), n, replace=False)]
        with torch.no_grad():
            env, _ = task.rollout(*task.episode_arrays(picked), task.greedy(model, n))
        walks = env.trajectory_poses()
    else:
        cfg = ObjectNavConfig()
        if args.preset:
            path = preset_path("objectnav", args.preset)
            apply_overrides(cfg, load_yaml_overrides(path), source=str(path))
        apply_overrides(cfg, parse_set(args.overrides), source="--set")
        cfg.model.graph = "none"  # the graph is what is being built
        task = ObjectNavTask(cfg)
        task.setup(None)
    graph = build_hzg(task, config, walks=walks)
    room = args.room
    if room is None:
        room = "kitchen" if "kitchen" in graph["adjacency"] else max(graph["adjacency"], key=lambda r: len(graph["adjacency"][r]))
    elif room not in graph["adjacency"]:
        raise LangnavError(f"--room {room!r}: no observation of that room type; observed: {', '.join(sorted(graph['adjacency']))}")
    save_hzg(graph, args.out)
    load_hzg(args.out)  # reads back
    draw_room_graph(graph, room, picture)
    zones = sum(len(z) for z in graph["zones"].values())
    print(
        f"{len(graph['houses'])} training houses, {graph['exploration']}: {graph['poses']} poses, {graph['observations']} observations -> {zones} zones "
        f"({len(graph['zones'])} room types x {config.k}), {len(graph['zone_edges'])} zone relations, {len(graph['object_edges'])} object relations, "
        f"{sum(len(e) for e in graph['adjacency'].values())} room-type co-occurrences"
    )
    print(f"wrote {args.out} and {picture} (the {room}) in {time.perf_counter() - t0:.1f} s")
    return 0


def _files(folder: Path | None, pattern: str) -> list[Path]:
    """The files of ``folder`` a command reads (none when the folder is not given or missing)."""
    return sorted(folder.glob(pattern)) if folder is not None and folder.is_dir() else []
