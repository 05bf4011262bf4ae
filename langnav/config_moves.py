"""Config keys that moved: old runs load, and an old key given now is an error naming the new one.

When the shape of a task's config changes (issue 32 gave every task the same ``world:`` and
``text:`` groups), the config class lists each old dotted key and where its value went as a
:class:`Moved` in its ``moved_keys`` class attribute. Three readers use the list:

* :func:`upgrade_config` rewrites a run's *saved* config (a checkpoint's ``config``, a run folder's
  ``config.yaml`` on ``--resume``) into today's shape, so every run trained before the change still
  loads, evaluates and resumes with the same settings;
* :func:`upgrade_keys` renames the config keys a checkpoint recorded its input files under
  (``input_files``, :mod:`langnav.digests`), so their digests are still checked;
* :func:`moved_hint` words the error for a key the *user* gives in the old shape (``--set``, a
  ``--config`` file, a preset): it is refused, naming the key to use, rather than accepted under
  two spellings.

A key *added* with a new default (:class:`Added`) is written into a saved config that lacks it
with the value the run had before the key existed, so an old run resumes as it was trained.

A move may drop a key (``new=None``): one the task never read, whose value is refused today by an
option rule anyway. A saved config that gave a dropped key another value than ``unless`` is refused
too (its value mattered, and nothing today would reproduce it) with a message naming the key.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from langnav.errors import LangnavError

_ANY = object()


@dataclass(frozen=True)
class Moved:
    """The saved key ``old`` (dotted) is ``new`` today (None: dropped, it was never read), its value
    passed through ``convert`` when given."""

    old: str
    new: str | None
    convert: Callable[[Any], Any] | None = None
    why: str = ""
    """Why a dropped key is gone (shown when a saved config gave it a value that mattered)."""
    unless: Any = _ANY
    """A dropped key: the values a saved config may hold for it (a tuple of allowed values; by
    default any: the key was never read)."""
    overwrite: bool = False
    """The old key's value replaces one already under ``new`` (whose key existed in the old shape
    too but was not read: the speaker's ``model.max_words`` over its old ``text.max_length``);
    otherwise a value already under ``new`` wins (the config was written after the move)."""


@dataclass(frozen=True)
class Added:
    """The key ``key`` (dotted) came after some runs were saved, with a default other than what
    those runs did: a saved config without it gets ``value``, the behaviour it was trained with."""

    key: str
    value: Any


def moved(old_section: str, new_section: str | None, names: Iterable[str], **kw: Any) -> tuple[Moved, ...]:
    """:class:`Moved` for each of ``names`` from ``old_section.name`` to ``new_section.name``
    (``new_section`` None: dropped; an empty section name: the top level)."""
    def join(section: str, name: str) -> str:
        return f"{section}.{name}" if section else name

    return tuple(Moved(join(old_section, n), join(new_section, n) if new_section is not None else None, **kw) for n in names)


def _section(tree: dict[str, Any], path: list[str]) -> dict[str, Any] | None:
    """The mapping at ``path`` (a list of keys) in ``tree``, or None when there is none."""
    node: Any = tree
    for part in path:
        node = node.get(part) if isinstance(node, dict) else None
    return node if isinstance(node, dict) else None


def _pop(tree: dict[str, Any], key: str) -> tuple[bool, Any]:
    *path, name = key.split(".")
    node = _section(tree, path)
    if node is None or name not in node:
        return False, None
    return True, node.pop(name)


def _has(tree: dict[str, Any], key: str) -> bool:
    *path, name = key.split(".")
    node = _section(tree, path)
    return node is not None and name in node


def _put(tree: dict[str, Any], key: str, value: Any) -> None:
    *path, name = key.split(".")
    node = tree
    for part in path:
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    node[name] = value


def _prune(tree: dict[str, Any], moves: Iterable[Moved]) -> None:
    """Remove the sections the moves emptied (an old ``synth: {}``), innermost first."""
    for move in moves:
        path = move.old.split(".")[:-1]
        while path:
            parent = _section(tree, path[:-1])
            if parent is None or parent.get(path[-1]) != {}:
                break
            del parent[path[-1]]
            path = path[:-1]


def upgrade_config(saved: Mapping[str, Any], moves: Iterable[Moved | Added], *, where: str = "saved config") -> dict[str, Any]:
    """A saved config (nested mappings) in today's shape: each moved key's value under its new key
    (a value already under the new key wins, the config was written after the move, unless the move
    says ``overwrite``), dropped keys removed, each added key it lacks given its old behaviour; the
    input is not changed. A dropped key whose value mattered is a
    :class:`~langnav.errors.LangnavError` naming ``where`` and the key."""
    tree = copy.deepcopy(dict(saved))
    given = tuple(moves)
    moves = tuple(m for m in given if isinstance(m, Moved))
    for move in moves:
        found, value = _pop(tree, move.old)
        if not found:
            continue
        if move.new is None:
            if move.unless is not _ANY and not any(value == v and type(value) is type(v) for v in move.unless):
                raise LangnavError(f"{where}: {move.old!r} is {value!r}, a setting this version no longer has ({move.why}); "
                                   f"the run cannot be reproduced with it: retrain it")
            continue
        if move.overwrite or not _has(tree, move.new):
            _put(tree, move.new, move.convert(value) if move.convert else value)
    _prune(tree, moves)
    for added in (m for m in given if isinstance(m, Added)):
        if not _has(tree, added.key):
            _put(tree, added.key, added.value)
    return tree


def upgrade_keys(recorded: Mapping[str, Any], moves: Iterable[Moved]) -> dict[str, Any]:
    """``recorded`` with each key that a move renames under its new name (the input files a
    checkpoint recorded by config key; ``"data.r2r_dir/R2R_train.json"`` keeps its key unless its
    part before ``/`` moved)."""
    renames = {m.old: m.new for m in moves if isinstance(m, Moved) and m.new is not None}
    out: dict[str, Any] = {}
    for key, value in recorded.items():
        head, sep, tail = str(key).partition("/")
        new = renames.get(head, head) + sep + tail
        out.setdefault(new, value)
    return out


def moved_hint(key: str, moves: Iterable[Moved]) -> str | None:
    """Words for a user's key that moved (``"it is now 'world.houses'"``), or None."""
    for move in (m for m in moves if isinstance(m, Moved)):
        if key == move.old or key.startswith(move.old + "."):
            if move.new is None:
                return f"this task never read it{' (' + move.why + ')' if move.why else ''}; drop it"
            return f"it is now {move.new + key[len(move.old):]!r}{' (given as ' + _convert_words(move) + ')' if move.convert else ''}"
    return None


def _convert_words(move: Moved) -> str:
    return (move.convert.__doc__ or "another value").strip().rstrip(".")
