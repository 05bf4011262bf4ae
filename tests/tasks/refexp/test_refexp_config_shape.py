"""The listener's config shape (issue 32): ``world:`` and ``text:`` replaced ``synth:``, the top-level
``max_length`` and ``model.glove``; runs trained before still load and evaluate as they did.

A config saved before the change had a ``synth:`` group (the house keys, and route keys the listener
never read), ``max_length`` and ``model.glove`` (a bool); it upgrades to ``world.*``,
``text.max_length`` and ``text.embeddings`` (``"glove"`` for true, ``"learned"`` for false) with the
same values (``text.min_count`` is 1, what the tokenizer always used). A checkpoint written in that
shape, its prior table recorded under ``synth.priors``, evaluates to the same metrics. An old key
given now is refused, naming the new one; the listener refuses the ``text`` keys it cannot honour.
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
from langnav.tasks.refexp.config import RefexpConfig
from langnav.tasks.refexp.task import RefexpTask
from langnav.text.config import TextConfig
from langnav.world.config import HOUSE_FIELDS
from langnav.world.houses.priors import DEFAULT_PRIORS
from tests.helpers.cli import run_cli
from tests.helpers.old_shape import old_checkpoint, synth_group
from tests.helpers.tiny import REFEXP, sets


def old_shape(config: dict) -> dict:
    """A listener config saved today, in the shape before issue 32 (``synth:``, ``max_length``, ``model.glove``)."""
    world, text = config.pop("world"), config.pop("text")
    config["synth"] = synth_group(world)
    config["max_length"] = text["max_length"]
    config["model"]["glove"] = text["embeddings"] == "glove"
    return config


@pytest.mark.parametrize("embeddings", ["glove", "learned"])
def test_an_old_saved_config_upgrades_to_the_new_keys_with_the_same_values(embeddings):
    today = to_dict(apply_overrides(RefexpConfig(), parse_set([*REFEXP, "text.max_length=16", f"text.embeddings={embeddings}"])))
    old = old_shape(copy.deepcopy(today))
    assert old["model"]["glove"] is (embeddings == "glove")
    upgraded = RefexpTask.upgraded_config(old, "old.pt")
    assert upgraded["world"] == {k: today["world"][k] for k in HOUSE_FIELDS}  # the route keys are dropped
    assert upgraded["text"] == {"max_length": 16, "embeddings": embeddings}
    assert not {"synth", "max_length"} & set(upgraded) and "glove" not in upgraded["model"]
    task = RefexpTask(apply_overrides(RefexpConfig(), upgraded, source=saved_source(Path("old.pt"))))  # no option rule fires
    assert to_dict(task.config) == today


def test_an_old_default_config_keeps_the_text_settings_the_listener_always_used():
    old = old_shape(to_dict(RefexpConfig()))
    assert old["max_length"] == 24 and old["model"]["glove"] is False
    config = apply_overrides(RefexpConfig(), RefexpTask.upgraded_config(old, "old.pt"), source=saved_source(Path("old.pt")))
    assert config.text == TextConfig(max_length=24, min_count=1, embeddings="learned")


def test_a_recorded_prior_table_follows_its_key():
    recorded = {"synth.priors": {"path": "p.yaml", "sha256": "0" * 64}}
    assert upgrade_keys(recorded, RefexpConfig.moved_keys) == {"world.priors": recorded["synth.priors"]}
    assert set(RefexpTask(apply_overrides(RefexpConfig(), {"world.priors": "p.yaml"})).input_files()) == {"world.priors"}


def test_an_old_glove_checkpoint_evaluates_as_it_did(tmp_path, capsys):
    priors = Path(shutil.copy(DEFAULT_PRIORS, tmp_path / "priors.yaml"))
    run = tmp_path / "run"
    train = ["train.stages=[{name: listener, iterations: 2}]", "train.eval_every=2", "train.checkpoint_every=2"]
    code, _, err = run_cli(["train", "refexp", "--out", run, *sets(*REFEXP, f"world.priors={priors}", "text.max_length=16", "text.embeddings=glove", *train)], capsys, fresh=True)
    assert code == 0, err
    new = run / "checkpoints" / "best.pt"
    old = old_checkpoint(new, tmp_path / "old.pt", old_shape)
    metrics = {}
    for name, ckpt in (("new", new), ("old", old)):
        code, _, err = run_cli(["eval", "refexp", "--checkpoint", ckpt, "--split", "test", "--metrics", tmp_path / f"{name}.json"], capsys, fresh=True)
        assert code == 0, err
        metrics[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert metrics["old"] == metrics["new"]


@pytest.mark.parametrize("item, says", [
    ("synth.houses=4", "it is now 'world.houses'"),
    ("max_length=16", "it is now 'text.max_length'"),
    ("model.glove=true", """it is now 'text.embeddings' (given as "glove" for true, "learned" for false)"""),
    ("synth.min_hops=2", "this task never read it"),
])  # fmt: skip
def test_an_old_key_given_now_is_refused_naming_the_new_one(item, says, tmp_path, capsys):
    key = item.split("=")[0]
    with pytest.raises(ConfigError) as err:
        apply_overrides(RefexpConfig(), parse_set([item]), source="--set")
    assert str(err.value).startswith(f"--set: unknown config key '{key}': {says}"), err.value
    run = tmp_path / "run"
    code, _, text = run_cli(["train", "refexp", "--out", run, "--set", item], capsys, fresh=True)
    assert code != 0 and "Traceback" not in text
    assert f"unknown config key '{key}': {says}" in text.strip().splitlines()[-1], text
    assert not run.exists()


def test_embeddings_the_listener_cannot_use_are_refused(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"--set: 'text.embeddings' is 'word2vec', which the listener does not support: set it to 'learned' or 'glove'"):
        RefexpTask(apply_overrides(RefexpConfig(), {"text.embeddings": "word2vec"}, source="--set"))
    with pytest.raises(ConfigError, match=r"'text.freeze_embeddings' is not read by task 'refexp'"):
        RefexpTask(apply_overrides(RefexpConfig(), {"text.embeddings": "glove", "text.freeze_embeddings": True}, source="--set"))
