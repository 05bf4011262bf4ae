"""scripts/reproduce_r2r_v2.py --report: the table of finished runs, with each final recipe's
bootstrap CI over seeds and its target check."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("reproduce_r2r_v2", REPO / "scripts" / "reproduce_r2r_v2.py")
r2r_v2 = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(r2r_v2)


def _fake_run(runs: Path, key: str, seed: int, sr: float, prag_sr: float | None) -> None:
    run = runs / f"{key}_s{seed}"
    (run / "metrics").mkdir(parents=True)
    for split in r2r_v2.SPLITS:
        (run / "metrics" / f"{split}.json").write_text(json.dumps({"SR": sr, "SPL": sr - 0.02, "nDTW": 0.6, "TL": 9.0}))
    if prag_sr is not None:
        (run / "pragmatic").mkdir()
        (run / "pragmatic" / "val_unseen.json").write_text(json.dumps({"SR": prag_sr, "SPL": 0.3, "nDTW": 0.3, "TL": 38.0}))
    (runs / f"{key}_s{seed}.usage.json").write_text(json.dumps({"minutes": 47.0 + seed, "peak_rss_mb": 1000.0}))


def test_report_gives_each_final_recipe_a_ci_and_checks_its_targets(tmp_path: Path, capsys) -> None:
    runs, out = tmp_path / "runs", tmp_path / "tables"
    for seed, (sr, prag) in enumerate([(0.55, 0.59), (0.56, 0.60), (0.57, 0.62)]):
        _fake_run(runs, "v2_known_graph", seed, sr, prag)
    _fake_run(runs, "fast", 0, 0.45, None)
    assert r2r_v2.main(["--report", "--rows", "fast,v2_known_graph", "--seeds", "0,1,2", "--row-seeds", "0",
                        "--runs", str(runs), "--out-dir", str(out), "--name", "t"]) == 0
    table = (out / "t.md").read_text()
    assert "| fast baseline | 0 | 45.0 |" in table
    assert "56.0 ± 1.0" in table  # mean ± sample std over the three seeds
    # the percentile bootstrap of three values lies within their range and contains the mean
    line = next(x for x in table.splitlines() if x.startswith("- held-out greedy"))
    lo, hi = (float(v) for v in line.split("SR 56.0 [")[1].split("]")[0].split(", "))
    assert 55.0 <= lo <= 56.0 <= hi <= 57.0
    assert "- held-out pragmatic: SR 60.3 [" in table
    printed = capsys.readouterr().out
    assert "target SR >= 0.55 on the held-out buildings: 0.560 -> holds" in printed
    assert "target SPL >= 0.48: 0.540 -> holds" in printed
    assert "target pragmatic SR >= 0.60: 0.603 -> holds" in printed
    assert "longest run 49.0 min -> holds" in printed
    saved = json.loads((out / "t.json").read_text())
    assert saved["v2_known_graph"]["seeds"] == [0, 1, 2]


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
