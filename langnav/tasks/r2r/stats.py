"""Dataset statistics of a world and its R2R splits (``langnav data stats``)."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

import numpy as np

from langnav.tasks.commands import Command, register_command
from langnav.tasks.kit.episodes import load_r2r
from langnav.text import tokenize
from langnav.world import World


def r2r_files(directory: Path) -> list[Path]:
    """``R2R_*.json`` files in a folder or its ``r2r/`` subfolder, sorted by split name."""
    files = sorted(directory.glob("R2R_*.json")) + sorted((directory / "r2r").glob("R2R_*.json"))
    return files


def world_stats(world: World) -> dict[str, float]:
    """Houses, viewpoints and edges per house (mean, min, max) and mean degree."""
    vps = np.array([s.num_viewpoints for s in world.scans])
    edges = np.array([len(s.edges) for s in world.scans])
    return {
        "houses": len(world.scans),
        "viewpoints_total": int(vps.sum()),
        "viewpoints_per_house_mean": float(vps.mean()),
        "viewpoints_per_house_min": int(vps.min()),
        "viewpoints_per_house_max": int(vps.max()),
        "edges_per_house_mean": float(edges.mean()),
        "mean_degree": float(world.degree.mean()),
    }


def split_stats(world: World, file: Path) -> dict[str, float]:
    """Paths, instructions, route length (m, steps), instruction length and vocabulary of a split."""
    data = load_r2r(file, world)
    paths = {}
    for e in data.episodes:
        paths.setdefault(e.path_id, e)
    lengths_m, steps = [], []
    for e in paths.values():
        g = np.array([world.global_index(e.scan, v) for v in e.path])
        lengths_m.append(float(world.distance(g[:-1], g[1:]).sum()) if len(g) > 1 else 0.0)
        steps.append(len(g) - 1)
    words = [len(tokenize(e.instruction)) for e in data.episodes]
    vocab = Counter(t for e in data.episodes for t in tokenize(e.instruction))
    if not paths:  # an empty split (``[]``): counts of 0, no means or extremes
        return {"paths": 0, "instructions": 0, "houses": 0, "route_m_mean": None, "route_steps_mean": None, "route_steps_min": None,
                "route_steps_max": None, "instruction_words_mean": None, "vocabulary": 0, "vocabulary_min5": 0}  # fmt: skip
    return {
        "paths": len(paths),
        "instructions": len(data.episodes),
        "houses": len({e.scan for e in data.episodes}),
        "route_m_mean": float(np.mean(lengths_m)),
        "route_steps_mean": float(np.mean(steps)),
        "route_steps_min": int(np.min(steps)),
        "route_steps_max": int(np.max(steps)),
        "instruction_words_mean": float(np.mean(words)),
        "vocabulary": len(vocab),
        "vocabulary_min5": sum(1 for c in vocab.values() if c >= 5),
    }


def format_stats(title: str, stats: dict[str, float]) -> str:
    """Aligned ``key  value`` lines under a title."""
    width = max(len(k) for k in stats)
    lines = [title]
    for k, v in stats.items():
        lines.append(f"  {k.ljust(width)}  {v:.2f}" if isinstance(v, float) else f"  {k.ljust(width)}  {v}")
    return "\n".join(lines)


# ----- the command ---------------------------------------------------------------------------------
def add_stats_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``langnav data stats``."""
    p.add_argument("dir", type=Path, help="folder with connectivity/ and R2R_*.json (or r2r/R2R_*.json)")
    p.add_argument("--json", type=Path, default=None, help="also write the statistics as JSON")
    p.add_argument(
        "--probes", action="store_true",
        help="also the world probes (relation transfer, appearance shift, house identity) of a procedural set: "
        "its houses are built again from DIR/synth_config.json, which langnav data synth writes",
    )  # fmt: skip


def run_stats(args: argparse.Namespace) -> int:
    """Body of ``langnav data stats``."""
    from langnav.errors import LangnavError
    from langnav.io import check_distinct, check_writable, make_parents, write_json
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
    if args.probes:
        out["probes"] = world_probes(args.dir)
        print(format_stats("world probes (issue 34's thresholds in docs/results/world.md)", out["probes"]))
    if args.json:
        write_json(make_parents(args.json), out, indent=2)
    return 0


def world_probes(directory: Path) -> dict[str, float]:
    """The ground-truth probes of a procedural set (:mod:`langnav.world.houses.probes`), its houses
    built again from the ``synth_config.json`` its export wrote; unseen = val_unseen + test."""
    import json

    from langnav.errors import DataError
    from langnav.world.houses.probes import world_probes as probes
    from langnav.world.houses.synth import SynthConfig, build_houses

    file = directory / "synth_config.json"
    if not file.is_file():
        raise DataError("no synth_config.json: --probes reads a procedural set written by langnav data synth", file=directory)
    try:
        config = SynthConfig(**json.loads(file.read_text())["config"])
    except (ValueError, KeyError, TypeError) as err:
        raise DataError(f"not a synth config ({type(err).__name__}: {err})", file=file) from None
    out = probes(build_houses(config), seed=config.seed)
    return {k: out[k] for k in ("relation_pairs", "relation_transfer", "appearance_shift", "identity_full", "identity_goalseg")}


STATS = register_command(Command("stats", "print houses, graph sizes, route and instruction statistics", add_stats_arguments, run_stats, group="data"))
