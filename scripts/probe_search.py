"""Probe object search in a world (issue 34): the two properties of the seeds' claims that need
episodes and agents, each against its threshold.

* chance success — a random walk that STOPs at its first detection of the goal (``random``) and
  one that STOPs at its first detection within the success distance (``random_near``), on the
  unseen houses (val_unseen and test): at most 1 % and 3 % (the sparse-reward claim needs them
  rare);
* memorisation gap — object search trained with the dense reward and full inputs for the default
  budget, over ``--seeds``: its SR in the training houses (val_seen) at least 0.15 above its SR in
  the unseen test houses (THDA and ExploreTillSeen need a gap to close).

Each seed ``s`` is a set of houses (``world.seed=s``) and the walks' or the agent's seed
(``train.seed=s``), so the figures are over house seeds. Chance success is judged on the rate over
every seed's episodes (each seed's 600 episodes estimate the same rate to about ±0.013); the
memorisation gap on the smallest seed's. ``--beside FILE`` adds the figures of another world's
probe (its JSON, e.g. the shipped houses') as a column.

The world is the object-search config given by ``--set`` pairs (the default: the houses with real
structure on the 1 m lattice, goals fixed per house, far goals and a 1 m success distance). Writes
``NAME.md`` / ``.json`` (``--name``, default ``search_probes``) to ``--out-dir``::

    python scripts/probe_search.py --seeds 0,1,2 --out-dir docs/tables
    python scripts/probe_search.py --skip-training ...      # chance success only
    python scripts/probe_search.py --env-steps 2000000 --runs runs/search_probes_2m ...  # a longer budget than the default 600 k
    python scripts/probe_search.py --set world.priors=shipped --name search_probes_shipped ...  # the first houses, the default episodes
    python scripts/probe_search.py --beside docs/tables/search_probes_shipped.json ...         # their figures beside these
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call  # noqa: E402

CHANCE_RANDOM, CHANCE_NEAR = 0.01, 0.03
"""Issue 34's thresholds: chance success of ``random`` and ``random_near`` at most these."""
MEMORISATION_GAP = 0.15
"""Issue 34's threshold: train SR at least this far above unseen SR."""
WORLD = (
    "world.priors=homes", "world.graph=lattice", "world.lattice_m=1.0", "data.goals_per_house=3", "data.success_distance_m=1.0",
    "data.min_distance_m=8", "task.max_steps=60",
)  # fmt: skip
"""The world probed by default (``--set`` pairs of ``langnav train objectnav``)."""
UNSEEN = ("val_unseen", "test")
AGENTS = ("random", "random_near")


def chance(sets: list[str], seeds: list[int]) -> dict:
    """SR of the two random walks on the unseen houses, per seed and pooled over the seeds."""
    from langnav.config import apply_overrides, parse_set
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    out: dict[str, dict] = {agent: {"per_seed": {}} for agent in AGENTS}
    for seed in seeds:
        task = ObjectNavTask(apply_overrides(ObjectNavConfig(), parse_set([*sets, *seed_sets(seed)]), source="--set"))
        task.setup(None)
        for agent in AGENTS:
            rng = np.random.default_rng(seed)
            out[agent]["per_seed"][str(seed)] = float(np.mean([task.score(split, *task.baseline(split, agent, rng), None)["SR"] for split in UNSEEN]))
    for agent in AGENTS:
        out[agent]["mean"] = float(np.mean(list(out[agent]["per_seed"].values())))  # every seed has as many episodes
    return out


def seed_sets(seed: int) -> tuple[str, str]:
    """The settings of seed ``seed``: its houses and its agent."""
    return f"world.seed={seed}", f"train.seed={seed}"


def budget(env_steps: int) -> str:
    """The ``train.stages`` setting of the default PPO stage (object search's defaults) with another budget."""
    return f"train.stages=[{{name: ppo, loop: on_policy, iterations: 0, env_steps: {env_steps}, ppo: {{num_envs: 32, rollout_steps: 64, epochs: 4, minibatches: 2}}}}]"


def memorisation(sets: list[str], seeds: list[int], runs: Path) -> dict:
    """Train the dense-reward, full-input agent per seed (skipped when its test metrics exist);
    val_seen SR (training houses), test SR (unseen) and their gap per seed."""
    per_seed = {}
    for seed in seeds:
        out = runs / f"dense_full_s{seed}"
        if not (out / "metrics" / "test.json").exists():
            pairs = [x for kv in (*sets, *seed_sets(seed), "train.threads=1") for x in ("--set", kv)]
            call([bin_path("langnav"), "train", "objectnav", "--reward", "dense", "--inputs", "full", *pairs, "--out", str(out), "--force"])
        seen = json.loads((out / "metrics" / "val_seen.json").read_text())["SR"]
        test = json.loads((out / "metrics" / "test.json").read_text())["SR"]
        per_seed[str(seed)] = {"train_sr": float(seen), "unseen_sr": float(test), "gap": float(seen - test)}
    gaps = [r["gap"] for r in per_seed.values()]
    return {"per_seed": per_seed, "mean_gap": float(np.mean(gaps)), "min_gap": float(np.min(gaps))}


def cell(values: list[float], figure: float, ok: bool) -> str:
    """``figure [min, max] passes`` over the seeds' ``values``."""
    spread = f" [{min(values):.3f}, {max(values):.3f}]" if len(values) > 1 else ""
    return f"{figure:.3f}{spread} {'passes' if ok else 'fails'}"


