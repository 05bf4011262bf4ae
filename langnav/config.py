"""Typed configuration: dataclasses with documented fields; YAML files and ``--set`` only override.

``apply_overrides(cfg, {"optim.lr": 1e-3})`` walks dotted keys through nested dataclasses. An
unknown key fails with the nearest valid name; values are converted to the declared type, so
``--set train.batch_size=64`` and a YAML ``train: {batch_size: 64}`` mean the same thing.

Fields declare the values they accept in their type, so a bad value fails when the config is
built (one line naming the key, the value and what is allowed), never at first use:

* a range as ``typing.Annotated`` metadata: ``lr: Annotated[float, Range(gt=0)] = 1e-3``, or one
  of the aliases below (``batch_size: BatchSize = 64``, ``dropout: Annotated[float, Range(ge=0, lt=1)]``);
* a choice as ``typing.Literal``: ``schedule: Literal["constant", "cosine", "step"] = "constant"``;
* floats are always finite (no NaN or infinity) unless their range says ``finite=False``;
* integers always have an upper bound too (``Seed``, ``Threads``, ``BatchSize``, ``Interval``,
  ``Width``... below, or an explicit ``le=``), so a huge value is refused here, not met as an
  allocation error or a crash; a test walks every task's config for an int without one;
* rules between fields as a method ``invalid_fields(self)`` yielding ``(field, "must be ...")``.

:func:`apply_overrides` checks the keys it sets; :func:`validate` checks a whole config (the task
constructor calls it, so the Python API is covered too) including the rules between fields.

Every YAML langnav reads (config files, ``--set`` values, the house priors) goes through
:func:`read_yaml` / :func:`parse_yaml`: ``yaml.safe_load`` with the file size, the nesting and the
values after alias expansion bounded, so a small hostile file cannot hang it.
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
        low = (f"[{_bound(self.ge)}", self.ge) if self.ge is not None else (f"({_bound(self.gt)}", self.gt) if self.gt is not None else None
        high = (f"{_bound(self.le)}]", self.le) if self.le is not None else (f"{_bound(self.lt)})", self.lt) if self.lt is not None else None
        if low and high:
            return f"in {low[0]}, {high[0]}"
        if low:
            return f"{'>=' if self.ge is not None else '>'} {_bound(low[1])}"
        if high:
            return f"{'<=' if self.le is not None else '<'} {_bound(high[1])}"
        return "any value"


def _bound(x: float) -> str:
    """A bound in words: whole numbers in full (``4294967295``, not ``4.29497e+09``), others as ``:g``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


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

# Every integer setting has an upper bound too (tests/bad_input/test_input_limits.py checks every
# task's config): without one a typo reaches an allocation error, an overflow or a crash deep inside
# numpy or torch instead of one line naming the key. The bounds are far beyond any real use.
MAX_SEED = 2**32 - 1
"""Largest seed: numpy's ``RandomState`` and most seeded libraries take [0, 2**32); the seeds langnav
derives from it (``seed + 1000 * rank + 7919 * iteration``, ``seed * 100003 + k``) stay far inside
torch's 64-bit seed range."""
Seed = Annotated[int, Range(ge=0, le=MAX_SEED)]
"""A random seed in [0, :data:`MAX_SEED`]."""
MAX_THREADS = 256
"""Most torch threads: more than a machine's cores only slow it down, and ``train.threads=100000``
ended in a segmentation fault inside torch (issue 31)."""
Threads = Annotated[int, Range(ge=0, le=MAX_THREADS)]
"""A thread count in [0, :data:`MAX_THREADS`] (0: the library's default)."""
MAX_ITERATIONS = 100_000_000
"""Most iterations of a stage, and the longest interval in iterations (evaluation, logging, warm-up,
patience): at 10 ms an iteration it is 12 days."""
Iterations = Annotated[int, Range(ge=0, le=MAX_ITERATIONS)]
"""A number of iterations in [0, :data:`MAX_ITERATIONS`] (0 often "off")."""
Interval = Annotated[int, Range(ge=1, le=MAX_ITERATIONS)]
"""Every this many iterations, in [1, :data:`MAX_ITERATIONS`]."""
MAX_BATCH = 16_384
"""Largest batch of episodes: a batch allocates its tensors once per episode (instructions, features,
hidden states), and this many already need gigabytes for the larger models."""
BatchSize = Annotated[int, Range(ge=1, le=MAX_BATCH)]
"""Episodes (or examples) per optimiser step, in [1, :data:`MAX_BATCH`]."""
MAX_EPISODE_STEPS = 10_000
"""Most actions of an episode: rollouts allocate per step (the presets use 15 to 60)."""
EpisodeSteps = Annotated[int, Range(ge=1, le=MAX_EPISODE_STEPS)]
"""An episode's step limit in [1, :data:`MAX_EPISODE_STEPS`]."""
MAX_EPISODES = 1_000_000
"""Most episodes a generated split holds (the presets use up to 4,000; each episode is kept in memory)."""
MAX_TOKENS = 1000
"""Most tokens kept of an instruction or expression (R2R's longest has about 200 words)."""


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


