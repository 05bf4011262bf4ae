"""PPO vs DD-PPO on point-goal navigation over the procedural houses (the task platform's proof).

Each seed is a normal ``langnav train pointnav`` run folder: ``single`` is one process with one
torch thread; ``ddp`` is ``torchrun --nproc_per_node 2`` (two gloo ranks of one thread, straggler
preemption on: the slower rank stops once the other has finished, ``sync_fraction`` 0.5). Both collect 32 envs × 32 steps per iteration in all (DD-PPO: 16 per rank, the
gradients averaged), so an iteration is the same update in both and only the wall-clock time should
differ; both stop at the same number of env steps (summed over ranks) and their curves are compared
against env steps. Finished runs are reused. Writes a markdown table (the best checkpoint's SR / SPL on val_seen,
val_unseen and the test houses — test evaluated once at the end, never chosen on — each mean
[95 % interval over seeds and episodes]; val_unseen SR averaged over every evaluation of the run,
how the curves compare; wall-clock minutes) and a plot of val_unseen SR against env steps (mean over seeds).

    python scripts/reproduce_pointnav.py --seeds 0,1,2,3,4 --runs runs/pointnav --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import check_selection, eval_rows, icell, interval_json, run_episodes, seed_cell, selection_of  # noqa: E402

SPLITS = ("val_seen", "val_unseen", "test")
REPORT = "test"


def stage(env_steps: int, ranks: int) -> str:
    """The PPO stage with the global batch split over ``ranks`` (32 envs in all), preemption with 2."""
    ppo = f"num_envs: {32 // ranks}, rollout_steps: 32, preempt: {str(ranks > 1).lower()}, sync_fraction: 0.5"
    return f"train.stages=[{{name: ppo, loop: on_policy, iterations: 0, env_steps: {env_steps}, ppo: {{{ppo}}}}}]"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(mode: str, seed: int, runs: Path, env_steps: int) -> Path:
    """Train one seed of one mode (skipped when its metrics exist); returns the run folder."""
    out = runs / f"{mode}_s{seed}"
    if (out / "metrics" / "test.episodes.json").exists():
        return out
    bin_dir = Path(sys.executable).parent
    args = ["train", "pointnav", "--out", str(out), "--set", f"train.seed={seed}", "--set", stage(env_steps, 2 if mode == "ddp" else 1), "--set", "train.threads=1"]
    # (the ddp stage is configs/pointnav/ddp.yaml's, with env_steps from --env-steps)
    if mode == "ddp":
        cmd = [str(bin_dir / "torchrun"), "--nproc_per_node", "2", "--master_port", str(free_port()), "-m", "langnav", *args]
    else:
        cmd = [str(bin_dir / "langnav"), *args]
    t0 = time.time()
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    (out / "wall_s.txt").write_text(f"{time.time() - t0:.1f}\n")
    return out


def curve(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = eval_rows(folder)
    return np.array([float(r["env_steps"]) for r in rows]), np.array([float(r["val_unseen/SR"]) for r in rows])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--modes", default="single,ddp")
    p.add_argument("--runs", type=Path, default=Path("runs/pointnav"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--env-steps", type=int, default=400_000)
    p.add_argument("--jobs", type=int, default=2, help="single-process runs side by side (DD-PPO runs use both cores, one at a time)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    modes = args.modes.split(",")
    folders: dict[str, list[Path]] = {}
    if "single" in modes:
        with ThreadPoolExecutor(args.jobs) as pool:
            folders["single"] = list(pool.map(lambda s: run("single", s, args.runs, args.env_steps), seeds))
    if "ddp" in modes:
        folders["ddp"] = [run("ddp", s, args.runs, args.env_steps) for s in seeds]

    lines = [
        f"PPO on point-goal navigation, procedural houses (60 houses: 40 train, 10 val_unseen, 10 test), {args.env_steps:,} env steps, "
        f"{len(seeds)} seeds {args.seeds}; best checkpoint by val_seen SR, test reported only. Mean [95 % interval over seeds and episodes] "
        "(langnav.stats.row_interval); the curve column and minutes: Student's t over the seeds.",
        "",
        "| mode | " + " | ".join(f"{s} {k}" for s in SPLITS for k in ("SR", "SPL")) + " | val_unseen SR along the curve | minutes |",
        "|---|" + "---|" * (2 * len(SPLITS) + 2),
    ]
    summary: dict = {"seeds": seeds, "selection": "val_seen/SR", "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)"}
    for mode, fs in folders.items():
        for s, f in zip(seeds, fs):
            check_selection(f"{mode} seed {s} ({f})", selection_of(f), REPORT)
        rows = {sp: {s: run_episodes(f, sp) for s, f in zip(seeds, fs)} for sp in SPLITS}
        walls = [float((f / "wall_s.txt").read_text()) / 60 if (f / "wall_s.txt").exists() else float("nan") for f in fs]
        label = "PPO, 1 process" if mode == "single" else "DD-PPO, 2 ranks (gloo, preemption)"
        cells = [icell(rows[sp], k) for sp in SPLITS for k in ("SR", "SPL")]
        along = [float(curve(f)[1].mean()) for f in fs]  # the mean of every evaluation: the curve, not its end
        lines.append(f"| {label} | {' | '.join(cells)} | {seed_cell(along)} | {np.nanmean(walls):.1f} |")
        summary[mode] = {sp: {k: interval_json(rows[sp], k) for k in ("SR", "SPL")} for sp in SPLITS} | {"curve_mean_SR": along, "minutes": walls}
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "pointnav_ppo.md").write_text("\n".join(lines) + "\n")
    (args.out_dir / "pointnav_ppo.json").write_text(json.dumps(summary, indent=1) + "\n")
    print("\n".join(lines))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for mode, fs in folders.items():
        curves = [curve(f) for f in fs]
        grid = np.unique(np.concatenate([c[0] for c in curves]))
        ys = np.array([np.interp(grid, x, y) for x, y in curves])
        label = "PPO, 1 process" if mode == "single" else "DD-PPO, 2 ranks"
        ax.plot(grid, ys.mean(0), marker="o", ms=3, label=f"{label} (mean of {len(fs)})")
        ax.fill_between(grid, ys.min(0), ys.max(0), alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("val_unseen SR")
    ax.set_title("point-goal navigation, unseen houses (band: min-max over seeds)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out_dir / "pointnav_ppo_curves.png", dpi=100)
    print(f"wrote {args.out_dir / 'pointnav_ppo.md'} and {args.out_dir / 'pointnav_ppo_curves.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
