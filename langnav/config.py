"""Typed configuration: dataclasses with documented fields; YAML files and ``--set`` only override.

``apply_overrides(cfg, {"optim.lr": 1e-3})`` walks dotted keys through nested dataclasses. An
unknown key fails with the nearest valid name; values are converted to the declared type, so
``--set train.batch_size=64`` and a YAML ``train: {batch_size: 64}`` mean the same thing.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from langnav.errors import LangnavError

T = TypeVar("T")


class ConfigError(LangnavError, ValueError):
    """A config key or value that does not fit the declared configuration."""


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
    """Set dotted keys (or nested mappings) on a dataclass config in place; returns it."""
    for key, value in _flatten(cfg, overrides):
        _set(cfg, key, value, source)
    return cfg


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


def _set(cfg: Any, key: str, value: Any, source: str) -> None:
    parts = key.split(".")
    target = cfg
    for i, part in enumerate(parts):
        names = [f.name for f in dataclasses.fields(target)]
        if part not in names:
            valid = field_names(cfg)
            close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{source}: unknown config key {key!r}{hint}")
        if i < len(parts) - 1:
            target = getattr(target, part)
            if not dataclasses.is_dataclass(target):
                raise ConfigError(f"{source}: {'.'.join(parts[: i + 1])!r} is a value, not a section")
    f = next(f for f in dataclasses.fields(target) if f.name == parts[-1])
    hints = typing.get_type_hints(type(target))
    setattr(target, parts[-1], _convert(value, hints[f.name], key, source))


def _convert(value: Any, tp: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{source}: {key!r} expects a mapping")
        obj = tp()
        apply_overrides(obj, value, source=source)
        return obj
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key, source)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{source}: bad value for {key!r}")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: {key!r} expects a list, got {value!r}")
        inner = args[0] if args else Any
        return [_convert(v, inner, key, source) for v in value]
    if tp is Any:
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{source}: {key!r} expects true/false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{source}: {key!r} expects an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            try:  # YAML 1.1 reads "1e-3" (no dot) as a string
                return float(value)
            except ValueError:
                pass
        raise ConfigError(f"{source}: {key!r} expects a number, got {value!r}")
    if tp is str:
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise ConfigError(f"{source}: {key!r} expects a string, got {value!r}")
    return value
