"""Benchmark the world and batched environment; prints and writes a JSON of the figures.

Figures: ``load_cold_s`` / ``load_cached_s`` (connectivity folder to a ready environment with
geometry-only features, empty vs warm graph cache); ``steps_per_s_b{1,64,512}`` (agent-steps/s of
random navigable panoramic actions in R2R-length episodes: each agent restarts through
``reset_agents`` at a random viewpoint after a random 6–15 steps; one observation per step, the
restarts folded in: ``step(observe=False)``, ``reset_agents(..., observe=False)``, ``observe()``;
every candidate's features and visited flag gathered each step); ``steps_per_s_b512_panorama`` (the same plus each agent's 36-view
geometry panorama); ``steps_per_s_b512_long`` (500-step episodes, no partial resets) and
``long_vs_short_ratio`` (long / R2R-length: above 1 by whatever the restarts cost);
``steps_per_s_b512_10step`` (10-step episodes, all agents restarted together by ``reset``) and
``long_vs_10step_ratio`` (long / 10-step: episode length alone, 1 when the step cost does not grow
with the episode);
``naive_steps_per_s_b512`` (a per-agent Python loop over networkx doing the same work: candidate
features, a visited flag per candidate and the restarts, measured in this run) and
``speedup_vs_naive``; ``score_2349_s`` (validate and score 2,349 R2R trajectories with every
metric) and ``peak_rss_mb``. Throughputs count seconds of this process's CPU time, which equals
wall time on an idle machine and stays meaningful when other work shares the cores; ``cpu_share``
(CPU / wall seconds of the throughput loops, 1 when the benchmark had a core to itself) says how
contended the run was.

Uses the 90 real Matterport graphs in ../shared/data when present, else generated graphs of
similar size (said in the output as ``"graphs"``); ``--graph lattice`` uses instead the finer graph
object search and RoomNav walk: ``--houses`` houses with real structure (``world.priors=homes``) on
the 1 m lattice (``load_cold_s`` is then their generation, ``load_cached_s`` is not measured).

    python scripts/bench_env.py --json bench_env.json
    python scripts/bench_env.py --graph lattice --json bench_env_lattice.json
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


SHORT_EPISODE_STEPS = (6, 15)
"""Range of R2R-length episodes in actions (inclusive), drawn per agent and episode."""
LONG_EPISODE_STEPS = 500
"""Length of the long episodes, to show the per-step cost does not grow with the episode."""
SHORT_FULL_RESET_STEPS = 10
"""Length of the short episodes that compare with the long ones on episode length alone."""


class Stopwatch:
    """Process CPU time of the throughput loops (what the figures use) and their wall time, summed."""

    def __init__(self) -> None:
        self.cpu = self.wall = 0.0

    def start(self) -> None:
        """Start timing one loop."""
        self._cpu0, self._wall0 = time.process_time(), time.perf_counter()

    def elapsed(self) -> float:
        """CPU seconds since ``start``."""
        return time.process_time() - self._cpu0

    def stop(self) -> float:
        """CPU seconds since ``start``, added (with the wall seconds) to the totals."""
        cpu = self.elapsed()
        self.cpu += cpu
        self.wall += time.perf_counter() - self._wall0
        return cpu


def steps_per_s(
    env,
    batch: int,
    rng: np.random.Generator,
    clock: Stopwatch,
    *,
    seconds: float = 2.0,
    panorama: bool = False,
    episode_steps: int | None = None,
) -> float:
    """Agent-steps per second of random navigable actions at a given batch size.

    R2R-length episodes by default (each agent restarted through ``reset_agents`` after a random
    :data:`SHORT_EPISODE_STEPS` steps); with ``episode_steps``, every agent walks that many steps
    between full resets.
    """
    env.config.panorama = panorama
    pool = np.flatnonzero(env.world.degree > 0)
    lo, hi = SHORT_EPISODE_STEPS
    chunk = 50  # steps between clock reads; random draws are made once per chunk, for all its steps
    obs = env.reset(pool[rng.integers(len(pool), size=batch)], rng.uniform(0, 2 * math.pi, batch))
    budget = rng.integers(lo, hi + 1, batch)
    degree = env.world.degree
    steps = 0
    clock.start()
    while True:
        pick = rng.random((chunk, batch))
        restarts = 0 if episode_steps else chunk * batch // lo  # at most this many in a chunk
        starts = pool[rng.integers(len(pool), size=restarts)]
        headings = rng.uniform(0, 2 * math.pi, restarts)
        lengths = rng.integers(lo, hi + 1, restarts)
        used = 0
        for t in range(chunk):
            act = (pick[t] * degree[obs["viewpoint"]]).astype(np.int64) + 1
            env.step(act, observe=False)  # one observation per step, restarts folded in
            if episode_steps:
                if env.steps[0] >= episode_steps:
                    obs = env.reset(pool[rng.integers(len(pool), size=batch)], rng.uniform(0, 2 * math.pi, batch))
                else:
                    obs = env.observe()
            else:
                ended = np.flatnonzero(env.steps >= budget)
                if len(ended):
                    new = slice(used, used + len(ended))
                    used = new.stop
                    env.reset_agents(ended, starts[new], headings[new], observe=False)
                    budget[ended] = lengths[new]
                obs = env.observe()
            assert obs["cand_features"].shape[0] == obs["cand_visited"].shape[0] == batch
        steps += chunk
        if clock.elapsed() >= seconds:
            return batch * steps / clock.stop()


def naive_steps_per_s(world, batch: int, rng: np.random.Generator, clock: Stopwatch, *, seconds: float = 2.0) -> float:
    """The same work (R2R-length episodes) as a per-agent Python loop over networkx graphs."""
    graphs = [s.graph() for s in world.scans]
    pos = [{n: d["position"] for n, d in g.nodes(data=True)} for g in graphs]
    pool = np.flatnonzero(world.degree > 0)
    lo, hi = SHORT_EPISODE_STEPS

    def start() -> list:
        g = int(rng.choice(pool))
        vp = world.viewpoint_id(g)
        # scan, viewpoint, heading, elevation, steps taken, episode length, viewpoints visited
        return [int(world.scan_of[g]), vp, float(rng.uniform(0, 2 * math.pi)), 0.0, 0, int(rng.integers(lo, hi + 1)), {vp}]

    agents = [start() for _ in range(batch)]
    steps = 0
    clock.start()
    while True:
        for i, agent in enumerate(agents):
            s, vp, heading, elevation, taken, length, visited = agent
            here = pos[s][vp]
            cands = []
            for nb in graphs[s].neighbors(vp):
                d = pos[s][nb] - here
                h = math.atan2(d[0], d[1])
                e = math.atan2(d[2], math.hypot(d[0], d[1]))
                dist = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
                feats = (math.cos(h - heading), math.sin(h - heading), math.cos(e - elevation), math.sin(e - elevation), dist)
                cands.append((nb, h, feats, nb in visited))
            nb, h, *_ = cands[int(rng.integers(len(cands)))]
            visited.add(nb)
            if taken + 1 >= length:
                agents[i] = start()
            else:
                agent[1:5] = nb, h, 0.0, taken + 1
        steps += 1
        if clock.elapsed() >= seconds:
            return batch * steps / clock.stop()


def score_time(world, rng: np.random.Generator, num: int = 2349, *, real: bool = True) -> tuple[float, str]:
    """Seconds to validate and score ``num`` random-agent trajectories with every metric."""
    from langnav.tasks.r2r.baselines import run_baseline
    from langnav.tasks.kit.episodes import load_r2r
    from langnav.tasks.kit.evaluate import evaluate_results
    from langnav.tasks.r2r.synthetic import routes_to_episodes
    from langnav.world.routes import sample_routes

    if real and (DATA / "r2r" / "R2R_train.json").exists():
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
    parser.add_argument("--seconds", type=float, default=2.0, help="CPU seconds per throughput measurement")
    parser.add_argument("--graph", choices=("matterport", "lattice"), default="matterport", help="the real graphs (or graphs like them), or homes houses on the 1 m lattice")
    parser.add_argument("--houses", type=int, default=60, help="houses of the lattice world (--graph lattice)")
    args = parser.parse_args(argv)

    from langnav.world.generated import random_world
    from langnav.world.houses.synth import SynthConfig, build_houses

    rng = np.random.default_rng(0)
    if args.graph == "lattice":
        t0 = time.perf_counter()
        world, env = ready_env(None, lambda: build_houses(SynthConfig(houses=args.houses, priors="homes", graph="lattice", lattice_m=1.0)).world)
        out: dict[str, object] = {"graphs": f"{args.houses} homes houses on the 1 m lattice", "load_cold_s": time.perf_counter() - t0}
        return _throughput(world, env, rng, out, args, real=False)
    connectivity = DATA / "connectivity" if (DATA / "connectivity").is_dir() else None
    generated = lambda: random_world(90, seed=0, cells=60, floors=2)  # noqa: E731  (~10.8k viewpoints)
    out = {"graphs": "90 real Matterport3D graphs" if connectivity else "90 generated graphs"}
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
    return _throughput(world, env, rng, out, args, real=connectivity is not None)


def _throughput(world, env, rng: np.random.Generator, out: dict, args: argparse.Namespace, *, real: bool) -> int:
    """Measure the throughputs and scoring time into ``out``, report them; ``real``: the world
    holds the real graphs (R2R's own instructions are scored)."""
    out["viewpoints"] = world.num_viewpoints
    out["mean_degree"] = float(world.degree.mean())
    clock = Stopwatch()
    for b in (1, 64, 512):
        out[f"steps_per_s_b{b}"] = steps_per_s(env, b, rng, clock, seconds=args.seconds)
    out["steps_per_s_b512_panorama"] = steps_per_s(env, 512, rng, clock, seconds=args.seconds, panorama=True)
    out["steps_per_s_b512_long"] = steps_per_s(env, 512, rng, clock, seconds=args.seconds, episode_steps=LONG_EPISODE_STEPS)
    out["long_vs_short_ratio"] = out["steps_per_s_b512_long"] / out["steps_per_s_b512"]
    out["steps_per_s_b512_10step"] = steps_per_s(env, 512, rng, clock, seconds=args.seconds, episode_steps=SHORT_FULL_RESET_STEPS)
    out["long_vs_10step_ratio"] = out["steps_per_s_b512_long"] / out["steps_per_s_b512_10step"]
    out["naive_steps_per_s_b512"] = naive_steps_per_s(world, 512, rng, clock, seconds=args.seconds)
    out["speedup_vs_naive"] = out["steps_per_s_b512"] / out["naive_steps_per_s_b512"]
    out["cpu_share"] = clock.cpu / clock.wall
    out["score_2349_s"], out["score_source"] = score_time(world, rng, real=real)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    report(out, args.json, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
