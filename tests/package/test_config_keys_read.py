"""Every key of the shared ``world:`` and ``text:`` groups is read by the task or refused at load.

For each task and each key of the two groups, the key is set (as ``--set`` would) to another valid
value than the task's default and the task is built: it is either refused (a
:class:`~langnav.config.ConfigError`: an option rule says the task does not read it, or reads it
only with another setting), or accepted — and then the task must really read it: its set-up and
model build on the tiny config touch that field (the config objects are traced while they run).
A key that is accepted and never read would do nothing in silence: the test names it.
"""

from __future__ import annotations

import copy
import dataclasses
import types
import typing
from typing import Any

import pytest

from langnav.config import ConfigError, _field_type, apply_overrides, parse_set
from langnav.tasks.base import BUILTIN_TASKS, get_task, task_names
from tests.helpers import tiny

GROUPS = ("world", "text")

TINY: dict[str, tuple[str, ...]] = {
    "r2r": tiny.R2R,
    "speaker": tuple(kv for kv in tiny.R2R if kv.startswith(("world.", "data."))),
    "pointnav": tiny.POINTNAV,
    "roomnav": tiny.ROOMNAV,
    "prior": tiny.PRIOR,
    "refexp": tiny.REFEXP,
    "objectnav": tiny.OBJECTNAV,
    "verifier": (),
    "find_policy": tiny.FIND_POLICY,
}
"""The tiny settings of each task (tests/helpers/tiny.py) its set-up runs with."""


def _other_value(tp: Any, default: Any) -> Any:
    """A valid value of type ``tp`` other than ``default``."""
    base, ranges = _field_type(tp)
    origin, args = typing.get_origin(base), typing.get_args(base)
    if origin is typing.Literal:
        return next(a for a in args if a != default)
    if origin in (typing.Union, types.UnionType):
        inner = next(a for a in args if a is not type(None))
        return _other_value(inner, None if default is None else default)
    if origin is list:
        return ["x"]
    if base is bool:
        return not default
    if base is int:
        value = (default or 0) + 1
        return value if all(r.allows(value) for r in ranges) else default - 1
    if base is float:
        return default / 2 if default else 0.1
    if base is str:
        return "glove" if default == "learned" else "other.txt"
    raise AssertionError(f"no other value for {tp!r}")


def _config(task: str):
    cls = get_task(task)
    return cls, apply_overrides(cls.config_class(), parse_set(list(TINY[task])), source="tests/helpers/tiny.py")


def _accepted(task: str) -> list[str]:
    """The keys of the two groups the task accepts with another value than its default."""
    cls, base = _config(task)
    hints = {g: typing.get_type_hints(type(getattr(base, g)), include_extras=True) for g in GROUPS}
    out = []
    for group in GROUPS:
        for f in dataclasses.fields(getattr(base, group)):
            cfg = copy.deepcopy(base)
            value = _other_value(hints[group][f.name], getattr(getattr(cls.config_class(), group), f.name))
            try:
                cls(apply_overrides(cfg, {f"{group}.{f.name}": value}, source="--set"))
            except ConfigError:
                continue
            out.append(f"{group}.{f.name}")
    return out


def _trace(section: Any, prefix: str, seen: set[str]) -> None:
    """Record every field of ``section`` read from now on (its class swapped for a recording subclass)."""
    cls = type(section)
    names = {f.name for f in dataclasses.fields(section)}

    def __getattribute__(self, name):  # noqa: N807
        if name in names:
            seen.add(prefix + name)
        return object.__getattribute__(self, name)

    section.__class__ = type(cls.__name__, (cls,), {"__getattribute__": __getattribute__})


@pytest.mark.parametrize("task", sorted(TINY))
def test_every_world_and_text_key_is_read_or_refused(task, tmp_path):
    builtin = sorted(n for n in task_names() if get_task(n).__module__ in BUILTIN_TASKS)
    assert sorted(TINY) == builtin, "a built-in task without tiny settings here"
    accepted = _accepted(task)
    if not accepted:
        return  # every key refused (the verifier's houses are its agent's)
    cls, cfg = _config(task)
    instance = cls(cfg)
    seen: set[str] = set()
    for group in GROUPS:
        _trace(getattr(instance.config, group), f"{group}.", seen)
    instance.setup(tmp_path)
    instance.build_model()
    unread = [key for key in accepted if key not in seen]
    assert not unread, f"task {task!r} accepts {unread} with another value but never reads them: read them or refuse them with an option rule"


def test_the_check_names_a_key_accepted_and_never_read(tmp_path, monkeypatch):
    """Without its ``text`` rules RoomNav would accept ``text.vocab`` (it builds its vocabulary from
    its own commands): the check fails and names it."""
    cls = get_task("roomnav")
    monkeypatch.setattr(cls, "option_rules", tuple(r for r in cls.option_rules if not r.field.startswith("text.")))
    with pytest.raises(AssertionError, match=r"task 'roomnav' accepts \[.*'text.vocab'.*\] with another value but never reads them"):
        test_every_world_and_text_key_is_read_or_refused("roomnav", tmp_path)
