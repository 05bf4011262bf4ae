"""The config shape of the tasks on R2R routes (the follower and the speaker): runs saved with the
world in ``data`` (``data.world``, ``data.synth.*``, ``data.connectivity``...) and the speaker's
``model.max_words`` load with the same values under today's keys, and the old keys given now are
refused naming the new ones."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch

from langnav.config import apply_overrides, to_dict
from langnav.config_moves import upgrade_keys
from langnav.config_rules import saved_source
from langnav.tasks.kit.route_config import R2RDataConfig
from langnav.tasks.r2r.config import R2RFollowerConfig
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.speaker.config import SpeakerTaskConfig
from langnav.tasks.speaker.task import SpeakerTask
from langnav.world.config import ROUTE_FIELDS, WorldConfig, synth_config
from langnav.world.houses.synth import SynthConfig

OLD_DATA = {
    "world": "real",
    "connectivity": "conn",
    "r2r_dir": "r2r",
    "features": "views.tsv",
    "synth": {"houses": 12, "seed": 3, "unseen_fraction": 0.25, "test_fraction": 0.2, "train_routes": 500, "val_routes": 50,
              "instructions_per_route": 2, "min_hops": 2, "max_hops": 5, "min_distance_m": 4.0, "priors": "priors.yaml"},
    "heldout_scans": ["scanA", "scanB"],
    "heldout_count": 3,
    "train_fraction": 0.5,
    "augmented": "aug.json",
    "augmented_share": 0.25,
    "env_dropout": 0.1,
}
"""A ``data:`` group as runs saved it before the ``world:`` group, every moved key off its default."""
NEW_WORLD = {"source": "real", "connectivity": "conn", "features": "views.tsv", "houses": 12, "seed": 3, "unseen_fraction": 0.25,
             "test_fraction": 0.2, "priors": "priors.yaml", "heldout_scans": ["scanA", "scanB"], "heldout_count": 3}
NEW_DATA = {"r2r_dir": "r2r", "train_routes": 500, "val_routes": 50, "instructions_per_route": 2, "min_hops": 2, "max_hops": 5,
            "min_distance_m": 4.0, "train_fraction": 0.5, "augmented": "aug.json", "augmented_share": 0.25, "env_dropout": 0.1}


def test_an_old_follower_checkpoint_config_upgrades_to_the_new_keys_with_the_same_values():
    old = {"data": copy.deepcopy(OLD_DATA), "text": {"max_length": 60, "vocab": "v.txt"}, "model": {"hidden": 64}}
    new = R2RFollowerTask.upgraded_config(old, "old.pt")
    assert new == {"world": NEW_WORLD, "data": NEW_DATA, "text": {"max_length": 60, "vocab": "v.txt"}, "model": {"hidden": 64}}
    assert old["data"] == OLD_DATA  # the saved config itself is not changed
    cfg = apply_overrides(R2RFollowerConfig(), new, source=saved_source("old.pt"))
    R2RFollowerTask(cfg)  # a saved config's values are not the user's: no option rule fires
    assert (cfg.world.source, cfg.world.houses, cfg.world.heldout_scans, cfg.data.train_routes, cfg.data.r2r_dir) == ("real", 12, ["scanA", "scanB"], 500, "r2r")


def test_an_old_speaker_checkpoint_config_upgrades_and_its_max_words_becomes_text_max_length():
    """The speaker read ``model.max_words``; the ``text.max_length`` saved beside it was never read."""
    old = {"data": copy.deepcopy(OLD_DATA), "text": {"max_length": 80, "min_count": 2}, "model": {"max_words": 60, "hidden": 64}}
    new = SpeakerTask.upgraded_config(old, "old.pt")
    assert new == {"world": NEW_WORLD, "data": NEW_DATA, "text": {"max_length": 60, "min_count": 2}, "model": {"hidden": 64}}
    assert SpeakerTask.upgraded_config({"text": {"max_length": 40}}, "new.pt") == {"text": {"max_length": 40}}  # today's shape stays
    cfg = apply_overrides(SpeakerTaskConfig(), new, source=saved_source("old.pt"))
    SpeakerTask(cfg)
    assert cfg.text.max_length == 60 and not hasattr(cfg.model, "max_words")


def _old_shape(saved: dict, *, speaker: bool = False) -> dict:
    """Today's saved config written as before (the inverse of the moves), as a checkpoint held it."""
    old = copy.deepcopy(saved)
    world, data = old.pop("world"), old["data"]
    data["world"] = world.pop("source")
    for key in ("connectivity", "features", "heldout_scans", "heldout_count"):
        data[key] = world.pop(key)
    world.pop("features_missing")  # newer than that shape: its default fills it
    data["synth"] = {**world, **{k: data.pop(k) for k in ROUTE_FIELDS}}
    if speaker:
        old["model"]["max_words"] = old["text"]["max_length"]
        old["text"]["max_length"] = 80  # never read by the speaker
    return old


@pytest.mark.parametrize("task, speaker", [(R2RFollowerTask, False), (SpeakerTask, True)], ids=["r2r", "speaker"])
def test_a_whole_old_saved_config_upgrades_to_the_same_config(task, speaker):
    cfg = task.config_class()
    cfg.world.houses, cfg.data.train_routes, cfg.text.max_length = 6, 150, 40
    saved = to_dict(cfg)
    old = _old_shape(saved, speaker=speaker)
    assert "world" not in old and old["data"]["synth"]["houses"] == 6
    expected = copy.deepcopy(saved)
    del expected["world"]["features_missing"]
    assert task.upgraded_config(old, "old.pt") == expected
    assert to_dict(apply_overrides(task.config_class(), task.upgraded_config(old, "old.pt"), source=saved_source("old.pt"))) == saved


