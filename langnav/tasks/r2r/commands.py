"""The R2R tasks' command-line hooks: ``langnav eval r2r`` (score a results file, run a baseline
agent, or evaluate a follower checkpoint, optionally with pragmatic re-ranking) and the world flags
``langnav train r2r|speaker`` share (``--connectivity``, ``--r2r-dir``, ``--features``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from langnav.errors import LangnavError


def add_eval_options(r2r: argparse.ArgumentParser) -> None:
    """Flags of ``langnav eval r2r``."""
    r2r.description = (
        "Score an R2R results file (--results FILE) or run a baseline agent (--agent) and write "
        "its results to --results. Real data: --data R2R_x.json --connectivity DIR. Without "
        "--connectivity, runs on generated fixture graphs with sampled routes."
    )
    r2r.add_argument("--results", type=Path, help="results file to score, or (with --agent) to write")
    r2r.add_argument("--agent", choices=("stop", "random", "shortest"), help="run this baseline agent instead of reading results")
    r2r.add_argument("--checkpoint", type=Path, help="evaluate a trained follower (RUN/checkpoints/best.pt)")
    r2r.add_argument("--split", help="with --checkpoint: split to evaluate (R2R_<split>.json in --r2r-dir, or a split of the training data)")
    r2r.add_argument("--r2r-dir", type=Path, help="with --checkpoint: folder holding R2R_<split>.json")
    r2r.add_argument("--features", type=Path, help="with --checkpoint: TSV / HDF5 view features (default: as in training)")
    r2r.add_argument("--vocab", type=Path, help="with --checkpoint: vocabulary file to check against the checkpoint's")
    r2r.add_argument("--pragmatic", type=int, metavar="K", help="with --checkpoint and --speaker: re-rank K follower routes by the speaker")
    r2r.add_argument("--speaker", type=Path, help="speaker checkpoint for --pragmatic")
    r2r.add_argument("--lambda", dest="lam", type=float, default=0.95, help="speaker weight of --pragmatic (default 0.95)")
    r2r.add_argument("--lambda-sweep", help="with --pragmatic: also score these comma-separated λ on the same candidates (e.g. to choose λ on val_seen)")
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


def add_world_flags(p: argparse.ArgumentParser) -> None:
    """``--connectivity``, ``--r2r-dir``, ``--features`` of ``langnav train r2r|speaker``."""
    p.add_argument("--connectivity", type=Path, help="real R2R: folder of <scan>_connectivity.json")
    p.add_argument("--r2r-dir", type=Path, help="real R2R: folder with R2R_train.json and R2R_val_seen.json")
    p.add_argument("--features", type=Path, help="TSV / HDF5 view features (default: geometry-only on real R2R)")


def apply_world_flags(cfg, args: argparse.Namespace) -> None:
    """Point a config's ``data`` at real R2R when the world flags are given."""
    if args.connectivity or args.r2r_dir:
        if not (args.connectivity and args.r2r_dir):
            raise LangnavError("real R2R needs both --connectivity DIR and --r2r-dir DIR")
        cfg.data.world = "real"
        cfg.data.connectivity = str(args.connectivity)
        cfg.data.r2r_dir = str(args.r2r_dir)
    if args.features:
        cfg.data.features = str(args.features)


def run_eval_r2r(args: argparse.Namespace) -> int:
    """Body of ``langnav eval r2r``."""
    from langnav.tasks.r2r.baselines import run_baseline
    from langnav.tasks.r2r.config import R2RTaskConfig
    from langnav.tasks.r2r.evaluate import evaluate_results, format_table
    from langnav.tasks.r2r.results import load_results, write_results

    config = R2RTaskConfig()
    if args.success_radius is not None:
        if not args.success_radius > 0:
            raise LangnavError("--success-radius must be positive")
        config.success_radius = args.success_radius
    if args.checkpoint is not None:
        return _eval_checkpoint(args, config)
    if args.agent is None and args.results is None:
        raise LangnavError("give --results FILE to score, --agent stop|random|shortest to run a baseline, or --checkpoint")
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


