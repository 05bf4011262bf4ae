"""``langnav eval r2r``: score a results file, run a baseline agent, or evaluate a follower
checkpoint, optionally with pragmatic re-ranking by a speaker run (reached through the registry).
The world flags of ``langnav train r2r|speaker`` are the kit's (:mod:`langnav.tasks.kit.world_flags`).

Every mode writes, with ``--episodes FILE``, the per-episode results of the scored episodes
(:mod:`langnav.tasks.kit.episode_results`, task ``r2r``): ids the ``instr_id``, one column per R2R
metric (NE … CLS) whose mean is the printed and ``--metrics`` figure, under one split named
``--split`` (``--checkpoint``), the ``--data`` file's name without ``R2R_`` and ``.json``
(``R2R_val_seen.json``: ``val_seen``), or ``generated`` (no ``--connectivity``). With
``--pragmatic`` the columns are the honest trajectories' (with the exploration; the summary's
top-level figures) and, under the prefix :data:`CHOSEN_PREFIX`, the chosen routes' alone (the
metrics JSON's ``chosen_only``); the ``--lambda-sweep`` values have none.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Annotated

import numpy as np

from langnav.config import Probability, Range, Seed, finite_float, flag_type, positive_float
from langnav.errors import LangnavError
from langnav.io import check_distinct, check_writable, make_parents, write_json
from langnav.tasks.kit.episode_results import EpisodeResults, write_episodes

DEFAULT_LAMBDA = 0.95
"""Speaker weight λ of ``--pragmatic`` (Fried et al. 2018)."""
MAX_PRAGMATIC = 100
"""Most follower routes ``--pragmatic K`` proposes per episode (each is a rollout and a speaker score)."""
MAX_GEN_SCANS = 1000
"""Most generated graphs of ``langnav eval r2r`` without ``--connectivity`` (about 3 ms each)."""
MAX_GEN_EPISODES = 200_000
"""Most sampled routes of ``langnav eval r2r`` without ``--data``."""
CHOSEN_PREFIX = "chosen_only/"
"""``--pragmatic --episodes``: the prefix of the chosen-routes-alone columns (``chosen_only/SR``
has the mean ``chosen_only.SR`` of the metrics JSON)."""
GENERATED_SPLIT = "generated"
"""``--episodes`` without ``--connectivity``: the split name of the generated graphs' routes."""

