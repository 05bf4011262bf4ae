"""Object search's config shape (issue 32): ``world:`` replaced ``synth:``, old runs still load.

A config saved before the change (a checkpoint's ``config``, a run folder's ``config.yaml``) had a
``synth:`` group of house and route keys; it upgrades to ``world.*`` with the same house values and
without the route keys, which object search never read, and builds the same houses. An old key given
now is refused, naming the new one."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from langnav.cli.main import main
from langnav.config import apply_overrides, to_dict
from langnav.config_moves import upgrade_keys
from langnav.config_rules import saved_source
from langnav.tasks.objectnav.search.config import ObjectNavConfig
from langnav.tasks.objectnav.search.task import ObjectNavTask
from langnav.world.config import HOUSE_FIELDS, synth_config
from langnav.world.houses.synth import SynthConfig, build_houses

OLD_SYNTH = {"houses": 6, "seed": 3, "unseen_fraction": 0.25, "test_fraction": 1 / 6, "priors": None,
             "train_routes": 1, "val_routes": 1, "instructions_per_route": 1, "min_hops": 3, "max_hops": 6, "min_distance_m": 6.0}  # fmt: skip
"""The ``synth:`` group an object-search run saved before issue 32 (its defaults' route keys)."""


def old_saved_config() -> dict:
    """Today's default config written in the old shape: ``synth:`` instead of ``world:`` and no ``text:``."""
    saved = to_dict(ObjectNavConfig())
    del saved["world"], saved["text"]
    return {"synth": dict(OLD_SYNTH), **saved}


def test_an_old_saved_config_upgrades_to_world_with_the_same_values_and_no_route_keys():
    old = old_saved_config()
    upgraded = ObjectNavTask.upgraded_config(old, "old.pt")
    rest = {k: v for k, v in old.items() if k != "synth"}
    old_keys = [k for k in HOUSE_FIELDS if k in OLD_SYNTH]  # the keys the group had (world.graph and world.lattice_m came later)
    assert upgraded == {**rest, "world": {k: OLD_SYNTH[k] for k in old_keys}}  # the route keys are gone, the rest untouched
    assert old["synth"] == OLD_SYNTH  # the saved config is not changed
    config = apply_overrides(ObjectNavConfig(), upgraded, source=saved_source(Path("old.pt")))
    task = ObjectNavTask(config)  # no option rule fires on a saved config
    assert {k: getattr(task.config.world, k) for k in old_keys} == {k: OLD_SYNTH[k] for k in old_keys}
    assert (task.config.world.graph, task.config.world.lattice_m) == ("sparse", 1.0)  # a later key keeps its default
    assert to_dict(task.config.text) == to_dict(ObjectNavConfig().text)


def test_the_upgraded_world_builds_the_houses_the_old_synth_group_built():
    """build_houses ignores the route keys, so dropping them leaves the houses and their split as they were."""
    config = apply_overrides(ObjectNavConfig(), ObjectNavTask.upgraded_config(old_saved_config(), "old.pt"), source=saved_source(Path("old.pt")))
    before = build_houses(SynthConfig(**OLD_SYNTH))
    after = build_houses(synth_config(config.world))
    assert pickle.dumps(after.houses) == pickle.dumps(before.houses)
    assert after.split_houses == before.split_houses


def test_a_recorded_prior_table_follows_its_key():
    recorded = {"synth.priors": {"path": "p.yaml", "sha256": "0" * 64}, "model.hzg": {"path": "h.json", "sha256": "1" * 64}}
    assert upgrade_keys(recorded, ObjectNavConfig.moved_keys) == {"world.priors": recorded["synth.priors"], "model.hzg": recorded["model.hzg"]}
    task = ObjectNavTask(apply_overrides(ObjectNavConfig(), {"world.priors": "p.yaml"}))
    assert set(task.input_files()) == {"world.priors"}


@pytest.mark.parametrize("item, says", [
    ("synth.houses=6", "unknown config key 'synth.houses': it is now 'world.houses'"),
    ("synth.train_routes=5", "unknown config key 'synth.train_routes': this task never read it"),
])  # fmt: skip
def test_an_old_key_given_now_is_refused_naming_the_new_one(item, says, tmp_path, capsys):
    run = tmp_path / "run"
    try:
        code = main(["train", "objectnav", "--out", str(run), "--set", item])
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code != 0 and "Traceback" not in err
    assert says in err.strip().splitlines()[-1], err
    assert not run.exists()
