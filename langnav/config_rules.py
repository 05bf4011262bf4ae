"""Every option is read or refused: rules between a task's config fields, declared as data.

A task lists its rules in ``Task.option_rules``; :meth:`~langnav.tasks.base.Task.__init__` checks
them with :func:`check_option_rules`, so the CLI, presets and the Python API are all covered. Two
kinds:

* :class:`Derived` — the task never reads ``field``: another field (``by``) sets what it would set
  (``model.action_space`` of the on-policy tasks comes from ``task.action_space``), or, with no
  ``by``, nothing reads it at all (``why`` says so). Setting it to another value than its default
  (and than ``by``'s) is an error naming both.
* :class:`Needs` — ``field`` is read only when ``on`` has one of ``values`` (or passes ``test``):
  THDA settings without a THDA stage, the noisy detector's settings with the ground-truth one.
  Setting it to another value than its default while ``on`` says otherwise is an error naming
  both and what ``on`` would need.

A field ending in ``.*`` stands for every field under that section (the ``on`` field and
``keep`` excepted). Rules fire only for fields the *user* set — through ``--set``, ``--config``, a
preset or :func:`~langnav.config.apply_overrides` (the ``_config_sources`` the config machinery
records); defaults never do. A preset is a bundle: when the user turns its feature off (``--preset
rtnet --set model.graph=none``), the preset's settings of that feature are unread by intent, not
an error; a preset that itself sets a field against its own ``on`` still is. A run's saved config (a checkpoint's ``config``, a run folder's
``config.yaml`` on ``--resume``) sets every field, so it is not the user setting them: every
reader of a saved config applies it with :func:`saved_source`, and the rules skip those values.

A curriculum stage's own rules (its ``ppo`` settings in a stage that runs no rollout) are declared
beside the stage (:meth:`~langnav.tasks.stages.TrainConfig.option_errors`) and checked here too.

A task's own ``langnav train`` flags (``--reward``, ``--head``...) set their keys with
:func:`apply_flag`: the flag is recorded as the keys' source, so the rules name it, and a key the
user also gave another value with ``--set`` or ``--config`` is an error naming both. A preset
(applied with :func:`preset_source`) is a starting point the flag overrides; so is a run's saved
config. Setting a key twice is not an error in general: ``--config`` files layer, ``--set``
overrides them and both override a preset or ``--resume``'s config, as documented; only a flag,
which says the same thing as a ``--set`` in other words, must not silently contradict one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from langnav.config import ConfigError, apply_overrides, field_names

class SavedSource(str):
    """The source of values restored from a run's saved config (the file name, tagged)."""


def saved_source(path: Any) -> SavedSource:
    """The ``source=`` to apply a run's saved config with, so the option rules skip its values."""
    return SavedSource(str(path))


class PresetSource(str):
    """The source of values from a preset (the file name, tagged): a task flag may override them."""


def preset_source(path: Any) -> PresetSource:
    """The ``source=`` to apply a preset with: the rules check its values, and a task flag given
    with it wins (:func:`apply_flag`)."""
    return PresetSource(str(path))


@dataclass(frozen=True)
class Derived:
    """``field`` is not read by the task: ``by`` sets what it would (or, without ``by``, nothing
    reads it; ``why`` says why)."""

    field: str
    by: str = ""
    why: str = ""
    keep: tuple[str, ...] = ()
    """Fields under a ``section.*`` that are read after all."""


@dataclass(frozen=True)
class Needs:
    """``field`` is read only when ``on`` is one of ``values`` (or ``test(value of on)`` holds;
    ``wants`` describes the test)."""

    field: str
    on: str
    values: tuple[Any, ...] = ()
    test: Callable[[Any], bool] | None = None
    wants: str = ""
    keep: tuple[str, ...] = ()
    """Fields under a ``section.*`` that are read either way."""

    def holds(self, value: Any) -> bool:
        """Whether a value of ``on`` makes ``field`` read."""
        return self.test(value) if self.test is not None else any(value == v and type(value) is type(v) for v in self.values)

    def describe(self) -> str:
        """What ``on`` must be, in words."""
        return self.wants or ("is " + " or ".join(map(repr, self.values)))


Rule = Derived | Needs


def is_set(value: Any) -> bool:
    """A ``Needs(test=is_set)`` test: the field is given (not None, not empty)."""
    return value is not None and value != "" and value != [] and value != {}


def get(cfg: Any, key: str) -> Any:
    """The value of a dotted key."""
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


def user_source(cfg: Any, key: str) -> str | None:
    """Where the user set a dotted key (a flag, a file), or None: left at its default or restored
    from a saved config."""
    *path, name = key.split(".")
    section = cfg
    for part in path:
        section = getattr(section, part)
    source = section.__dict__.get("_config_sources", {}).get(name) if dataclasses.is_dataclass(section) else None
    if source is None or isinstance(source, SavedSource):
        return None
    return source


def _expand(cfg: Any, field: str, skip: Iterable[str]) -> list[str]:
    if not field.endswith(".*"):
        return [field]
    section = field[:-2]
    skip = set(skip)
    return [f"{section}.{k}" for k in field_names(get(cfg, section)) if f"{section}.{k}" not in skip]


