"""Share of the objects a procedural-house speaker names that are really on or beside the route.

    python scripts/check_speaker_landmarks.py --speaker RUN/checkpoints/best.pt [--split test] [--json out.json]

The speaker describes every route of the split (greedy or beam, with its landmark bias); each named object category is checked
against the house annotations (``langnav.tasks.speaker.landmarks``), and again requiring a colour
it names to match (the perception features carry no colour, so colours can only be guessed).
The same check on the annotator's own reference instructions is printed beside it for scale.

Default splits: val_seen, val_unseen and test. The speaker chose its checkpoint on one of them (its
``train.select_metric``, val_unseen BLEU by default): that split is shown but marked, and the
figure to report is test's. Each share has a 95 % percentile bootstrap interval over routes (the
named objects of one instruction are not independent, so routes are resampled, the share a ratio of
sums; 10,000 resamples, seeded).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch


def route_interval(per_route: np.ndarray, resamples: int = 10_000) -> tuple[float, float]:
    """95 % percentile bootstrap interval of sum(grounded) / sum(mentioned) over routes
    (``per_route``: one row (grounded, mentioned) per route)."""
    from scipy.stats import bootstrap

    if per_route[:, 1].sum() == 0:
        return float("nan"), float("nan")
    per_route = per_route.astype(np.float64)
    res = bootstrap((per_route[:, 0], per_route[:, 1]), lambda g, m, axis=-1: g.sum(axis) / np.maximum(m.sum(axis), 1), paired=True, vectorized=True,
                    n_resamples=resamples, method="percentile", random_state=0)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speaker", type=Path, required=True)
    parser.add_argument("--split", action="append", help="splits to check (default val_seen, val_unseen and test)")
    parser.add_argument("--beam", type=int, default=0, help="beam search instead of greedy decoding")
    parser.add_argument("--grounding", type=float, action="append", help="landmark bias weight, repeatable: one row each (default: the speaker's config)")
    parser.add_argument("--json", type=Path, help="write the figures here, and the table beside it (.md)")
    args = parser.parse_args(argv)

    from langnav.tasks.speaker.landmarks import LandmarkCheck
    from langnav.tasks.speaker.metrics import bleu4
    from langnav.tasks.speaker.task import DEFAULT_EVAL_SPLITS, load_speaker_task

    task, model = load_speaker_task(args.speaker, args.split)  # default: val_seen, val_unseen and test, those the run has
    splits = args.split or [s for s in DEFAULT_EVAL_SPLITS if s in task.splits]
    chosen_on = str(task.config.train.select_metric).split("/")[0]
    from langnav.errors import LangnavError

    try:
        task.check_outputs({"--json": args.json, "--json (its table)": args.json.with_suffix(".md") if args.json else None}, {"--speaker": args.speaker})  # nor a file the speaker run reads
    except LangnavError as err:
        raise SystemExit(str(err)) from None
    if not task.data.houses:
        raise SystemExit(f"{args.speaker}: the landmark check needs a speaker of the procedural houses")
    rows: dict[str, dict] = {}
    for weight in args.grounding or [model.config.grounding]:
        out = rows[f"grounding {weight:g}"] = {}
        for split in splits:
            data = task.splits[split]
            with torch.no_grad():
                hyps = task.describe(model, data, beam=args.beam, grounding=weight)
            ref_paths = [p for p, refs in zip(data.paths, data.references) for _ in refs]
            ref_texts = [r for refs in data.references for r in refs]
            per_route = np.array([(c.grounded, c.mentioned) for c in (task.landmark_check([p], [h]) for p, h in zip(data.paths, hyps))], dtype=np.int64)
            s = LandmarkCheck(mentioned=int(per_route[:, 1].sum()), grounded=int(per_route[:, 0].sum()))  # the split's totals
            ci = route_interval(per_route)
            sc = task.landmark_check(data.paths, hyps, with_colour=True)
            r = task.landmark_check(ref_paths, ref_texts)
            rc = task.landmark_check(ref_paths, ref_texts, with_colour=True)
            out[split] = {
                "routes": len(data.paths), "beam": args.beam, "grounding": weight,
                "speaker_mentions": s.mentioned, "speaker_grounded": s.grounded, "speaker_share": round(s.share, 4),
                "speaker_share_interval": {"mean": s.share, "low": ci[0], "high": ci[1], "method": "percentile bootstrap over routes"},
                "chosen_on": split == chosen_on,
                "speaker_share_with_colour": round(sc.share, 4), "speaker_BLEU": round(bleu4(hyps, data.references), 2),
                "reference_mentions": r.mentioned, "reference_share": round(r.share, 4), "reference_share_with_colour": round(rc.share, 4),
            }
            mark = " (the split the speaker chose its checkpoint on: not a figure to report)" if split == chosen_on else ""
            print(f"grounding {weight:g}, {split}{mark}: speaker {s.grounded}/{s.mentioned} = {100 * s.share:.1f}% [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] of named objects on or beside the route "
                  f"({100 * sc.share:.1f}% when a colour it names must match too); reference instructions {100 * r.share:.1f}% "
                  f"({100 * rc.share:.1f}%); speaker BLEU-4 {bleu4(hyps, data.references):.1f}")
    shown = [sp for sp in splits if sp != chosen_on]
    lines = [
        f"Speaker landmarks ({args.speaker}; {'greedy' if not args.beam else f'beam {args.beam}'}): the share (%) of the objects the speaker names that lie on or beside "
        f"the route, 95 % percentile bootstrap interval over routes; the checkpoint was chosen on {chosen_on} (not shown); references: the same check on the annotators' instructions.",
        "", "| decoding | split | BLEU-4 | landmarks on / beside the route | with colour too | objects named | references |", "|---|---|---|---|---|---|---|",
    ]
    for name, out in rows.items():
        for sp in shown:
            o, iv = out[sp], out[sp]["speaker_share_interval"]
            lines.append(f"| {name} | {sp} | {o['speaker_BLEU']:.1f} | {100 * iv['mean']:.1f} [{100 * iv['low']:.1f}, {100 * iv['high']:.1f}] | "
                         f"{100 * o['speaker_share_with_colour']:.1f} | {o['speaker_mentions']} | {100 * o['reference_share']:.1f} |")
    body = {"speaker": str(args.speaker), "selection": task.config.train.select_metric, "report": "test", "interval": "percentile bootstrap over routes", "rows": rows}
    print("\n".join(lines))
    if args.json:
        args.json.write_text(json.dumps(body, indent=2) + "\n")
        args.json.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