NEEDS = (
    ("split", "--split", "checkpoint", "--checkpoint"),
    ("r2r_dir", "--r2r-dir", "checkpoint", "--checkpoint"),
    ("features", "--features", "checkpoint", "--checkpoint"),
    ("vocab", "--vocab", "checkpoint", "--checkpoint"),
    ("pragmatic", "--pragmatic", "checkpoint", "--checkpoint"),
    ("pragmatic", "--pragmatic", "speaker", "--speaker"),
    ("speaker", "--speaker", "pragmatic", "--pragmatic K"),
    ("lam", "--lambda", "pragmatic", "--pragmatic K"),
    ("lambda_sweep", "--lambda-sweep", "pragmatic", "--pragmatic K"),
    ("progress_weight", "--progress-weight", "pragmatic", "--pragmatic K"),
    ("skip_invalid", "--skip-invalid", "data", "--data"),
    ("no_cache", "--no-cache", "connectivity", "--connectivity"),
)
"""(flag, its name, the flag it needs, that one's name): ``langnav eval r2r`` flags that mean
nothing without another (so they are an error instead of being silently ignored)."""
EXCLUDES = (
    ("agent", "--agent", "checkpoint", "--checkpoint"),
    ("data", "--data", "checkpoint", "--checkpoint (give --r2r-dir and --split)"),
    ("allow_partial", "--allow-partial", "checkpoint", "--checkpoint"),
    ("allow_partial", "--allow-partial", "agent", "--agent (its results are complete)"),
    ("gen_scans", "--gen-scans", "connectivity", "--connectivity (the graphs are read, not generated)"),
    ("gen_scans", "--gen-scans", "checkpoint", "--checkpoint"),
    ("gen_episodes", "--gen-episodes", "connectivity", "--connectivity (the episodes come from --data)"),
    ("gen_episodes", "--gen-episodes", "checkpoint", "--checkpoint"),
)
"""(flag, its name, a flag it cannot go with, that one's name)."""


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
    r2r.add_argument("--features-missing", choices=("error", "zeros"), help="with --features: a viewpoint the file lacks is an error or zero features (default: as in training)")
    r2r.add_argument("--vocab", type=Path, help="with --checkpoint: vocabulary file to check against the checkpoint's")
    r2r.add_argument("--pragmatic", type=flag_type(Annotated[int, Range(ge=1, le=MAX_PRAGMATIC)]), metavar="K", help=f"with --checkpoint and --speaker: re-rank K (at most {MAX_PRAGMATIC}) follower routes by the speaker")
    r2r.add_argument("--speaker", type=Path, help="speaker checkpoint for --pragmatic")
    r2r.add_argument("--lambda", dest="lam", type=flag_type(Probability), default=None, help=f"speaker weight of --pragmatic, in [0, 1] (default {DEFAULT_LAMBDA})")
    r2r.add_argument("--lambda-sweep", help="with --pragmatic: also score these comma-separated λ on the same candidates (e.g. to choose λ on val_seen)")
    r2r.add_argument("--progress-weight", type=finite_float, default=None, metavar="MU", help="with --pragmatic and a follower with a progress monitor: add MU x its predicted progress at each route's end to the score")
    r2r.add_argument("--data", type=Path, help="R2R JSON with the episodes (e.g. R2R_val_seen.json)")
    r2r.add_argument("--connectivity", type=Path, help="folder of <scan>_connectivity.json files")
    r2r.add_argument("--metrics", type=Path, help="write the metrics JSON here")
    r2r.add_argument(
        "--episodes", type=Path, metavar="FILE",
        help="write the per-episode results here (ids: instr_ids; one column per R2R metric; split: --split, the --data file's name "
        f"without R2R_ and .json, or {GENERATED_SPLIT!r}; with --pragmatic also the chosen routes' alone, as {CHOSEN_PREFIX}SR, ...)",
    )  # fmt: skip
    r2r.add_argument("--success-radius", type=positive_float, default=None, help="success radius in metres (default 3.0)")
    r2r.add_argument("--allow-partial", action="store_true", help="score the instr_ids present, report missing/unknown ones")
    r2r.add_argument("--skip-invalid", action="store_true", help="skip (and count) invalid records of --data instead of failing")
    r2r.add_argument("--seed", type=flag_type(Seed), default=0, help="seed of the random agent and of generated graphs")
    r2r.add_argument("--gen-scans", type=flag_type(Annotated[int, Range(ge=1, le=MAX_GEN_SCANS)]), default=None, help=f"generated graphs when no --connectivity is given (default 8, at most {MAX_GEN_SCANS})")
    r2r.add_argument("--gen-episodes", type=flag_type(Annotated[int, Range(ge=1, le=MAX_GEN_EPISODES)]), default=None, help=f"sampled routes when no --connectivity is given (default 500, at most {MAX_GEN_EPISODES})")
    r2r.add_argument("--no-cache", action="store_true", help="do not use the on-disk graph cache")


def run_eval(args: argparse.Namespace) -> int:
    """Body of ``langnav eval r2r``."""
    from langnav.tasks.kit.evaluate import evaluate_results, format_table
    from langnav.tasks.kit.results import load_results, write_results
    from langnav.tasks.kit.route_config import R2RTaskConfig
    from langnav.tasks.r2r.baselines import run_baseline

    check_flags(args)
    args.lam = DEFAULT_LAMBDA if args.lam is None else args.lam
    config = R2RTaskConfig()
    if args.success_radius is not None:
        config.success_radius = args.success_radius
    if args.checkpoint is not None:
        return _eval_checkpoint(args, config)
    if args.agent is None and args.results is None:
        raise LangnavError("give --results FILE to score, --agent stop|random|shortest to run a baseline, or --checkpoint")
    world, episodes, source = _load_episodes(args)
    if args.agent:
        results = run_baseline(args.agent, world, episodes, config, seed=args.seed)
        if args.results:
            write_results(make_parents(args.results), results)
            print(f"wrote {len(results)} trajectories to {args.results}")
        file = f"<{args.agent} agent>"
    else:
        results = load_results(args.results)
        file = str(args.results)
    if any(not e.has_reference for e in episodes):
        print(f"{source}: no reference paths (test split); results written, nothing to score{_unwritten(args)}")
        return 0
    ev = evaluate_results(world, episodes, results, success_radius=config.success_radius, file=file, allow_partial=args.allow_partial)
    if ev.missing or ev.unknown:
        print(f"scored {len(ev.instr_ids)} trajectories; {len(ev.missing)} instr_ids of the data had none, {len(ev.unknown)} were not in the data")
    title = f"R2R evaluation: {args.agent + ' agent' if args.agent else args.results} on {source} (success radius {config.success_radius:g} m)"
    print(format_table(ev.summary, title))
    if args.metrics:
        write_json(make_parents(args.metrics), ev.summary, indent=2)
        print(f"wrote metrics to {args.metrics}")
    _write_episodes(args, episode_split(args), ev.episode_results(record=file))
    return 0


