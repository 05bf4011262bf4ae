"""Run the bad-input suite (tests/bad_input) and print its reliability table for docs/results/reliability.md.

    python scripts/reliability_table.py [pytest args...]

One row per fault class: how many cases, how many ended in one clear error line (exit code != 0)
and how many in a correct result, as each test expects (``@pytest.mark.fault(CLASS, expect=...)``),
and any case that did not. Exit code: pytest's.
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
    table: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        held = r["outcome"] == "passed"
        table[r["class"]][r["expect"] if held else r["outcome"]].append(r["case"])
    print("\n| class | cases | clear error: one line naming the culprit, exit != 0, nothing half-written | correct result | failed or skipped |")
    print("|---|---:|---:|---:|---|")
    totals = [0, 0, 0]
    for cls, outcomes in sorted(table.items()):
        errors, results = len(outcomes.get("error", [])), len(outcomes.get("result", []))
        bad = "; ".join(f"{k}: {', '.join(v)}" for k, v in outcomes.items() if k not in ("error", "result")) or "-"
        n = sum(len(v) for v in outcomes.values())
        totals = [totals[0] + n, totals[1] + errors, totals[2] + results]
        print(f"| {cls} | {n} | {errors} | {results} | {bad} |")
    print(f"| **all** | **{totals[0]}** | **{totals[1]}** | **{totals[2]}** | |")
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
