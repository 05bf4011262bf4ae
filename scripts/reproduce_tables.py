"""Reproduce the thesis' navigation tables (ch. 3) with ``langnav train r2r``, on either world.

Tables (NE, SR, SPL, nDTW of each run's best checkpoint — chosen on val_unseen — on val_seen,
val_unseen and the unseen ``test`` houses, which are evaluated once at the end and reported; each
cell the mean [95 % interval over seeds and episodes], :func:`langnav.stats.row_interval`; a run
that chose on the reported split is refused; ``table_<N>_<world>.json`` beside each table):

* ``3.1`` feedback: teacher forcing, student forcing, teacher → student, teacher → mixed (the default);
* ``3.2`` word embeddings: learned, GloVe (fixed / fine-tuned), word2vec (fixed / fine-tuned);
* ``3.3`` previous-action embedding size 32 / 200 / 500 / 800;
* ``ablation`` the default recipe without language (every word ``<UNK>``) or without perception.

Every row is a normal ``langnav train r2r`` run folder under ``--runs``; rows that share a config
(the default recipe is a row of all three tables) share one run, and finished runs are reused.
Each run uses one torch thread: on 2 cores the small LSTM trains as fast with one thread as with
two, so ``--jobs 2`` (two runs side by side) finishes about twice as many runs per hour. Several
invocations may share ``--runs``: a run another invocation is training is waited for, not repeated.

    python scripts/reproduce_tables.py --table all --seeds 1 --jobs 2 --out-dir docs/tables
    python scripts/reproduce_tables.py --table 3.3 --world real --connectivity ../shared/data/connectivity \\
        --r2r-dir ../shared/data/r2r --iterations 3000 --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import check_selection, claim, claim_line, icell, interval_json, run_episodes, selection_of  # noqa: E402

KEYS = ("NE", "SR", "SPL", "nDTW")
SPLITS = ("val_seen", "val_unseen", "test")
REPORT = "test"


def configs(iterations: int) -> dict[str, dict]:
    """``--set`` overrides of every distinct run, by run name (``iterations`` per run in total)."""
    half = iterations // 2

    def stages(*parts: tuple[str, int, str]) -> list[dict]:
        return [{"name": n, "iterations": i, "feedback": f, "teacher_prob": 0.5} for n, i, f in parts]

    default = stages(("teacher", half, "teacher"), ("mix", iterations - half, "mix"))
    out = {
        "teacher": {"train.stages": stages(("teacher", iterations, "teacher"))},
        "student": {"train.stages": stages(("student", iterations, "student"))},
        "teacher_student": {"train.stages": stages(("teacher", half, "teacher"), ("student", iterations - half, "student"))},
        "default": {"train.stages": default},
    }
    for emb in ("glove", "word2vec"):
        for freeze in (True, False):
            out[f"{emb}_{'fixed' if freeze else 'tuned'}"] = {"train.stages": default, "text.embeddings": emb, "text.freeze_embeddings": freeze}
    for d in (200, 500, 800):
        out[f"prev{d}"] = {"train.stages": default, "model.prev_action_dim": d}
    out["unk"] = {"train.stages": default, "data.unk_instructions": True}
    out["zero_features"] = {"train.stages": default, "data.zero_features": True}
    return out


TABLES: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "ablation": ("does the benchmark need language and perception?", [
        ("full model (default)", "default"),
        ("every instruction word `<UNK>`", "unk"),
        ("perception features zeroed", "zero_features"),
    ]),
    "3.1": ("feedback during training", [
        ("teacher forcing", "teacher"),
        ("student forcing", "student"),
        ("teacher → student", "teacher_student"),
        ("teacher → mixed ½ (default)", "default"),
    ]),
    "3.2": ("word embeddings", [
        ("learned (default)", "default"),
        ("GloVe 50-d, fixed", "glove_fixed"),
        ("GloVe 50-d, fine-tuned", "glove_tuned"),
        ("word2vec, fixed", "word2vec_fixed"),
        ("word2vec, fine-tuned", "word2vec_tuned"),
    ]),
    "3.3": ("previous-action embedding size", [
        ("32 (default)", "default"),
        ("200", "prev200"),
        ("500", "prev500"),
        ("800", "prev800"),
    ]),
}


CLAIMS: dict[str, list[tuple[str, str, str, str]]] = {
    "ablation": [
        ("the full model > every instruction word <UNK>", "default", "unk", "Thomason et al. 2019: a follower without language falls well below the full model"),
        ("the full model > perception features zeroed", "default", "zero_features", "Thomason et al. 2019: a follower without vision falls well below the full model"),
    ],
    "3.1": [("student forcing > teacher forcing", "student", "teacher", "Anderson et al. 2018 / thesis Table 3.1: unseen SR 21.8 vs 19.6 / 22.34 vs 20.51")],
    "3.2": [("GloVe 50-d, fine-tuned > learned embeddings", "glove_tuned", "default", "thesis Table 3.2: unseen SR 23.49 vs 22.34 (NE 7.15 vs 7.67 m)")],
    "3.3": [("an 800-d previous-action embedding > 32-d", "prev800", "default", "thesis Table 3.3: unseen SR 23.93 vs 22.34")],
}
"""The directional claims each table judges on test SR (paired over seeds and episodes): (claim,
row A, row B, the seed's figure)."""


def command(name: str, overrides: dict, seed: int, run_dir: Path, args: argparse.Namespace) -> list[str]:
    """The ``langnav train r2r`` command of one run."""
    sets = {**overrides, "train.seed": seed, "train.eval_every": max(1, args.iterations // 4), "train.checkpoint_every": args.iterations, "train.threads": 1}
    cmd = [sys.executable, "-m", "langnav.cli.main", "train", "r2r", "--out", str(run_dir)]
    if args.world == "real":
        cmd += ["--connectivity", args.connectivity, "--r2r-dir", args.r2r_dir]
    for key, value in sets.items():
        cmd += ["--set", f"{key}={json.dumps(value)}"]
    return cmd


def run_dir_of(name: str, seed: int, args: argparse.Namespace) -> Path:
    return args.runs / args.world / f"{name}_seed{seed}"


def episodes_of(run_dir: Path) -> dict:
    """{split: per-episode results} of a finished run (refused when it chose on the reported split)."""
    check_selection(str(run_dir), selection_of(run_dir), REPORT)
    return {s: run_episodes(run_dir, s) for s in SPLITS}


def try_run(name: str, overrides: dict, seed: int, args: argparse.Namespace) -> bool:
    """Train one run unless it is finished or another worker holds it; whether it is finished."""
    run_dir = run_dir_of(name, seed, args)
    done = run_dir / "metrics" / f"{REPORT}.episodes.json"
    if done.exists() and not args.force:
        return True
    # The lock and the log lie beside the run folder: langnav trains only into a new or empty
    # folder. An interrupted run (a stopped session: SIGTERM saves checkpoints/last.pt) is
    # continued with --resume, bit for bit; one stopped before its first checkpoint is trained
    # again over its own folder (--force; langnav refuses it on a folder it did not make).
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    lock, log_path = run_dir.parent / f".{run_dir.name}.training", run_dir.parent / f"{run_dir.name}.log"
    if not _claim(lock):
        return False
    resume = (run_dir / "checkpoints" / "last.pt").exists() and not args.force
    cmd = command(name, overrides, seed, run_dir, args) + (["--resume"] if resume else ["--force"] if run_dir.exists() else [])
    print(f"[tables] start {run_dir}", flush=True)
    t0 = time.time()
    try:
        with open(log_path, "a" if resume else "w") as log:
            rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
    finally:
        lock.unlink(missing_ok=True)
    if rc != 0:
        raise SystemExit(f"{run_dir}: training failed (exit {rc}); see {log_path}")
    minutes = (time.time() - t0) / 60
    TRAINED.append(minutes)
    print(f"[tables] done {run_dir} in {minutes:.1f} min", flush=True)
    return True


def wall_note(seconds: float, runs: int) -> str:
    """How long the command took, and how much of it was training: the runs it trained (each one's
    minutes) and those it found finished (trained by an earlier invocation, whose times it does not know)."""
    trained = sorted(TRAINED)
    said = f"{seconds / 60:.0f} min wall for all tables of the command"
    if trained:
        said += f"; it trained {len(trained)} of the {runs} runs, {trained[0]:.0f}–{trained[-1]:.0f} min each"
    if len(trained) < runs:
        said += f"; {runs - len(trained)} finished runs were reused from earlier invocations"
    return said


def worker(jobs: list[tuple[str, int]], cfgs: dict[str, dict], args: argparse.Namespace) -> None:
    """Train every job not finished and not held by another worker; then wait for the held ones."""
    while True:
        finished = [try_run(name, cfgs[name], seed, args) for name, seed in jobs]
        if all(finished):
            return
        time.sleep(10)


TRAINED: list[float] = []
"""Minutes of each run this process trained (the others were finished before it started)."""
_CLAIMING = threading.Lock()
"""Serialises the claims of this process's workers (a stale lock's takeover reads, then unlinks)."""


def _claim(lock: Path) -> bool:
    """Atomically create ``lock`` holding this process's id (written to a private file first, then
    hard-linked into place, so no reader sees it empty); False when a live process holds it. The
    lock of a process that is gone (a killed session) is taken over."""
    with _CLAIMING:
        mine = lock.with_name(f"{lock.name}.{os.getpid()}.{threading.get_ident()}")
        mine.write_text(f"{os.getpid()}\n")
        try:
            for _ in range(2):
                try:
                    os.link(mine, lock)
                    return True
                except FileExistsError:
                    pass
                try:
                    pid = int(lock.read_text().strip() or -1)
                    if pid <= 0:
                        raise ValueError(pid)
                    os.kill(pid, 0)
                    return False  # its holder is alive
                except (ProcessLookupError, ValueError, FileNotFoundError):
                    lock.unlink(missing_ok=True)  # gone: take it over
                except PermissionError:
                    return False  # alive, another user's
            return False
        finally:
            mine.unlink(missing_ok=True)


def table_markdown(table: str, results: dict[tuple[str, int], dict], args: argparse.Namespace) -> tuple[str, dict]:
    """One table as markdown and JSON (cells: mean [95 % interval over seeds and episodes]; NE in m, the rest in %)."""
    title, rows = TABLES[table]
    seeds = list(range(args.seeds))
    lines = [
        f"Table {table}, {title}, {args.world} world: {args.iterations} iterations per run, {args.seeds} seed{'s' if args.seeds > 1 else ''}; "
        f"mean [95 % interval over seeds and episodes] (langnav.stats.row_interval{'; one seed: over the episodes only' if args.seeds == 1 else ''}); "
        f"best checkpoint by val_unseen SR, `{REPORT}` reported only. NE in m, SR / SPL / nDTW in %.",
        "",
        "| variant | " + " | ".join(f"{s} {k}" for s in SPLITS for k in KEYS) + " |",
        "|---|" + "---|" * (len(SPLITS) * len(KEYS)),
    ]
    body: dict = {"seeds": seeds, "selection": "val_unseen/SR", "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)", "rows": {}}
    for label, name in rows:
        by = {split: {s: results[(name, s)][split] for s in seeds} for split in SPLITS}
        cells = [icell(by[split], k, 2, 1.0) if k == "NE" else icell(by[split], k, 1, 100.0) for split in SPLITS for k in KEYS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
        body["rows"][label] = {"run": name, **{f"{split}/{k}": interval_json(by[split], k) for split in SPLITS for k in KEYS}}
    claims = [
        claim(f"R2R Table {table}: {text} ({args.world}, {REPORT} SR)", {s: results[(a, s)][REPORT] for s in seeds}, {s: results[(b, s)][REPORT] for s in seeds}, "SR",
              seed_direction="A > B", reference=reference, scale=100.0)
        for text, a, b, reference in CLAIMS.get(table, [])
    ]  # fmt: skip
    if claims:
        body["claims"] = claims
        lines += ["", "Claims (paired over seeds and episodes, test SR in points):", "", *(f"- {claim_line(c, 1)}" for c in claims)]
    runs = ", ".join(sorted({f"`{args.runs / args.world / name}_seed*`" for _, name in rows}))
    lines += ["", f"Run folders: {runs}."]
    return "\n".join(lines) + "\n", body


def main(argv: list[str] | None = None) -> int:
    from langnav.versions import warn_if_unpinned

    warn_if_unpinned(Path(__file__).resolve().parents[1] / "constraints.txt")  # figures made with other libraries may differ
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", required=True, choices=(*TABLES, "all"))
    parser.add_argument("--world", default="procedural", choices=("procedural", "real"))
    parser.add_argument("--connectivity")
    parser.add_argument("--r2r-dir")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=2400, help="iterations per run (default: the default recipe's 2,400)")
    parser.add_argument("--jobs", type=int, default=1, help="runs trained side by side (one torch thread each)")
    parser.add_argument("--runs", type=Path, default=Path("runs/tables"))
    parser.add_argument("--out-dir", type=Path, required=True, help="folder for table_<N>_<world>.md")
    parser.add_argument("--force", action="store_true", help="retrain even when a run folder has metrics")
    args = parser.parse_args(argv)
    if args.world == "real" and not (args.connectivity and args.r2r_dir):
        parser.error("--world real needs --connectivity and --r2r-dir")

    tables = list(TABLES) if args.table == "all" else [args.table]
    cfgs = configs(args.iterations)
    names = list(dict.fromkeys(name for t in tables for _, name in TABLES[t][1]))
    jobs = [(name, seed) for seed in range(args.seeds) for name in names]
    t0 = time.time()
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for f in [pool.submit(worker, jobs, cfgs, args) for _ in range(max(1, args.jobs))]:
            f.result()
    results = {(name, seed): episodes_of(run_dir_of(name, seed, args)) for name, seed in jobs}
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for t in tables:
        text, body = table_markdown(t, results, args)
        path = args.out_dir / f"table_{t.replace('.', '_')}_{args.world}.md"
        path.write_text(text + f"\nCommand: `python {' '.join(sys.argv)}` ({wall_note(time.time() - t0, len(jobs))}).\n")
        path.with_suffix(".json").write_text(json.dumps(body, indent=2) + "\n")
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
