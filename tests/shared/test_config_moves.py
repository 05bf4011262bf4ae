"""Moved config keys: saved configs upgrade, recorded input keys follow, old keys given now are refused."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import pytest

from langnav.config import ConfigError, apply_overrides
from langnav.config_moves import Moved, moved, moved_hint, upgrade_config, upgrade_keys
from langnav.errors import LangnavError

MOVES = (
    Moved("data.world", "world.source"),
    *moved("data.synth", "world", ("houses", "seed")),
    *moved("data.synth", "data", ("train_routes",)),
    Moved("model.max_words", "text.max_length", overwrite=True),
    Moved("model.glove", "text.embeddings", convert=lambda on: "glove" if on else "learned"),
    Moved("data.knob", None, why="it did nothing", unless=(0,)),
)


def test_a_saved_config_moves_every_key_and_drops_emptied_sections():
    saved = {"data": {"world": "real", "synth": {"houses": 6, "seed": 2, "train_routes": 40}, "r2r_dir": "x"},
             "text": {"max_length": 80, "vocab": None}, "model": {"max_words": 60, "glove": True, "hidden": 8}}
    out = upgrade_config(saved, MOVES)
    assert out == {"data": {"r2r_dir": "x", "train_routes": 40}, "text": {"vocab": None, "max_length": 60, "embeddings": "glove"},
                   "model": {"hidden": 8}, "world": {"source": "real", "houses": 6, "seed": 2}}
    assert saved["data"]["synth"]["houses"] == 6  # the input is not changed


def test_a_config_already_in_the_new_shape_is_unchanged():
    new = {"world": {"source": "procedural", "houses": 6}, "data": {"train_routes": 4}, "text": {"max_length": 20}}
    assert upgrade_config(new, MOVES) == new


def test_a_dropped_key_whose_value_mattered_is_refused_naming_it():
    assert upgrade_config({"data": {"knob": 0}}, MOVES) == {}
    with pytest.raises(LangnavError, match=r"run.pt: 'data.knob' is 3, a setting this version no longer has \(it did nothing\)"):
        upgrade_config({"data": {"knob": 3}}, MOVES, where="run.pt")


def test_recorded_input_keys_follow_their_moves():
    recorded = {"data.synth.houses": 1, "data.r2r_dir/R2R_train.json": 2, "text.vocab": 3}
    assert upgrade_keys(recorded, MOVES) == {"world.houses": 1, "data.r2r_dir/R2R_train.json": 2, "text.vocab": 3}
    assert upgrade_keys({"data.world/x.json": 1}, MOVES) == {"world.source/x.json": 1}


def test_moved_hint_names_the_new_key_or_says_to_drop_it():
    assert moved_hint("data.synth.houses", MOVES) == "it is now 'world.houses'"
    assert moved_hint("data.knob", MOVES) == "this task never read it (it did nothing); drop it"
    assert moved_hint("model.hidden", MOVES) is None


@dataclass
class _World:
    houses: int = 60


@dataclass
class _Config:
    moved_keys: ClassVar[tuple[Moved, ...]] = (*moved("synth", "world", ("houses",)),)
    world: _World = field(default_factory=_World)


def test_an_old_key_given_now_is_refused_naming_the_new_one():
    with pytest.raises(ConfigError, match=r"--set: unknown config key 'synth.houses': it is now 'world.houses'"):
        apply_overrides(_Config(), {"synth.houses": 4}, source="--set")
    with pytest.raises(ConfigError, match=r"it is now 'world.houses'"):
        apply_overrides(_Config(), {"synth": {"houses": 4}}, source="a.yaml")
    assert apply_overrides(_Config(), {"world.houses": 4}).world.houses == 4


def test_every_task_upgrades_its_own_default_config_to_itself():
    """A config saved by today's version passes through the upgrade unchanged (the moves only touch old keys)."""
    from langnav.config import to_dict
    from langnav.tasks.base import get_task, task_names

    for name in task_names():
        cls = get_task(name)
        saved = to_dict(cls.config_class())
        assert cls.upgraded_config(saved, "test") == saved, name


def test_every_task_config_has_the_same_world_and_text_groups():
    from dataclasses import fields

    from langnav.tasks.base import BUILTIN_TASKS, get_task, task_names
    from langnav.text.config import TextConfig
    from langnav.world.config import WorldConfig

    for name in task_names():
        if get_task(name).__module__ not in BUILTIN_TASKS:
            continue  # a test's own task
        groups = {f.name: f for f in fields(get_task(name).config_class)}
        assert "world" in groups and "text" in groups, f"task {name!r} lacks a world: or text: group"
        config = get_task(name).config_class()
        assert type(config.world) is WorldConfig and type(config.text) is TextConfig, name
