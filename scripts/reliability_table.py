"""Run the bad-input suite (tests/bad_input) and print its reliability table for docs/results.md.

    python scripts/reliability_table.py [pytest args...]

One row per fault class: how many cases, what a correct outcome is (one clear line and exit code
!= 0, or a correct result), and how many cases ended that way. Exit code: pytest's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.jsonl"
        env = {**os.environ, "LANGNAV_RELIABILITY_REPORT": str(report), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
        code = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(ROOT / "tests" / "bad_input"), *argv], cwd=ROOT, env=env)
        rows = [json.loads(line) for line in report.read_text().splitlines()] if report.exists() else []
    table: dict[tuple[str, str], dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        table[(r["class"], r["expect"])][r["outcome"]].append(r["case"])
    print("\n| class | cases | correct outcome | held | failed / skipped |")
    print("|---|---:|---|---:|---|")
    total = held = 0
    for (cls, expect), outcomes in sorted(table.items()):
        n = sum(len(v) for v in outcomes.values())
        ok = len(outcomes.get("passed", []))
        total, held = total + n, held + ok
        what = "one clear line, exit != 0, nothing half-written" if expect == "error" else "correct result"
        bad = "; ".join(f"{k}: {', '.join(v)}" for k, v in outcomes.items() if k != "passed") or "-"
        print(f"| {cls} | {n} | {what} | {ok} | {bad} |")
    print(f"| **all** | **{total}** | | **{held}** | |")
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
