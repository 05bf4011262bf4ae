"""Folders that langnav writes (run folders, report folders) carry a marker naming the files it
wrote there, so that replacing or clearing the folder removes exactly those files and nothing else.

The marker is ``.langnav-<kind>.json`` in the folder (``kind`` is ``run``, ``report`` or ``data``)::

    {"format": "langnav-run", "version": 1, "task": "r2r", "id": "<uuid4 hex>",
     "created": "2026-12-24T00:10:00Z",
     "files": ["checkpoints/best.pt", "config.yaml", ...],
     "folders": ["checkpoints", "metrics", "tb"],
     "patterns": ["tb/events.out.tfevents.*"]}

``files`` are the paths, relative to the folder, that langnav wrote (or will write) there;
``folders`` the folders it created, removed only once empty; ``patterns`` globs for files whose
names a library chooses (TensorBoard's event files). :meth:`Manifest.clear` removes the listed files
(a symlink is removed, never its target), the temporary siblings of atomic writes next to them
(``.NAME.*.tmp``, :mod:`langnav.io`), the pattern matches, the listed folders that are then empty
and the marker; every other file stays, and a one-line note on stderr counts what stayed. A folder
without a marker is never cleared; an entry that leaves the folder (``..``, an absolute path, a
symlinked parent) is never followed.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from langnav.errors import LangnavError

FORMAT_VERSION = 1
"""Version of the marker's layout (a newer one is refused, not guessed at)."""
KINDS = ("run", "report", "data")
PATTERNS = frozenset({"tb/events.out.tfevents.*"})
"""The only ``patterns`` a marker may hold: the names of files a library chooses that langnav writes
(TensorBoard's, :mod:`langnav.training.run_folder`). Any other (``*``, say) would make
:meth:`Manifest.clear` remove files langnav did not write, so a marker holding one is refused."""


def marker_name(kind: str) -> str:
    """The marker's file name for a folder of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"unknown folder kind {kind!r}")
    return f".langnav-{kind}.json"


def _entry(marker: Path, value: object) -> str:
    """A marker entry checked to be a relative path inside the folder."""
    if not isinstance(value, str) or not value:
        raise LangnavError(f"{marker}: entry {value!r} is not a path (the marker is damaged; remove the folder yourself)")
    p = PurePosixPath(value)
    if p.is_absolute() or ".." in p.parts or "\\" in value:
        raise LangnavError(f"{marker}: entry {value!r} leaves the folder (the marker is damaged; remove the folder yourself)")
    return str(p)


def _inside(root: Path, path: Path) -> bool:
    """``path``'s parent, symlinks resolved, is ``root`` or below it."""
    try:
        return path.parent.resolve().is_relative_to(root)
    except OSError:
        return False


