"""Reading and writing the project's files: errors name the file and the fault, and nothing is
ever half-written.

Reading: :func:`read_json` parses a JSON file of an expected shape, with one-line errors.

Writing: every file langnav writes goes through :func:`atomic_open` (or the helpers on top of it):
the content is written to a temporary file in the same folder and renamed over the target only once
it is complete, so readers see the old file or the new one, never a mixture. Failures on the user's
path (a folder where a file was expected, a missing or unwritable folder) become one
:class:`~langnav.errors.LangnavError` naming the path. :func:`check_distinct` refuses, before any
work, an output path that is one of the command's inputs or another of its outputs.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from os import PathLike
from pathlib import Path
from typing import IO, Any

from langnav.errors import DataError, LangnavError


def read_json(path: str | PathLike[str], what: str, expect: type = list) -> Any:
    """Parse a JSON file that must hold a ``expect`` (list or dict); ``what`` names it in errors."""
    file = str(path)
    try:
        data = json.loads(Path(path).read_text())
    except OSError as err:
        raise DataError(f"cannot read {what} ({err.strerror})", file=file) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        where = f"line {err.lineno}, column {err.colno}: {err.msg}" if isinstance(err, json.JSONDecodeError) else str(err)
        raise DataError(f"not valid JSON ({where})", file=file) from None
    except RecursionError:
        raise DataError("not valid JSON (nested too deeply)", file=file) from None
    except ValueError as err:  # an integer past Python's digit limit, say
        raise DataError(f"not valid JSON ({err})", file=file) from None
    if not isinstance(data, expect):
        raise DataError(f"expected a JSON {'list' if expect is list else 'object'} ({what})", file=file)
    return data



def path_error(path: str | os.PathLike[str], err: OSError, doing: str = "cannot write") -> LangnavError:
    """One line for an ``OSError`` on a user path: ``<path>: cannot write (<reason>)``."""
    reason = err.strerror or str(err)
    if isinstance(err, IsADirectoryError) or Path(path).is_dir():
        reason = "is a folder, not a file"
    return LangnavError(f"{path}: {doing} ({reason})")


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary sibling of ``path`` for writing; rename it over ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched. ``mode`` is ``"w"`` or
    ``"wb"``; ``kwargs`` go to :func:`open` (``newline``, ``encoding``)."""
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open writes whole files: mode 'w' or 'wb'")
    path = Path(path)
    if path.is_dir():
        raise LangnavError(f"{path}: cannot write (is a folder, not a file)")
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise path_error(path, err) from None
    try:
        if "b" not in mode:
            kwargs.setdefault("encoding", "utf-8")
        with os.fdopen(fd, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise path_error(path, err) from None
        raise


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_open(path, "w") as f:
        f.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def finite_json(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (JSON has no NaN or infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = None) -> Path:
    """Write ``obj`` as strict JSON (non-finite numbers as ``null``) atomically; returns the path."""
    text = json.dumps(finite_json(obj), indent=indent, allow_nan=False)
    return write_text(path, text + "\n")


def check_writable(path: str | os.PathLike[str], *, folder: bool = False) -> Path:
    """Fail before any work is done when ``path`` (a file, or with ``folder`` a folder) cannot be
    written: it is a folder (a file), or its nearest existing parent is a file or not writable.
    Missing parent folders are fine (the writer creates them); nothing is created here."""
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise LangnavError(f"{path}: cannot write (a file, not a folder)")
    if not folder and path.is_dir():
        raise LangnavError(f"{path}: cannot write (is a folder, not a file)")
    ancestor = path if folder else path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise LangnavError(f"{path}: cannot write ({ancestor} is a file, not a folder)")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise LangnavError(f"{path}: cannot write (permission denied in {ancestor})")
    return path


def make_parents(path: str | os.PathLike[str]) -> Path:
    """Create the missing parent folders of the file ``path`` (after :func:`check_writable`);
    returns the path."""
    path = check_writable(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise path_error(path, err) from None
    return path


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """``a`` and ``b`` name one file: the same path once ``..``, relative parts and symlinks are
    resolved, or (both existing) the same file under two names (a hard link)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def check_distinct(inputs: Mapping[str, Any], outputs: Mapping[str, Any]) -> None:
    """Fail before any work when an output of a command is one of its inputs, or two of its
    outputs are one file (also through a symlink, a hard link, ``..`` or a relative path): one
    error naming both flags and the path.

    Keys name the flags (``"--metrics"``, ``"--out (its .png picture)"``); a value is a path,
    several paths (a folder's files, a derived file beside the named one) or None (not given)."""

    def pairs(flags: Mapping[str, Any]) -> list[tuple[str, Path]]:
        out = []
        for flag, value in flags.items():
            if value is None:
                continue
            for p in [value] if isinstance(value, (str, os.PathLike)) else value:
                if p is not None and str(p):
                    out.append((flag, Path(p)))
        return out

    def also(a: Path, b: Path) -> str:
        return " (the same file)" if str(a) == str(b) else f" (the same file as {b})"

    ins, outs = pairs(inputs), pairs(outputs)
    for i, (flag, path) in enumerate(outs):
        for in_flag, in_path in ins:
            if same_file(path, in_path):
                raise LangnavError(f"{path}: {flag} would overwrite the input {in_flag}{also(path, in_path)}; give {flag} another path")
        for other_flag, other in outs[:i]:
            if same_file(path, other):
                raise LangnavError(f"{path}: {other_flag} and {flag} name one file{'' if str(path) == str(other) else f' (also as {other})'}; one would overwrite the other: give them different paths")
