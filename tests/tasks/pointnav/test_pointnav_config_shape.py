"""Point-goal navigation's config shape (issue 32): ``world:`` and ``data:`` replaced ``synth:`` and a
``text:`` group (refused) was added; runs trained before still load and evaluate as they did.

A config saved before the change had a ``synth:`` group of house keys and route keys (which PointNav
reads: they decide its training pairs and its evaluation routes); it upgrades to ``world.*`` and
``data.*`` with the same values, and the defaults of ``data`` are the old ``synth`` route defaults
(one training route and instruction per route, 300 evaluation routes). A checkpoint written in that
shape, its prior table recorded under ``synth.priors``, evaluates to the same metrics. An old key
given now is refused, naming the new one.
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
from langnav.tasks.pointnav.config import PointNavConfig
from langnav.tasks.pointnav.task import PointNavTask
from langnav.world.config import HOUSE_FIELDS, ROUTE_FIELDS, RouteConfig, synth_config
from langnav.world.houses.priors import DEFAULT_PRIORS
from langnav.world.houses.synth import SynthConfig
from tests.helpers.cli import run_cli
from tests.helpers.old_shape import old_checkpoint, synth_group
from tests.helpers.tiny import POINTNAV, sets


def old_shape(config: dict) -> dict:
    """A PointNav config saved today, in the shape before issue 32 (``synth:`` of houses and routes, no ``world:``, ``data:`` or ``text:``)."""
    world, data = config.pop("world"), config.pop("data")
    del config["text"]
    config["synth"] = synth_group(world, routes=data)
    return config


def test_the_route_defaults_are_the_old_synth_defaults():
    assert synth_config(PointNavConfig().world, PointNavConfig().data) == SynthConfig(train_routes=1, val_routes=300, instructions_per_route=1)
    assert isinstance(PointNavConfig().data, RouteConfig)


def test_an_old_saved_config_upgrades_to_the_new_keys_with_the_same_values():
    today = to_dict(apply_overrides(PointNavConfig(), parse_set([*POINTNAV, "data.min_hops=2", "world.seed=3"])))
    old = old_shape(copy.deepcopy(today))
    upgraded = PointNavTask.upgraded_config(old, "old.pt")
    assert upgraded["world"] == {k: today["world"][k] for k in HOUSE_FIELDS}
    assert upgraded["data"] == {k: today["data"][k] for k in ROUTE_FIELDS} == {**today["data"], "min_hops": 2, "val_routes": 40}
    assert "synth" not in upgraded and "text" not in upgraded
    task = PointNavTask(apply_overrides(PointNavConfig(), upgraded, source=saved_source(Path("old.pt"))))  # no option rule fires
    assert to_dict(task.config) == today


def test_a_recorded_prior_table_follows_its_key():
    recorded = {"synth.priors": {"path": "p.yaml", "sha256": "0" * 64}}
    assert upgrade_keys(recorded, PointNavConfig.moved_keys) == {"world.priors": recorded["synth.priors"]}
    assert set(PointNavTask(apply_overrides(PointNavConfig(), {"world.priors": "p.yaml"})).input_files()) == {"world.priors"}


def test_an_old_checkpoint_evaluates_as_it_did(tmp_path, capsys):
    priors = Path(shutil.copy(DEFAULT_PRIORS, tmp_path / "priors.yaml"))
    run = tmp_path / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 16}}]"
    items = sets("world.houses=8", "data.val_routes=20", "data.min_hops=2", f"world.priors={priors}", stage, "train.eval_every=1000", "train.threads=1")
    code, _, err = run_cli(["train", "pointnav", "--out", run, *items], capsys, fresh=True)
    assert code == 0, err
    new = run / "checkpoints" / "best.pt"
    old = old_checkpoint(new, tmp_path / "old.pt", old_shape)
    metrics = {}
    for name, ckpt in (("new", new), ("old", old)):
        code, _, err = run_cli(["eval", "pointnav", "--checkpoint", ckpt, "--split", "val_unseen", "--metrics", tmp_path / f"{name}.json"], capsys, fresh=True)
        assert code == 0, err
        metrics[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert metrics["old"] == metrics["new"] and metrics["new"]["val_unseen"]["n"] == 20


@pytest.mark.parametrize("item, says", [
    ("synth.houses=4", "it is now 'world.houses'"),
    ("synth.val_routes=20", "it is now 'data.val_routes'"),
    ("synth.min_distance_m=4", "it is now 'data.min_distance_m'"),
])  # fmt: skip
def test_an_old_key_given_now_is_refused_naming_the_new_one(item, says, tmp_path, capsys):
    key = item.split("=")[0]
    with pytest.raises(ConfigError, match=f"--set: unknown config key '{key}': {says}"):
        apply_overrides(PointNavConfig(), parse_set([item]), source="--set")
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "pointnav", "--out", run, "--set", item], capsys, fresh=True)
    assert code != 0 and "Traceback" not in err
    assert f"unknown config key '{key}': {says}" in err.strip().splitlines()[-1], err
    assert not run.exists()
