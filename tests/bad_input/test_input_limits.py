"""Limits on inputs (issue 31, build 3): a small input cannot buy unbounded cost.

* YAML aliases: every YAML langnav reads (``--config``, ``--set`` values, the house priors) goes
  through :func:`langnav.config.parse_yaml`, which counts a document's values with its aliases
  expanded and refuses more than ``MAX_YAML_NODES`` — a "billion laughs" file fails at once, in
  one line naming the file (or the ``--set`` key), the line and the fault; a harmless anchor still
  works and means what the expanded text means.
* config files that are not YAML text (not UTF-8, binary, a folder, too large, a list): one line.
* unbounded integers: every integer setting of every task declares an upper bound (the walker
  below fails on a new field without one), and so does every integer command-line flag.
"""

from __future__ import annotations

import dataclasses
import time
import types
import typing
from pathlib import Path
from typing import Annotated

import pytest

from langnav.config import (
    MAX_YAML_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    ConfigError,
    Range,
    _field_type,
    _hints,
    apply_overrides,
    load_yaml_overrides,
    parse_set,
    parse_yaml,
    to_dict,
)

from .conftest import assert_clear_error, assert_nothing_written, run_cli

ALIASES = "YAML aliases"
FILES = "config files"
INTS = "unbounded integers"


def _laughs(levels: int = 9, width: int = 9, key: str = "lol") -> str:
    """A "billion laughs" document: level i aliases level i-1 ``width`` times (width**levels values)."""
    lines = [f"{key}:", f"  l0: &l0 [{', '.join(['ha'] * width)}]"]
    lines += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def _train(tmp_path: Path, *extra) -> list:
    return ["train", "r2r", "--out", tmp_path / "run", *extra]


# ----- YAML aliases ----------------------------------------------------------------------------------
@pytest.mark.fault(ALIASES, expect="error")
def test_billion_laughs_in_config_fails_at_once_naming_file_and_line(tmp_path, capsys):
    path = tmp_path / "lol.yaml"
    path.write_text(_laughs())
    assert len(path.read_bytes()) < 1024  # 9**9 = 387 million values from under 1 KB
    start = time.perf_counter()
    code, _, err = run_cli(_train(tmp_path, "--config", path), capsys)
    assert time.perf_counter() - start < 1.0
    line = assert_clear_error(code, err, str(path), "line 7", f"more than {MAX_YAML_NODES} values once aliases are expanded", "alias *l4")
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, {"lol.yaml"})


@pytest.mark.fault(ALIASES, expect="error")
def test_billion_laughs_in_a_set_value_fails_at_once_naming_the_key(tmp_path, capsys):
    value = "[&a [ha, ha, ha, ha, ha, ha, ha, ha, ha, ha], " + ", ".join(
        f"&{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 10)}]" for i in range(8)
    ) + "]"
    assert len(value) < 1024
    start = time.perf_counter()
    code, _, err = run_cli(_train(tmp_path, "--set", f"train.stages={value}"), capsys)
    assert time.perf_counter() - start < 1.0
    assert_clear_error(code, err, "--set train.stages", "line 1, column", "once aliases are expanded")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(ALIASES, expect="error")
@pytest.mark.parametrize(
    "text, says",
    [
        ("a: &a [x, *a]\n", "line 1, column 11: alias *a is inside the value it names"),
        ("wide: &w [" + ", ".join(["x"] * 1000) + "]\nmany: [" + ", ".join(["*w"] * 200) + "]\n", "line 2, column"),
        ("deep: " + "[" * (MAX_YAML_DEPTH + 5) + "]" * (MAX_YAML_DEPTH + 5) + "\n", f"nested deeper than {MAX_YAML_DEPTH} levels"),
        ("a: *nowhere\n", "line 1, column 4: found undefined alias 'nowhere'"),
        ("a: &x 1\nb: &x 2\n", "found duplicate anchor"),
    ],
    ids=["recursive alias", "one anchor aliased 200 times past the bound", "nesting too deep", "undefined alias", "duplicate anchor"],
)
def test_alias_and_nesting_faults_are_one_line(text, says):
    start = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        parse_yaml(text, "x.yaml")
    assert time.perf_counter() - start < 1.0
    message = str(err.value)
    assert "\n" not in message and message.startswith("x.yaml: not valid YAML: ") and says in message, message


@pytest.mark.fault(ALIASES, expect="error")
def test_billion_laughs_in_house_priors_is_a_data_error(tmp_path):
    from langnav.errors import DataError
    from langnav.world.houses.priors import load_priors

    path = tmp_path / "priors.yaml"
    path.write_text(_laughs(key="rooms"))
    start = time.perf_counter()
    with pytest.raises(DataError) as err:
        load_priors(path)
    assert time.perf_counter() - start < 1.0
    assert str(err.value).startswith(f"{path}: not valid YAML: line 7") and "\n" not in str(err.value)


