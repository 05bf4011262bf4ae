"""Typed configuration: dataclasses with documented fields; YAML files and ``--set`` only override.

``apply_overrides(cfg, {"optim.lr": 1e-3})`` walks dotted keys through nested dataclasses. An
unknown key fails with the nearest valid name; values are converted to the declared type, so
``--set train.batch_size=64`` and a YAML ``train: {batch_size: 64}`` mean the same thing.

Fields declare the values they accept in their type, so a bad value fails when the config is
built (one line naming the key, the value and what is allowed), never at first use:

* a range as ``typing.Annotated`` metadata: ``lr: Annotated[float, Range(gt=0)] = 1e-3``, or one
  of the aliases below (``batch_size: PosInt = 64``, ``dropout: Annotated[float, Range(ge=0, lt=1)]``);
* a choice as ``typing.Literal``: ``schedule: Literal["constant", "cosine", "step"] = "constant"``;
* floats are always finite (no NaN or infinity) unless their range says ``finite=False``;
* rules between fields as a method ``invalid_fields(self)`` yielding ``(field, "must be ...")``.

:func:`apply_overrides` checks the keys it sets; :func:`validate` checks a whole config (the task
constructor calls it, so the Python API is covered too) including the rules between fields.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import functools
import math
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar

import yaml

from langnav.errors import LangnavError

T = TypeVar("T")


class ConfigError(LangnavError, ValueError):
    """A config key or value that does not fit the declared configuration."""


# ----- declaring what a field accepts ----------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Range:
    """Bounds of a numeric field, used as ``Annotated[int, Range(ge=1)]``.

    ``ge`` / ``gt``: lower bound (inclusive / exclusive); ``le`` / ``lt``: upper bound; ``finite``:
    whether a float must be finite (the default; NaN always fails a bound)."""

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    finite: bool = True

    def allows(self, value: float) -> bool:
        """Whether ``value`` is within the bounds."""
        if isinstance(value, float) and math.isnan(value):
            return False
        return not (
            (self.ge is not None and value < self.ge)
            or (self.gt is not None and value <= self.gt)
            or (self.le is not None and value > self.le)
            or (self.lt is not None and value >= self.lt)
        )

    def describe(self) -> str:
        """The bounds in words: ``">= 1"``, ``"> 0"``, ``"in [0, 1)"``."""
        low = (f"[{self.ge:g}", self.ge) if self.ge is not None else (f"({self.gt:g}", self.gt) if self.gt is not None else None
        high = (f"{self.le:g}]", self.le) if self.le is not None else (f"{self.lt:g})", self.lt) if self.lt is not None else None
        if low and high:
            return f"in {low[0]}, {high[0]}"
        if low:
            return f"{'>=' if self.ge is not None else '>'} {low[1]:g}"
        if high:
            return f"{'<=' if self.le is not None else '<'} {high[1]:g}"
        return "any value"


PosInt = Annotated[int, Range(ge=1)]
"""A count or size of at least 1."""
NonNegInt = Annotated[int, Range(ge=0)]
"""A count that may be 0 (often "off")."""
PosFloat = Annotated[float, Range(gt=0)]
"""A finite number > 0 (a learning rate, a radius)."""
NonNegFloat = Annotated[float, Range(ge=0)]
"""A finite number >= 0 (a weight, a duration; 0 often means "off")."""
Probability = Annotated[float, Range(ge=0, le=1)]
"""A probability or share in [0, 1]."""
DropoutRate = Annotated[float, Range(ge=0, lt=1)]
"""A dropout probability in [0, 1) (1 would drop everything and divide by 0)."""
MAX_WIDTH = 8192
"""Largest layer size a model config accepts: one LSTM of this size already needs about 2 GB."""
Width = Annotated[int, Range(ge=1, le=MAX_WIDTH)]
"""A layer or embedding size in [1, :data:`MAX_WIDTH`]."""


def _field_type(tp: Any) -> tuple[Any, list[Range]]:
    """(base type, ranges) of a possibly ``Annotated`` type."""
    if typing.get_origin(tp) is Annotated:
        base, *meta = typing.get_args(tp)
        return base, [m for m in meta if isinstance(m, Range)]
    return tp, []


def _describe(tp: Any, ranges: list[Range]) -> str:
    kind = "an integer" if tp is int else "a finite number" if tp is float and all(r.finite for r in ranges) else "a number"
    bounds = " and ".join(r.describe() for r in ranges)
    return f"{kind} {bounds}" if bounds else kind


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, include_extras=True)


# ----- building configs ------------------------------------------------------------------------------
def field_names(cfg: Any, prefix: str = "") -> list[str]:
    """All dotted field names of a (nested) dataclass instance."""
    names = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            names += field_names(value, f"{prefix}{f.name}.")
        else:
            names.append(f"{prefix}{f.name}")
    return names


def apply_overrides(cfg: T, overrides: Mapping[str, Any], *, source: str = "override") -> T:
    """Set dotted keys (or nested mappings) on a dataclass config in place; returns it.

    Each value is converted to its field's type and checked against its range or choices here;
    rules between fields wait for :func:`validate` (a later override may still fix them)."""
    return _apply(cfg, overrides, source, "")


def validate(cfg: T, *, source: str | None = None) -> T:
    """Check every field of a (nested) dataclass config: types, ranges, choices, finiteness and
    the rules between fields (``invalid_fields``); returns ``cfg`` (ints given for floats become
    floats). The error names the dotted key, the value, what is allowed and, when known, the file
    or flag that set the value."""
    _validate(cfg, "", source)
    return cfg


def _validate(cfg: Any, prefix: str, source: str | None) -> None:
    hints = _hints(type(cfg))
    sources = cfg.__dict__.get("_config_sources", {})
    for f in dataclasses.fields(cfg):
        old = getattr(cfg, f.name)
        new = _convert(old, hints[f.name], f"{prefix}{f.name}", sources.get(f.name, source))
        if new is not old:
            object.__setattr__(cfg, f.name, new)
    for name, rule in getattr(cfg, "invalid_fields", lambda: ())():
        # A rule between fields names one of them; its source, or else that of a field set here.
        where = sources.get(name) or next(reversed(sources.values()), None) or source
        raise ConfigError(f"{_where(where, prefix + name)} {rule}, got {getattr(cfg, name)!r}")


def _where(source: str | None, key: str) -> str:
    return f"{source}: {key!r}" if source else f"config key {key!r}"


def load_yaml_overrides(path: str | Path) -> dict[str, Any]:
    """Read a YAML config file as a mapping of overrides."""
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except OSError as err:
        raise ConfigError(f"{path}: cannot read config ({err.strerror})") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of config keys")
    return data


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["a.b=1", "c=[1, 2]"]`` → ``{"a.b": 1, "c": [1, 2]}`` (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value, got {item!r}")
        out[key.strip()] = yaml.safe_load(raw) if raw.strip() else ""
    return out


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain nested dicts (for YAML / JSON)."""
    return dataclasses.asdict(cfg)


