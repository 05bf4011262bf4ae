"""Benchmark the procedural world: time and peak memory to generate N houses with everything.

"Everything" = floor plans, graphs with their dense arrays, objects, routes with instructions for
every split, the simulated-perception view features and per-view object boxes, and (timed
separately) the export in the real formats.

    python scripts/bench_synth.py --houses 100 --json bench_synth.json
    python scripts/bench_synth.py --houses 100 --priors langnav/world/houses/priors_homes.yaml --graph lattice

With ``--priors`` or ``--graph`` the shipped houses on the sparse graph are measured first, in the
same run, and the other world's generate + perceive time is printed as a ratio of theirs (issue
34: at most 2).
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
    parser.add_argument("--priors", default=None, help="a prior table (default: the shipped one)")
    parser.add_argument("--graph", default="sparse", choices=("sparse", "lattice"))
    parser.add_argument("--lattice-m", type=float, default=1.0)
    args = parser.parse_args(argv)
    if args.priors is None and args.graph == "sparse":
        out = measure(args.houses, args.seed)
    else:
        base = measure(args.houses, args.seed, export_too=False)
        out = measure(args.houses, args.seed, priors=args.priors, graph=args.graph, lattice_m=args.lattice_m)
        out["baseline_generate_perceive_s"] = base["houses_routes_instructions_s"] + base["perception_s"]
        out["baseline_viewpoints"] = base["viewpoints"]
        out["ratio_to_baseline"] = (out["houses_routes_instructions_s"] + out["perception_s"]) / out["baseline_generate_perceive_s"]
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report(out, args.json, indent=2)
    return 0


def measure(houses: int, seed: int, *, priors: str | None = None, graph: str = "sparse", lattice_m: float = 1.0, export_too: bool = True) -> dict[str, object]:
    """Times of one world: houses, routes and instructions; perception; export."""
    from langnav.features.procedural import ProceduralFeatures
    from langnav.world.houses.synth import SynthConfig, build, export

    out: dict[str, object] = {"houses": houses, "priors": priors or "shipped", "graph": graph}
    t0 = time.perf_counter()
    data = build(SynthConfig(houses=houses, seed=seed, priors=priors, graph=graph, lattice_m=lattice_m))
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
    if export_too:
        with tempfile.TemporaryDirectory() as tmp:
            t2 = time.perf_counter()
            export(data, tmp)
            out["export_s"] = time.perf_counter() - t2
    return out


if __name__ == "__main__":
    sys.exit(main())