@pytest.mark.fault(ALIASES, expect="result")
def test_a_harmless_anchor_still_works_and_means_the_expanded_text(tmp_path):
    from langnav.tasks.r2r.config import R2RFollowerConfig

    anchored = tmp_path / "anchored.yaml"
    anchored.write_text(
        "train:\n"
        "  stages:\n"
        "    - &teacher {name: a, iterations: 3, feedback: teacher, loss_weights: &w {imitation: 1.0}}\n"
        "    - {<<: *teacher, name: b, feedback: student}\n"
        "    - {name: c, iterations: 2, loss_weights: *w}\n"
    )
    plain = tmp_path / "plain.yaml"
    plain.write_text(
        "train:\n"
        "  stages:\n"
        "    - {name: a, iterations: 3, feedback: teacher, loss_weights: {imitation: 1.0}}\n"
        "    - {name: b, iterations: 3, feedback: student, loss_weights: {imitation: 1.0}}\n"
        "    - {name: c, iterations: 2, loss_weights: {imitation: 1.0}}\n"
    )
    assert load_yaml_overrides(anchored) == load_yaml_overrides(plain)
    got = apply_overrides(R2RFollowerConfig(), load_yaml_overrides(anchored), source=str(anchored))
    want = apply_overrides(R2RFollowerConfig(), load_yaml_overrides(plain), source=str(plain))
    assert to_dict(got) == to_dict(want)
    assert [s.name for s in got.train.stages] == ["a", "b", "c"]


@pytest.mark.fault(ALIASES, expect="result")
def test_every_shipped_yaml_reads_as_safe_load_reads_it():
    import yaml

    from langnav.world.houses.priors import DEFAULT_PRIORS

    repo = Path(__file__).resolve().parents[2]
    files = sorted((repo / "configs").glob("*/*.yaml")) + [DEFAULT_PRIORS]
    assert len(files) > 10
    for path in files:
        text = path.read_text(encoding="utf-8")
        assert parse_yaml(text, str(path)) == yaml.safe_load(text), path