@dataclass
class Manifest:
    """What langnav wrote into one folder (module docstring)."""

    folder: Path
    kind: str
    task: str
    id: str = field(default_factory=lambda: uuid.uuid4().hex)
    created: str = field(default_factory=lambda: datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"))
    files: set[str] = field(default_factory=set)
    folders: set[str] = field(default_factory=set)
    patterns: set[str] = field(default_factory=set)

    @property
    def marker(self) -> Path:
        """The marker file."""
        return self.folder / marker_name(self.kind)

    @classmethod
    def read(cls, folder: str | os.PathLike[str], kind: str) -> Manifest | None:
        """The manifest of ``folder`` (None when it has no marker); a damaged marker is an error."""
        folder = Path(folder)
        marker = folder / marker_name(kind)
        if not marker.is_file():
            return None
        try:
            data = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
            raise LangnavError(f"{marker}: not a readable langnav marker ({type(err).__name__}); remove the folder yourself") from None
        if not isinstance(data, dict) or data.get("format") != f"langnav-{kind}":
            raise LangnavError(f"{marker}: not a langnav {kind} marker (format {data.get('format') if isinstance(data, dict) else None!r})")
        if data.get("version") != FORMAT_VERSION:
            raise LangnavError(f"{marker}: marker version {data.get('version')!r}, this langnav reads version {FORMAT_VERSION}")
        lists = {}
        for key in ("files", "folders", "patterns"):
            value = data.get(key, [])
            if not isinstance(value, list):
                raise LangnavError(f"{marker}: {key!r} is not a list (the marker is damaged; remove the folder yourself)")
            lists[key] = {_entry(marker, v) for v in value}
        unknown = sorted(lists["patterns"] - PATTERNS)
        if unknown:
            raise LangnavError(f"{marker}: pattern {unknown[0]!r} is not one langnav writes (the marker is damaged; remove the folder yourself)")
        task, id_, created = data.get("task"), data.get("id"), data.get("created")
        if not all(isinstance(v, str) for v in (task, id_, created)):
            raise LangnavError(f"{marker}: 'task', 'id' and 'created' must be strings (the marker is damaged)")
        return cls(folder, kind, task, id_, created, **lists)

    def add(self, *paths: str) -> None:
        """Record files langnav writes (paths relative to the folder)."""
        self.files.update(_entry(self.marker, PurePosixPath(p).as_posix()) for p in paths)

    def add_folder(self, *paths: str) -> None:
        """Record folders langnav creates (relative to the folder)."""
        self.folders.update(_entry(self.marker, p) for p in paths)

    def save(self) -> Path:
        """Write the marker (atomically)."""
        from langnav.io import write_json

        data = {
            "format": f"langnav-{self.kind}", "version": FORMAT_VERSION, "task": self.task, "id": self.id, "created": self.created,
            "files": sorted(self.files), "folders": sorted(self.folders), "patterns": sorted(self.patterns),
        }  # fmt: skip
        return write_json(self.marker, data, indent=1)

    def snapshot(self) -> dict[str, tuple[int, int, int]]:
        """Every file and folder under the folder (symlinks not followed, the marker left out) with
        its inode, modification time and size: what :meth:`record_changes` compares against."""
        out: dict[str, tuple[int, int, int]] = {}
        if not self.folder.is_dir():
            return out
        for dirpath, dirnames, filenames in os.walk(self.folder):
            for name in dirnames + filenames:
                p = Path(dirpath) / name
                rel = p.relative_to(self.folder).as_posix()
                if rel == marker_name(self.kind):
                    continue
                st = p.lstat()
                out[rel + ("/" if name in dirnames else "")] = (st.st_ino, st.st_mtime_ns, st.st_size)
        return out

    def record_changes(self, before: dict[str, tuple[int, int, int]]) -> None:
        """Record every file (and folder) that appeared or was rewritten since ``before``."""
        for rel, stat in self.snapshot().items():
            if rel.endswith("/"):
                if rel not in before:
                    self.folders.add(rel[:-1])
            elif before.get(rel) != stat:
                self.files.add(rel)

    def clear(self, *, note: str = "", quiet: bool = False) -> int:
        """Remove what langnav wrote (module docstring); returns the number of files kept. ``note``
        (e.g. ``"--force"``) starts the stderr line about kept files (none with ``quiet``)."""
        root = self.folder.resolve()
        for rel in sorted(self.files):
            p = self.folder / rel
            if not _inside(root, p):
                continue
            for tmp in p.parent.glob(f".{p.name}.*.tmp") if p.parent.is_dir() else ():
                tmp.unlink(missing_ok=True)
            if p.is_symlink() or p.is_file():
                p.unlink(missing_ok=True)
        for pattern in sorted(self.patterns):
            for p in self.folder.glob(pattern):
                if _inside(root, p) and (p.is_symlink() or p.is_file()):
                    p.unlink(missing_ok=True)
        for rel in sorted(self.folders, key=lambda r: -len(PurePosixPath(r).parts)):
            p = self.folder / rel
            if _inside(root, p) and p.is_dir() and not p.is_symlink():
                try:
                    p.rmdir()
                except OSError:
                    pass  # not empty: it holds files that are not langnav's
        for tmp in self.folder.glob(f".{self.marker.name}.*.tmp"):
            tmp.unlink(missing_ok=True)
        self.marker.unlink(missing_ok=True)
        kept = sum(len(files) for _, _, files in os.walk(self.folder)) if self.folder.is_dir() else 0
        if kept and not quiet:
            print(f"langnav: {note + ': ' if note else ''}kept {kept} file{'' if kept == 1 else 's'} in {self.folder} that langnav did not write", file=sys.stderr)
        return kept

    def owns(self, path: str | os.PathLike[str]) -> bool:
        """``path`` is a file :meth:`clear` would remove."""
        target = os.path.realpath(path)
        for rel in self.files:
            if os.path.realpath(self.folder / rel) == target:
                return True
        return any(os.path.realpath(p) == target for pattern in self.patterns for p in self.folder.glob(pattern))


def is_empty(folder: Path) -> bool:
    """``folder`` is missing or holds nothing."""
    return not folder.exists() or (folder.is_dir() and not any(folder.iterdir()))


def claim_folder(folder: str | os.PathLike[str], kind: str, flag: str) -> None:
    """Check, before any work, that ``folder`` may receive new output of ``kind`` (a report, a
    dataset): it is missing, empty, or holds earlier langnav output of that kind (cleared by
    :func:`start_folder`); a folder with files but no marker is refused (nothing in it is touched)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise LangnavError(f"{folder}: {flag} needs a folder, and this is a file")
    if is_empty(folder) or Manifest.read(folder, kind) is not None:
        return
    raise LangnavError(
        f"{folder}: {flag} writes only into a new or empty folder or one holding earlier langnav output of this kind "
        f"(no {marker_name(kind)} here, so its files are not known to be langnav's); choose another folder or empty this one"
    )


def start_folder(folder: str | os.PathLike[str], kind: str, task: str, flag: str) -> Manifest:
    """Clear earlier langnav output of ``kind`` from ``folder`` (after :func:`claim_folder`) and
    return the new output's manifest, saved (the folder is created)."""
    folder = Path(folder)
    claim_folder(folder, kind, flag)
    old = Manifest.read(folder, kind)
    if old is not None:
        old.clear(note=flag)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        from langnav.io import path_error

        raise path_error(folder, err, "cannot create the folder") from None
    manifest = Manifest(folder, kind, task)
    manifest.save()
    return manifest


def report_paths(folder: str | os.PathLike[str], names: Iterable[str] = ()) -> list[Path]:
    """What a report into ``folder`` writes or clears: the folder, the files its marker lists and
    ``names`` (the report's own file names), for :func:`langnav.io.check_distinct`."""
    folder = Path(folder)
    old = Manifest.read(folder, "report") if folder.is_dir() else None
    return [folder, *(folder / n for n in (sorted(old.files) if old else ())), *(folder / n for n in names)]
