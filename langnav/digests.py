"""The inputs a run depends on, by SHA-256: recorded when it trains, checked when it is evaluated or resumed.

A task names its input files (``Task.input_files``: config key → path); :func:`record` gives
``{key: {"path": str, "sha256": hex}}`` for checkpoints and ``meta.json`` (key ``input_files``), and :func:`check`
raises one :class:`~langnav.errors.LangnavError` naming the key and the file when a file is
missing or its content changed. A directory's digest covers the names and contents of the regular
files directly inside it (sorted by name). Digests are cached per process by (path, size, mtime),
so checking a large file twice reads it once.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from langnav.errors import LangnavError

CHUNK_BYTES = 1 << 20
"""Bytes read at a time while hashing."""
_CACHE: dict[tuple[str, int, int], str] = {}


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes (cached by path, size and modification time)."""
    path = Path(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _CACHE:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            while chunk := f.read(CHUNK_BYTES):
                h.update(chunk)
        _CACHE[key] = h.hexdigest()
    return _CACHE[key]


def path_sha256(path: str | Path) -> str:
    """:func:`file_sha256` of a file; for a directory, the SHA-256 of ``name\\0digest\\n`` of each
    regular file directly inside it, sorted by name."""
    path = Path(path)
    if not path.is_dir():
        return file_sha256(path)
    h = hashlib.sha256()
    for entry in sorted(os.scandir(path), key=lambda e: e.name):
        if entry.is_file():
            h.update(f"{entry.name}\0{file_sha256(entry.path)}\n".encode())
    return h.hexdigest()


def record(files: Mapping[str, str | Path], *, what: str = "input") -> dict[str, dict[str, str]]:
    """``{key: {"path": str, "sha256": hex}}`` of every file; a missing one is an error naming it."""
    out = {}
    for key, path in files.items():
        try:
            out[key] = {"path": str(path), "sha256": path_sha256(path)}
        except OSError as err:
            raise LangnavError(f"{path}: cannot read the {what} {key!r} ({err.strerror or err})") from None
    return out


def check(recorded: Any, files: Mapping[str, str | Path], *, where: str) -> None:
    """Every input a run recorded (``recorded``, from its checkpoint) that it still names
    (``files``) has the recorded SHA-256; else one error naming ``where`` (the checkpoint), the
    key and the file. A run recorded before digests existed (``recorded`` empty) passes."""
    if not isinstance(recorded, Mapping):
        return
    for key, path in files.items():
        entry = recorded.get(key)
        if not isinstance(entry, Mapping) or "sha256" not in entry:
            continue
        old = str(entry["sha256"])
        if not Path(path).exists():
            raise LangnavError(f"{where}: the run's input {key!r} ({path}) is missing; the run was trained on it (SHA-256 {old[:16]}…): restore it")
        try:
            new = path_sha256(path)
        except OSError as err:
            raise LangnavError(f"{path}: cannot read the run's input {key!r} ({err.strerror or err})") from None
        if new != old:
            moved = f" (recorded as {entry.get('path')})" if str(entry.get("path", path)) != str(path) else ""
            raise LangnavError(
                f"{where}: the run's input {key!r} ({path}{moved}) has changed since the run recorded it: its SHA-256 is {new[:16]}…, "
                f"the run recorded {old[:16]}…; restore the file the run was trained on, or train a new run"
            )
