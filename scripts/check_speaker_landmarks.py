"""Share of the objects a procedural-house speaker names that are really on or beside the route.

    python scripts/check_speaker_landmarks.py --speaker RUN/checkpoints/best.pt [--split val_unseen] [--json out.json]

The speaker describes every route of the split (greedy or beam, with its landmark bias); each named object category is checked
against the house annotations (``langnav.tasks.speaker.landmarks``), and again requiring a colour
it names to match (the perception features carry no colour, so colours can only be guessed).
The same check on the annotator's own reference instructions is printed beside it for scale.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speaker", type=Path, required=True)
    parser.add_argument("--split", action="append", help="splits to check (default val_seen and val_unseen)")
    parser.add_argument("--beam", type=int, default=0, help="beam search instead of greedy decoding")
    parser.add_argument("--grounding", type=float, help="landmark bias weight (default: the speaker's config)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)

    from langnav.tasks.speaker.landmarks import check_landmarks
    from langnav.tasks.speaker.metrics import bleu4
    from langnav.tasks.speaker.task import load_speaker_task

    splits = args.split or ["val_seen", "val_unseen"]
    task, model = load_speaker_task(args.speaker, splits)
    if not task.data.houses:
        raise SystemExit(f"{args.speaker}: the landmark check needs a speaker of the procedural houses")
    houses, categories, colours = task.data.houses, task.categories, task.colours
    world = task.data.world
    out = {}
    for split in splits:
        data = task.splits[split]
        with torch.no_grad():
            hyps = task.describe(model, data, beam=args.beam, grounding=args.grounding)
        speaker_items, reference_items = [], []
        for path, hyp, refs in zip(data.paths, hyps, data.references):
            scan = world.scan_name_of(int(path[0]))
            local = path - int(world.offsets[world.scan_index(scan)])
            speaker_items.append((scan, local, hyp))
            reference_items += [(scan, local, r) for r in refs]
        s = check_landmarks(houses, speaker_items, categories, colours, with_colour=False)
        sc = check_landmarks(houses, speaker_items, categories, colours)
        r = check_landmarks(houses, reference_items, categories, colours, with_colour=False)
        rc = check_landmarks(houses, reference_items, categories, colours)
        out[split] = {
            "routes": len(data.paths), "beam": args.beam, "grounding": args.grounding if args.grounding is not None else model.config.grounding,
            "speaker_mentions": s.mentioned, "speaker_grounded": s.grounded, "speaker_share": round(s.share, 4),
            "speaker_share_with_colour": round(sc.share, 4), "speaker_BLEU": round(bleu4(hyps, data.references), 2),
            "reference_mentions": r.mentioned, "reference_share": round(r.share, 4), "reference_share_with_colour": round(rc.share, 4),
        }
        print(f"{split}: speaker {s.grounded}/{s.mentioned} = {100 * s.share:.1f}% of named objects on or beside the route "
              f"({100 * sc.share:.1f}% when a colour it names must match too); reference instructions {100 * r.share:.1f}% "
              f"({100 * rc.share:.1f}%); speaker BLEU-4 {bleu4(hyps, data.references):.1f}")
    print(json.dumps(out))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
