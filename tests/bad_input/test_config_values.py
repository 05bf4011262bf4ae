"""Config values: zero, negative, non-finite, unknown choices and wrong types fail when the config is
built — through ``--set``, a YAML ``--config`` file and the Python API — with one line naming the
key, the value and what is allowed; nothing is written. Every shipped preset validates."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Annotated

import pytest

from langnav.config import ConfigError, Range, apply_overrides, load_yaml_overrides, parse_set, validate

from .conftest import assert_clear_error, assert_nothing_written, run_cli

CONFIG = "config values"

# (task, --set item, key named in the error, value named in the error)
BAD_SET = [
    ("r2r", "train.batch_size=0", "train.batch_size", "got 0"),
    ("r2r", "train.batch_size=-5", "train.batch_size", "got -5"),
    ("r2r", "train.stages=[{name: a, iterations: -3}]", "train.stages[0].iterations", "got -3"),
    ("r2r", "train.optim.lr=0", "train.optim.lr", "> 0"),
    ("r2r", "train.optim.lr=-0.1", "train.optim.lr", "got -0.1"),
    ("r2r", "train.optim.lr=nan", "train.optim.lr", "got nan"),
    ("r2r", "train.optim.lr=.inf", "train.optim.lr", "got inf"),
    ("r2r", "train.optim.weight_decay=-1", "train.optim.weight_decay", ">= 0"),
    ("r2r", "train.optim.ema=1", "train.optim.ema", "in [0, 1)"),
    ("r2r", "train.optim.schedule=linear", "train.optim.schedule", "'constant', 'cosine', 'step'"),
    ("r2r", "train.stages=[{name: a, feedback: argmax}]", "train.stages[0].feedback", "'teacher', 'student', 'mix'"),
    ("r2r", "train.stages=[{name: a, feedback: mix, teacher_prob: 1.5}]", "train.stages[0].teacher_prob", "in [0, 1]"),
    ("r2r", "train.stages=[{name: a, lr_scale: 0}]", "train.stages[0].lr_scale", "> 0"),
    ("r2r", "train.stages=[{name: a, loss_weights: {imitation: .nan}}]", "train.stages[0].loss_weights.imitation", "got nan"),
    ("r2r", "train.eval_every=0", "train.eval_every", "in [1, 100000000]"),
    ("r2r", "train.checkpoint_every=-1", "train.checkpoint_every", "in [1, 100000000]"),
    ("r2r", "train.log_every=0", "train.log_every", "in [1, 100000000]"),
    ("r2r", "train.patience=-2", "train.patience", "in [0, 100000000]"),
    ("r2r", "train.time_limit_min=-5", "train.time_limit_min", ">= 0"),
    ("r2r", "train.time_limit_min=.nan", "train.time_limit_min", "got nan"),
    ("r2r", "train.seed=-1", "train.seed", "in [0, 4294967295]"),
    ("r2r", "model.dropout=1.0", "model.dropout", "in [0, 1)"),
    ("r2r", "model.hidden=0", "model.hidden", "got 0"),
    ("r2r", "model.action_space=teleport", "model.action_space", "'panoramic', 'low_level'"),
    ("r2r", "task.success_radius=0", "task.success_radius", "> 0"),
    ("r2r", "task.max_steps=0", "task.max_steps", "in [1, 10000]"),
    ("r2r", "world.source=mars", "world.source", "'procedural', 'real'"),
    ("r2r", "data.env_dropout=1", "data.env_dropout", "in [0, 1)"),
    ("r2r", "data.train_fraction=0", "data.train_fraction", "in (0, 1]"),
    ("r2r", "world.houses=2", "world.houses", "in [3, 1000]"),
    ("r2r", "data.min_distance_m=-1", "data.min_distance_m", ">= 0"),
    ("r2r", "text.max_length=1", "text.max_length", "in [2, 1000]"),
    ("speaker", "text.max_length=0", "text.max_length", "got 0"),
    ("speaker", "model.grounding=-1", "model.grounding", ">= 0"),
    ("speaker", "model.feature_dropout=.inf", "model.feature_dropout", "got inf"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {gamma: 1.5}}]", "train.stages[0].ppo.gamma", "in [0, 1]"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {gae_lambda: -0.1}}]", "train.stages[0].ppo.gae_lambda", "in [0, 1]"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {algo: trpo}}]", "train.stages[0].ppo.algo", "'ppo', 'a2c'"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {epochs: 0}}]", "train.stages[0].ppo.epochs", "in [1, 1000]"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, ppo: {sync_fraction: 0}}]", "train.stages[0].ppo.sync_fraction", "in (0, 1]"),
    ("pointnav", "train.stages=[{name: p, loop: on_policy, env_steps: -100}]", "train.stages[0].env_steps", "in [0, 1000000000000]"),
    ("pointnav", "task.rewards={success: .inf}", "task.rewards.success", "got inf"),
    ("pointnav", "data.val_routes=0", "data.val_routes", "got 0"),
]

WRONG_TYPES = [
    ("r2r", "train.batch_size=abc", "train.batch_size", "expects an integer"),
    ("r2r", "train.batch_size=2.5", "train.batch_size", "expects an integer"),
    ("r2r", "train.optim.lr=[1]", "train.optim.lr", "expects a number"),
    ("r2r", "train.tensorboard=3", "train.tensorboard", "expects true/false"),
    ("r2r", "train.optim.schedule=3", "train.optim.schedule", "must be one of"),
    ("r2r", "train.stages=[{name: a, loss_weights: [1, 2]}]", "train.stages[0].loss_weights", "expects a mapping"),
]

# Rules between fields: checked once the whole config is built (a later override may fix them).
CROSS_FIELD = [
    ("r2r", ["data.min_hops=7"], "data.max_hops", "must be >= min_hops (7)"),
    ("r2r", ["task.random_min_steps=9"], "task.random_max_steps", "must be >= random_min_steps (9)"),
    ("r2r", ["train.stages=[]"], "train.stages", "at least one stage"),
    ("r2r", ["train.stages=[{name: a, env_steps: 50}]"], "train.stages[0].env_steps", "'supervised' stage"),
    ("r2r", ["world.unseen_fraction=0.6", "world.test_fraction=0.4"], "world.houses", "training house"),
    ("pointnav", ["task.rewards={distance: 1.0}"], "task.rewards", "unknown reward term 'distance'"),
]


def _train(task: str, tmp_path: Path, *extra: str) -> list[str]:
    return ["train", task, "--out", tmp_path / "run", *extra]


@pytest.mark.fault(CONFIG, expect="error")
@pytest.mark.parametrize("task, item, key, value", BAD_SET + WRONG_TYPES, ids=[f"{t}:{i}" for t, i, _, _ in BAD_SET + WRONG_TYPES])
def test_bad_set_value_fails_before_anything_is_written(task, item, key, value, tmp_path, capsys):
    code, _, err = run_cli(_train(task, tmp_path, "--set", item), capsys)
    line = assert_clear_error(code, err, "--set", repr(key), value)
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(CONFIG, expect="error")
@pytest.mark.parametrize("task, items, key, rule", CROSS_FIELD, ids=[f"{t}:{'+'.join(i)}" for t, i, _, _ in CROSS_FIELD])
def test_rules_between_fields_fail_when_the_task_is_built(task, items, key, rule, tmp_path, capsys):
    args = [a for item in items for a in ("--set", item)]
    code, _, err = run_cli(_train(task, tmp_path, *args), capsys)
    assert_clear_error(code, err, "--set", repr(key), rule)
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(CONFIG, expect="result")
def test_a_rule_between_fields_waits_for_the_last_override(tmp_path):
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask

    cfg = apply_overrides(R2RFollowerConfig(), parse_set(["data.min_hops=7"]), source="--set")
    apply_overrides(cfg, parse_set(["data.max_hops=8"]), source="--set")
    assert R2RFollowerTask(cfg).config.data.max_hops == 8


YAML_CASES = [
    ("train:\n  batch_size: -1\n", "train.batch_size", "got -1"),
    ("train:\n  optim: {lr: .nan}\n", "train.optim.lr", "got nan"),
    ("train:\n  stages:\n    - {name: a, loop: offline}\n", "train.stages[0].loop", "'supervised', 'on_policy', 'mixed'"),
    ("world: {houses: 1000000000}\n", "world.houses", "in [3, 1000]"),
    ("model:\n  dropout: -0.5\n", "model.dropout", "in [0, 1)"),
    ("data: {min_hops: 9}\n", "data.max_hops", "must be >= min_hops (9)"),
]


@pytest.mark.fault(CONFIG, expect="error")
@pytest.mark.parametrize("text, key, value", YAML_CASES, ids=[k for _, k, _ in YAML_CASES])
def test_bad_yaml_value_names_the_file(text, key, value, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    code, _, err = run_cli(_train("r2r", tmp_path, "--config", path), capsys)
    assert_clear_error(code, err, str(path), repr(key), value)
    assert_nothing_written(tmp_path, {"bad.yaml"})


def _changed(cfg, changes: dict):
    """``cfg`` with attributes set as the Python API sets them (``a__b`` is ``cfg.a.b``)."""
    for dotted, value in changes.items():
        *path, name = dotted.split("__")
        target = cfg
        for part in path:
            target = getattr(target, part)
        setattr(target, name, value)
    return cfg


API_CASES = [
    ("r2r", {"train__batch_size": -1}, "train.batch_size"),
    ("r2r", {"train__optim__lr": math.nan}, "train.optim.lr"),
    ("r2r", {"train__optim__schedule": "linear"}, "train.optim.schedule"),
    ("r2r", {"model__hidden": 0}, "model.hidden"),
    ("r2r", {"task__success_radius": math.inf}, "task.success_radius"),
    ("r2r", {"world__houses": 10**9}, "world.houses"),
    ("r2r", {"train__batch_size": "64"}, "train.batch_size"),
    ("speaker", {"model__dropout": 1.0}, "model.dropout"),
    ("pointnav", {"task__max_steps": 0}, "task.max_steps"),
    ("pointnav", {"train__threads": -1}, "train.threads"),
]


@pytest.mark.fault(CONFIG, expect="error")
@pytest.mark.parametrize("task, changes, key", API_CASES, ids=[f"{t}:{k}" for t, _, k in API_CASES])
def test_python_api_task_constructor_validates(task, changes, key):
    from langnav.tasks.base import get_task

    cls = get_task(task)
    with pytest.raises(ConfigError) as info:
        cls(_changed(cls.config_class(), changes))
    message = str(info.value)
    assert repr(key) in message and "\n" not in message


@pytest.mark.fault(CONFIG, expect="error")
@pytest.mark.parametrize("fields, key", [({"houses": 2}, "houses"), ({"min_hops": 5, "max_hops": 4}, "max_hops"), ({"seed": -1}, "seed"), ({"train_routes": 0}, "train_routes")])
def test_python_api_house_generator_validates(fields, key):
    from langnav.world.houses.synth import SynthConfig, build

    with pytest.raises(ConfigError) as info:
        build(SynthConfig(**fields))
    assert repr(key) in str(info.value)


@pytest.mark.fault(CONFIG, expect="error")
@pytest.mark.parametrize("fields, key", [({"decode": "nucleus"}, "decode"), ({"env_dropout": 1.0}, "env_dropout"), ({"routes": 0}, "routes"), ({"temperature": math.nan}, "temperature")])
def test_python_api_augment_config_validates(fields, key):
    from langnav.tasks.speaker.augment import AugmentConfig, augment

    with pytest.raises(ConfigError) as info:
        augment("no-speaker-needed.pt", AugmentConfig(**fields))  # checked before the speaker is read
    assert repr(key) in str(info.value)


@pytest.mark.fault(CONFIG, expect="result")
def test_python_api_int_for_a_float_field_becomes_a_float():
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask

    task = R2RFollowerTask(_changed(R2RFollowerConfig(), {"train__optim__lr": 1, "task__success_radius": 3}))
    assert isinstance(task.config.train.optim.lr, float) and task.config.task.success_radius == 3.0


@pytest.mark.fault(CONFIG, expect="result")
def test_a_field_may_allow_non_finite_values():
    @dataclasses.dataclass
    class Limits:
        budget: Annotated[float, Range(ge=0, finite=False)] = math.inf

    assert validate(Limits()).budget == math.inf
    with pytest.raises(ConfigError, match=r"'budget' must be a number >= 0, got -1.0"):
        validate(Limits(budget=-1.0))


def _presets() -> list[tuple[str, str]]:
    from langnav.resources import preset_names
    from langnav.tasks.base import task_names

    return [(task, name) for task in task_names() for name in preset_names(task)]


@pytest.mark.fault(CONFIG, expect="result")
@pytest.mark.parametrize("task, preset", _presets(), ids=[f"{t}/{p}" for t, p in _presets()])
def test_every_shipped_preset_validates(task, preset):
    from langnav.resources import preset_path
    from langnav.tasks.base import get_task

    cls = get_task(task)
    path = preset_path(task, preset)
    cfg = apply_overrides(cls.config_class(), load_yaml_overrides(path), source=str(path))
    assert cls(cfg).config is cfg  # the task constructor validates the whole config


@pytest.mark.fault(CONFIG, expect="result")
def test_every_task_default_config_validates():
    from langnav.tasks.base import get_task, task_names

    for name in task_names():
        cls = get_task(name)
        validate(cls.config_class())
        cls()


@pytest.mark.fault(CONFIG, expect="result")
def test_every_preset_file_in_the_repository_is_found():
    """The presets the parametrised test runs are every ``configs/**/*.yaml`` of the checkout."""
    from langnav.resources import preset_names

    root = Path(__file__).resolve().parents[2] / "configs"
    files = {(p.parent.name, p.stem) for p in root.glob("*/*.yaml")}
    plans = {("find", name) for name in preset_names("find")}  # langnav train find's plans, not a task's config
    assert files and files <= set(_presets()) | plans


@pytest.mark.fault(CONFIG, expect="result")
def test_every_shipped_find_plan_reads() -> None:
    """Each ``configs/find/*.yaml`` is a plan ``langnav train find`` reads: known keys, components
    and seeds, and every component's preset one its task ships."""
    import argparse

    from langnav.resources import preset_names
    from langnav.tasks.find.commands import COMPONENT_TASKS
    from langnav.tasks.find.train import read_plan

    names = preset_names("find")
    assert names
    for name in names:
        plan, _ = read_plan(argparse.Namespace(plan=None, preset=name))
        for component, spec in (plan.get("components") or {}).items():
            if (spec or {}).get("preset"):
                assert spec["preset"] in preset_names(COMPONENT_TASKS[component]), (name, component)