def _apply(cfg: T, overrides: Mapping[str, Any], source: str, prefix: str) -> T:
    for key, value in _flatten(cfg, overrides):
        _set(cfg, key, value, source, prefix)
    return cfg


def _flatten(cfg: Any, mapping: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Dotted (key, value) pairs; a mapping is descended into only where the config has a section."""
    out = []
    for k, v in mapping.items():
        key = f"{prefix}{k}"
        section = cfg
        missing = object()
        for part in str(k).split("."):
            section = getattr(section, part, missing) if dataclasses.is_dataclass(section) else missing
        # Descend into sections (and into unknown names, so errors show the full dotted key);
        # a mapping given for a plain dict-valued field is that field's value.
        if isinstance(v, Mapping) and (dataclasses.is_dataclass(section) or section is missing):
            out += _flatten(section if section is not missing else None, v, key + ".")
        else:
            out.append((key, v))
    return out


def _set(cfg: Any, key: str, value: Any, source: str, prefix: str = "") -> None:
    parts = key.split(".")
    target = cfg
    for i, part in enumerate(parts):
        names = [f.name for f in dataclasses.fields(target)]
        if part not in names:
            valid = field_names(cfg)
            close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            inside = f" in {prefix[:-1]!r}" if prefix else ""
            raise ConfigError(f"{source}: unknown config key {key!r}{inside}{hint}")
        if i < len(parts) - 1:
            target = getattr(target, part)
            if not dataclasses.is_dataclass(target):
                raise ConfigError(f"{source}: {prefix + '.'.join(parts[: i + 1])!r} is a value, not a section")
    name = parts[-1]
    setattr(target, name, _convert(value, _hints(type(target))[name], prefix + key, source))
    target.__dict__.setdefault("_config_sources", {})[name] = source  # named by validate's errors


def _convert(value: Any, tp: Any, key: str, source: str | None, ranges: tuple[Range, ...] = ()) -> Any:
    """``value`` as type ``tp`` (checked against its ranges / choices), or a ConfigError."""
    where = _where(source, key)
    base, own = _field_type(tp)
    if own:
        return _convert(value, base, key, source, ranges + tuple(own))
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            _validate(value, key + ".", source)
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} expects a mapping")
        return _apply(tp(), value, source or "config", key + ".")
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key, source, ranges)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{where}: bad value")
    if origin is typing.Literal:
        for choice in args:
            if value == choice and type(value) is type(choice):
                return choice
        raise ConfigError(f"{where} must be one of {', '.join(map(repr, args))}, got {value!r}")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} expects a list, got {value!r}")
        inner = args[0] if args else Any
        return [_convert(v, inner, f"{key}[{i}]", source, ranges) for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} expects a mapping, got {value!r}")
        k_tp, v_tp = args if args else (Any, Any)
        return {_convert(k, k_tp, key, source): _convert(v, v_tp, f"{key}.{k}", source, ranges) for k, v in value.items()}
    if tp is Any:
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where} expects true/false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return _check_range(value, int, ranges, where)
        raise ConfigError(f"{where} expects an integer, got {value!r}")
    if tp is float:
        number = None
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            number = float(value)
        elif isinstance(value, str):
            try:  # YAML 1.1 reads "1e-3" (no dot) as a string
                number = float(value)
            except ValueError:
                pass
        if number is None:
            raise ConfigError(f"{where} expects a number, got {value!r}")
        return _check_range(number, float, ranges, where)
    if tp is str:
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise ConfigError(f"{where} expects a string, got {value!r}")
    return value


def _check_range(value: float, tp: type, ranges: tuple[Range, ...], where: str) -> Any:
    finite = all(r.finite for r in ranges)
    if (finite and not math.isfinite(value)) or not all(r.allows(value) for r in ranges):
        raise ConfigError(f"{where} must be {_describe(tp, list(ranges))}, got {value!r}")
    return value


# ----- the same checks for command-line flags -------------------------------------------------------
def flag_type(tp: Any) -> Callable[[str], Any]:
    """An argparse ``type=`` for a (possibly ``Annotated``) int or float type: a bad value is
    argparse's one-line usage error naming the flag, e.g. ``argument --routes: must be an integer
    >= 1, got -5``. An optional type (``X | None``) gives the flag of ``X``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        (tp,) = [a for a in typing.get_args(tp) if a is not type(None)]
    base, ranges = _field_type(tp)
    if base not in (int, float):
        raise TypeError(f"flag_type takes an int or float type, not {tp!r}")

    def parse(text: str) -> Any:
        try:
            value = base(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expects {'an integer' if base is int else 'a number'}, got {text!r}") from None
        try:
            return _check_range(value, base, tuple(ranges), "")
        except ConfigError as err:
            raise argparse.ArgumentTypeError(str(err).strip()) from None

    parse.__name__ = _describe(base, ranges)
    return parse


def field_flag(cls: type, name: str) -> Callable[[str], Any]:
    """:func:`flag_type` of a config field, so a flag and the key it sets accept the same values."""
    return flag_type(_hints(cls)[name])


positive_int = flag_type(PosInt)
"""``type=`` of a flag taking a count >= 1."""
non_negative_int = flag_type(NonNegInt)
"""``type=`` of a flag taking a count >= 0."""
finite_float = flag_type(float)
"""``type=`` of a flag taking any finite number."""
positive_float = flag_type(PosFloat)
"""``type=`` of a flag taking a finite number > 0."""
probability = flag_type(Probability)
"""``type=`` of a flag taking a probability in [0, 1]."""
