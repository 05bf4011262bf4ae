"""Reproduce the second-generation R2R follower's ablation on real R2R, geometry only (issue 17).

Rows, each one switch on top of the ``fast`` recipe, then all of them (the ``v2`` preset):

* ``fast`` — the first-generation recipe (``--preset fast``);
* ``il_rl`` — imitation + reinforcement (teacher forcing, then ``il_rl`` stages);
* ``progress`` — the progress-monitor loss term;
* ``graph_map`` — the global action space over the explored graph;
* ``backtranslation`` — speaker-written routes described on feature-dropped views, half of every batch;
  ``backtranslation_fifth`` a fifth of every batch; ``backtranslation_teacher`` half of every batch
  of the teacher-forcing stage only (then the real routes alone);
* ``ema`` — an exponential moving average of the weights is what is evaluated and saved;
* ``v2`` — ``--preset v2`` (all of the above but back-translation; ``v2_bt`` adds it,
  ``v2_bt_teacher`` adds it to the teacher-forcing stage only);
  ``v2_no_walk_cost`` is it without the IL + RL reward's cost per metre walked;
  ``v2_seen_beyond`` adds what lies beyond each candidate among the viewpoints visible from the
  agent's standpoint (:mod:`langnav.env.seen_beyond`; still a single run);
* ``known_graph``, ``v2_known_graph`` — ``fast`` and ``v2`` in the pre-explored setting: the
  building's navigation graph is known and each candidate carries what lies beyond it
  (:mod:`langnav.env.known_graph`). These are not single-run results and are reported apart.

The back-translation rows first train a geometry-only speaker and write its augmented routes
(``langnav train speaker``, ``langnav data augment --env-dropout``), once. Every run is one
``langnav train r2r`` on one torch thread (``--jobs`` at a time); its wall time and peak resident
memory (``os.wait4``) are recorded in the run folder. Model selection uses the selection part of the
package's held-out buildings (val_unseen) only; the figures are those of the report part
(``test``, evaluated once at the end) and of val_seen, and a run that chose on ``test`` is refused.
The final recipe of each setting (``v2``, a single run that knows what it has seen;
``v2_known_graph``, pre-explored) runs over ``--seeds``, is re-ranked pragmatically on ``test`` (K
routes, the speaker, λ) and is checked against the issue's targets. Writes ``NAME.md`` / ``.json``
(``--name``, default ``r2r_v2_table``): SR, SPL, nDTW and TL on both splits, each the mean [95 %
interval over the seeds each row has and the episodes] (:func:`langnav.stats.row_interval`; one
seed: over the episodes only).

    python scripts/reproduce_r2r_v2.py --connectivity ../shared/data/connectivity --r2r-dir ../shared/data/r2r \\
        --seeds 0,1,2 --row-seeds 0 --jobs 2 --out-dir docs/tables
    python scripts/reproduce_r2r_v2.py ... --report      # the table of the finished runs only
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, check_selection, icell, interval, interval_json, run_episodes, selection_of  # noqa: E402

SPLITS = ("test", "val_seen")
REPORT = "test"
KEYS = ("SR", "SPL", "nDTW", "TL")
IL_RL_STAGES = "[{name: teacher, iterations: 2000, feedback: teacher}, {name: il_rl, iterations: 4500, feedback: il_rl, loss_weights: {imitation: 0.2}, ppo: {gamma: 0.9, entropy_coef: 0.01}}]"
ROWS = {
    "fast": ("fast baseline", ["--preset", "fast"]),
    "il_rl": ("+ IL + RL", ["--preset", "fast", "--set", f"train.stages={IL_RL_STAGES}", "--set", "train.time_limit_min=55", "--set", "task.active_only=true"]),
    "progress": ("+ progress monitor", ["--preset", "fast", "--set", "model.progress_monitor=true"]),
    "graph_map": ("+ graph map", ["--preset", "fast", "--set", "model.graph_map=true"]),
    "backtranslation": ("+ back-translation", ["--preset", "fast", "@bt"]),
    "backtranslation_fifth": ("+ back-translation, a fifth of every batch", ["--preset", "fast", "@bt:0.2"]),
    "backtranslation_teacher": ("+ back-translation in teacher forcing only", ["--preset", "fast", "@bt:teacher"]),
    "ema": ("+ weight average (EMA)", ["--preset", "fast", "--set", "train.optim.ema=0.999"]),
    "v2_no_walk_cost": ("all but back-translation, no cost per metre walked", ["--preset", "v2", "--set", "task.walk_penalty=0"]),
    "v2": ("all but back-translation (`--preset v2`)", ["--preset", "v2"]),
    "v2_seen_beyond": ("all but back-translation, + what lies beyond each candidate among the seen viewpoints", ["--preset", "v2", "--set", "model.seen_beyond=true"]),
    "v2_bt": ("all", ["--preset", "v2", "@bt"]),
    "v2_bt_teacher": ("all, back-translation in teacher forcing only", ["--preset", "v2", "@bt:teacher"]),
    "known_graph": ("fast + the known graph (pre-explored setting)", ["--preset", "fast", "--set", "model.known_graph=true"]),
    "v2_known_graph": ("`--preset v2` + the known graph (pre-explored setting)", ["--preset", "v2", "--set", "model.known_graph=true"]),
}
"""Row key: (label, flags of ``langnav train r2r``; ``@bt[:SHARE][:teacher]`` stands for the
back-translation data, see :func:`bt_flags`)."""
FINALS = {"v2": "single run: the agent knows what it has seen", "v2_known_graph": "pre-explored: the building's navigation graph is known"}
"""The final recipe of each setting (row key: setting): run over ``--seeds``, re-ranked
pragmatically, checked against the issue's targets."""


