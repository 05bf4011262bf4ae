"""``langnav data hzg``: build the heterogeneous zone graph (:mod:`~langnav.tasks.objectnav.scene_graph.hzg`)
from random walks in the object-search task's training houses, or from a trained agent's episodes.

It sits above the graph and the search task (:mod:`~langnav.tasks.objectnav.search.task`), which never
import it; :mod:`langnav.tasks.commands` finds it."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from langnav.config import field_flag
from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command
from langnav.tasks.objectnav.scene_graph.hzg import HZGConfig, build_hzg, draw_room_graph, load_hzg, save_hzg


def add_hzg_arguments(hz: argparse.ArgumentParser) -> None:
    """Flags of ``langnav data hzg`` (its numbers accept what the :class:`HZGConfig` fields they set accept)."""
    hflag = lambda name: field_flag(HZGConfig, name)  # noqa: E731
    hz.add_argument("--out", type=Path, required=True, help="HZG JSON to write (a picture of one room type's graph goes beside it, .png)")
    hz.add_argument("--k", type=hflag("k"), default=HZGConfig.k, help=f"zones per room type (default {HZGConfig.k})")
    hz.add_argument("--walks", type=hflag("walks_per_house"), default=HZGConfig.walks_per_house, help=f"random walks per training house (default {HZGConfig.walks_per_house})")
    hz.add_argument("--steps", type=hflag("walk_steps"), default=HZGConfig.walk_steps, help=f"panoramic steps per walk (default {HZGConfig.walk_steps})")
    hz.add_argument("--min-count", type=hflag("min_count"), default=HZGConfig.min_count, help=f"keep relations seen at least this often (default {HZGConfig.min_count})")
    hz.add_argument("--seed", type=hflag("seed"), default=0, help="seed of the walks and of k-means")
    hz.add_argument("--room", default=None, help="room type of the picture (default: kitchen, or the most connected room type observed when no kitchen was)")
    hz.add_argument("--agent", type=Path, help="explore with this object-search checkpoint's greedy episodes (--walks of them per training house) instead of random walks; its run's houses and detector are used")
    hz.add_argument("--reuse", action="store_true", help="keep --out when it exists and was built with these settings, for these houses and detector, by this code (else build it again)")
    hz.add_argument("--shuffle-log", action="store_true", help="permute the walks of the exploration log before building: a check that the file does not depend on their order (it is the same)")
    hz.add_argument("--preset", help="an objectnav preset whose houses and detector to use (default: the objectnav defaults)")
    hz.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="objectnav config override (e.g. task.detector=gt)")


def run_hzg(args: argparse.Namespace) -> int:
    """Body of ``langnav data hzg``."""
    import torch

    from langnav.config import apply_overrides, load_yaml_overrides, parse_set, validate
    from langnav.io import check_distinct, check_writable
    from langnav.resources import preset_path
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask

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
    if args.reuse and args.agent:
        raise LangnavError("--reuse keeps a graph of random walks; a graph of --agent episodes is built again each time")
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
        if args.reuse and _reusable(args.out, config, cfg):
            print(f"kept {args.out}: built with these settings, for these houses and detector, by this code")
            return 0
        task = ObjectNavTask(cfg)
        task.setup(None)
    graph = build_hzg(task, config, walks=walks, shuffle=args.shuffle_log)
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


def _reusable(path: Path, config: HZGConfig, cfg) -> bool:
    """Whether the HZG at ``path`` is what this command would build now (else says why it is rebuilt)."""
    from dataclasses import asdict

    from langnav.errors import DataError
    from langnav.tasks.objectnav.scene_graph.hzg import stale

    if not path.exists():
        return False
    try:
        graph = load_hzg(path)
    except DataError as err:
        print(f"building {path} again: {err}")
        return False
    why = stale(graph, cfg) or (None if graph.get("settings") == asdict(config) else f"it was built with other settings ({graph.get('settings')})")
    why = why or (None if graph.get("exploration") == "random walks" else f"it was built from {graph.get('exploration')}")
    if why:
        print(f"building {path} again: {why}")
    return why is None


HZG = register_command(Command("hzg", "build the heterogeneous zone graph of object search from exploration of its training houses", add_hzg_arguments, run_hzg, group="data"))
