"""scripts/same_figures.py: comparing two run folders (no training; fake runs written here)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest
import torch

from langnav.checkpoints import save_checkpoint

_PATH = Path(__file__).resolve().parents[2] / "scripts" / "same_figures.py"
_SPEC = importlib.util.spec_from_file_location("same_figures", _PATH)
sf = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = sf  # dataclasses look their module up while the class is built
_SPEC.loader.exec_module(sf)

LOG_HEADER = "iteration,stage,loss,train_steps_per_s,val/SR\n"


def _fake_run(folder: Path, *, weight: float = 0.5, steps_per_s: float = 1000.0, sr: float = 0.25) -> Path:
    """A tiny run folder: two checkpoints, log.csv, eval.csv, metrics, config, meta and command."""
    torch.manual_seed(0)
    model = {"encoder.weight": torch.randn(3, 4), "decoder.bias": torch.full((2,), weight)}
    optim = {"state": {0: {"step": torch.tensor(2.0), "exp_avg": torch.ones(3, 4)}}, "param_groups": [{"lr": 1e-3, "params": [0]}]}
    (folder / "checkpoints").mkdir(parents=True)
    for name in ("last", "best"):
        save_checkpoint(folder / "checkpoints" / f"{name}.pt", {"task": "toy", "model": model, "optim": optim, "config": {"train": {"seed": 0}}, "state": {"iteration": 20}})
    (folder / "log.csv").write_text(LOG_HEADER + f"10,train,1.5,{steps_per_s},\n20,train,1.25,{steps_per_s * 1.1},{sr}\n")
    (folder / "eval.csv").write_text(f"iteration,stage,val/SR\n20,train,{sr}\n")
    (folder / "metrics").mkdir()
    (folder / "metrics" / "val.json").write_text(json.dumps({"n": 4, "SR": sr, "SPL": 0.2}))
    (folder / "config.yaml").write_text("train:\n  seed: 0\n  threads: 1\n")
    (folder / "meta.json").write_text(json.dumps({"git_sha": str(folder), "torch": "x", "seed": 0}))
    (folder / "command.txt").write_text(f"langnav train toy --out {folder}\n")
    (folder / "curves.png").write_bytes(folder.name.encode())
    return folder


def test_identical_runs_are_the_same(tmp_path: Path) -> None:
    base, new = _fake_run(tmp_path / "base"), _fake_run(tmp_path / "new")
    result = sf.compare_runs(base, new)
    assert result.same, result.differences
    assert result.summary() == "same"
    # two checkpoints, both CSVs, the metrics, config.yaml and meta.json; command.txt and the plot are skipped
    assert result.files == 7


def test_one_changed_weight_is_named(tmp_path: Path) -> None:
    base, new = _fake_run(tmp_path / "base"), _fake_run(tmp_path / "new", weight=0.75)
    result = sf.compare_runs(base, new)
    assert not result.same
    assert result.differences == [("checkpoints/best.pt", "model.decoder.bias"), ("checkpoints/last.pt", "model.decoder.bias")]
    assert result.summary() == "differs: checkpoints/best.pt model.decoder.bias"


def test_a_one_ulp_change_differs_and_names_the_cell(tmp_path: Path) -> None:
    sr = 0.25
    base = _fake_run(tmp_path / "base", sr=sr)
    new = _fake_run(tmp_path / "new", sr=float(torch.nextafter(torch.tensor(sr, dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64))))
    found = dict(sf.compare_runs(base, new).differences)
    assert found == {"log.csv": "row 2 (iteration 20) column val/SR", "eval.csv": "row 1 (iteration 20) column val/SR", "metrics/val.json": "SR"}


def test_timing_columns_host_fields_and_paths_are_ignored(tmp_path: Path) -> None:
    base, new = _fake_run(tmp_path / "base"), _fake_run(tmp_path / "new", steps_per_s=2345.0)
    assert (base / "log.csv").read_text() != (new / "log.csv").read_text()
    assert sf.compare_runs(base, new).same


def test_a_file_written_by_one_side_only_differs(tmp_path: Path) -> None:
    base, new = _fake_run(tmp_path / "base"), _fake_run(tmp_path / "new")
    save_checkpoint(new / "checkpoints" / "stage_0_train.pt", {"task": "toy", "model": {}, "config": {}})
    assert sf.compare_runs(base, new).differences == [("checkpoints/stage_0_train.pt", "only in new")]


def test_an_optimiser_state_difference_is_found(tmp_path: Path) -> None:
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    model = {"w": torch.zeros(2)}
    save_checkpoint(a, {"task": "toy", "model": model, "optim": {"state": {0: {"exp_avg": torch.zeros(2)}}}, "config": {}})
    save_checkpoint(b, {"task": "toy", "model": model, "optim": {"state": {0: {"exp_avg": torch.tensor([0.0, -0.0])}}}, "config": {}})
    assert sf.compare_checkpoints(a, b) == "optim.state.0.exp_avg"  # -0.0 is another bit pattern


@pytest.mark.parametrize(
    ("name", "timing"),
    [("train_steps_per_s", True), ("collect_steps_per_s", True), ("time", True), ("wall_s", True), ("elapsed", True), ("eval/seconds", True),
     ("val_seen/SR", False), ("iteration", False), ("time_limit_min", False), ("env_steps", False), ("loss", False)],
)
def test_timing_names(name: str, timing: bool) -> None:
    assert sf.is_timing(name) is timing


def test_quick_commands_replace_the_budget_and_keep_the_recipe() -> None:
    run = Path("/runs/x")
    for job in sf.JOBS.values():
        full, quick = job.commands(run, False), job.commands(run, True)
        assert full[0][:2] == quick[0][:2] == ["train", job.name]
        assert full[0][-2:] == quick[0][-2:] == ["--out", str(run)]
        assert "train.threads=1" in full[0] and "train.threads=1" in quick[0]
        assert [c[:2] for c in full[1:]] == [c[:2] for c in quick[1:]]
        assert all(str(run) in " ".join(c) and "{run}" not in " ".join(c) for c in full[1:])
    assert sf.JOBS["roomnav"].commands(run, True)[0][2:4] == ["--preset", "full"]


def test_the_bootstrap_report_is_checked(tmp_path: Path) -> None:
    root = tmp_path / "tree"
    good = f"same_figures: langnav {root}/langnav/__init__.py\nsame_figures: configs {root}/configs\n"
    assert sf.origin_fault(good, root) is None
    assert "not from" in sf.origin_fault("same_figures: langnav /elsewhere/langnav/__init__.py\n", root)
    assert "presets read from" in sf.origin_fault(f"same_figures: langnav {root}/langnav/__init__.py\nsame_figures: configs /work/x/configs\n", root)
    assert "another tree" in sf.origin_fault(good + "same_figures: stray langnav.io /elsewhere/langnav/io.py\n", root)
    assert "did not report" in sf.origin_fault("", root)


def test_a_key_or_column_on_one_side_only_is_named_with_its_side(tmp_path: Path) -> None:
    assert sf.compare_values({"train": {"seed": 0}}, {"train": {"seed": 0, "nonfinite": "stop"}}) == "train.nonfinite (only in new)"
    (tmp_path / "a.csv").write_text("iteration,loss,train_steps_per_s\n1,0.5,10\n")
    (tmp_path / "b.csv").write_text("iteration,loss\n1,0.5\n")  # a timing column alone may come and go
    assert sf.compare_csv(tmp_path / "a.csv", tmp_path / "b.csv") is None
    (tmp_path / "b.csv").write_text("iteration,loss,grad_norm\n1,0.5,2.0\n")
    assert sf.compare_csv(tmp_path / "a.csv", tmp_path / "b.csv") == "columns (grad_norm only in new)"


def test_a_declared_new_setting_is_no_difference_but_anything_else_is(monkeypatch) -> None:
    monkeypatch.setattr(sf, "NEW_SETTINGS", {"train.device"})
    base = {"config": {"train": {"seed": 0}}}
    assert sf.compare_values(base, {"config": {"train": {"seed": 0, "device": "auto"}}}) is None  # a checkpoint's config
    assert sf.compare_values(base["config"], {"train": {"seed": 0, "device": "auto"}}) is None  # config.yaml
    assert sf.compare_values(base, {"config": {"train": {"seed": 1, "device": "auto"}}}) == "config.train.seed"
    assert sf.compare_values(base, {"config": {"train": {"seed": 0, "threads": 2}}}) == "config.train.threads (only in new)"
    assert sf.compare_values({"train": {"seed": 0, "device": "cpu"}}, {"train": {"seed": 0}}) == "train.device (only in base)"  # a removed one still is


def test_the_upgrade_gives_an_old_config_the_new_shape_over_the_new_defaults(tmp_path):
    """What --upgrade-configs compares: an old PointNav config (``synth:``) as the new tree loads it."""
    from langnav.config import to_dict
    from langnav.tasks.pointnav.config import PointNavConfig

    upgrade = sf.ConfigUpgrade(_PATH.parents[1], "pointnav")
    config, keys = upgrade({"synth": {"houses": 8, "seed": 2, "val_routes": 40}, "task": {"max_steps": 20}}, {"synth.priors": {"sha256": "0" * 64}})
    expected = to_dict(PointNavConfig())
    expected["world"].update(houses=8, seed=2)
    expected["data"]["val_routes"] = 40
    expected["task"]["max_steps"] = 20
    assert config == json.loads(json.dumps(expected)) and keys == {"world.priors": {"sha256": "0" * 64}}
    assert upgrade({"synth": {"houses": 8}})[1] is None
