"""RoomNav's config shape (issue 32): ``world:`` and ``text:`` replaced ``synth:`` and
``task.max_length``; runs trained before still load and evaluate as they did.

A config saved before the change had a ``synth:`` group (the house keys, and route keys RoomNav never
read) and ``task.max_length``; it upgrades to ``world.*`` and ``text.max_length`` with the same
values (``text.min_count`` is 1, what the tokenizer always used). A checkpoint written in that shape,
its prior table recorded under ``synth.priors``, evaluates to the same metrics and still notices an
edited table. An old key given now is refused, naming the new one.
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
from langnav.tasks.roomnav.config import RoomNavConfig
from langnav.tasks.roomnav.task import RoomNavTask
from langnav.text.config import TextConfig
from langnav.world.config import HOUSE_FIELDS
from langnav.world.houses.priors import DEFAULT_PRIORS
from tests.helpers.cli import run_cli
from tests.helpers.old_shape import old_checkpoint, synth_group
from tests.helpers.tiny import ROOMNAV, ROOMNAV_MODEL, sets


def old_shape(config: dict) -> dict:
    """A RoomNav config saved today, in the shape before issue 32 (``synth:``, ``task.max_length``)."""
    world, text = config.pop("world"), config.pop("text")
    config["synth"] = synth_group(world)
    config["task"]["max_length"] = text["max_length"]
    return config


def test_an_old_saved_config_upgrades_to_the_new_keys_with_the_same_values():
    today = to_dict(apply_overrides(RoomNavConfig(), parse_set([*ROOMNAV, "text.max_length=12"])))
    old = old_shape(copy.deepcopy(today))
    upgraded = RoomNavTask.upgraded_config(old, "old.pt")
    assert upgraded["world"] == {k: today["world"][k] for k in HOUSE_FIELDS}  # the route keys are dropped
    assert upgraded["text"] == {"max_length": 12}
    assert "synth" not in upgraded and "max_length" not in upgraded["task"]
    assert old["synth"]["houses"] == 4 and old["task"]["max_length"] == 12  # the saved config is not changed
    task = RoomNavTask(apply_overrides(RoomNavConfig(), upgraded, source=saved_source(Path("old.pt"))))  # no option rule fires
    assert to_dict(task.config) == today


def test_an_old_default_config_keeps_the_text_settings_roomnav_always_used():
    old = old_shape(to_dict(RoomNavConfig()))
    assert old["task"]["max_length"] == 20
    config = apply_overrides(RoomNavConfig(), RoomNavTask.upgraded_config(old, "old.pt"), source=saved_source(Path("old.pt")))
    assert config.text == TextConfig(max_length=20, min_count=1)


def test_a_recorded_prior_table_follows_its_key():
    recorded = {"synth.priors": {"path": "p.yaml", "sha256": "0" * 64}}
    assert upgrade_keys(recorded, RoomNavConfig.moved_keys) == {"world.priors": recorded["synth.priors"]}
    assert set(RoomNavTask(apply_overrides(RoomNavConfig(), {"world.priors": "p.yaml"})).input_files()) == {"world.priors"}


def test_an_old_checkpoint_evaluates_as_it_did(tmp_path, capsys):
    priors = Path(shutil.copy(DEFAULT_PRIORS, tmp_path / "priors.yaml"))
    run = tmp_path / "run"
    model = [f"model.{k}={v}" for k, v in ROOMNAV_MODEL.items()]
    train = ["train.stages=[{name: teacher, iterations: 2}]", "train.eval_every=2", "train.checkpoint_every=2", "train.threads=1"]
    code, _, err = run_cli(["train", "roomnav", "--out", run, *sets(*ROOMNAV, f"world.priors={priors}", "text.max_length=12", *model, *train)], capsys, fresh=True)
    assert code == 0, err
    new = run / "checkpoints" / "best.pt"
    old = old_checkpoint(new, tmp_path / "old.pt", old_shape)
    metrics = {}
    for name, ckpt in (("new", new), ("old", old)):
        code, _, err = run_cli(["eval", "roomnav", "--checkpoint", ckpt, "--split", "val_unseen", "--metrics", tmp_path / f"{name}.json"], capsys, fresh=True)
        assert code == 0, err
        metrics[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert metrics["old"] == metrics["new"]
    priors.write_text(priors.read_text() + "\n# edited\n")
    code, _, err = run_cli(["eval", "roomnav", "--checkpoint", old, "--split", "val_unseen"], capsys, fresh=True)
    assert code != 0 and "'world.priors'" in err and "has changed" in err, err


@pytest.mark.parametrize("item, says", [
    ("synth.houses=4", "it is now 'world.houses'"),
    ("synth.priors=p.yaml", "it is now 'world.priors'"),
    ("task.max_length=12", "it is now 'text.max_length'"),
    ("synth.val_routes=5", "this task never read it"),
])  # fmt: skip
def test_an_old_key_given_now_is_refused_naming_the_new_one(item, says, tmp_path, capsys):
    key = item.split("=")[0]
    with pytest.raises(ConfigError, match=f"--set: unknown config key '{key}': {says}"):
        apply_overrides(RoomNavConfig(), parse_set([item]), source="--set")
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "roomnav", "--out", run, "--set", item], capsys, fresh=True)
    assert code != 0 and "Traceback" not in err
    assert f"unknown config key '{key}': {says}" in err.strip().splitlines()[-1], err
    assert not run.exists()


def test_text_min_count_is_read_and_never_drops_a_room_word():
    """The default keeps every word (room names included); a count that would make a room word
    ``<UNK>`` is refused, naming the key."""
    task = RoomNavTask(apply_overrides(RoomNavConfig(), parse_set(list(ROOMNAV))))
    task.setup(None)
    assert all(w in task.tokenizer.index for t in task.rooms.types for w in t.split())
    strict = RoomNavTask(apply_overrides(RoomNavConfig(), parse_set([*ROOMNAV, "text.min_count=1000"]), source="--set"))
    with pytest.raises(ConfigError, match=r"--set: 'text.min_count' is 1000: the room words .* would be <UNK>.*lower text.min_count"):
        strict.setup(None)
