"""Typed configuration: dotted overrides, nested mappings, type conversion, --set parsing, YAML files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from langnav.config import ConfigError, apply_overrides, field_names, load_yaml_overrides, parse_set, to_dict
from langnav.tasks.r2r.config import R2RFollowerConfig
from langnav.training.config import StageConfig
from langnav.world.config import WorldConfig
from langnav.world.houses.synth import SynthConfig


@pytest.fixture
def cfg() -> R2RFollowerConfig:
    return R2RFollowerConfig()


# ----- keys ------------------------------------------------------------------------------------
def test_dotted_keys_reach_nested_dataclasses(cfg):
    out = apply_overrides(cfg, {"train.optim.lr": 0.01, "world.houses": 6, "model.hidden": 64, "train.batch_size": 8})
    assert out is cfg
    assert cfg.train.optim.lr == 0.01
    assert cfg.world.houses == 6
    assert cfg.model.hidden == 64
    assert cfg.train.batch_size == 8
    # untouched siblings keep their defaults
    assert cfg.data.train_routes == SynthConfig().train_routes
    assert cfg.train.optim.grad_clip == 5.0


def test_nested_mappings_mean_the_same_as_dotted_keys(cfg):
    apply_overrides(cfg, {"train": {"optim": {"lr": 0.01}, "batch_size": 8}, "world": {"houses": 6}})
    dotted = apply_overrides(R2RFollowerConfig(), {"train.optim.lr": 0.01, "train.batch_size": 8, "world.houses": 6})
    assert to_dict(cfg) == to_dict(dotted)
    # a mixture of both styles
    apply_overrides(cfg, {"train": {"optim.weight_decay": 0.5}, "world.seed": 3})
    assert cfg.train.optim.weight_decay == 0.5
    assert cfg.world.seed == 3
    assert cfg.train.optim.lr == 0.01


def test_a_whole_section_can_be_a_mapping_value(cfg):
    apply_overrides(cfg, {"world": {"houses": 9, "source": "procedural"}, "data": {"val_routes": 7}})
    assert isinstance(cfg.world, WorldConfig)
    assert (cfg.world.houses, cfg.data.val_routes) == (9, 7)


def test_field_names_lists_every_leaf(cfg):
    names = field_names(cfg)
    assert "train.batch_size" in names and "train.optim.lr" in names and "world.houses" in names
    assert "train.optim" not in names  # sections are not leaves
    assert len(names) == len(set(names))


# ----- type conversion ---------------------------------------------------------------------------
def test_int_for_float_is_converted(cfg):
    apply_overrides(cfg, {"train.optim.lr": 1})
    assert cfg.train.optim.lr == 1.0
    assert isinstance(cfg.train.optim.lr, float)


def test_str_for_int_fails_naming_the_key(cfg):
    with pytest.raises(ConfigError, match=r"'train\.batch_size' expects an integer") as info:
        apply_overrides(cfg, {"train.batch_size": "big"})
    assert "big" in str(info.value)
    assert cfg.train.batch_size == R2RFollowerConfig().train.batch_size  # unchanged


@pytest.mark.parametrize(
    "key, value, expects",
    [
        ("train.batch_size", 3.5, "integer"),
        ("train.batch_size", True, "integer"),
        ("train.optim.lr", "fast", "number"),
        ("train.optim.lr", False, "number"),
        ("train.tensorboard", 1, "true/false"),
        ("train.tensorboard", "maybe", "true/false"),
        ("world.heldout_scans", "abc", "list"),
        ("train.optim", 3, "mapping"),
        ("train.stages", {"name": "x"}, "list"),
    ],
)
def test_wrong_types_fail_naming_the_key(cfg, key, value, expects):
    with pytest.raises(ConfigError, match=expects) as info:
        apply_overrides(cfg, {key: value})
    assert repr(key) in str(info.value)


def test_optional_and_string_fields(cfg):
    apply_overrides(cfg, {"text.vocab": "v.txt", "world.features": None, "text.embeddings": "glove"})
    assert cfg.text.vocab == "v.txt" and cfg.world.features is None and cfg.text.embeddings == "glove"
    apply_overrides(cfg, {"text.vocab": None})
    assert cfg.text.vocab is None
    apply_overrides(cfg, {"world.heldout_scans": ["a", "b"]})
    assert cfg.world.heldout_scans == ["a", "b"]


def test_source_is_named_in_errors(cfg):
    with pytest.raises(ConfigError, match=r"^configs/x\.yaml: "):
        apply_overrides(cfg, {"train.batch_size": "x"}, source="configs/x.yaml")


# ----- unknown keys ------------------------------------------------------------------------------
def test_unknown_key_suggests_nearest_name(cfg):
    with pytest.raises(ConfigError, match=r"unknown config key 'train\.batch_sise'; did you mean 'train\.batch_size'\?"):
        apply_overrides(cfg, {"train.batch_sise": 4})


@pytest.mark.parametrize(
    "overrides, suggestion",
    [
        ({"trian": {"batch_size": 4}}, "train.batch_size"),
        ({"train.optim.lrr": 0.1}, "train.optim.lr"),
        ({"world.house": 6}, "world.houses"),
        ({"model": {"hiden": 64}}, "model.hidden"),
    ],
)
def test_unknown_key_suggestions(cfg, overrides, suggestion):
    with pytest.raises(ConfigError, match=f"did you mean '{suggestion}'"):
        apply_overrides(cfg, overrides)


def test_unknown_key_without_near_name_has_no_suggestion(cfg):
    with pytest.raises(ConfigError, match="unknown config key 'zzzzzzzz'") as info:
        apply_overrides(cfg, {"zzzzzzzz": 1})
    assert "did you mean" not in str(info.value)


def test_value_used_as_section_fails(cfg):
    with pytest.raises(ConfigError, match=r"'train\.seed' is a value, not a section"):
        apply_overrides(cfg, {"train.seed.x": 1})


# ----- --set -----------------------------------------------------------------------------------
def test_parse_set_values_are_yaml():
    out = parse_set(["a.b=1", "c=[1, 2]", "d=true", "e=no", "f=0.5", "g=hello", "h=null", "i=", "j={x: 1}", "k = 2 "])
    assert out == {"a.b": 1, "c": [1, 2], "d": True, "e": False, "f": 0.5, "g": "hello", "h": None, "i": "", "j": {"x": 1}, "k": 2}
    assert isinstance(out["a.b"], int) and isinstance(out["f"], float)


def test_parse_set_value_may_contain_equals():
    assert parse_set(["text.vocab=a=b.txt"]) == {"text.vocab": "a=b.txt"}


@pytest.mark.parametrize("item", ["novalue", "=3", " =3"])
def test_parse_set_malformed(item):
    with pytest.raises(ConfigError, match="key=value"):
        parse_set([item])


def test_set_then_apply(cfg):
    apply_overrides(cfg, parse_set(["train.batch_size=16", "train.optim.lr=0.003", "train.tensorboard=true", "world.heldout_scans=[a, b]"]), source="--set")
    assert cfg.train.batch_size == 16 and cfg.train.optim.lr == 0.003 and cfg.train.tensorboard is True
    assert cfg.world.heldout_scans == ["a", "b"]


def test_set_learning_rate_in_exponent_notation(cfg):
    # BUG (langnav/config.py, parse_set / _convert): PyYAML follows YAML 1.1, where "1e-3" (no dot)
    # is a string, so `--set train.optim.lr=1e-3` (and `lr: 1e-3` in a config file) fails with
    # "expects a number, got '1e-3'". Suggested fix: in _convert accept a str for float fields when
    # float(value) parses (or resolve [-+]?d+[eE][-+]?d+ as float in a custom SafeLoader).
    apply_overrides(cfg, parse_set(["train.optim.lr=1e-3"]), source="--set")
    assert cfg.train.optim.lr == pytest.approx(1e-3)


def test_yaml_file_learning_rate_in_exponent_notation(cfg, tmp_path: Path):
    # Same YAML 1.1 bug as above, through a config file.
    path = tmp_path / "lr.yaml"
    path.write_text("train:\n  optim:\n    lr: 3e-4\n")
    apply_overrides(cfg, load_yaml_overrides(path), source=str(path))
    assert cfg.train.optim.lr == pytest.approx(3e-4)


# ----- stages ------------------------------------------------------------------------------------
def test_stages_from_yaml_mapping_list(cfg, tmp_path: Path):
    path = tmp_path / "stages.yaml"
    path.write_text(
        "train:\n"
        "  stages:\n"
        "    - {name: warm, iterations: 5, feedback: teacher}\n"
        "    - name: explore\n"
        "      iterations: 7\n"
        "      feedback: mix\n"
        "      teacher_prob: 0.25\n"
        "      lr_scale: 0.5\n"
    )
    apply_overrides(cfg, load_yaml_overrides(path), source=str(path))
    assert [type(s) for s in cfg.train.stages] == [StageConfig, StageConfig]
    warm, explore = cfg.train.stages
    assert (warm.name, warm.iterations, warm.feedback) == ("warm", 5, "teacher")
    assert (explore.name, explore.iterations, explore.feedback, explore.teacher_prob, explore.lr_scale) == ("explore", 7, "mix", 0.25, 0.5)
    assert warm.lr_scale == 1.0 and warm.data == "train"  # defaults for the keys not given


def test_stages_from_set(cfg):
    apply_overrides(cfg, parse_set(["train.stages=[{name: a, iterations: 3}, {name: b, iterations: 4, feedback: student}]"]))
    assert [(s.name, s.iterations, s.feedback) for s in cfg.train.stages] == [("a", 3, "teacher"), ("b", 4, "student")]


def test_stage_with_unknown_key_suggests(cfg):
    with pytest.raises(ConfigError, match="did you mean 'iterations'"):
        apply_overrides(cfg, {"train": {"stages": [{"name": "a", "iters": 3}]}})


def test_stage_with_bad_value(cfg):
    with pytest.raises(ConfigError, match="integer"):
        apply_overrides(cfg, {"train.stages": [{"iterations": "many"}]})


def test_stage_loss_weights_mapping(cfg):
    # BUG (langnav/config.py, _flatten): inside a stage mapping, _flatten recurses into the
    # `loss_weights` dict ({"aux": 0.5} → key "loss_weights.aux"), and _set then fails with
    # "'loss_weights' is a value, not a section". So the documented per-loss weights can't be set from
    # YAML / --set, and a checkpoint or config.yaml whose stages have loss_weights can't be loaded
    # (load_follower, --resume). Suggested fix: only flatten a mapping when the field it names is a
    # dataclass section (walk the config while flattening), or skip fields typed dict[...].
    apply_overrides(cfg, {"train": {"stages": [{"name": "a", "iterations": 3, "loss_weights": {"aux": 0.5}}]}})
    assert cfg.train.stages[0].loss_weights == {"aux": 0.5}


# ----- YAML files and round trips -----------------------------------------------------------------
def test_load_yaml_overrides(tmp_path: Path):
    path = tmp_path / "c.yaml"
    path.write_text("train:\n  batch_size: 8\nworld.houses: 6\n")
    assert load_yaml_overrides(path) == {"train": {"batch_size": 8}, "world.houses": 6}
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_yaml_overrides(empty) == {}


def test_bad_yaml_names_the_file(tmp_path: Path):
    path = tmp_path / "broken.yaml"
    path.write_text("train: [batch_size: 8\n  optim: {\n")
    with pytest.raises(ConfigError, match="not valid YAML") as info:
        load_yaml_overrides(path)
    assert str(path) in str(info.value)


def test_yaml_that_is_not_a_mapping_names_the_file(tmp_path: Path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping") as info:
        load_yaml_overrides(path)
    assert str(path) in str(info.value)


def test_missing_yaml_names_the_file(tmp_path: Path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match="cannot read") as info:
        load_yaml_overrides(path)
    assert str(path) in str(info.value)


def test_resolved_config_round_trips_through_yaml(tmp_path: Path):
    """config.yaml as the trainer writes it reads back into the same config (resume, load_follower)."""
    cfg = R2RFollowerConfig()
    apply_overrides(
        cfg,
        {
            "world.houses": 6,
            "data.train_routes": 150,
            "model.hidden": 64,
            "train.optim.lr": 0.0001,
            "train.stages": [{"name": "t", "iterations": 3}, {"name": "s", "iterations": 2, "feedback": "student", "lr_scale": 0.5}],
            "world.heldout_scans": ["x"],
            "text.vocab": "v.txt",
        },
    )
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    back = apply_overrides(R2RFollowerConfig(), load_yaml_overrides(path), source=str(path))
    assert to_dict(back) == to_dict(cfg)
    assert back == cfg
