"""Failure modes of the trained object-search agents on the unseen ``test`` houses, per seed and
pooled, with the ground-truth detector beside the noisy one.

For every seed k it takes ``ets_goalseg_s<k>`` (noisy detector, the default recipe) and
``ets_goalseg_gt_s<k>`` (ground truth) of ``--runs`` (``scripts/reproduce_objectnav.py`` trains
them), runs ``langnav eval objectnav --checkpoint RUN/checkpoints/best.pt --split test --failures
RUN/failures_test`` once (the report is reused while its checkpoint is older than it) and writes
``objectnav_failures.md`` / ``.json``: per agent and seed the SR, the failures, and each mode's share
of the classified failures with its 95 % percentile bootstrap interval over episodes (the report's
own, :mod:`langnav.tasks.objectnav.failures.statistics`); then per detector the modes' shares pooled
over the seeds, with a 95 % Student's t interval over the seeds' shares (each seed's agent fails on
its own episodes, so seeds are the units). Nothing is chosen here; the checkpoints were chosen on
``val_seen``.

    python scripts/objectnav_failure_table.py --seeds 0,1,2,3,4 --runs runs/objectnav_table --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, check_selection, seed_interval, selection_of  # noqa: E402

from langnav.tasks.objectnav.failures.rules import MODE_TITLES, MODES  # noqa: E402

AGENTS = (("noisy", "ets_goalseg"), ("ground truth", "ets_goalseg_gt"))
"""Agents: label, run key (``<key>_s<seed>`` under ``--runs``)."""
SPLIT = "test"


def report(run: Path) -> dict:
    """The test split of the run's failure report (written when missing or older than best.pt)."""
    folder = run / "failures_test"
    path = folder / "failures.json"
    ckpt = run / "checkpoints" / "best.pt"
    if not path.exists() or path.stat().st_mtime < ckpt.stat().st_mtime:
        call([bin_path("langnav"), "eval", "objectnav", "--checkpoint", str(ckpt), "--split", SPLIT, "--failures", str(folder)])
    return json.loads(path.read_text())["splits"][SPLIT]


def pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f}"


def mode_cell(row: dict) -> str:
    """A mode's share with its interval, ``0`` when no failure has it."""
    if not row["count"]:
        return "0"
    return f"{pct(row['share'])} [{pct(row['ci_low'])}, {pct(row['ci_high'])}]"


def record(values: list[float]) -> dict[str, float]:
    """The seeds' mean and interval (:func:`tableutil.seed_interval`) as a record of the tables' JSON."""
    iv = seed_interval(values)
    return {"mean": iv.mean, "low": iv.low, "high": iv.high}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--runs", type=Path, default=Path("runs/objectnav_table"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    head = "| agent | SR % | failures | " + " | ".join(MODE_TITLES[m] for m in MODES) + " |"
    rule = "|---" * (3 + len(MODES)) + "|"
    lines = [
        f"Failure modes on the unseen `{SPLIT}` houses (`langnav eval objectnav --failures`; rules in "
        "`langnav/tasks/objectnav/failures/rules.py`): share of the classified failures (%), 95 % percentile bootstrap "
        "interval over episodes; checkpoints chosen on val_seen SR.",
        "", head, rule,
    ]
    out: dict = {"seeds": seeds, "split": SPLIT, "selection": "val_seen/SR", "report": SPLIT, "agents": {}}
    pooled_lines = ["", f"Pooled over seeds {args.seeds}: each mode's share, mean over the seeds [95 % Student's t interval over the seeds].", "",
                    "| agent | SR % | failures per seed | " + " | ".join(MODE_TITLES[m] for m in MODES) + " |", rule]
    for label, key in AGENTS:
        per_seed = {}
        for s in seeds:
            run = args.runs / f"{key}_s{s}"
            check_selection(f"{key} seed {s} ({run})", selection_of(run), SPLIT)
            r = report(run)
            per_seed[s] = r
            lines.append(f"| {label}, seed {s} | {pct(r['SR'])} | {r['failures']} | " + " | ".join(mode_cell(r["modes"][m]) for m in MODES) + " |")
        pooled = {m: record([per_seed[s]["modes"][m]["share"] or 0.0 for s in seeds]) for m in MODES}
        sr = record([per_seed[s]["SR"] for s in seeds])
        pooled_lines.append(
            f"| {label} | {pct(sr['mean'])} [{pct(sr['low'])}, {pct(sr['high'])}] | {np.mean([per_seed[s]['failures'] for s in seeds]):.0f} | "
            + " | ".join(f"{pct(v['mean'])} [{pct(v['low'])}, {pct(v['high'])}]" for v in pooled.values()) + " |"
        )
        largest = max(MODES, key=lambda m: pooled[m]["mean"])
        out["agents"][label] = {
            "run": key,
            "seeds": {str(s): {"SR": r["SR"], "failures": r["failures"], "modes": r["modes"]} for s, r in per_seed.items()},
            "pooled": {"SR": sr, "modes": pooled, "largest": largest},
            "largest_per_seed": {str(s): max(MODES, key=lambda m: per_seed[s]["modes"][m]["share"] or 0.0) for s in seeds},
        }
    text = "\n".join(lines + pooled_lines)
    print(text)
    (args.out_dir / "objectnav_failures.md").write_text(text + "\n")
    (args.out_dir / "objectnav_failures.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out_dir / 'objectnav_failures.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
