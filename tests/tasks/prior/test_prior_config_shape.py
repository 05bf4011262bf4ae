"""The object→room prior's config shape (issue 32): ``world:`` replaced ``synth:`` and a ``text:``
group (refused) was added; runs trained before still load and evaluate as they did.

A config saved before the change had a ``synth:`` group (the house keys, and route keys the prior
never read) and no ``text:``; it upgrades to ``world.*`` with the same values. A checkpoint written in
that shape, its prior table recorded under ``synth.priors``, evaluates to the same metrics. An old
key given now is refused, naming the new one; the house keys are still refused with ``data.csv``
(no house is built), the prior table still read.
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import pytest

from langnav.config import ConfigError, apply_overrides, parse_set, to_dict
from langnav.config_moves import upgrade_keys
from langnav.config_rules import saved_source
from langnav.tasks.prior.config import PriorConfig
from langnav.tasks.prior.task import PriorTask
from langnav.world.config import HOUSE_FIELDS
from langnav.world.houses.priors import DEFAULT_PRIORS
from tests.helpers.cli import run_cli
from tests.helpers.old_shape import old_checkpoint, synth_group
from tests.helpers.tiny import PRIOR, sets


def old_shape(config: dict) -> dict:
    """A prior config saved today, in the shape before issue 32 (``synth:``, no ``text:``)."""
    world = config.pop("world")
    del config["text"]
    config["synth"] = synth_group(world)
    return config


def test_an_old_saved_config_upgrades_to_the_new_keys_with_the_same_values():
    today = to_dict(apply_overrides(PriorConfig(), parse_set([*PRIOR, "world.unseen_fraction=0.25"])))
    old = old_shape(copy.deepcopy(today))
    upgraded = PriorTask.upgraded_config(old, "old.pt")
    assert upgraded["world"] == {k: today["world"][k] for k in HOUSE_FIELDS}  # the route keys are dropped
    assert "synth" not in upgraded and "text" not in upgraded
    task = PriorTask(apply_overrides(PriorConfig(), upgraded, source=saved_source(Path("old.pt"))))  # no option rule fires
    assert to_dict(task.config) == today


def test_a_recorded_prior_table_follows_its_key():
    recorded = {"synth.priors": {"path": "p.yaml", "sha256": "0" * 64}, "data.csv": {"path": "rows.csv", "sha256": "1" * 64}}
    assert upgrade_keys(recorded, PriorConfig.moved_keys) == {"world.priors": recorded["synth.priors"], "data.csv": recorded["data.csv"]}
    task = PriorTask(apply_overrides(PriorConfig(), {"world.priors": "p.yaml", "data.csv": "rows.csv"}))
    assert set(task.input_files()) == {"world.priors", "data.csv"}


def test_an_old_checkpoint_evaluates_as_it_did(tmp_path, capsys):
    priors = Path(shutil.copy(DEFAULT_PRIORS, tmp_path / "priors.yaml"))
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "prior", "--out", run, *sets(*PRIOR, f"world.priors={priors}", "train.stages=[{name: prior, iterations: 8}]", "train.eval_every=4")], capsys, fresh=True)
    assert code == 0, err
    new = run / "checkpoints" / "best.pt"
    old = old_checkpoint(new, tmp_path / "old.pt", old_shape)
    metrics = {}
    for name, ckpt in (("new", new), ("old", old)):
        code, _, err = run_cli(["eval", "prior", "--checkpoint", ckpt, "--split", "test", "--metrics", tmp_path / f"{name}.json"], capsys, fresh=True)
        assert code == 0, err
        metrics[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert metrics["old"] == metrics["new"]
    priors.write_text(priors.read_text() + "\n# edited\n")
    code, _, err = run_cli(["eval", "prior", "--checkpoint", old, "--split", "test"], capsys, fresh=True)
    assert code != 0 and "'world.priors'" in err and "has changed" in err, err


@pytest.mark.parametrize("item, says", [
    ("synth.houses=4", "it is now 'world.houses'"),
    ("synth.priors=p.yaml", "it is now 'world.priors'"),
    ("synth.train_routes=5", "this task never read it"),
])  # fmt: skip
def test_an_old_key_given_now_is_refused_naming_the_new_one(item, says, tmp_path, capsys):
    key = item.split("=")[0]
    with pytest.raises(ConfigError, match=f"--set: unknown config key '{key}': {says}"):
        apply_overrides(PriorConfig(), parse_set([item]), source="--set")
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "prior", "--out", run, "--set", item], capsys, fresh=True)
    assert code != 0 and "Traceback" not in err
    assert f"unknown config key '{key}': {says}" in err.strip().splitlines()[-1], err
    assert not run.exists()


@pytest.mark.parametrize("key", [k for k in HOUSE_FIELDS if k != "priors"])
def test_house_keys_are_refused_with_a_csv_and_the_prior_table_is_not(key):
    value = {"houses": 4, "seed": 2, "unseen_fraction": 0.25, "test_fraction": 0.25, "graph": "lattice", "lattice_m": 0.5}[key]
    with pytest.raises(ConfigError, match=f"'world.{key}' is only read when 'data.csv' is empty"):
        PriorTask(apply_overrides(PriorConfig(), {"data.csv": "rows.csv", f"world.{key}": value}, source="--set"))
    PriorTask(apply_overrides(PriorConfig(), {"data.csv": "rows.csv", "world.priors": "p.yaml"}, source="--set"))
