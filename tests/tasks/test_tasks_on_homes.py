"""Every built-in task trains and evaluates on the houses with real structure (issue 34's
``priors_homes.yaml``: anchored objects, styles, layouts), selected with ``world.priors``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from langnav.cli.main import main
from tests.helpers.tiny import sets
from tests.tasks.test_per_episode_results import COMMON, CONFIGS

HOMES = "homes"
"""The shipped table by its name (``world.priors`` takes a name of :data:`~langnav.world.houses.priors.SHIPPED_TABLES` or a path)."""
TASKS = [t for t in CONFIGS if t != "verifier"]  # the verifier reads the world of the object-search run it is given


@pytest.mark.parametrize("task", TASKS)
def test_a_task_trains_on_the_homes_houses(task: str, tmp_path: Path) -> None:
    torch.set_num_threads(1)
    out = tmp_path / task
    assert main(["train", task, "--out", str(out), *sets(*CONFIGS[task], *COMMON, f"world.priors={HOMES}")]) == 0
    metrics = [p for p in (out / "metrics").glob("*.json") if not p.name.endswith((".episodes.json", "_results.json"))]
    assert metrics, f"{task}: no metrics written"
    for p in metrics:
        assert json.loads(p.read_text()), p
    assert "priors: homes" in (out / "config.yaml").read_text()


@pytest.mark.parametrize("task", ["objectnav", "roomnav", "pointnav"])
def test_a_task_trains_on_the_lattice(task: str, tmp_path: Path) -> None:
    torch.set_num_threads(1)
    out = tmp_path / task
    extra = ("world.graph=lattice", "world.lattice_m=1.0", f"world.priors={HOMES}")
    assert main(["train", task, "--out", str(out), *sets(*CONFIGS[task], *COMMON, *extra)]) == 0
    assert "graph: lattice" in (out / "config.yaml").read_text()
    assert any((out / "metrics").glob("*.json"))
