"""Probe the structure of a set of procedural houses (issue 34): the properties the seeds' claims
depend on, measured from the ground truth on the shipped houses and on another prior table, over
several house seeds, each against its threshold.

* relation transfer — left / right relations of the 50 most frequent category pairs with a
  direction in the training houses hold in the unseen houses (``>= 0.80``, over at least 20 such
  pairs; RTNet);
* appearance shift — a room recogniser trained on the training houses loses on unseen houses
  (``>= 0.10``; SIL);
* house identity — one view names its house from its full features (``>= 0.90``) and not from the
  GoalSeg channels alone (``<= 0.30``).

Each probe is :mod:`langnav.world.houses.probes`; "unseen" is every held-out house (val_unseen and
test). Writes ``NAME.md`` / ``.json`` (``--name``, default ``world_probes``) to ``--out-dir``::

    python scripts/probe_houses.py --tables shipped,langnav/world/houses/priors_homes.yaml --seeds 0,1,2 --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from langnav.world.houses.priors import DEFAULT_PRIORS
from langnav.world.houses.probes import APPEARANCE_SHIFT, HOUSE_IDENTITY_FULL, HOUSE_IDENTITY_GOALSEG, world_probes
from langnav.world.houses.synth import SynthConfig, build_houses

RELATION_TRANSFER = 0.80
"""Issue 34's threshold for the relation-transfer probe."""
MIN_PAIRS = 20
"""Fewest pairs with a direction in training for the relation-transfer figure to mean anything."""
PROBES = (  # key, label, threshold, whether the figure must be at least (True) or at most (False) it
    ("relation_pairs", "pairs with a left / right direction in training (of the 50 asked)", MIN_PAIRS, True),
    ("relation_transfer", "relation transfer (their agreement in unseen houses)", RELATION_TRANSFER, True),
    ("appearance_shift", "appearance shift (room recogniser, seen − unseen)", APPEARANCE_SHIFT, True),
    ("identity_full", "house identity, full features", HOUSE_IDENTITY_FULL, True),
    ("identity_goalseg", "house identity, GoalSeg alone", HOUSE_IDENTITY_GOALSEG, False),
)


def probe(table: str | None, seed: int, houses: int) -> dict:
    """Every probe of one house set (``table`` None: the shipped priors)."""
    t = time.perf_counter()
    out = world_probes(build_houses(SynthConfig(houses=houses, seed=seed, priors=table)), seed=seed)
    return {**out, "seconds": time.perf_counter() - t}


def table_name(table: str | None) -> str:
    return "shipped" if table is None else Path(table).stem.replace("priors_", "")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tables", default=f"shipped,{DEFAULT_PRIORS.with_name('priors_homes.yaml')}", help="comma-separated prior tables (shipped: the default one)")
    p.add_argument("--seeds", default="0,1,2", help="house seeds (world.seed)")
    p.add_argument("--houses", type=int, default=60, help="houses per set (the tasks' default: 60)")
    p.add_argument("--out-dir", type=Path, default=None, help="write NAME.md and NAME.json here")
    p.add_argument("--name", default="world_probes")
    args = p.parse_args(argv)
    tables = [None if t == "shipped" else t for t in args.tables.split(",") if t]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    results: dict[str, dict[str, dict]] = {}
    for table in tables:
        name = table_name(table)
        results[name] = {}
        for seed in seeds:
            r = probe(table, seed, args.houses)
            results[name][str(seed)] = r
            print(f"[probe] {name} seed {seed}: " + ", ".join(f"{k} {r[k]:.3f}" for k, *_ in PROBES) + f" ({r['seconds']:.1f} s)", flush=True)
    lines = [
        f"World probes over house seeds {','.join(map(str, seeds))} ({args.houses} houses each; unseen = val_unseen + test): mean [min, max] over the seeds; "
        "a probe passes when every seed meets its threshold.",
        "",
        "| probe | threshold | " + " | ".join(results) + " |",
        "|---|---|" + "---|" * len(results),
    ]
    summary: dict[str, dict] = {}
    for key, label, threshold, at_least in PROBES:
        cells = []
        for name, per_seed in results.items():
            v = np.array([r[key] for r in per_seed.values()])
            ok = bool(np.all(v >= threshold) if at_least else np.all(v <= threshold))
            summary.setdefault(name, {})[key] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max()), "passes": ok}
            fmt = "{:.0f}" if key == "relation_pairs" else "{:.2f}"
            cells.append(f"{fmt.format(v.mean())} [{fmt.format(v.min())}, {fmt.format(v.max())}] {'passes' if ok else 'fails'}")
        lines.append(f"| {label} | {'≥' if at_least else '≤'} {(f'{threshold:.0f}' if key == 'relation_pairs' else f'{threshold:.2f}')} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    print("\n" + text)
    if args.out_dir is not None:
        args.out_dir.mkdir(parents=True, exist_ok=True)
        (args.out_dir / f"{args.name}.md").write_text(text)
        body = {"seeds": seeds, "houses": args.houses, "thresholds": {k: {"value": t, "at_least": a} for k, _, t, a in PROBES}, "summary": summary, "per_seed": results}
        (args.out_dir / f"{args.name}.json").write_text(json.dumps(body, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
