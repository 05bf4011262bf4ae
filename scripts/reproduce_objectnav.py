"""Object search: the reference's Table 2 (rewards and inputs) and Table 3 (THDA) on the graph,
random-exploration baselines, and training throughput with DD-PPO over 2 ranks beside 1.

Trains every configuration once per seed — normal run folders under ``--runs``, one torch thread
each, ``--jobs`` at a time; finished runs are reused — and evaluates each best checkpoint (chosen
on val_seen SR, the training houses) on ``val_seen`` (training houses, held-out starts: the
"train" column) and on the held-out ``test`` houses (the "unseen" column; never used to choose
anything). THDA's zero-shot row is the same run's ``checkpoints/stage_0_thda.pt``, the model at the
end of pre-training on inserted objects.

* Table 2: dense path efficiency, sparse success, sparse + exploration, ExploreTillSeen — each with
  full inputs (every category's share) — then ExploreTillSeen with GoalSeg from the noisy detector
  (the default) and from the ground truth; and ExploreTillSeen with the exploration weight on the
  reference's per-step scale (25 × 40 / 500, our step limit over the reference's, = 2) and between
  (8); the claim uses the weight best on ``val_unseen``.
* Table 3: GoalSeg (the default); + THDA + fine-tune; + THDA zero-shot.
* Baselines (``langnav eval objectnav --agent``): ``random`` (a random walk that stops at the first
  detection of the goal), ``random_near`` (stops at the first detection within the success
  distance), one run per seed; ``oracle``.
* Throughput: env steps per second of training (collect + update; ``train_steps_per_s`` of the
  runs' logs, median over logged iterations) of a default run alone on one rank, and of DD-PPO over
  two ranks (``torchrun --nproc_per_node 2``, ``--preset ddp``), both ``--throughput-steps`` long
  and run one after the other with nothing else on the machine.

Each cell: mean [95 % interval over seeds and episodes] (:func:`langnav.stats.row_interval`, from
each evaluation's per-episode results); a run that chose its checkpoint on ``test`` is refused.
ExploreTillSeen's exploration weight is chosen among :data:`ETS_WEIGHTS` on ``val_unseen``. Then the
preconditions (the dense-reward agent's memorisation gap; a random walk's success) and the seed's
directional claims, each judged on the paired interval of the difference (``untestable here`` when
its precondition fails). Prints and writes ``objectnav_tables.md`` / ``.json`` and
``objectnav_curves.png`` (val_seen and val_unseen SR against env steps, mean over seeds), with what
each reward term pays per training episode (:func:`reward_payout`), and checks the issue's targets.

    python scripts/reproduce_objectnav.py --seeds 0,1,2,3,4 --runs runs/objectnav_table --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import csv
import json
import socket
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, check_selection, claim, claim_line, eval_rows, icell, interval, interval_json, run_episodes, selection_of  # noqa: E402

from langnav.stats import Precondition  # noqa: E402

RUNS = {
    "dense_full": ["--reward", "dense", "--inputs", "full"],
    "sparse_full": ["--reward", "sparse", "--inputs", "full"],
    "sparse_explore_full": ["--reward", "sparse_explore", "--inputs", "full"],
    "ets_full": ["--inputs", "full"],
    "ets_goalseg": [],
    "ets_goalseg_gt": ["--detector", "gt"],
    "thda": ["--thda"],
    "ets_w8_full": ["--inputs", "full", "--set", "task.rewards={slack: -0.01, exploration_until_seen: 8.0, goal_seen: 3.0, progress_after_seen: 1.0, success: 10.0}"],
    "ets_scaled_full": ["--inputs", "full", "--set", "task.rewards={slack: -0.01, exploration_until_seen: 2.0, goal_seen: 3.0, progress_after_seen: 1.0, success: 10.0}"],
}
"""Training configurations: ``langnav train objectnav`` flags."""
ETS_WEIGHTS = {25.0: "ets_full", 8.0: "ets_w8_full", 2.0: "ets_scaled_full"}
"""ExploreTillSeen's exploration weight (full inputs): the reference's 25, and 8 and 2 (25 × 40 / 500:
our step limit over the reference's). The ExploreTillSeen claim uses the weight whose runs have the
highest mean SR on ``val_unseen`` (unseen houses that are not reported), never the test split."""
MEMORISATION = 0.10
MEMORISATION_WHY = (
    "THDA and ExploreTillSeen are remedies for agents that memorise their training houses (the reference: 94-97 % SR on "
    "training houses against 8 % on unseen ones under the dense reward); their claims need the dense-reward agent to "
    "overfit, by at least 10 points of SR from the training houses (held-out starts) to the unseen test houses"
)
RANDOM_SUCCESS = 0.05
RANDOM_SUCCESS_WHY = (
    "a success-only reward fails in the reference because an untrained agent almost never reaches the goal; where a "
    "random walk that stops at its first detection succeeds more than 5 % of the time, the reward is not sparse in effect"
)
TABLE2 = (
    ("Dense path efficiency (full inputs)", "dense_full", "best.pt", 10.2, 95.7),
    ("Sparse success (full inputs)", "sparse_full", "best.pt", 0.0, 0.0),
    ("Sparse success + exploration (full inputs)", "sparse_explore_full", "best.pt", 10.8, 78.9),
    ("ExploreTillSeen (full inputs)", "ets_full", "best.pt", 14.5, 85.0),
    ("ExploreTillSeen (GoalSeg, noisy detector)", "ets_goalseg", "best.pt", 20.0, 79.2),
    ("ExploreTillSeen (GoalSeg, ground truth)", "ets_goalseg_gt", "best.pt", 40.7, 97.2),
    ("ExploreTillSeen, exploration weight 25 → 8 (full inputs)", "ets_w8_full", "best.pt", None, None),
    ("ExploreTillSeen, exploration weight 25 → 2 (full inputs)", "ets_scaled_full", "best.pt", None, None),
)
"""Rows: label, run, checkpoint, the reference's val SR and train SR (%)."""
TABLE3 = (
    ("GoalSeg", "ets_goalseg", "best.pt", 20.0, None),
    ("+ THDA + fine-tune", "thda", "best.pt", 28.4, None),
    ("+ THDA zero-shot (pre-trained only)", "thda", "stage_0_thda.pt", 11.4, None),
)
BASELINE_AGENTS = ("random", "random_near")
SEEN, UNSEEN = "val_seen", "test"
COLUMNS = ((SEEN, "SR"), (SEEN, "SPL"), (UNSEEN, "SR"), (UNSEEN, "SPL"), (UNSEEN, "SoftSPL"), (UNSEEN, "DTS"))


def train(key: str, seed: int, runs: Path) -> Path:
    """Train one configuration and seed (skipped when its metrics exist); the run folder."""
    out = runs / f"{key}_s{seed}"
    if not (out / "metrics" / "val_unseen.json").exists():
        call([bin_path("langnav"), "train", "objectnav", *RUNS[key], "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"])
    return out


def evaluate(run: Path, checkpoint: str) -> dict:
    """Per-episode val_seen and test results of one checkpoint of a run ({split: EpisodeResults}; cached in the run folder)."""
    path = run / "metrics" / f"table_{Path(checkpoint).stem}.json"
    episodes = path.with_suffix(".episodes.json")
    if not episodes.exists():
        call([bin_path("langnav"), "eval", "objectnav", "--checkpoint", str(run / "checkpoints" / checkpoint), "--split", SEEN, "--split", UNSEEN, "--metrics", str(path), "--episodes", str(episodes)])
    return {split: run_episodes(run, split, episodes) for split in (SEEN, UNSEEN)}


def baseline(agent: str, seed: int, runs: Path) -> dict:
    """Per-episode val_seen and test results of a baseline agent ({split: EpisodeResults})."""
    path = runs / "baselines" / f"{agent}_s{seed}.json"
    episodes = path.with_suffix(".episodes.json")
    if not episodes.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        call([bin_path("langnav"), "eval", "objectnav", "--agent", agent, "--seed", str(seed), "--split", SEEN, "--split", UNSEEN, "--metrics", str(path), "--episodes", str(episodes)])
    return {split: run_episodes(path.parent, split, episodes) for split in (SEEN, UNSEEN)}


def val_unseen_sr(run: Path) -> float:
    """The run's SR on val_unseen (its final evaluation of best.pt): what a design choice may be made on."""
    return float(json.loads((run / "metrics" / "val_unseen.json").read_text())["SR"])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def throughput(runs: Path, steps: int) -> dict[str, dict[str, float]]:
    """Training env steps/s on one rank and with DD-PPO over two, each run alone."""
    out = {}
    for mode in ("single", "ddp"):
        folder = runs / f"throughput_{mode}"
        if not (folder / "metrics" / "val_unseen.json").exists():
            args = ["train", "objectnav", "--out", str(folder), "--force", "--set", "train.threads=1", "--set", "train.eval_every=100000", "--set", "train.log_every=1"]
            if mode == "ddp":
                args += ["--preset", "ddp"]
            stage = "{name: ppo, loop: on_policy, iterations: 0, env_steps: %d, ppo: {num_envs: %d, rollout_steps: 64%s}}" % (steps, 16 if mode == "ddp" else 32, ", preempt: true, sync_fraction: 0.5" if mode == "ddp" else "")
            args += ["--set", f"train.stages=[{stage}]"]
            cmd = [bin_path("torchrun"), "--nproc_per_node", "2", "--master_port", str(free_port()), "-m", "langnav", *args] if mode == "ddp" else [bin_path("langnav"), *args]
            t0 = time.time()
            call(cmd)
            (folder / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
        with open(folder / "log.csv") as f:
            rates = [float(r["train_steps_per_s"]) for r in csv.DictReader(f)][1:]
        out[mode] = {"env_steps_per_s": float(np.median(rates)), "wall_s": float((folder / "wall_s.txt").read_text())}
    return out


PAID_TERMS = ("exploration", "exploration_until_seen", "goal_seen", "progress", "progress_after_seen", "success")
"""Reward terms of the payout table, in its column order (the slack is the episode length × its weight)."""


def reward_payout(runs: list[Path], last: int = 10) -> dict[str, float]:
    """What each reward term pays per training episode at the end of training, mean over the runs'
    last ``last`` logged iterations: weight × the term's logged per-step value (``reward/<term>`` of
    ``log.csv``, unweighted) × env steps per iteration / episodes finished in it; with the episode
    length (steps / episodes) and the training episodes' SR."""
    import yaml

    from langnav.tasks.objectnav.search.config import RECIPES

    per_run = []
    for run in runs:
        cfg = yaml.safe_load((run / "config.yaml").read_text())
        weights = cfg["task"].get("rewards") or RECIPES[cfg["task"]["reward"]]
        ppo = cfg["train"]["stages"][-1]["ppo"]
        steps = ppo["num_envs"] * ppo["rollout_steps"]
        with open(run / "log.csv") as f:
            rows = [r for r in csv.DictReader(f) if r.get("train/episodes") and float(r["train/episodes"]) > 0][-last:]
        length = np.array([steps / float(r["train/episodes"]) for r in rows])  # env steps per finished episode, each row
        vals = {"length": float(length.mean()), "SR": np.mean([float(r["train/SR"]) for r in rows])}
        for term in (t for t in PAID_TERMS if t in weights):
            vals[term] = float(np.mean(weights[term] * np.array([float(r[f"reward/{term}"]) for r in rows]) * length))
        per_run.append(vals)
    return {k: float(np.mean([v[k] for v in per_run])) for k in per_run[0]}


def curves_plot(folders: dict[str, list[Path]], path: Path) -> str:
    """val_seen and val_unseen SR against env steps (mean over seeds), one line per configuration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for key, runs in folders.items():
        curves = []
        for run in runs:
            rows = eval_rows(run)
            curves.append([(float(r["env_steps"]), float(r["val_seen/SR"]), float(r["val_unseen/SR"])) for r in rows])
        n = min(len(c) for c in curves)
        arr = np.array([c[:n] for c in curves]).mean(0)
        for ax, col in zip(axes, (1, 2)):
            ax.plot(arr[:, 0], arr[:, col], marker=".", label=key)
    for ax, split in zip(axes, ("val_seen (training houses)", "val_unseen (unseen houses)")):
        ax.set_xlabel("env steps")
        ax.set_title(f"{split} SR, mean over seeds")
    axes[0].set_ylabel("SR")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--runs", type=Path, default=Path("runs/objectnav_table"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (each one torch thread)")
    p.add_argument("--throughput-steps", type=int, default=65536, help="env steps of each throughput run (0: skip)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out_dir.mkdir(parents=True, exist_ok=True)

    jobs = [(key, seed) for seed in seeds for key in RUNS]
    with ThreadPoolExecutor(args.jobs) as pool:
        folders = dict(zip(jobs, pool.map(lambda j: train(j[0], j[1], args.runs), jobs)))
    for (key, s), run in folders.items():
        check_selection(f"{key} seed {s} ({run})", selection_of(run), UNSEEN)
    evals = sorted({(key, ckpt, s) for rows in (TABLE2, TABLE3) for _, key, ckpt, _, _ in rows for s in seeds} | {(k, "best.pt", s) for k in ETS_WEIGHTS.values() for s in seeds})
    with ThreadPoolExecutor(args.jobs) as pool:
        done = dict(zip(evals, pool.map(lambda e: evaluate(folders[(e[0], e[2])], e[1]), evals)))
    base_jobs = [(a, s) for a in BASELINE_AGENTS for s in seeds]
    with ThreadPoolExecutor(args.jobs) as pool:
        based = dict(zip(base_jobs, pool.map(lambda b: baseline(b[0], b[1], args.runs), base_jobs)))
    oracle = baseline("oracle", 0, args.runs)

    def row(key: str, ckpt: str, split: str) -> dict:
        return {s: done[(key, ckpt, s)][split] for s in seeds}

    def brow(agent: str, split: str) -> dict:
        return {s: based[(agent, s)][split] for s in seeds}

    def digits(m: str) -> int:
        return 2 if m == "DTS" else 3

    head = "| " + " | ".join(f"{'train' if sp == SEEN else 'unseen'} {m}" for sp, m in COLUMNS) + " |"
    n = len(done[evals[0]][UNSEEN])
    lines = [
        f"Object search on the graph: mean [95 % interval over seeds and episodes] (langnav.stats.row_interval), seeds {args.seeds}; "
        f"'train' = `{SEEN}` (training houses, held-out starts), 'unseen' = `{UNSEEN}` houses ({n} episodes each); best checkpoint by val_seen SR, "
        "the exploration weight of the ExploreTillSeen claim by val_unseen SR; nothing chosen on test. Reference SR in % (val / train).",
        "",
    ]
    out: dict[str, dict] = {"seeds": seeds, "episodes": n, "selection": ["val_seen/SR", "val_unseen/SR"], "report": UNSEEN, "interval": "seeds × episodes (langnav.stats.row_interval)", "tables": {}}
    for title, rows in (("Table 2 — rewards and inputs", TABLE2), ("Table 3 — THDA (GoalSeg, noisy detector)", TABLE3)):
        lines += [f"**{title}**", "", "| model " + head + " reference val / train |", "|---" + "|---" * (len(COLUMNS) + 1) + "|"]
        table = {}
        for label, key, ckpt, ref_val, ref_train in rows:
            cells = [icell(row(key, ckpt, sp), m, digits(m)) for sp, m in COLUMNS]
            ref = "—" if ref_val is None else f"{ref_val}" + (f" / {ref_train}" if ref_train is not None else "")
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {ref} |")
            table[label] = {"run": key, "checkpoint": ckpt, **{f"{sp}/{m}": interval_json(row(key, ckpt, sp), m) for sp, m in COLUMNS}}
        out["tables"][title] = table
        lines.append("")
    lines += ["**Baselines**", "", "| agent " + head, "|---" + "|---" * len(COLUMNS) + "|"]
    for agent in BASELINE_AGENTS:
        lines.append(f"| {agent} | " + " | ".join(icell(brow(agent, sp), m, digits(m)) for sp, m in COLUMNS) + " |")
    lines.append("| oracle | " + " | ".join(f"{interval({0: oracle[sp]}, m).mean:.{digits(m)}f}" for sp, m in COLUMNS) + " |")
    out["baselines"] = {a: {f"{sp}/{m}": interval_json(brow(a, sp), m) for sp, m in COLUMNS} for a in BASELINE_AGENTS}

    # the exploration weight, chosen on val_unseen
    weight_sr = {w: float(np.mean([val_unseen_sr(folders[(k, s)]) for s in seeds])) for w, k in ETS_WEIGHTS.items()}
    chosen = max(weight_sr, key=weight_sr.get)
    lines += ["", "ExploreTillSeen exploration weight (full inputs), val_unseen SR mean over seeds: " + ", ".join(f"{w:g}: {v:.3f}" for w, v in weight_sr.items()) + f" -> {chosen:g}"]
    out["ets_weight"] = {"val_unseen_SR": {str(w): v for w, v in weight_sr.items()}, "chosen": chosen}

    def unseen(key: str, ckpt: str = "best.pt") -> dict:
        return row(key, ckpt, UNSEEN)

    gap = interval(row("dense_full", "best.pt", SEEN), "SR").mean - interval(unseen("dense_full"), "SR").mean
    memo = Precondition("memorisation gap of the dense-reward agent (train SR − unseen SR)", gap, MEMORISATION, why=MEMORISATION_WHY)
    rand = interval(brow("random", UNSEEN), "SR").mean
    sparse_pre = Precondition("success of a random walk that stops at its first detection (unseen SR)", rand, RANDOM_SUCCESS, at_least=False, why=RANDOM_SUCCESS_WHY)
    specs = [
        ("Object search: dense reward > sparse (full inputs, unseen SR)", "dense_full", "sparse_full", "dense 10.2 > sparse 0.0 (val SR %)", sparse_pre),
        ("Object search: exploration bonus > sparse (full inputs, unseen SR)", "sparse_explore_full", "sparse_full", "10.8 > 0.0", sparse_pre),
        (f"Object search: ExploreTillSeen (weight {chosen:g}, chosen on val_unseen) > dense (full inputs, unseen SR)", ETS_WEIGHTS[chosen], "dense_full", "14.5 > 10.2", memo),
        ("Object search: ground-truth GoalSeg > noisy (unseen SR)", "ets_goalseg_gt", "ets_goalseg", "40.7 > 20.0", None),
        ("Object search: THDA + fine-tune > no THDA (GoalSeg, unseen SR)", "thda", "ets_goalseg", "28.4 > 20.0", memo),
    ]
    lines += ["", "Preconditions:", "", f"- {memo.line()}", f"- {sparse_pre.line()}", "", "Claims (paired over seeds and episodes):", ""]
    claims = []
    for name, a, b, reference, pre in specs:
        c = claim(name, unseen(a), unseen(b), "SR", seed_direction="A > B", reference=reference, precondition=pre)
        claims.append(c)
        lines.append(f"- {claim_line(c)}")
    out["claims"] = claims
    rand_near = interval(brow("random_near", UNSEEN), "SR").mean
    default = interval(unseen("ets_goalseg"), "SR").mean
    checks = {
        "sparse success alone stays near 0 (unseen SR < 0.05)": (interval(unseen("sparse_full"), "SR").mean, interval(unseen("sparse_full"), "SR").mean < 0.05),
        "default recipe unseen SR >= 3 x random": (default / rand if rand else float("inf"), default >= 3 * rand),
        "(stronger) default recipe unseen SR vs random_near": (default / rand_near if rand_near else float("inf"), default >= 3 * rand_near),
    }
    lines += ["", "Targets:", ""]
    for what, (value, ok) in checks.items():
        lines.append(f"- {what}: {value:.3f} — {'holds' if ok else 'does NOT hold'}")
    out["checks"] = {k: bool(v[1]) for k, v in checks.items()}
    out["ratios"] = {"default_over_random": checks["default recipe unseen SR >= 3 x random"][0], "default_over_random_near": checks["(stronger) default recipe unseen SR vs random_near"][0]}
    if args.throughput_steps:
        tp = throughput(args.runs, args.throughput_steps)
        ratio = tp["ddp"]["env_steps_per_s"] / tp["single"]["env_steps_per_s"]
        lines += ["", f"Training throughput (collect + update, {args.throughput_steps} env steps, run alone): one rank {tp['single']['env_steps_per_s']:.0f} env-steps/s; "
                  f"DD-PPO over 2 ranks {tp['ddp']['env_steps_per_s']:.0f} env-steps/s ({ratio:.2f}x); wall {tp['single']['wall_s']:.0f} s / {tp['ddp']['wall_s']:.0f} s with set-up."]  # fmt: skip
        out["throughput"] = tp
    lines += ["", f"**What each reward term pays per training episode** (end of training: the last 10 logged iterations of `log.csv`, mean over seeds {args.seeds}; exploration and goal-seen pay until the goal is detected)", "",
              "| recipe | episode length | train SR | " + " | ".join(t.replace("_", " ") for t in PAID_TERMS) + " |", "|---" * (3 + len(PAID_TERMS)) + "|"]
    out["reward_payout"] = {}
    for label, key, _, _, _ in TABLE2:
        pay = reward_payout([folders[(key, s)] for s in seeds])
        out["reward_payout"][key] = pay
        lines.append(f"| {label} | {pay['length']:.1f} | {pay['SR']:.2f} | " + " | ".join(f"{pay[t]:.2f}" if t in pay else "—" for t in PAID_TERMS) + " |")
    lines += ["", f"Learning curves: {curves_plot({k: [folders[(k, s)] for s in seeds] for k in RUNS}, args.out_dir / 'objectnav_curves.png')}"]
    text = "\n".join(lines)
    print(text)
    (args.out_dir / "objectnav_tables.md").write_text(text + "\n")
    (args.out_dir / "objectnav_tables.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