def check_flags(args: argparse.Namespace) -> None:
    """Flags that need another (:data:`NEEDS`) or cannot go with one (:data:`EXCLUDES`), the
    numbers of ``--lambda-sweep``, and output paths that cannot be written or that name an input
    or each other: one clear error before any work."""
    given = lambda dest: getattr(args, dest) not in (None, False)
    for dest, flag, other, other_flag in NEEDS:
        if given(dest) and not given(other):
            raise LangnavError(f"{flag} needs {other_flag}")
    for dest, flag, other, other_flag in EXCLUDES:
        if given(dest) and given(other):
            raise LangnavError(f"{flag} is not used with {other_flag}")
    if given("checkpoint") and given("connectivity") and not given("r2r_dir"):
        raise LangnavError("--connectivity with --checkpoint is read only with --r2r-dir (without it the run's own world and episodes are used)")
    lambda_sweep(args.lambda_sweep)
    results_out = bool(args.results and (args.agent or args.checkpoint))  # --results is an output only then
    outputs = {"--metrics": args.metrics, "--episodes": args.episodes, "--results": args.results if results_out else None}
    for flag, path in outputs.items():
        if path:
            try:
                check_writable(path)
            except LangnavError as err:
                raise LangnavError(f"{flag}: {err}") from None
    inputs = {flag: getattr(args, dest) for dest, flag in (("checkpoint", "--checkpoint"), ("speaker", "--speaker"), ("data", "--data"), ("vocab", "--vocab"), ("features", "--features"))}
    inputs["--results"] = None if results_out else args.results
    inputs["--connectivity"] = sorted(args.connectivity.glob("*_connectivity.json")) if args.connectivity and args.connectivity.is_dir() else None
    inputs["--r2r-dir"] = args.r2r_dir / f"R2R_{args.split}.json" if args.r2r_dir and args.split else None  # the file it reads
    check_distinct(inputs, outputs)


def episode_split(args: argparse.Namespace) -> str:
    """The split name of ``--episodes`` (see the module docstring)."""
    if args.checkpoint is not None:
        return args.split
    if args.connectivity is None:
        return GENERATED_SPLIT
    stem = Path(args.data).name.removesuffix(".json")
    return stem.removeprefix("R2R_") or stem


def _write_episodes(args: argparse.Namespace, split: str, results: EpisodeResults) -> None:
    """``--episodes``: write ``results`` as the per-episode results of ``split``."""
    if args.episodes:
        write_episodes(make_parents(args.episodes), "r2r", {split: results})
        print(f"wrote the per-episode results to {args.episodes}")


def _unwritten(args: argparse.Namespace) -> str:
    """`` (--metrics and --episodes not written)`` when they were asked for, for a split without references."""
    flags = [flag for flag, path in (("--metrics", args.metrics), ("--episodes", args.episodes)) if path]
    return f" ({' and '.join(flags)} not written)" if flags else ""


def lambda_sweep(text: str | None) -> list[float]:
    """The λ values of ``--lambda-sweep`` (comma-separated, each in [0, 1])."""
    if not text:
        return []
    try:
        lams = [float(x) for x in text.split(",")]
    except ValueError:
        raise LangnavError(f"--lambda-sweep takes comma-separated numbers, not {text!r}") from None
    bad = [x for x in lams if not 0 <= x <= 1]  # NaN fails this too
    if bad:
        raise LangnavError(f"--lambda-sweep values must be in [0, 1], got {bad[0]!r}")
    return lams