def rule_errors(cfg: Any, rules: Iterable[Rule], *, task: str = "this task") -> Iterator[str]:
    """One message per field the user set against a rule."""
    defaults = None
    for rule in rules:
        skip = {*(f"{rule.field[:-2]}.{k}" for k in rule.keep)} if rule.field.endswith(".*") else set()
        if isinstance(rule, Needs):
            skip.add(rule.on)
            if rule.holds(get(cfg, rule.on)):
                continue
        for key in _expand(cfg, rule.field, skip):
            source = user_source(cfg, key)
            if source is None:
                continue
            if isinstance(rule, Needs) and isinstance(source, PresetSource) and not isinstance(user_source(cfg, rule.on) or PresetSource(), PresetSource):
                continue  # the user turned the preset's feature off: its settings of it go unread by intent
            # An unread field given its default changes nothing (tiny test configs, presets and
            # copies of a run's config.yaml that write the defaults out), nor does an overwritten
            # one given the value that overwrites it.
            defaults = defaults if defaults is not None else type(cfg)()
            value, default = get(cfg, key), get(defaults, key)
            if _same(value, default) or (isinstance(rule, Derived) and rule.by and _same(value, get(cfg, rule.by))):
                continue
            where = f"{source}: {key!r}"
            if isinstance(rule, Derived) and rule.by:
                yield (f"{where} is not read by task {task!r}: {rule.by!r} sets it ({rule.by} is {get(cfg, rule.by)!r}"
                       f"{'; ' + rule.why if rule.why else ''}); set {rule.by!r} instead of {key!r}")
            elif isinstance(rule, Derived):
                yield f"{where} is not read by task {task!r} ({rule.why}); drop it"
            else:
                on, by = repr(get(cfg, rule.on)), user_source(cfg, rule.on)
                now = f", and {rule.on} is {on}" if len(on) <= 60 else " (not so here)"
                now += f" (set by {by})" if by and by != source else ""
                drop = source if source.startswith("--") and source != "--set" else repr(key)  # a task flag (apply_flag)
                yield (f"{where} is only read when {rule.on!r} {rule.describe()}{now}, so "
                       f"{key} = {get(cfg, key)!r} would do nothing: set {rule.on!r} accordingly, or drop {drop}")


def _same(a: Any, b: Any) -> bool:
    return a == b and type(a) is type(b)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_option_rules(cfg: Any, rules: Iterable[Rule], *, task: str = "this task") -> None:
    """Raise a :class:`~langnav.config.ConfigError` for the first field set against a rule (the
    task's ``rules``, then the curriculum's own, :meth:`~langnav.tasks.stages.TrainConfig.option_errors`)."""
    for message in rule_errors(cfg, rules, task=task):
        raise ConfigError(message)
    for message in getattr(getattr(cfg, "train", None), "option_errors", lambda: ())():
        raise ConfigError(message)


def apply_flag(cfg: Any, flag: str, values: Mapping[str, Any], *, source: str | None = None, shown: str | None = None) -> Any:
    """Set the dotted keys a task flag stands for (``{"task.reward": "dense"}`` for ``--reward
    dense``) with the flag as their source (``source``, default ``flag``), so the option rules and
    the value checks name it; returns ``cfg``. A key the user also set to another value through
    ``--set`` or ``--config`` is a :class:`~langnav.config.ConfigError` naming both (the flag would
    silently win; ``shown`` describes the flag's value there); a preset's value
    (:func:`preset_source`), a saved config's and a default are overridden."""
    for key, value in values.items():
        before, given = get(cfg, key), user_source(cfg, key)
        apply_overrides(cfg, {key: value}, source=source or flag)
        after = get(cfg, key)
        if given is not None and not isinstance(given, PresetSource) and not _same(before, after):
            raise ConfigError(f"{flag} sets {key!r} to {shown or _short(after)}, but {given} sets it to {_short(before)}: give one of them, or the same value")
    return cfg


def check_rule_fields(cfg: Any, rules: Iterable[Rule]) -> None:
    """Every field a rule names exists in ``cfg`` (a test of the tables, not of user input)."""
    for rule in rules:
        keys = [rule.field[:-2] if rule.field.endswith(".*") else rule.field, getattr(rule, "by", "") or None, getattr(rule, "on", None)]
        for key in filter(None, keys):
            get(cfg, key)


def unused(section: str, names: Iterable[str], why: str) -> tuple[Derived, ...]:
    """:class:`Derived` rules without ``by``: fields ``section.name`` no one reads (``why``)."""
    return tuple(Derived(f"{section}.{n}", why=why) for n in names)


def changed_without(cfg: Any, rules: Iterable[Needs]) -> Iterator[tuple[str, str]]:
    """``invalid_fields`` pairs for a config built with keyword arguments (no sources recorded):
    each :class:`Needs` field given another value than its default while ``on`` leaves it unread."""
    defaults = type(cfg)()
    for rule in rules:
        if rule.holds(get(cfg, rule.on)):
            continue
        for key in _expand(cfg, rule.field, {rule.on, *(f"{rule.field[:-2]}.{k}" for k in rule.keep)}):
            value, default = get(cfg, key), get(defaults, key)
            if not (value == default and type(value) is type(default)):
                yield key, f"is only read when {rule.on!r} {rule.describe()} ({rule.on} is {get(cfg, rule.on)!r}): leave it at {default!r} or set {rule.on!r}"


def user_changed(cfg: Any, name: str) -> bool:
    """Whether the user set field ``name`` of a config section to another value than its class
    default (for ``invalid_fields`` rules within one section, e.g. a curriculum stage)."""
    if user_source(cfg, name) is None:
        return False
    value, default = getattr(cfg, name), getattr(type(cfg)(), name)
    return not (value == default and type(value) is type(default))
