"""scripts/probe_search.py: the chance-success probe of an object-search world, written as a table and JSON."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from tests.helpers.paths import REPO
from tests.helpers.tiny import OBJECTNAV_WORLD

_SPEC = importlib.util.spec_from_file_location("probe_search", REPO / "scripts" / "probe_search.py")
probe_search = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = probe_search
_SPEC.loader.exec_module(probe_search)


def test_chance_success_of_a_tiny_world(tmp_path: Path) -> None:
    sets = [x for kv in OBJECTNAV_WORLD for x in ("--set", kv)]
    assert probe_search.main([*sets, "--seeds", "0,1", "--skip-training", "--out-dir", str(tmp_path)]) == 0
    body = json.loads((tmp_path / "search_probes.json").read_text())
    for agent in ("random", "random_near"):
        sr = body["chance"][agent]
        assert set(sr["per_seed"]) == {"0", "1"} and 0.0 <= sr["mean"] <= 1.0
    assert "memorisation" not in body and len(body["passes"]) == 2  # no training asked, no gap row
    assert body["passes"]["chance success, random walk stopping at its first detection"] == (body["chance"]["random"]["mean"] <= 0.01)
    table = (tmp_path / "search_probes.md").read_text()
    assert "| chance success, random walk stopping at its first detection | ≤ 0.01 |" in table


def test_each_seed_is_its_own_houses_and_another_world_stands_beside(tmp_path: Path) -> None:
    """Seed s draws houses of world.seed=s (the chance figure is over house seeds, not only over
    walks in one set of houses), and ``--beside`` puts another world's figures in a column."""
    sets = [x for kv in OBJECTNAV_WORLD for x in ("--set", kv)]
    assert probe_search.seed_sets(3) == ("world.seed=3", "train.seed=3")
    assert probe_search.main([*sets, "--seeds", "0", "--skip-training", "--out-dir", str(tmp_path), "--name", "one"]) == 0
    assert probe_search.main([*sets, "--seeds", "1", "--skip-training", "--out-dir", str(tmp_path), "--name", "two", "--beside", str(tmp_path / "one.json")]) == 0
    one, two = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("one", "two"))
    assert two["beside"]["seeds"] == [0] and two["beside"]["settings"] == one["settings"]
    row = next(line for line in (tmp_path / "two.md").read_text().splitlines() if line.startswith("| chance success, random walk"))
    assert row.split(" | ")[2].startswith(f"{one['chance']['random']['mean']:.3f}") and row.split(" | ")[3].startswith(f"{two['chance']['random']['mean']:.3f}"), row
    bad = tmp_path / "bad.json"
    bad.write_text('{"chance": {}}')
    with pytest.raises(SystemExit, match="bad.json: not a probe_search.py JSON"):
        probe_search.main([*sets, "--seeds", "0", "--skip-training", "--beside", str(bad)])


def test_a_longer_budget_is_the_default_stage_with_more_env_steps() -> None:
    from langnav.config import apply_overrides, parse_set
    from langnav.tasks.objectnav.search.config import ObjectNavConfig

    default = ObjectNavConfig()
    longer = apply_overrides(ObjectNavConfig(), parse_set([probe_search.budget(2_000_000)]), source="test")
    (a,), (b,) = default.train.stages, longer.train.stages
    assert b.env_steps == 2_000_000 and a.env_steps == 600_000
    assert (b.name, b.loop, b.ppo) == (a.name, a.loop, a.ppo)