def _eval_checkpoint(args: argparse.Namespace, config) -> int:
    """``langnav eval r2r --checkpoint``: greedy decoding of a trained follower on one split."""
    from langnav.tasks.base import load_run
    from langnav.tasks.kit.evaluate import Evaluation, evaluate_results, format_table
    from langnav.tasks.kit.results import write_results
    from langnav.tasks.r2r.task import R2RFollowerTask
    from langnav.text.vocab import Tokenizer

    if not args.split:
        raise LangnavError("--checkpoint needs --split NAME (e.g. val_unseen)")
    run = load_run(args.checkpoint, R2RFollowerTask, "an R2R follower")
    cfg, tokenizer, extra = run.task.config, run.tokenizer(), run.extra
    if args.vocab:
        Tokenizer.load(args.vocab).check(tokenizer.hash, file=str(args.checkpoint))
    if args.success_radius is not None:
        cfg.task.success_radius = config.success_radius
    task = R2RFollowerTask(cfg)
    task.check_outputs({"--metrics": args.metrics, "--episodes": args.episodes, "--results": args.results})  # never over a file the run reads
    if args.r2r_dir:
        file = args.r2r_dir / f"R2R_{args.split}.json"
        if not file.exists():
            found = sorted(p.stem[4:] for p in args.r2r_dir.glob("R2R_*.json"))
            raise LangnavError(f"{file}: no such split file (splits here: {', '.join(found) or 'none'})")
        connectivity = args.connectivity or (cfg.world.connectivity and Path(cfg.world.connectivity))
        if not connectivity:
            raise LangnavError("--r2r-dir needs --connectivity DIR")
        # Read here of the run's own inputs: its graphs and features unless a flag replaces them, and
        # its word vectors (the model is built with them before its weights are loaded).
        task.check_inputs(extra, str(args.checkpoint), keep={"world.connectivity", "world.features", "text.embeddings"}, replaced=_replaced(args))
        task.setup_files(connectivity, file, tokenizer, features=str(args.features) if args.features else cfg.world.features, split=args.split,
                         features_missing=args.features_missing or cfg.world.features_missing)  # fmt: skip
        source = str(file)
    else:
        # The run's world, episodes and augmented data are read as it trained (the vocabulary comes
        # from the checkpoint, so text.vocab is not); its features unless --features replaces them.
        task.check_inputs(extra, str(args.checkpoint), replaced={"text.vocab", *(["world.features"] if args.features else [])})
        if args.features:
            cfg.world.features = str(args.features)
        if args.features_missing:
            cfg.world.features_missing = args.features_missing
        task.setup(None, splits=[args.split], tokenizer=tokenizer)
        source = f"{cfg.world.source} split {args.split}"
    task.check_checkpoint(extra, str(args.checkpoint))
    model = run.load_model(task.build_model())
    data = task.splits[args.split]
    extra = sweep = None
    if args.pragmatic:
        results, extra, sweep = _pragmatic(task, model, data, args)
    else:
        results = task.predict(model, data)
    if args.results:
        write_results(make_parents(args.results), results)
        print(f"wrote {len(results)} trajectories to {args.results}")
    if not all(e.has_reference for e in data.episodes):
        print(f"{source}: no reference paths; results written, nothing to score{_unwritten(args)}")
        return 0

    def score(trajectories: dict) -> Evaluation:
        return evaluate_results(task.world, data.episodes, trajectories, success_radius=cfg.task.success_radius, file=str(args.checkpoint))

    ev = score(results)
    title = f"R2R evaluation: {args.checkpoint} on {source} ({task.feature_name})"
    summary, per_episode = ev.summary, ev.episode_results(record=f"{args.checkpoint} on {source}")
    if extra is not None:
        title += f", pragmatic K={args.pragmatic} λ={args.lam}" + (f" μ={args.progress_weight:g}" if args.progress_weight else "") + ", trajectories include the exploration"
        chosen = score(extra)
        print(format_table(chosen.summary, "the chosen routes alone (as if the candidates were explored beforehand)"))
        summary = {**summary, "chosen_only": chosen.summary}
        per_episode = _with_chosen(per_episode, chosen.episode_results(prefix=CHOSEN_PREFIX))
        if sweep:
            for lam, (honest_l, chosen_l) in sweep.items():
                sweep[lam] = {**score(honest_l).summary, "chosen_only": score(chosen_l).summary}
                print(f"λ={lam:g}: SR {sweep[lam]['SR']:.3f}, SPL {sweep[lam]['SPL']:.3f} (chosen routes alone: SPL {sweep[lam]['chosen_only']['SPL']:.3f})")
            summary["lambda_sweep"] = {f"{lam:g}": m for lam, m in sweep.items()}
    print(format_table(ev.summary, title))
    if args.metrics:
        write_json(make_parents(args.metrics), summary, indent=2)
        print(f"wrote metrics to {args.metrics}")
    _write_episodes(args, args.split, per_episode)
    return 0