def test_the_input_files_an_old_run_recorded_are_checked_under_their_new_keys(tmp_path: Path):
    r2r = tmp_path / "r2r"
    r2r.mkdir()
    (r2r / "R2R_train.json").write_text("[]")
    recorded = {"data.connectivity": 1, "data.features": 2, "data.r2r_dir/R2R_train.json": 3, "data.augmented": 4, "text.vocab": 5}
    new = upgrade_keys(recorded, R2RFollowerConfig.moved_keys)
    assert new == {"world.connectivity": 1, "world.features": 2, "data.r2r_dir/R2R_train.json": 3, "data.augmented": 4, "text.vocab": 5}
    real = {"world.source": "real", "world.connectivity": "c", "world.features": "f.tsv", "data.r2r_dir": str(r2r), "data.augmented": "a.json", "text.vocab": "v.txt"}
    assert set(R2RFollowerTask(apply_overrides(R2RFollowerConfig(), real)).input_files()) == set(new)
    assert upgrade_keys({"data.synth.priors": 1}, SpeakerTaskConfig.moved_keys) == {"world.priors": 1}
    assert set(SpeakerTask(apply_overrides(SpeakerTaskConfig(), {"world.priors": "p.yaml"})).input_files()) == {"world.priors"}


def test_only_the_default_houses_and_routes_are_those_of_the_shipped_vocabulary():
    """The route data loads a shipped vocabulary when ``synth_config(world, data)`` is a shipped
    table's default, as it did when ``data.synth`` was: a changed house or route key builds one."""
    from langnav.tasks.kit.route_data import shipped_vocab

    assert synth_config(WorldConfig(), R2RDataConfig()) == SynthConfig()
    assert shipped_vocab(SynthConfig()) == "procedural_homes"  # the default houses are the homes table's
    assert shipped_vocab(SynthConfig(priors="shipped")) == shipped_vocab(SynthConfig(priors=None)) == "procedural"  # None: a config saved before
    assert shipped_vocab(synth_config(WorldConfig(houses=6), R2RDataConfig())) is None
    assert shipped_vocab(synth_config(WorldConfig(priors="shipped"), R2RDataConfig(train_routes=150))) is None
    assert shipped_vocab(SynthConfig(priors="my_table.yaml")) is None
    assert synth_config(WorldConfig(), R2RDataConfig(r2r_dir="elsewhere", augmented="a.json")) == SynthConfig()  # not house or route keys


@pytest.mark.parametrize("table", ["shipped", "homes"])
def test_a_shipped_vocabulary_is_what_its_default_houses_build(table):
    """``vocab/<name>.txt`` holds the words of the table's default training instructions used at least
    ``text.min_count`` times, in :meth:`Tokenizer.build`'s order: the file cannot go stale."""
    from langnav.resources import vocab_file
    from langnav.tasks.kit.route_data import SHIPPED_MIN_COUNT, SHIPPED_VOCABS
    from langnav.text.config import TextConfig
    from langnav.text.vocab import Tokenizer
    from langnav.world.houses.synth import build

    assert TextConfig().min_count == SHIPPED_MIN_COUNT
    data = build(SynthConfig(priors=table))
    built = Tokenizer.build([text for item in data.items["train"] for text in item["instructions"]], min_count=SHIPPED_MIN_COUNT)
    assert Tokenizer.load(vocab_file(SHIPPED_VOCABS[table])).tokens == built.tokens


@pytest.mark.parametrize(
    "task, item, new",
    [
        ("r2r", "data.synth.houses=6", "'world.houses'"),
        ("r2r", "data.synth.train_routes=150", "'data.train_routes'"),
        ("r2r", "data.world=real", "'world.source'"),
        ("speaker", "data.connectivity=conn", "'world.connectivity'"),
        ("speaker", "model.max_words=40", "'text.max_length'"),
    ],
)
def test_an_old_key_given_now_is_refused_naming_the_new_one(task, item, new, tmp_path, capsys):
    from langnav.cli.main import main

    code = main(["train", task, "--out", str(tmp_path / "run"), "--set", item])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code != 0 and f"unknown config key {item.split('=')[0]!r}: it is now {new}" in err, err
    assert not (tmp_path / "run").exists()


def test_the_speaker_model_decodes_at_most_its_max_words():
    from langnav.models.speaker import Speaker, SpeakerConfig

    torch.manual_seed(0)
    model = Speaker(SpeakerConfig(hidden=8, step_dim=8, word_dim=8, view_attention=False), 12, 5, bos_id=2, eos_id=3, max_words=7).eval()
    route, route_len = torch.randn(3, 4, 5), torch.tensor([4, 2, 3])
    assert [len(s) for s in model.generate(route, route_len, min_words=100)] == [7, 7, 7]  # <EOS> never allowed: all 7 words
    assert [len(s) for s in model.generate(route, route_len, min_words=100, max_words=4)] == [4, 4, 4]
    assert all(len(h[0][0]) == 7 for h in model.beam_search(route, route_len, beam=2, min_words=100))
