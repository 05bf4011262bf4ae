"""scripts/objectnav_failure_table.py: the failure-mode table of the object-search agents, per seed
and pooled over the seeds, read from each run's failure report; a run chosen on test is refused."""

from __future__ import annotations

import importlib.util
import json
import os

import pytest

from langnav.tasks.objectnav.failures.rules import MODES
from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("objectnav_failure_table", REPO / "scripts" / "objectnav_failure_table.py")
table = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(table)


def _run(root, key: str, seed: int, sr: float, shares: dict[str, float], select: str = "val_seen/SR"):
    """A run folder with a config, a checkpoint and a failure report newer than the checkpoint."""
    run = root / f"{key}_s{seed}"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text(f"train:\n  select_metric: {select}\n")
    ckpt = run / "checkpoints" / "best.pt"
    ckpt.write_bytes(b"x")
    os.utime(ckpt, (1, 1))  # older than the report: the report is reused, no evaluation runs
    modes = {m: {"count": int(100 * shares.get(m, 0.0)), "share": shares.get(m, 0.0), "ci_low": 0.0, "ci_high": 1.0} for m in MODES}
    (run / "failures_test").mkdir()
    (run / "failures_test" / "failures.json").write_text(json.dumps({"splits": {"test": {"SR": sr, "failures": 100, "modes": modes}}}))


def test_the_table_pools_each_detector_over_its_seeds(tmp_path) -> None:
    runs = tmp_path / "runs"
    for s, (a, b) in enumerate(((0.6, 0.4), (0.4, 0.6))):
        _run(runs, "ets_goalseg", s, 0.5, {"commitment": a, "false_detection": b})
        _run(runs, "ets_goalseg_gt", s, 0.4, {"last_mile": 1.0})
    assert table.main(["--seeds", "0,1", "--runs", str(runs), "--out-dir", str(tmp_path / "out")]) == 0
    body = json.loads((tmp_path / "out" / "objectnav_failures.json").read_text())
    noisy = body["agents"]["noisy"]
    commitment = noisy["pooled"]["modes"]["commitment"]
    assert commitment["mean"] == pytest.approx(0.5)
    lo, hi = commitment["low"], commitment["high"]
    assert lo < 0.5 < hi  # the seeds disagree: a wide interval
    assert noisy["largest_per_seed"] == {"0": "commitment", "1": "false_detection"}
    assert body["agents"]["ground truth"]["pooled"]["largest"] == "last_mile"
    md = (tmp_path / "out" / "objectnav_failures.md").read_text()
    assert "| noisy, seed 1 | 50.0 | 100 |" in md and "| ground truth | 40.0 [40.0, 40.0] |" in md


def test_a_run_chosen_on_test_is_refused(tmp_path) -> None:
    runs = tmp_path / "runs"
    _run(runs, "ets_goalseg", 0, 0.5, {"commitment": 1.0}, select="test/SR")
    with pytest.raises(SystemExit, match="chosen on 'test'"):
        table.main(["--seeds", "0", "--runs", str(runs), "--out-dir", str(tmp_path / "out")])