def _with_chosen(honest: EpisodeResults, chosen: EpisodeResults) -> EpisodeResults:
    """The honest trajectories' columns and the chosen routes' (the same episodes, in the same order)."""
    if honest.ids != chosen.ids:  # both score every episode of the split, in its order
        raise LangnavError(f"--pragmatic: the chosen routes were scored on other episodes ({len(chosen)}) than the trajectories ({len(honest)})")
    return EpisodeResults.of(honest.ids, {**honest.metrics, **chosen.metrics})


def _replaced(args: argparse.Namespace) -> set[str]:
    """The run's recorded inputs that ``--connectivity`` and ``--features`` replace (with ``--r2r-dir``)."""
    return {key for key, flag in (("world.connectivity", args.connectivity), ("world.features", args.features)) if flag}


def _pragmatic(task, model, data, args: argparse.Namespace):
    """Speaker re-ranking of K follower routes (the speaker task's ``score_routes`` and ``rerank``,
    reached through the registry): the --lambda trajectories (honest, chosen alone) and those of
    every --lambda-sweep value."""
    from langnav.tasks.base import load_run

    if not args.speaker:
        raise LangnavError("--pragmatic needs --speaker RUN/checkpoints/best.pt")
    run = load_run(args.speaker, "speaker", "a speaker")
    speaker = run.task
    lams = lambda_sweep(args.lambda_sweep)
    scored = speaker.score_routes(run, task, model, data, k=args.pragmatic, seed=args.seed)
    mu = args.progress_weight or 0.0
    if mu and scored.progress is None:
        raise LangnavError(f"--progress-weight: {args.checkpoint} has no progress monitor (train with model.progress_monitor=true)")
    honest, chosen = speaker.rerank(task.world, data, scored, args.lam, mu=mu)
    return honest, chosen, {lam: speaker.rerank(task.world, data, scored, lam, mu=mu) for lam in lams}


def _load_episodes(args: argparse.Namespace):
    """World and episodes from real data flags, or generated graphs with sampled routes."""
    from langnav.tasks.kit.episodes import load_r2r
    from langnav.tasks.r2r.synthetic import routes_to_episodes
    from langnav.world import load_world
    from langnav.world.generated import random_world
    from langnav.world.routes import sample_routes

    if args.connectivity is None:
        if args.data is not None:
            raise LangnavError("--data needs --connectivity DIR (the graphs of its scans)")
        scans = 8 if args.gen_scans is None else args.gen_scans
        episodes = 500 if args.gen_episodes is None else args.gen_episodes
        world = random_world(scans, seed=args.seed)
        routes = sample_routes(world, episodes, np.random.default_rng(args.seed))
        return world, routes_to_episodes(world, routes, np.random.default_rng(args.seed)), f"{scans} generated graphs"
    if args.data is None:
        raise LangnavError("--connectivity needs --data R2R_x.json (the episodes to evaluate)")
    world = load_world(args.connectivity, cache=not args.no_cache)
    data = load_r2r(args.data, world, skip_invalid=args.skip_invalid)
    if data.skipped:
        print(f"skipped {len(data.skipped)} invalid records of {args.data}; first: {data.skipped[0]}")
    if not data.episodes:
        raise LangnavError(f"{args.data}: no episodes")
    return world, data.episodes, str(args.data)
