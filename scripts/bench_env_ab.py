"""The batched env of this tree against the env of another commit, in one process.

    OMP_NUM_THREADS=1 python scripts/bench_env_ab.py --against bb8a527 [--rounds 8 --seconds 1.5]

``langnav/env/batch.py`` of the other commit is loaded beside the current one; both run
``bench_env.py``'s R2R-length workload (batch 512, random navigable actions, every agent restarted
through ``reset_agents`` after a random 6–15 steps, one observation per step) in alternating rounds, so both see the same machine state. Prints agent-steps/s per round (process
CPU time) and the median ratio current / other.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench_env import Stopwatch, steps_per_s  # scripts/ is on sys.path when run as a script

ROOT = Path(__file__).resolve().parents[1]


def load_other(commit: str):
    source = subprocess.run(["git", "show", f"{commit}:langnav/env/batch.py"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    folder = Path(tempfile.mkdtemp())
    path = folder / "batch_other.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("langnav.env._batch_other", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def rate(module, world, seconds: float, batch: int, seed: int) -> float:
    """:func:`bench_env.steps_per_s` (R2R-length episodes) of an env built from ``module``."""
    return steps_per_s(module.BatchNavEnv(world, None, module.EnvConfig()), batch, np.random.default_rng(seed), Stopwatch(), seconds=seconds)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", required=True, help="git commit whose langnav/env/batch.py is the baseline")
    p.add_argument("--connectivity", type=Path, default=ROOT.parent / "shared" / "data" / "connectivity")
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--seconds", type=float, default=1.5)
    p.add_argument("--batch", type=int, default=512)
    args = p.parse_args()
    from langnav.env import batch as current
    from langnav.world import load_world

    world = load_world(args.connectivity)
    other = load_other(args.against)
    ratios = []
    for r in range(args.rounds):
        old = rate(other, world, args.seconds, args.batch, r)
        new = rate(current, world, args.seconds, args.batch, r)
        ratios.append(new / old)
        print(f"round {r}: {args.against} {old / 1e6:.2f} M/s, this tree {new / 1e6:.2f} M/s, ratio {new / old:.3f}")
    print(f"median ratio this tree / {args.against}: {statistics.median(ratios):.3f} (min {min(ratios):.3f}, max {max(ratios):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