def probe_rows(body: dict) -> dict[str, tuple[str, tuple[str, bool]]]:
    """Each probe of ``body`` (a probe's JSON): its threshold and its cell (figure, per-seed range, verdict)."""
    rows: dict[str, tuple[str, tuple[str, bool]]] = {}
    for agent, label, threshold in (("random", "chance success, random walk stopping at its first detection", CHANCE_RANDOM),
                                    ("random_near", "chance success, stopping at its first detection within the success distance", CHANCE_NEAR)):
        c = body["chance"][agent]
        ok = c["mean"] <= threshold
        rows[label] = (f"≤ {threshold:.2f}", (cell(list(c["per_seed"].values()), c["mean"], ok), ok))
    if "memorisation" in body:
        m = body["memorisation"]
        ok = m["min_gap"] >= MEMORISATION_GAP
        gaps = [r["gap"] for r in m["per_seed"].values()]
        rows["memorisation gap, dense reward and full inputs (train − unseen SR, the smallest seed)"] = (f"≥ {MEMORISATION_GAP:.2f}", (cell(gaps, m["min_gap"], ok), ok))
    return rows


def read_beside(path: Path) -> dict:
    """Another world's probe JSON (``--beside``), checked to hold what a column needs."""
    try:
        body = json.loads(path.read_text())
        probe_rows(body)
        if not isinstance(body["settings"], list) or not isinstance(body["seeds"], list):  # named in the caption
            raise TypeError("settings and seeds must be lists")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise SystemExit(f"{path}: not a probe_search.py JSON ({type(err).__name__}: {err})") from None
    return body


def table(body: dict, rows: dict, beside: dict | None, label: str = "beside") -> str:
    """The probes as a markdown table: this world's figures, and ``beside``'s in a column before them."""
    seeds = ",".join(map(str, body["seeds"]))
    caption = [f"Object-search probes over seeds {seeds} (each seed its own houses and agent) on the unseen houses (val_unseen and test): "
               "the figure (chance success: the rate over every seed's episodes; the gap: the smallest seed's) [min, max over the seeds]; "
               f"settings: `{' '.join(body['settings'])}`."]
    if beside is None:
        head, rule = "| probe | threshold | figure |", "|---|---|---|"
        lines = [f"| {label} | {thr} | {c} |" for label, (thr, (c, _)) in rows.items()]
    else:
        other = probe_rows(beside)
        caption.append(f"Beside them, the world of `{' '.join(beside['settings']) or 'the defaults'}` (seeds {','.join(map(str, beside['seeds']))}).")
        head, rule = f"| probe | threshold | {label} | figure |", "|---|---|---|---|"
        lines = [f"| {label} | {thr} | {other[label][1][0] if label in other else '-'} | {c} |" for label, (thr, (c, _)) in rows.items()]
    return "\n".join([" ".join(caption), "", head, rule, *lines]) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--set", dest="sets", action="append", default=None, help="an object-search setting KEY=VALUE (repeatable; default: the probed world)")
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--runs", type=Path, default=Path("runs/search_probes"))
    p.add_argument("--skip-training", action="store_true", help="measure chance success only")
    p.add_argument("--env-steps", type=int, default=None, help="train each agent this many env steps (default: object search's own budget, 600 k)")
    p.add_argument("--out-dir", type=Path, default=None)
    p.add_argument("--name", default="search_probes")
    p.add_argument("--beside", type=Path, default=None, help="another world's probe JSON, whose figures become a column")
    p.add_argument("--beside-label", default="beside", help="the heading of that column (default: beside)")
    args = p.parse_args(argv)
    beside = read_beside(args.beside) if args.beside else None
    sets = list(args.sets) if args.sets else list(WORLD)
    if args.env_steps is not None:
        if not 1_000 <= args.env_steps <= 1_000_000_000:
            p.error(f"--env-steps must be in [1000, 1e9], got {args.env_steps}")
        sets.append(budget(args.env_steps))
    seeds = [int(s) for s in args.seeds.split(",") if s]
    t = time.perf_counter()
    body: dict = {"settings": sets, "seeds": seeds, "chance": chance(sets, seeds)}
    print(f"[probe] chance success: random {body['chance']['random']['mean']:.3f}, random_near {body['chance']['random_near']['mean']:.3f} ({time.perf_counter() - t:.0f} s)", flush=True)
    if not args.skip_training:
        body["memorisation"] = memorisation(sets, seeds, args.runs)
        print(f"[probe] memorisation gap: mean {body['memorisation']['mean_gap']:.3f}, min {body['memorisation']['min_gap']:.3f}", flush=True)
    rows = probe_rows(body)
    body["passes"] = {label: bool(ok) for label, (_, (_, ok)) in rows.items()}
    text = table(body, rows, beside, args.beside_label)
    if beside is not None:
        body["beside"] = {"file": str(args.beside), "settings": beside["settings"], "seeds": beside["seeds"]}
    print("\n" + text)
    if args.out_dir is not None:
        args.out_dir.mkdir(parents=True, exist_ok=True)
        (args.out_dir / f"{args.name}.md").write_text(text)
        (args.out_dir / f"{args.name}.json").write_text(json.dumps(body, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