def _eval_checkpoint(args: argparse.Namespace, config) -> int:
    """``langnav eval r2r --checkpoint``: greedy decoding of a trained follower on one split."""

    from langnav.tasks.r2r.evaluate import evaluate_results, format_table
    from langnav.tasks.r2r.follower_task import R2RFollowerTask, load_follower
    from langnav.tasks.r2r.results import write_results
    from langnav.text.vocab import Tokenizer

    if not args.split:
        raise LangnavError("--checkpoint needs --split NAME (e.g. val_unseen)")
    cfg, tokenizer, ckpt = load_follower(args.checkpoint)
    if args.vocab:
        Tokenizer.load(args.vocab).check(tokenizer.hash, file=str(args.checkpoint))
    if args.success_radius is not None:
        cfg.task.success_radius = config.success_radius
    task = R2RFollowerTask(cfg)
    if args.r2r_dir:
        file = args.r2r_dir / f"R2R_{args.split}.json"
        if not file.exists():
            found = sorted(p.stem[4:] for p in args.r2r_dir.glob("R2R_*.json"))
            raise LangnavError(f"{file}: no such split file (splits here: {', '.join(found) or 'none'})")
        connectivity = args.connectivity or (cfg.data.connectivity and Path(cfg.data.connectivity))
        if not connectivity:
            raise LangnavError("--r2r-dir needs --connectivity DIR")
        task.setup_files(connectivity, file, tokenizer, features=str(args.features) if args.features else cfg.data.features, split=args.split)
        source = str(file)
    else:
        if args.features:
            cfg.data.features = str(args.features)
        task.setup(None, splits=[args.split], tokenizer=tokenizer)
        source = f"{cfg.data.world} split {args.split}"
    task.check_checkpoint(ckpt["extra"], str(args.checkpoint))
    model = task.build_model()
    model.load_state_dict(ckpt["model"])
    data = task.splits[args.split]
    extra = sweep = None
    if args.pragmatic:
        results, extra, sweep = _pragmatic(task, model, data, args)
    else:
        results = task.predict(model, data)
    if args.results:
        write_results(args.results, results)
        print(f"wrote {len(results)} trajectories to {args.results}")
    if not all(e.has_reference for e in data.episodes):
        print(f"{source}: no reference paths; results written, nothing to score")
        return 0
    ev = evaluate_results(task.world, data.episodes, results, success_radius=cfg.task.success_radius, file=str(args.checkpoint))
    title = f"R2R evaluation: {args.checkpoint} on {source} ({task.feature_name})"
    summary = ev.summary
    if extra is not None:

        def score(trajectories: dict) -> dict:
            return evaluate_results(task.world, data.episodes, trajectories, success_radius=cfg.task.success_radius, file=str(args.checkpoint)).summary

        title += f", pragmatic K={args.pragmatic} λ={args.lam}, trajectories include the exploration"
        chosen = score(extra)
        print(format_table(chosen, "the chosen routes alone (as if the candidates were explored beforehand)"))
        summary = {**summary, "chosen_only": chosen}
        if sweep:
            for lam, (honest_l, chosen_l) in sweep.items():
                sweep[lam] = {**score(honest_l), "chosen_only": score(chosen_l)}
                print(f"λ={lam:g}: SR {sweep[lam]['SR']:.3f}, SPL {sweep[lam]['SPL']:.3f} (chosen routes alone: SPL {sweep[lam]['chosen_only']['SPL']:.3f})")
            summary["lambda_sweep"] = {f"{lam:g}": m for lam, m in sweep.items()}
    print(format_table(ev.summary, title))
    if args.metrics:
        args.metrics.parent.mkdir(parents=True, exist_ok=True)
        args.metrics.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"wrote metrics to {args.metrics}")
    return 0


def _pragmatic(task, model, data, args: argparse.Namespace):
    """Speaker re-ranking of K follower routes (langnav.tasks.speaker.pragmatic): the --lambda
    trajectories (honest, chosen alone) and those of every --lambda-sweep value."""
    from langnav.models.speaker import Speaker
    from langnav.tasks.speaker.pragmatic import rerank, score_candidates
    from langnav.tasks.speaker.routes import step_dim, view_dim
    from langnav.tasks.speaker.task import load_speaker

    if not args.speaker:
        raise LangnavError("--pragmatic needs --speaker RUN/checkpoints/best.pt")
    if args.pragmatic < 1:
        raise LangnavError(f"--pragmatic K needs K >= 1, not {args.pragmatic}")
    s_cfg, s_tok, s_ckpt = load_speaker(args.speaker)
    dim = task.features.shape[2]
    if s_ckpt["extra"].get("feature_dim") != dim:
        raise LangnavError(f"{args.speaker}: speaker built for {s_ckpt['extra'].get('feature_dim')}-d features, the follower's are {dim}-d")
    head = s_ckpt["model"].get("landmark_head.weight")  # scoring needs no landmark words
    speaker = Speaker(s_cfg.model, len(s_tok), step_dim(dim), view_dim(dim), bos_id=s_tok.bos_id, eos_id=s_tok.eos_id,
                      landmark_classes=0 if head is None else int(head.shape[0]))
    speaker.load_state_dict(s_ckpt["model"])
    try:
        lams = [float(x) for x in args.lambda_sweep.split(",")] if args.lambda_sweep else []
    except ValueError:
        raise LangnavError(f"--lambda-sweep takes comma-separated numbers, not {args.lambda_sweep!r}") from None
    scored = score_candidates(task, model, speaker, s_tok, data, k=args.pragmatic, seed=args.seed)
    honest, chosen = rerank(task.world, data, scored, args.lam)
    return honest, chosen, {lam: rerank(task.world, data, scored, lam) for lam in lams}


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
