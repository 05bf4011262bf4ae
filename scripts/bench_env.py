"""Benchmark the world and batched environment; prints and writes a JSON of the figures.

Figures: ``load_cold_s`` / ``load_cached_s`` (connectivity folder to a ready environment with
geometry-only features, empty vs warm graph cache), ``steps_per_s_b{1,64,512}`` (agent-steps/s with
random navigable panoramic actions, every candidate's features gathered each step),
``steps_per_s_b512_panorama`` (the same plus each agent's 36-view geometry panorama),
``naive_steps_per_s_b512`` (a per-agent Python loop over networkx doing the same candidate work,
measured in this run) and ``speedup_vs_naive``, ``score_2349_s`` (validate and score 2,349 R2R
trajectories with every metric) and ``peak_rss_mb``.

Uses the 90 real Matterport graphs in ../shared/data when present, else generated graphs of
similar size (said in the output as ``"graphs"``).

    python scripts/bench_env.py --json bench_env.json
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchutil import report  # noqa: E402  (scripts/ is on sys.path when run as a script)

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"


def ready_env(connectivity: Path | None, generated):
    """Load graphs and build a panoramic env with geometry features (the timed unit of work)."""
    from langnav.env import BatchNavEnv, EnvConfig
    from langnav.features import GeometryFeatures
    from langnav.world import load_world

    world = load_world(connectivity) if connectivity else generated()
    env = BatchNavEnv(world, GeometryFeatures().table(world), EnvConfig(panorama=False))
    return world, env


def steps_per_s(env, batch: int, rng: np.random.Generator, *, seconds: float = 2.0, panorama: bool = False) -> float:
    """Agent-steps per second of random navigable actions at a given batch size."""
    env.config.panorama = panorama
    starts = rng.choice(np.flatnonzero(env.world.degree > 0), batch)
    obs = env.reset(starts)
    degree = env.world.degree
    steps, t0 = 0, time.perf_counter()
    while True:
        for _ in range(50):
            act = (rng.random(batch) * degree[obs["viewpoint"]]).astype(np.int64) + 1
            obs, _, _ = env.step(act)
            assert "cand_features" in obs
        steps += 50
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return batch * steps / elapsed


def naive_steps_per_s(world, batch: int, rng: np.random.Generator, *, seconds: float = 2.0) -> float:
    """The same work as a per-agent Python loop over networkx graphs."""
    graphs = [s.graph() for s in world.scans]
    pos = [{n: d["position"] for n, d in g.nodes(data=True)} for g in graphs]
    starts = rng.choice(np.flatnonzero(world.degree > 0), batch)
    agents = [(int(world.scan_of[g]), world.viewpoint_id(int(g)), 0.0) for g in starts]
    steps, t0 = 0, time.perf_counter()
    while True:
        new = []
        for s, vp, heading in agents:
            here = pos[s][vp]
            cands = []
            for nb in graphs[s].neighbors(vp):
                d = pos[s][nb] - here
                h = math.atan2(d[0], d[1])
                e = math.atan2(d[2], math.hypot(d[0], d[1]))
                dist = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
                cands.append((nb, math.sin(h - heading), math.cos(h - heading), math.sin(e), math.cos(e), dist))
            nb, *_ = cands[int(rng.integers(len(cands)))]
            d = pos[s][nb] - here
            new.append((s, nb, math.atan2(d[0], d[1])))
        agents = new
        steps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            return batch * steps / elapsed


def score_time(world, rng: np.random.Generator, num: int = 2349) -> tuple[float, str]:
    """Seconds to validate and score ``num`` random-agent trajectories with every metric."""
    from langnav.tasks.r2r.baselines import run_baseline
    from langnav.tasks.r2r.dataset import load_r2r
    from langnav.tasks.r2r.evaluate import evaluate_results
    from langnav.tasks.r2r.synthetic import routes_to_episodes
    from langnav.world.routes import sample_routes

    if (DATA / "r2r" / "R2R_train.json").exists():
        episodes = load_r2r(DATA / "r2r" / "R2R_train.json", world).episodes[:num]
        source = "R2R_train (first 2,349 instructions)"
    else:
        episodes = routes_to_episodes(world, sample_routes(world, num, rng), rng)
        source = "sampled routes"
    results = run_baseline("random", world, episodes, seed=0)
    t0 = time.perf_counter()
    evaluate_results(world, episodes, results, success_radius=3.0)
    return time.perf_counter() - t0, source


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument("--seconds", type=float, default=2.0, help="time per throughput measurement")
    args = parser.parse_args(argv)

    from langnav.world.generated import random_world

    connectivity = DATA / "connectivity" if (DATA / "connectivity").is_dir() else None
    generated = lambda: random_world(90, seed=0, cells=60, floors=2)  # noqa: E731  (~10.8k viewpoints)
    rng = np.random.default_rng(0)
    out: dict[str, object] = {"graphs": "90 real Matterport3D graphs" if connectivity else "90 generated graphs"}
    with tempfile.TemporaryDirectory() as cache:
        os.environ["LANGNAV_CACHE_DIR"] = cache
        t0 = time.perf_counter()
        ready_env(connectivity, generated)
        out["load_cold_s"] = time.perf_counter() - t0
        cached = []
        for _ in range(3):
            t0 = time.perf_counter()
            world, env = ready_env(connectivity, generated)
            cached.append(time.perf_counter() - t0)
        out["load_cached_s"] = min(cached)
    out["viewpoints"] = world.num_viewpoints
    for b in (1, 64, 512):
        out[f"steps_per_s_b{b}"] = steps_per_s(env, b, rng, seconds=args.seconds)
    out["steps_per_s_b512_panorama"] = steps_per_s(env, 512, rng, seconds=args.seconds, panorama=True)
    out["naive_steps_per_s_b512"] = naive_steps_per_s(world, 512, rng, seconds=args.seconds)
    out["speedup_vs_naive"] = out["steps_per_s_b512"] / out["naive_steps_per_s_b512"]
    out["score_2349_s"], out["score_source"] = score_time(world, rng)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report(out, args.json, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