def run(cmd: list[str], done: Path, log: Path) -> dict[str, float] | None:
    """Run ``cmd`` (one OpenMP thread, output to ``log``) unless ``done`` exists; its wall minutes
    and peak resident memory (MB), also written beside ``log``."""
    usage = log.with_suffix(".usage.json")
    if done.exists():
        return json.loads(usage.read_text()) if usage.exists() else None
    log.parent.mkdir(parents=True, exist_ok=True)
    print(f"[r2r-v2] {' '.join(cmd[1:])}", flush=True)
    t0 = time.time()
    with open(log, "w") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env={**os.environ, "OMP_NUM_THREADS": "1"})
        _, status, rusage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}; see {log}")
    out = {"minutes": (time.time() - t0) / 60, "peak_rss_mb": rusage.ru_maxrss / 1024}
    usage.write_text(json.dumps(out) + "\n")
    print(f"[r2r-v2] done in {out['minutes']:.1f} min, peak {out['peak_rss_mb']:.0f} MB -> {done}", flush=True)
    return out


def backtranslation(args, world: list[str]) -> Path:
    """The speaker's augmented routes (trained and written once)."""
    speaker = args.runs / "speaker"
    run([bin_path("langnav"), "train", "speaker", "--out", str(speaker), *world, "--set", "train.threads=1", "--force",
         "--set", f"train.stages=[{{name: speaker, iterations: {args.speaker_iterations}}}]"],
        speaker / "metrics" / "val_unseen.json", args.runs / "speaker.log")
    aug = args.runs / "augmented.json"
    run([bin_path("langnav"), "data", "augment", "--speaker", str(speaker / "checkpoints" / "best.pt"), "--routes", str(args.routes),
         "--env-dropout", str(args.bt_dropout), "--out", str(aug)], aug, args.runs / "augment.log")
    return aug


def bt_flags(aug: Path, flags: list[str]) -> list[str]:
    """``@bt[:SHARE][:teacher]`` → the augmented data, SHARE (default 0.5) of every batch, in every
    stage of the row's recipe or (``teacher``) in its teacher-forcing stages only."""
    marks = [f for f in flags if f.startswith("@bt")]
    if not marks:
        return flags
    from langnav.config import read_yaml
    from langnav.resources import preset_path

    opts = marks[0].split(":")[1:]
    teacher_only = "teacher" in opts
    share = next((float(o) for o in opts if o != "teacher"), 0.5)
    preset = flags[flags.index("--preset") + 1]
    stages = read_yaml(preset_path("r2r", preset))["train"]["stages"]
    for s in stages:
        if not teacher_only or s.get("feedback", "teacher") == "teacher":
            s["data"] = "train+augmented"
    rest = [f for f in flags if f not in marks]
    return rest + ["--set", f"data.augmented={aug}", "--set", f"data.augmented_share={share}", "--set", f"train.stages={json.dumps(stages)}"]


