"""The bad-input suite: every case ends in one clear line (exit code != 0) or a correct result.

Each test carries ``@pytest.mark.fault(CLASS, expect="error" | "result")``; ``scripts/reliability_table.py``
runs this folder and prints the table of classes x cases x outcome for ``docs/results/reliability.md``.
Helpers: :func:`run_cli` runs the CLI in this process and :func:`assert_clear_error` checks the
contract (non-zero exit, one line on stderr naming the culprit, no traceback).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from hypothesis import settings

from tests.helpers.cli import run_cli  # noqa: F401 (the bad-input tests import it from here)

# Fuzzing draws the same examples on every run (a failure in CI reproduces locally); set
# HYPOTHESIS_PROFILE=explore (and LANGNAV_FUZZ_EXAMPLES) for fresh random examples.
settings.register_profile("langnav", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "langnav"))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "fault(cls, expect='error'): a bad-input case of class cls (reliability table)")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "bad_input" in str(item.fspath) and item.get_closest_marker("fault") is None:
            raise pytest.UsageError(f"{item.nodeid}: every bad-input test needs @pytest.mark.fault(CLASS)")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call):
    outcome = yield
    report = outcome.get_result()
    path = os.environ.get("LANGNAV_RELIABILITY_REPORT")
    marker = item.get_closest_marker("fault")
    if not path or marker is None or report.when != "call" and not (report.when == "setup" and report.skipped):
        return
    row = {
        "class": marker.args[0],
        "expect": marker.kwargs.get("expect", "error"),
        "case": item.nodeid.split("::", 1)[-1],
        "outcome": report.outcome,
    }
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")


def assert_clear_error(code: int, err: str, *culprits: str) -> str:
    """Exit code != 0, no traceback, the last stderr line names every culprit; returns that line."""
    assert code != 0, f"expected an error exit, got 0; stderr: {err!r}"
    assert "Traceback" not in err, err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert lines, "no error message on stderr"
    line = lines[-1]
    for culprit in culprits:
        assert str(culprit) in line, f"{culprit!r} not named in {line!r}"
    return line


def assert_nothing_written(folder: Path, before: set[str]) -> None:
    """No file appeared in ``folder`` (recursively) beyond ``before``."""
    now = {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.exists() else set()
    assert now <= before, f"half-written files left behind: {sorted(now - before)}"
