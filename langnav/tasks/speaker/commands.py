"""The speaker's commands: ``langnav eval speaker`` (BLEU-4, landmark grounding and the round trip of a
trained speaker) and ``langnav data augment`` (speaker instructions for new routes)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Annotated

from langnav.config import NonNegFloat, Range, flag_type
from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command


def add_eval_options(p: argparse.ArgumentParser) -> None:
    """Flags of ``langnav eval speaker``."""
    p.description = (
        "Describe every route of the splits with the speaker (greedy, or --beam K) and score corpus BLEU-4 "
        "against all references; on the procedural houses also the share of named objects on or beside the "
        "route. With --follower, the round trip: that follower's R2R metrics on the speaker's instructions "
        "and on one human instruction per route."
    )
    p.add_argument("--checkpoint", type=Path, required=True, help="speaker checkpoint (RUN/checkpoints/best.pt)")
    p.add_argument("--split", action="append", help="splits (default val_seen, val_unseen and test, as langnav eval of every task)")
    from langnav.tasks.speaker.augment import MAX_BEAM

    p.add_argument("--beam", type=flag_type(Annotated[int, Range(ge=0, le=MAX_BEAM)]), default=0, help=f"beam search with this width (at most {MAX_BEAM}) instead of greedy decoding (0)")
    p.add_argument("--grounding", type=flag_type(NonNegFloat), help="landmark bias weight of a speaker with a landmark head (default: the speaker's config)")
    p.add_argument("--follower", type=Path, help="follower checkpoint for the round trip")
    p.add_argument("--metrics", type=Path, help="write the metrics JSON here")
    p.add_argument("--results", type=Path, help="write the instructions (path_id, instruction, references) here")


def run_eval(args: argparse.Namespace) -> int:
    """Body of ``langnav eval speaker``."""
    import torch

    from langnav.io import check_distinct, check_writable, make_parents, write_json
    from langnav.tasks.base import load_run
    from langnav.tasks.speaker.metrics import bleu4
    from langnav.tasks.speaker.roundtrip import round_trip
    from langnav.tasks.speaker.task import DEFAULT_EVAL_SPLITS, load_speaker_task

    for path in (args.metrics, args.results):
        if path:
            check_writable(path)  # before the speaker runs, not after
    check_distinct({"--checkpoint": args.checkpoint, "--follower": args.follower}, {"--metrics": args.metrics, "--results": args.results})
    task, model = load_speaker_task(args.checkpoint, args.split)  # default: the eval splits and the report split the run's data has
    splits = args.split or [s for s in DEFAULT_EVAL_SPLITS if s in task.splits]
    task.check_outputs({"--metrics": args.metrics, "--results": args.results})  # nor a file the speaker run reads
    if args.grounding is not None and model.landmark_head is None:
        raise LangnavError(f"--grounding needs a speaker with a landmark head, and {args.checkpoint} has none")
    follower = ftask = None
    if args.follower is not None:
        run = load_run(args.follower, "r2r", "an R2R follower")  # the follower task, through the registry
        ftask = run.task
        if ftask.config.world.source != task.config.world.source:
            raise LangnavError(f"{args.follower}: a follower of the {ftask.config.world.source} world cannot walk {task.config.world.source} routes")
        ftask.check_inputs(run.extra, str(args.follower), replaced={"text.vocab"})  # the follower's own world, episodes and features (its vocabulary is in the checkpoint)
        ftask.check_outputs({"--metrics": args.metrics, "--results": args.results})  # nor one the follower run reads
        ftask.setup(None, splits=splits, tokenizer=run.tokenizer())
        ftask.check_checkpoint(run.extra, str(args.follower))
        follower = run.load_model(ftask.build_model())
    out, rows = {}, {}
    for split in splits:
        data = task.splits[split]
        with torch.no_grad():
            hyps = task.describe(model, data, beam=args.beam, grounding=args.grounding)
        m: dict = {"routes": len(data.paths), "BLEU": bleu4(hyps, data.references), "length": sum(len(h.split()) for h in hyps) / max(1, len(hyps))}
        if task.data.houses:
            m["landmarks"] = task.landmark_share(data, hyps)
            m["landmarks_with_colour"] = task.landmark_share(data, hyps, with_colour=True)
        if follower is not None:
            m["round_trip"] = round_trip(ftask, follower, ftask.splits[split], dict(zip(data.path_ids, hyps)))
        out[split] = m
        rows[split] = [{"path_id": p, "instruction": h, "references": r} for p, h, r in zip(data.path_ids, hyps, data.references)]
        line = f"{split}: {len(hyps)} routes, BLEU-4 {m['BLEU']:.1f}, mean length {m['length']:.1f} words"
        if "landmarks" in m:
            line += f", landmarks on or beside the route {100 * m['landmarks']:.1f}%"
        if "round_trip" in m:
            rt = m["round_trip"]
            line += f"; round trip SR {rt['speaker']['SR']:.3f} (human instructions {rt['human']['SR']:.3f})"
        print(line)
    print(json.dumps(out))
    for path, obj in ((args.metrics, out), (args.results, rows)):
        if path:
            write_json(make_parents(path), obj, indent=1)
            print(f"wrote {path}")
    return 0


# ----- langnav data augment ------------------------------------------------------------------------
def add_augment_arguments(a: argparse.ArgumentParser) -> None:
    """Flags of ``langnav data augment`` (its numbers accept what the ``AugmentConfig`` fields they set accept)."""
    from langnav.config import field_flag
    from langnav.tasks.speaker.augment import AugmentConfig
    from langnav.world.houses.synth import MAX_ROUTES

    flag = lambda name: field_flag(AugmentConfig, name)  # noqa: E731
    a.add_argument("--speaker", type=Path, required=True, help="speaker checkpoint (RUN/checkpoints/best.pt)")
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


def run_augment(args: argparse.Namespace) -> int:
    """Body of ``langnav data augment``."""
    import time

    from langnav.config import validate
    from langnav.io import check_distinct, check_writable
    from langnav.tasks.kit.episodes import load_r2r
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

        cfg = load_speaker(args.speaker)[0]
        if cfg.world.source == "real":
            conn, r2r = cfg.world.connectivity, cfg.data.r2r_dir
            own = world(None if args.connectivity else conn and Path(conn), None if args.r2r_dir else r2r and Path(r2r))
            check_distinct({f"{flag} of the speaker run": files for flag, files in own.items()}, {"--out": args.out})
    t0 = time.perf_counter()
    items = augment(args.speaker, config, connectivity=str(args.connectivity) if args.connectivity else None, r2r_dir=str(args.r2r_dir) if args.r2r_dir else None, progress=True)
    write_augmented(args.out, items)
    from dataclasses import asdict

    from langnav.provenance import write_record
    from langnav.tasks.speaker.augment import AUGMENT_CODE

    command = " ".join(["langnav", "data", "augment", "--speaker", str(args.speaker), "--out", str(args.out), "--routes", str(args.routes), "--seed", str(args.seed)])
    write_record(args.out, command=command, settings=asdict(config), inputs={"speaker": args.speaker}, code=AUGMENT_CODE)
    n = sum(len(it["instructions"]) for it in items)
    load_r2r(args.out)  # the file must read back as R2R
    print(f"wrote {len(items)} routes, {n} instructions to {args.out} in {time.perf_counter() - t0:.1f} s")
    print(f"example: {items[0]['instructions'][0]}")
    return 0


def _files(folder: Path | None, pattern: str) -> list[Path]:
    """The files of ``folder`` a command reads (none when the folder is not given or missing)."""
    return sorted(folder.glob(pattern)) if folder is not None and folder.is_dir() else []


AUGMENT = register_command(Command("augment", "write speaker instructions for new routes in the training buildings (R2R format)", add_augment_arguments, run_augment, group="data"))