# ----- config files ----------------------------------------------------------------------------------
BAD_FILES = [
    ("latin-1", "train:\n  seed: 1  # caf\xe9\n".encode("latin-1"), "not a UTF-8 text file (byte 0xe9 on line 2)"),
    ("utf-16", "train: {seed: 1}\n".encode("utf-16"), "not a UTF-8 text file (byte 0xff on line 1)"),
    ("binary", bytes(range(256)) * 8, "not a UTF-8 text file (byte 0x80 on line 2)"),
    ("NUL bytes", b"train:\n  seed: 1\x00\x00\n", "line 2: unacceptable character #x0000"),
    ("a list", b"- train.seed: 1\n- train.batch_size: 2\n", "expected a mapping of config keys, got a list"),
    ("a scalar", b"hello\n", "expected a mapping of config keys, got 'hello'"),
    ("two documents", b"train: {seed: 1}\n---\ntrain: {seed: 2}\n", "line 2, column 1: expected a single document in the stream, but found another document"),
    ("bad YAML", b"train: {seed: 1\n", "not valid YAML: line 2, column 1"),
    ("too large", b"# filler\n" * (MAX_YAML_BYTES // 9 + 1), f"larger than {MAX_YAML_BYTES} bytes"),
]


@pytest.mark.fault(FILES, expect="error")
@pytest.mark.parametrize("data, says", [c[1:] for c in BAD_FILES], ids=[c[0] for c in BAD_FILES])
def test_config_file_that_is_not_a_yaml_mapping_is_one_line(data, says, tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    code, _, err = run_cli(_train(tmp_path, "--config", path), capsys)
    line = assert_clear_error(code, err, f"{path}: ", says)
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, {"bad.yaml"})


@pytest.mark.fault(FILES, expect="error")
@pytest.mark.parametrize("kind", ["folder", "missing"])
def test_config_path_that_is_no_file_is_one_line(kind, tmp_path, capsys):
    path = tmp_path / "cfg.yaml"
    if kind == "folder":
        path.mkdir()
    code, _, err = run_cli(_train(tmp_path, "--config", path), capsys)
    assert_clear_error(code, err, str(path), "cannot read config")
    assert not (tmp_path / "run").exists()


@pytest.mark.fault(FILES, expect="result")
@pytest.mark.parametrize("text", ["", "\n# only a comment\n", "~\n"], ids=["empty", "comment only", "null"])
def test_empty_config_file_overrides_nothing(text, tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert load_yaml_overrides(path) == {}


@pytest.mark.fault(FILES, expect="error")
@pytest.mark.parametrize("data, says", [c[1:] for c in BAD_FILES[:4]] + [(b"- a\n", "expected a mapping at the top level")], ids=[c[0] for c in BAD_FILES[:4]] + ["a list"])
def test_priors_file_that_is_not_yaml_text_is_a_data_error(data, says, tmp_path):
    from langnav.errors import DataError
    from langnav.world.houses.priors import load_priors

    path = tmp_path / "priors.yaml"
    path.write_bytes(data)
    with pytest.raises(DataError) as err:
        load_priors(path)
    assert str(err.value).startswith(f"{path}: ") and says in str(err.value) and "\n" not in str(err.value)


@pytest.mark.fault(FILES, expect="error")
def test_priors_folder_is_a_data_error(tmp_path):
    from langnav.errors import DataError
    from langnav.world.houses.priors import load_priors

    with pytest.raises(DataError, match="cannot read priors"):
        load_priors(tmp_path)


@pytest.mark.fault(FILES, expect="error")
@pytest.mark.parametrize("item, says", [("train.seed=[1,", "--set train.seed: not valid YAML: line 1, column 4"), ("train.seed=\x00", "--set train.seed: not valid YAML: line 1: unacceptable character #x0000")])
def test_set_value_that_is_not_yaml_is_one_line(item, says, tmp_path, capsys):
    code, _, err = run_cli(_train(tmp_path, "--set", item), capsys)
    assert_clear_error(code, err, says)
    assert_nothing_written(tmp_path, set())


# ----- unbounded integers ----------------------------------------------------------------------------
HUGE_SETTINGS = [
    ("train.threads=100000", "train.threads", "in [0, 256], got 100000"),
    ("train.seed=1099511627776", "train.seed", "in [0, 4294967295], got 1099511627776"),
    ("train.seed=-1", "train.seed", "in [0, 4294967295], got -1"),
    ("world.seed=1099511627776", "world.seed", "in [0, 4294967295]"),
    ("train.batch_size=1000000000", "train.batch_size", "in [1, 16384], got 1000000000"),
    ("train.stages=[{name: a, iterations: 1000000000000}]", "train.stages[0].iterations", "in [0, 100000000]"),
    ("train.eval_every=1000000000000", "train.eval_every", "in [1, 100000000]"),
    ("train.optim.warmup=1000000000000", "train.optim.warmup", "in [0, 100000000]"),
    ("task.max_steps=1000000000", "task.max_steps", "in [1, 10000]"),
    ("text.max_length=1000000000", "text.max_length", "in [2, 1000]"),
    ("data.max_hops=1000000", "data.max_hops", "in [1, 100]"),
    ("model.hidden=1000000", "model.hidden", "in [1, 8192]"),
]


@pytest.mark.fault(INTS, expect="error")
@pytest.mark.parametrize("item, key, says", HUGE_SETTINGS, ids=[i for i, _, _ in HUGE_SETTINGS])
def test_huge_integer_setting_is_refused_through_set(item, key, says, tmp_path, capsys):
    code, _, err = run_cli(_train(tmp_path, "--set", item), capsys)
    line = assert_clear_error(code, err, "--set", repr(key), says)
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(INTS, expect="error")
@pytest.mark.parametrize("item, key, says", HUGE_SETTINGS[:5], ids=[i for i, _, _ in HUGE_SETTINGS[:5]])
def test_huge_integer_setting_is_refused_through_config(item, key, says, tmp_path, capsys):
    dotted, _, value = item.partition("=")
    path = tmp_path / "huge.yaml"
    path.write_text(f"{dotted}: {value}\n")
    code, _, err = run_cli(_train(tmp_path, "--config", path), capsys)
    assert_clear_error(code, err, str(path), repr(key), says)
    assert_nothing_written(tmp_path, {"huge.yaml"})


@pytest.mark.fault(INTS, expect="error")
@pytest.mark.parametrize(
    "task, item, key",
    [
        ("objectnav", "train.stages=[{name: p, loop: on_policy, ppo: {epochs: 100000000}}]", "train.stages[0].ppo.epochs"),
        ("objectnav", "train.stages=[{name: p, loop: on_policy, env_steps: 1000000000000000}]", "train.stages[0].env_steps"),
        ("objectnav", "thda.episodes=1000000000", "thda.episodes"),
        ("objectnav", "data.seed=-1", "data.seed"),
        ("refexp", "scenes.scenes_per_house=1000000000", "scenes.scenes_per_house"),
        ("refexp", "text.max_length=-5", "text.max_length"),
        ("verifier", "data.unseen_episodes=1000000000", "data.unseen_episodes"),
        ("verifier", "semantics.samples=1000000000", "semantics.samples"),
        ("prior", "data.seed=4294967296", "data.seed"),
        ("roomnav", "sil.seed=4294967296", "sil.seed"),
    ],
)
def test_integer_settings_of_other_tasks_are_bounded(task, item, key, tmp_path, capsys):
    code, _, err = run_cli(["train", task, "--out", tmp_path / "run", "--set", item], capsys)
    assert_clear_error(code, err, "--set", repr(key), "must be an integer in [")
    assert_nothing_written(tmp_path, set())


def _user_configs() -> list[tuple[str, type]]:
    """Every registered task's config class, and the configs that commands build from flags."""
    from langnav.tasks.base import get_task, task_names
    from langnav.tasks.objectnav.failures.rules import FailureConfig
    from langnav.tasks.objectnav.scene_graph.hzg import HZGConfig
    from langnav.tasks.speaker.augment import AugmentConfig

    return [(name, get_task(name).config_class) for name in task_names()] + [
        ("data hzg", HZGConfig),
        ("--failures-set", FailureConfig),
        ("data augment", AugmentConfig),
    ]


def _unbounded_ints(tp, key: str, has_upper: bool = False):
    """Dotted keys of the int leaves of type ``tp`` with no upper bound (descending into nested
    dataclasses, lists, tuples, dict values and optionals)."""
    base, ranges = _field_type(tp)
    has_upper = has_upper or any(r.le is not None or r.lt is not None for r in ranges)
    origin, args = typing.get_origin(base), typing.get_args(base)
    if dataclasses.is_dataclass(base):
        hints = _hints(base)
        for f in dataclasses.fields(base):
            yield from _unbounded_ints(hints[f.name], f"{key}.{f.name}" if key else f.name)
    elif origin in (typing.Union, types.UnionType, list, tuple):
        for a in args:
            if a is not type(None) and a is not Ellipsis:
                yield from _unbounded_ints(a, f"{key}[]" if origin in (list, tuple) else key, has_upper)
    elif origin is dict:
        yield from _unbounded_ints(args[1], f"{key}.*", has_upper)
    elif base is int and not has_upper:
        yield key


@pytest.mark.fault(INTS, expect="result")
def test_every_integer_setting_declares_an_upper_bound():
    """A new integer field must say how large it may be: ``Annotated[int, Range(ge=.., le=..)]``
    or an alias of :mod:`langnav.config` (``Seed``, ``Width``, ``BatchSize``, ``Interval``...)."""
    configs = _user_configs()
    assert {"r2r", "objectnav", "verifier", "refexp"} <= {name for name, _ in configs}
    missing = [f"{name}: {key}" for name, cls in configs for key in _unbounded_ints(cls, "")]
    assert not missing, f"integer settings without an upper bound: {missing}"


@dataclasses.dataclass
class _Inner:
    ok: Annotated[int, Range(ge=0, le=9)] = 0
    bare: int = 0
    many: list[int] = dataclasses.field(default_factory=list)
    weights: dict[str, int] = dataclasses.field(default_factory=dict)
    maybe: int | None = None


@dataclasses.dataclass
class _Outer:
    inner: _Inner = dataclasses.field(default_factory=_Inner)
    bounded: list[Annotated[int, Range(le=4)]] = dataclasses.field(default_factory=list)
    weights: dict[str, Annotated[int, Range(ge=0, le=4)]] = dataclasses.field(default_factory=dict)


@pytest.mark.fault(INTS, expect="result")
def test_the_walker_finds_an_unbounded_field():
    assert list(_unbounded_ints(_Outer, "")) == ["inner.bare", "inner.many[]", "inner.weights.*", "inner.maybe"]


def _integer_flags():
    """(command, flag, type) of every command-line option whose values are parsed by a ``type=``."""
    import argparse

    from langnav.cli.main import build_parser

    def walk(parser: argparse.ArgumentParser, command: str):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield from walk(sub, f"{command} {name}".strip())
            elif action.type is not None and action.option_strings:
                yield command, action.option_strings[-1], action.type

    return list(walk(build_parser(), ""))


@pytest.mark.fault(INTS, expect="result")
def test_every_integer_flag_has_an_upper_bound():
    import argparse

    flags = _integer_flags()
    assert any(flag == "--seed" for _, flag, _ in flags)
    unbounded = []
    for command, flag, parse in flags:
        try:
            value = parse("1" + "0" * 30)
        except (argparse.ArgumentTypeError, ValueError, TypeError):
            continue  # refused (or not a number at all)
        if isinstance(value, int) and not isinstance(value, bool):
            unbounded.append(f"langnav {command} {flag}")
    assert not unbounded, f"integer flags that accept 10**30: {unbounded}"
