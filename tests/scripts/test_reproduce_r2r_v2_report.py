"""scripts/reproduce_r2r_v2.py --report: the table of finished runs on the report buildings, with
each final recipe's interval over seeds and episodes and its target check; a run chosen on the
reported split is refused."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from langnav.tasks.kit.episode_results import EpisodeResults, write_episodes

from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("reproduce_r2r_v2", REPO / "scripts" / "reproduce_r2r_v2.py")
r2r_v2 = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(r2r_v2)


N = 200


def _episodes(sr: float, spl_gap: float = 0.02) -> EpisodeResults:
    """N episodes whose SR column (0 / 1) has mean ``sr``."""
    ones = int(round(sr * N))
    success = np.array([1.0] * ones + [0.0] * (N - ones))
    return EpisodeResults.of([f"{k}_0" for k in range(N)], {"SR": success, "SPL": success * (1 - spl_gap / max(sr, 1e-9)), "nDTW": np.full(N, 0.6), "TL": np.full(N, 9.0)})


def _fake_run(runs: Path, key: str, seed: int, sr: float, prag_sr: float | None) -> None:
    run = runs / f"{key}_s{seed}"
    (run / "metrics").mkdir(parents=True)
    (run / "config.yaml").write_text("train:\n  select_metric: val_unseen/SR\n")
    for split in r2r_v2.SPLITS:
        write_episodes(run / "metrics" / f"{split}.episodes.json", "r2r", {split: _episodes(sr)})
    if prag_sr is not None:
        (run / "pragmatic").mkdir()
        write_episodes(run / "pragmatic" / "test.episodes.json", "r2r", {"test": _episodes(prag_sr)})
    (runs / f"{key}_s{seed}.usage.json").write_text(json.dumps({"minutes": 47.0 + seed, "peak_rss_mb": 1000.0}))


def test_report_gives_each_final_recipe_an_interval_and_checks_its_targets(tmp_path: Path, capsys) -> None:
    runs, out = tmp_path / "runs", tmp_path / "tables"
    for seed, (sr, prag) in enumerate([(0.55, 0.59), (0.56, 0.60), (0.57, 0.62)]):
        _fake_run(runs, "v2_known_graph", seed, sr, prag)
    _fake_run(runs, "fast", 0, 0.45, None)
    assert r2r_v2.main(["--report", "--rows", "fast,v2_known_graph", "--seeds", "0,1,2", "--row-seeds", "0",
                        "--runs", str(runs), "--out-dir", str(out), "--name", "t"]) == 0
    table = (out / "t.md").read_text()
    assert "| fast baseline | 0 | 45.0 [" in table  # one seed: the interval over the episodes
    line = next(x for x in table.splitlines() if x.startswith("- test greedy"))
    lo, hi = (float(v) for v in line.split("SR 56.0 [")[1].split("]")[0].split(", "))
    assert lo < 56.0 < hi
    assert "- test pragmatic: SR 60.3 [" in table
    printed = capsys.readouterr().out
    assert "target SR >= 0.55 on the held-out test buildings: 0.560 -> holds" in printed
    assert "target SPL >= 0.48: 0.540 -> holds" in printed
    assert "target pragmatic SR >= 0.60: 0.603 -> holds" in printed
    assert "longest run 49.0 min -> holds" in printed
    saved = json.loads((out / "t.json").read_text())
    assert saved["report"] == "test" and saved["rows"]["v2_known_graph"]["seeds"] == [0, 1, 2]
    assert saved["rows"]["v2_known_graph"]["test/SR"]["seeds"] == 3


def test_a_run_chosen_on_the_reported_split_is_refused(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    _fake_run(runs, "fast", 0, 0.45, None)
    (runs / "fast_s0" / "config.yaml").write_text("train:\n  select_metric: test/SR\n")
    with pytest.raises(SystemExit, match="chosen on 'test' and reported on 'test'"):
        r2r_v2.main(["--report", "--rows", "fast", "--row-seeds", "0", "--runs", str(runs), "--out-dir", str(tmp_path / "t")])


def test_back_translation_rows_mix_the_augmented_routes_where_they_say(tmp_path: Path) -> None:
    aug = tmp_path / "augmented.json"

    def flags_of(key: str) -> dict[str, str]:
        out = r2r_v2.bt_flags(aug, r2r_v2.ROWS[key][1])
        assert not any(f.startswith("@bt") for f in out)
        sets = [out[i + 1] for i, f in enumerate(out) if f == "--set"]
        return dict(s.split("=", 1) for s in sets)

    half = flags_of("backtranslation")
    assert half["data.augmented"] == str(aug) and half["data.augmented_share"] == "0.5"
    assert [s.get("data") for s in json.loads(half["train.stages"])] == ["train+augmented", "train+augmented"]
    assert flags_of("backtranslation_fifth")["data.augmented_share"] == "0.2"
    teacher = json.loads(flags_of("backtranslation_teacher")["train.stages"])
    assert [(s["feedback"], s.get("data")) for s in teacher] == [("teacher", "train+augmented"), ("mix", None)]
    assert r2r_v2.bt_flags(aug, r2r_v2.ROWS["fast"][1]) == r2r_v2.ROWS["fast"][1]
