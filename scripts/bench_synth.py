"""Benchmark the procedural world: time and peak memory to generate N houses with everything.

"Everything" = floor plans, graphs with their dense arrays, objects, routes with instructions for
every split, the simulated-perception view features and per-view object boxes, and (timed
separately) the export in the real formats.

    python scripts/bench_synth.py --houses 100 --json bench_synth.json
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from benchutil import report  # noqa: E402  (scripts/ is on sys.path when run as a script)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--houses", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)

    from langnav.features.procedural import ProceduralFeatures
    from langnav.world.houses.synth import SynthConfig, build, export

    out: dict[str, object] = {"houses": args.houses}
    t0 = time.perf_counter()
    data = build(SynthConfig(houses=args.houses, seed=args.seed))
    out["houses_routes_instructions_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    world = data.world
    store = ProceduralFeatures(data.houses)
    store.table(world)  # ray casting, per-view object boxes and the feature vectors
    boxes = sum(len(store.boxes(h.name).objects) for h in data.houses)
    out["perception_s"] = time.perf_counter() - t1
    out["total_s"] = time.perf_counter() - t0
    out["viewpoints"] = world.num_viewpoints
    out["object_boxes"] = boxes
    out["routes"] = sum(len(v) for v in data.items.values())
    with tempfile.TemporaryDirectory() as tmp:
        t2 = time.perf_counter()
        export(data, tmp)
        out["export_s"] = time.perf_counter() - t2
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report(out, args.json, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