# ----- reading YAML (config files, --set values, the house priors) -----------------------------------
MAX_YAML_BYTES = 1 << 20
"""Largest YAML file langnav reads (1 MiB; the presets are about 1 KB, the house priors 8 KB)."""
MAX_YAML_NODES = 100_000
"""Most values (scalars, lists, mappings) a YAML document may hold once its aliases are expanded;
the presets hold under 100, a run's resolved config under 300, the house priors about 1,200."""
MAX_YAML_DEPTH = 100
"""Deepest nesting of lists and mappings in a YAML document (the presets and the priors nest at most
5 deep; PyYAML recurses per level, so thousands of ``[`` would exhaust the stack)."""


class YAMLFileError(ConfigError):
    """A YAML input that cannot be read: ``str(err)`` is ``"<where>: <fault>"``, one line."""

    def __init__(self, where: str, fault: str) -> None:
        self.where = where
        self.fault = fault
        super().__init__(f"{where}: {fault}")


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a document too large once its aliases are expanded.

    Anchors and aliases stay allowed (a stage list may reuse one ``ppo:`` block), but each alias
    counts as every value it stands for, so the document's expanded size is counted exactly while
    it is composed, before anything is built: a "billion laughs" document (each level aliasing the
    previous one several times) fails at the first alias that crosses :data:`MAX_YAML_NODES`, in
    time linear in the text. A recursive alias (a node that contains itself) is refused, and so is
    nesting deeper than :data:`MAX_YAML_DEPTH` (it would exhaust the stack)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._expanded = 0  # values so far, aliases expanded
        self._sizes: dict[int, int] = {}  # id(node) -> expanded size, for complete nodes
        self._open: list[str | None] = []  # anchors of the collections being composed
        self._checked: set[int] = set()  # mappings whose keys were checked (before a merge flattens them)

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102 (PyYAML hook)
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            if event.anchor in self._open:
                raise yaml.composer.ComposerError(None, None, f"alias *{event.anchor} is inside the value it names (a recursive alias)", event.start_mark)
            node = super().compose_node(parent, index)
            self._count(self._size(node), event.start_mark, f" (alias *{event.anchor})")
            return node
        if len(self._open) >= MAX_YAML_DEPTH:
            raise yaml.composer.ComposerError(None, None, f"nested deeper than {MAX_YAML_DEPTH} levels", event.start_mark)
        self._open.append(getattr(event, "anchor", None))
        try:
            node = super().compose_node(parent, index)
        finally:
            self._open.pop()
        self._count(1, event.start_mark, "")
        return node

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:  # noqa: D102 (PyYAML hook)
        # A key given twice in one mapping is refused (PyYAML keeps the last in silence, so a
        # repeated ``seed:`` would drop the first); keys a ``<<`` merge brings may be overridden.
        if isinstance(node, yaml.MappingNode) and id(node) not in self._checked:
            self._checked.add(id(node))
            first: dict[tuple[str, str], int] = {}
            for key, _ in node.value:
                if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                    if (key.tag, key.value) in first:
                        raise yaml.constructor.ConstructorError(
                            None, None, f"key {key.value!r} is given twice in one mapping (first on line {first[key.tag, key.value] + 1})", key.start_mark
                        )
                    first[key.tag, key.value] = key.start_mark.line
        return super().construct_mapping(node, deep)

    def _size(self, node: Any) -> int:
        """Values in a complete node with its aliases expanded (memoised: shared nodes count once each)."""
        size = self._sizes.get(id(node))
        if size is None:
            if isinstance(node, yaml.SequenceNode):
                size = 1 + sum(self._size(child) for child in node.value)
            elif isinstance(node, yaml.MappingNode):
                size = 1 + sum(self._size(k) + self._size(v) for k, v in node.value)
            else:
                size = 1
            self._sizes[id(node)] = size
        return size

    def _count(self, values: int, mark: Any, what: str) -> None:
        self._expanded += values
        if self._expanded > MAX_YAML_NODES:
            raise yaml.composer.ComposerError(None, None, f"more than {MAX_YAML_NODES} values once aliases are expanded{what}", mark)


