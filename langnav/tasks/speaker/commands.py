"""The speaker's command-line hook ``langnav eval speaker``: BLEU-4, landmark grounding and the round trip of a trained speaker."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Annotated

from langnav.config import NonNegFloat, Range, flag_type
from langnav.errors import LangnavError


def add_eval_options(p: argparse.ArgumentParser) -> None:
    """Flags of ``langnav eval speaker``."""
    p.description = (
        "Describe every route of the splits with the speaker (greedy, or --beam K) and score corpus BLEU-4 "
        "against all references; on the procedural houses also the share of named objects on or beside the "
        "route. With --follower, the round trip: that follower's R2R metrics on the speaker's instructions "
        "and on one human instruction per route."
    )
    p.add_argument("--checkpoint", type=Path, required=True, help="speaker checkpoint (RUN/checkpoints/best.pt)")
    p.add_argument("--split", action="append", help="splits (default val_seen and val_unseen)")
    from langnav.tasks.speaker.augment import MAX_BEAM

    p.add_argument("--beam", type=flag_type(Annotated[int, Range(ge=0, le=MAX_BEAM)]), default=0, help=f"beam search with this width (at most {MAX_BEAM}) instead of greedy decoding (0)")
    p.add_argument("--grounding", type=flag_type(NonNegFloat), help="landmark bias weight of a speaker with a landmark head (default: the speaker's config)")
    p.add_argument("--follower", type=Path, help="follower checkpoint for the round trip")
    p.add_argument("--metrics", type=Path, help="write the metrics JSON here")
    p.add_argument("--results", type=Path, help="write the instructions (path_id, instruction, references) here")


def run_eval_speaker(args: argparse.Namespace) -> int:
    """Body of ``langnav eval speaker``."""
    import torch

    from langnav.io import check_distinct, check_writable, make_parents, write_json
    from langnav.tasks.r2r.follower_task import R2RFollowerTask, load_follower
    from langnav.tasks.speaker.metrics import bleu4
    from langnav.tasks.speaker.roundtrip import round_trip
    from langnav.tasks.speaker.task import load_speaker_task

    for path in (args.metrics, args.results):
        if path:
            check_writable(path)  # before the speaker runs, not after
    check_distinct({"--checkpoint": args.checkpoint, "--follower": args.follower}, {"--metrics": args.metrics, "--results": args.results})
    splits = args.split or ["val_seen", "val_unseen"]
    task, model = load_speaker_task(args.checkpoint, splits)
    task.check_outputs({"--metrics": args.metrics, "--results": args.results})  # nor a file the speaker run reads
    if args.grounding is not None and model.landmark_head is None:
        raise LangnavError(f"--grounding needs a speaker with a landmark head, and {args.checkpoint} has none")
    follower = ftask = None
    if args.follower is not None:
        fcfg, ftok, fckpt = load_follower(args.follower)
        if fcfg.data.world != task.config.data.world:
            raise LangnavError(f"{args.follower}: a follower of the {fcfg.data.world} world cannot walk {task.config.data.world} routes")
        ftask = R2RFollowerTask(fcfg)
        ftask.check_inputs(fckpt.get("extra"), str(args.follower), replaced={"text.vocab"})  # the follower's own world, episodes and features (its vocabulary is in the checkpoint)
        ftask.check_outputs({"--metrics": args.metrics, "--results": args.results})  # nor one the follower run reads
        ftask.setup(None, splits=splits, tokenizer=ftok)
        ftask.check_checkpoint(fckpt["extra"], str(args.follower))
        follower = ftask.build_model()
        follower.load_state_dict(fckpt["model"])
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