def train(key: str, seed: int, args, world: list[str], aug: Path | None) -> Path:
    """One row and seed; the run folder."""
    out = args.runs / f"{key}_s{seed}"
    flags = bt_flags(aug, ROWS[key][1]) if aug else ROWS[key][1]
    run([bin_path("langnav"), "train", "r2r", *flags, *world, "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"],
        out / "metrics" / f"{REPORT}.episodes.json", args.runs / f"{key}_s{seed}.log")
    return out


def pragmatic(run_dir: Path, split: str, args) -> Path:
    """The final recipe's pragmatic re-ranking on one split."""
    out = run_dir / "pragmatic" / f"{split}.json"
    episodes = out.with_suffix(".episodes.json")
    run([bin_path("langnav"), "eval", "r2r", "--checkpoint", str(run_dir / "checkpoints" / "best.pt"), "--split", split,
         "--pragmatic", str(args.pragmatic), "--speaker", str(args.runs / "speaker" / "checkpoints" / "best.pt"),
         "--lambda", str(args.lam), "--metrics", str(out), "--episodes", str(episodes)], episodes, out.with_suffix(".log"))
    return out


def cell_of(rows: dict, key: str) -> str:
    """One cell: mean [95 % interval over seeds and episodes], SR / SPL / nDTW in %, TL in m."""
    return icell(rows, key, 2) if key == "TL" else icell(rows, key, 1, 100.0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connectivity", type=Path, default=Path("../shared/data/connectivity"))
    p.add_argument("--r2r-dir", type=Path, default=Path("../shared/data/r2r"))
    p.add_argument("--seeds", default="0,1,2", help=f"seeds of the final recipes ({', '.join(FINALS)})")
    p.add_argument("--row-seeds", default="0", help="seeds of the other rows")
    p.add_argument("--rows", default=",".join(ROWS), help="comma-separated row keys")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (each one torch thread)")
    p.add_argument("--runs", type=Path, default=Path("runs/r2r_v2"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--speaker-iterations", type=int, default=2500)
    p.add_argument("--routes", type=int, default=8000, help="back-translated routes")
    p.add_argument("--bt-dropout", type=float, default=0.4, help="environmental dropout of the speaker's views")
    p.add_argument("--pragmatic", type=int, default=8, help="routes re-ranked for the final recipe (0: none)")
    p.add_argument("--lam", type=float, default=0.7, help="speaker weight of the re-ranking")
    p.add_argument("--name", default="r2r_v2_table", help="file name (no suffix) of the table in --out-dir")
    p.add_argument("--report", action="store_true", help="run nothing: the table of the finished runs")
    args = p.parse_args(argv)
    world = ["--connectivity", str(args.connectivity), "--r2r-dir", str(args.r2r_dir)]
    rows = [r for r in args.rows.split(",") if r]
    unknown = sorted(set(rows) - set(ROWS))
    if unknown:
        p.error(f"unknown rows {unknown}; rows: {', '.join(ROWS)}")
    seeds_of = {k: [int(s) for s in (args.seeds if k in FINALS else args.row_seeds).split(",")] for k in rows}
    jobs = [(k, s) for k in rows for s in seeds_of[k]]
    needs_speaker = args.pragmatic > 0 or any(f.startswith("@bt") for k in rows for f in ROWS[k][1])
    if not args.report:
        args.runs.mkdir(parents=True, exist_ok=True)
        aug = backtranslation(args, world) if needs_speaker else None
        with ThreadPoolExecutor(args.jobs) as pool:
            list(pool.map(lambda j: train(j[0], j[1], args, world, aug), jobs))
            if args.pragmatic:
                todo = [(k, s, sp) for k in rows if k in FINALS for s in seeds_of[k] for sp in SPLITS]
                list(pool.map(lambda j: pragmatic(args.runs / f"{j[0]}_s{j[1]}", j[2], args), todo))
    done = {(k, s) for k, s in jobs if (args.runs / f"{k}_s{s}" / "metrics" / f"{REPORT}.episodes.json").exists()}
    header = "| row | seeds | " + " | ".join(f"{sp} {k}" for sp in SPLITS for k in KEYS) + " | min/run | peak MB |"
    lines = [header, "|" + "---|" * (4 + len(SPLITS) * len(KEYS))]
    table: dict[str, dict] = {}
    finals: dict[str, tuple[dict, dict | None]] = {}  # key -> (test episodes, pragmatic test episodes) of a final recipe
    for key in rows:
        seeds = [s for s in seeds_of[key] if (key, s) in done]
        if not seeds:
            continue
        folders = {s: args.runs / f"{key}_s{s}" for s in seeds}
        for s, f in folders.items():
            check_selection(f"{key} seed {s} ({f})", selection_of(f), REPORT)
        by = {sp: {s: run_episodes(f, sp) for s, f in folders.items()} for sp in SPLITS}
        usage = [json.loads(u.read_text()) for u in (args.runs / f"{key}_s{s}.usage.json" for s in seeds) if u.exists()]
        cells = [cell_of(by[sp], k) for sp in SPLITS for k in KEYS]
        minutes = f"{np.mean([u['minutes'] for u in usage]):.0f}" if usage else "–"
        peak = f"{max(u['peak_rss_mb'] for u in usage):.0f}" if usage else "–"
        lines.append(f"| {ROWS[key][0]} | {','.join(map(str, seeds))} | " + " | ".join(cells) + f" | {minutes} | {peak} |")
        table[key] = {"seeds": seeds, **{f"{sp}/{k}": interval_json(by[sp], k) for sp in SPLITS for k in KEYS}, "usage": usage}
        prag = {s: f / "pragmatic" / f"{REPORT}.episodes.json" for s, f in folders.items()}
        pm = None
        if key in FINALS and all(x.exists() for x in prag.values()):
            pm = {s: run_episodes(folders[s] / "pragmatic", REPORT, x) for s, x in prag.items()}
            lines.append(f"| {ROWS[key][0]}, pragmatic K={args.pragmatic} λ={args.lam} ({REPORT}, honest TL) | {','.join(map(str, seeds))} | "
                         + " | ".join(cell_of(pm, k) for k in KEYS) + " | " + " | ".join("" for _ in KEYS) + " | | |")
            table[key]["pragmatic"] = {f"{REPORT}/{k}": interval_json(pm, k) for k in KEYS}
        if key in FINALS:
            finals[key] = (by[REPORT], pm)
    print("\n".join(lines))
    for key, setting in FINALS.items():
        final = table.get(key)
        if final:
            seeds, intervals = ",".join(map(str, final["seeds"])), interval_lines(*finals[key])
            print(f"\n{ROWS[key][0]} ({setting}), seeds {seeds}:", *intervals, sep="\n")
            check_targets(*finals[key], final["usage"])
            lines += ["", f"{ROWS[key][0]}, seeds {seeds}:", *(f"- {x}" for x in intervals)]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    foot = (f"\nReal R2R, geometry only; `{REPORT}` = the report part of the package's held-out buildings (val_unseen, the other part, chooses each checkpoint); "
            f"SR / SPL / nDTW in %, TL in m; mean [95 % interval over seeds and episodes].\nCommand: `python {' '.join(sys.argv)}`; runs in `{args.runs}`.\n")
    (args.out_dir / f"{args.name}.md").write_text("\n".join(lines) + "\n" + foot)
    body = {"selection": "val_unseen/SR", "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)", "rows": table}
    (args.out_dir / f"{args.name}.json").write_text(json.dumps(body, indent=1) + "\n")
    return 0


def interval_lines(greedy: dict, prag: dict | None) -> list[str]:
    """Mean and 95 % interval over the seeds and episodes of one final recipe's test SR and SPL
    (greedy, and re-ranked where measured)."""
    out = []
    for name, rows in (("greedy", greedy), ("pragmatic", prag)):
        if rows:
            out.append(f"{REPORT} {name}: SR {icell(rows, 'SR', 1, 100.0)}, SPL {icell(rows, 'SPL', 1, 100.0)} (mean [95 % interval over seeds and episodes])")
    return out


def check_targets(greedy: dict, prag: dict | None, usage: list[dict]) -> None:
    """Print the issue's targets for one final recipe's runs."""
    sr, spl = interval(greedy, "SR").mean, interval(greedy, "SPL").mean
    print(f"target SR >= 0.55 on the held-out test buildings: {sr:.3f} -> {'holds' if sr >= 0.55 else 'fails'}")
    print(f"target SPL >= 0.48: {spl:.3f} -> {'holds' if spl >= 0.48 else 'fails'}")
    if prag:
        psr = interval(prag, "SR").mean
        print(f"target pragmatic SR >= 0.60: {psr:.3f} -> {'holds' if psr >= 0.60 else 'fails'}")
    if usage:
        mins = max(u["minutes"] for u in usage)
        print(f"target training <= 60 min: longest run {mins:.1f} min -> {'holds' if mins <= 60 else 'fails'}")


if __name__ == "__main__":
    sys.exit(main())