def _yaml_fault(err: yaml.YAMLError, text: str) -> str:
    """A PyYAML error as one line: ``"line 3, column 7: <problem> (<context>)"``."""
    if isinstance(err, yaml.MarkedYAMLError) and err.problem_mark is not None:
        mark = err.problem_mark
        problem = " ".join(str(err.problem).split())
        context = " ".join(err.context.split()) if err.context else ""
        # PyYAML's context reads before its problem when the problem starts "but found ..."
        fault = f"{context}, {problem}" if context and problem.startswith("but ") else f"{problem} ({context})" if context else problem
        return f"line {mark.line + 1}, column {mark.column + 1}: {fault}"
    if isinstance(err, yaml.reader.ReaderError):
        line = text.count("\n", 0, err.position) + 1
        return f"line {line}: unacceptable character #x{err.character:04x} (control characters are not allowed)"
    return " ".join(str(err).split())


def parse_yaml(text: str, where: str) -> Any:
    """The value of a YAML document, read like ``yaml.safe_load`` but with the expanded size and the
    nesting bounded (see :class:`_BoundedLoader`); any fault is a :class:`YAMLFileError` naming
    ``where`` (a file, a ``--set`` item), the line and the fault."""
    loader = None
    try:
        loader = _BoundedLoader(text)  # its reader already refuses control characters
        return loader.get_single_data()
    except yaml.YAMLError as err:
        raise YAMLFileError(where, f"not valid YAML: {_yaml_fault(err, text)}") from None
    except RecursionError:  # PyYAML's constructor recurses too; the depth bound keeps this unreachable
        raise YAMLFileError(where, "not valid YAML: nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml(path: str | Path, what: str = "config") -> Any:
    """The value of the YAML file ``path`` (UTF-8, at most :data:`MAX_YAML_BYTES`), parsed by
    :func:`parse_yaml`; a file that cannot be read (missing, a folder, too large, not UTF-8, not
    YAML) is a :class:`YAMLFileError` ``"<path>: <fault>"`` (``what`` names the kind of file)."""
    where = str(path)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as err:
        raise YAMLFileError(where, f"cannot read {what} ({err.strerror or err})") from None
    if len(data) > MAX_YAML_BYTES:
        raise YAMLFileError(where, f"larger than {MAX_YAML_BYTES} bytes, too large for a {what} file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise YAMLFileError(where, f"not a UTF-8 text file (byte 0x{data[err.start]:02x} on line {line})") from None
    return parse_yaml(text, where)


def load_yaml_overrides(path: str | Path) -> dict[str, Any]:
    """Read a YAML config file as a mapping of overrides (an empty file: none), with
    :func:`read_yaml`'s bounds; any fault is one :class:`ConfigError` line naming the file."""
    data = read_yaml(path, "config") or {}
    if not isinstance(data, dict):
        got = "a list" if isinstance(data, list) else f"{data!r:.60}"
        raise YAMLFileError(str(path), f"expected a mapping of config keys, got {got}")
    return data


def parse_set(items: list[str], flag: str = "--set") -> dict[str, Any]:
    """``["a.b=1", "c=[1, 2]"]`` → ``{"a.b": 1, "c": [1, 2]}`` (values parsed as YAML by
    :func:`parse_yaml`, so bounded alike; a fault names ``flag`` and the item's key)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"{flag} expects key=value, got {item!r}")
        out[key.strip()] = parse_yaml(raw, f"{flag} {key.strip()}") if raw.strip() else ""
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
            moved = _moved_hint(cfg, prefix + key)
            valid = field_names(cfg)
            close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
            hint = f": {moved}" if moved else f"; did you mean {close[0]!r}?" if close else ""
            inside = f" in {prefix[:-1]!r}" if prefix else ""
            raise ConfigError(f"{source}: unknown config key {key!r}{inside}{hint}")
        if i < len(parts) - 1:
            target = getattr(target, part)
            if not dataclasses.is_dataclass(target):
                raise ConfigError(f"{source}: {prefix + '.'.join(parts[: i + 1])!r} is a value, not a section")
    name = parts[-1]
    setattr(target, name, _convert(value, _hints(type(target))[name], prefix + key, source))
    target.__dict__.setdefault("_config_sources", {})[name] = source  # named by validate's errors


def _moved_hint(cfg: Any, key: str) -> str | None:
    """Words for a key the config class lists as moved (its ``moved_keys``, :mod:`langnav.config_moves`)."""
    moves = getattr(type(cfg), "moved_keys", ())
    if not moves:
        return None
    from langnav.config_moves import moved_hint

    return moved_hint(key, moves)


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
