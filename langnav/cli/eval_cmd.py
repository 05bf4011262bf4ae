"""``langnav eval r2r``: score a results file, or run a baseline agent and score it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from langnav.errors import LangnavError


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``eval`` and its tasks."""
    p = sub.add_parser("eval", help="evaluate agents or results files")
    tasks = p.add_subparsers(dest="task", metavar="TASK", required=True)
    r2r = tasks.add_parser(
        "r2r",
        help="score an R2R results file or run a baseline agent",
        description=(
            "Score an R2R results file (--results FILE) or run a baseline agent (--agent) and write "
            "its results to --results. Real data: --data R2R_x.json --connectivity DIR. Without "
            "--connectivity, runs on generated fixture graphs with sampled routes."
        ),
    )
    r2r.add_argument("--results", type=Path, help="results file to score, or (with --agent) to write")
    r2r.add_argument("--agent", choices=("stop", "random", "shortest"), help="run this baseline agent instead of reading results")
    r2r.add_argument("--data", type=Path, help="R2R JSON with the episodes (e.g. R2R_val_seen.json)")
    r2r.add_argument("--connectivity", type=Path, help="folder of <scan>_connectivity.json files")
    r2r.add_argument("--metrics", type=Path, help="write the metrics JSON here")
    r2r.add_argument("--success-radius", type=float, default=None, help="success radius in metres (default 3.0)")
    r2r.add_argument("--allow-partial", action="store_true", help="score the instr_ids present, report missing/unknown ones")
    r2r.add_argument("--skip-invalid", action="store_true", help="skip (and count) invalid records of --data instead of failing")
    r2r.add_argument("--seed", type=int, default=0, help="seed of the random agent and of generated graphs")
    r2r.add_argument("--gen-scans", type=int, default=8, help="generated graphs when no --connectivity is given")
    r2r.add_argument("--gen-episodes", type=int, default=500, help="sampled routes when no --data is given")
    r2r.add_argument("--no-cache", action="store_true", help="do not use the on-disk graph cache")
    r2r.set_defaults(func=run_eval_r2r)


def run_eval_r2r(args: argparse.Namespace) -> int:
    """Body of ``langnav eval r2r``."""
    from langnav.tasks.r2r.baselines import run_baseline
    from langnav.tasks.r2r.config import R2RTaskConfig
    from langnav.tasks.r2r.dataset import load_r2r
    from langnav.tasks.r2r.evaluate import evaluate_results, format_table
    from langnav.tasks.r2r.results import load_results, write_results

    config = R2RTaskConfig()
    if args.success_radius is not None:
        if not args.success_radius > 0:
            raise LangnavError("--success-radius must be positive")
        config.success_radius = args.success_radius
    if args.agent is None and args.results is None:
        raise LangnavError("give --results FILE to score, or --agent stop|random|shortest to run a baseline")
    world, episodes, source = _load_episodes(args)
    if args.agent:
        results = run_baseline(args.agent, world, episodes, config, seed=args.seed)
        if args.results:
            write_results(args.results, results)
            print(f"wrote {len(results)} trajectories to {args.results}")
        file = f"<{args.agent} agent>"
    else:
        results = load_results(args.results)
        file = str(args.results)
    if any(not e.has_reference for e in episodes):
        print(f"{source}: no reference paths (test split); results written, nothing to score")
        return 0
    ev = evaluate_results(world, episodes, results, success_radius=config.success_radius, file=file, allow_partial=args.allow_partial)
    if ev.missing or ev.unknown:
        print(f"scored {len(ev.instr_ids)} trajectories; {len(ev.missing)} instr_ids of the data had none, {len(ev.unknown)} were not in the data")
    title = f"R2R evaluation: {args.agent + ' agent' if args.agent else args.results} on {source} (success radius {config.success_radius:g} m)"
    print(format_table(ev.summary, title))
    if args.metrics:
        args.metrics.parent.mkdir(parents=True, exist_ok=True)
        args.metrics.write_text(json.dumps(ev.summary, indent=2) + "\n")
        print(f"wrote metrics to {args.metrics}")
    return 0


def _load_episodes(args: argparse.Namespace):
    """World and episodes from real data flags, or generated graphs with sampled routes."""
    from langnav.tasks.r2r.dataset import load_r2r
    from langnav.tasks.r2r.synthetic import routes_to_episodes
    from langnav.world import load_world
    from langnav.world.generated import random_world
    from langnav.world.routes import sample_routes

    if args.connectivity is None:
        if args.data is not None:
            raise LangnavError("--data needs --connectivity DIR (the graphs of its scans)")
        world = random_world(args.gen_scans, seed=args.seed)
        routes = sample_routes(world, args.gen_episodes, np.random.default_rng(args.seed))
        return world, routes_to_episodes(world, routes, np.random.default_rng(args.seed)), f"{args.gen_scans} generated graphs"
    if args.data is None:
        raise LangnavError("--connectivity needs --data R2R_x.json (the episodes to evaluate)")
    world = load_world(args.connectivity, cache=not args.no_cache)
    data = load_r2r(args.data, world, skip_invalid=args.skip_invalid)
    if data.skipped:
        print(f"skipped {len(data.skipped)} invalid records of {args.data}; first: {data.skipped[0]}")
    if not data.episodes:
        raise LangnavError(f"{args.data}: no episodes")
    return world, data.episodes, str(args.data)
