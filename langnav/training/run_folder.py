"""The trainer's claim on a run folder: its marker (:mod:`langnav.outdir`), what ``--force``
removes and what ``--resume`` accepts.

How the marker's list stays complete: the folder is claimed empty (or emptied of the old run's
files), a snapshot is taken, and once set-up is done (the task's ``setup(run_dir)`` with its split
files and vocabulary, then ``config.yaml``, ``command.txt``, ``meta.json``) every file that
appeared or was rewritten since is recorded, together with the names the trainer writes later:
:func:`trainer_files` (``log.csv``, ``eval.csv``, ``curves.png``, ``report.html``, ``checkpoints/{last,best}.pt``,
``checkpoints/stage_<i>_<name>.pt`` of every stage, ``metrics/<split>.json``,
``metrics/<split>_results.json`` and ``metrics/<split>.episodes.json`` of every evaluated split) and TensorBoard's event files under
``tb/``. A resumed run records its set-up again (a lengthened curriculum adds its stages' names).

A folder without the marker is never removed. ``--resume`` of a run written before the marker
existed (``checkpoints/last.pt`` of the task) continues it with a warning and writes the marker.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from langnav.errors import LangnavError
from langnav.io import path_error
from langnav.outdir import Manifest, is_empty, marker_name

MARKER = marker_name("run")
TRAINER_FILES = ("config.yaml", "command.txt", "meta.json", "log.csv", "eval.csv", "curves.png", "report.html", "checkpoints/last.pt", "checkpoints/best.pt")
"""Files of every run, by name (relative to the run folder)."""
TRAINER_FOLDERS = ("checkpoints", "metrics", "tb")
TENSORBOARD_FILES = "tb/events.out.tfevents.*"


def trainer_files(stages: Sequence[Any], splits: Iterable[str]) -> list[str]:
    """The files the trainer writes into a run of these stages and evaluated splits."""
    return [
        *TRAINER_FILES,
        *(f"checkpoints/stage_{i}_{stage.name}.pt" for i, stage in enumerate(stages)),
        *(name for split in splits for name in (f"metrics/{split}.json", f"metrics/{split}_results.json", f"metrics/{split}.episodes.json")),
    ]


def looks_like_run(folder: Path) -> bool:
    """A run written before the marker existed: ``meta.json`` naming a task and ``config.yaml``."""
    try:
        meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(meta, dict) and isinstance(meta.get("task"), str) and (folder / "config.yaml").is_file()


class RunFolder:
    """A run folder claimed by one ``Trainer.fit`` (module docstring): :meth:`claim` before
    anything is written, :meth:`begin` once the folder exists, :meth:`commit` after set-up,
    :meth:`abandon` when set-up fails."""

    def __init__(self, folder: Path, task: str, *, resume: bool) -> None:
        self.folder, self.task, self.resume = Path(folder), task, resume
        self.manifest: Manifest | None = None
        self.replaced = False  # --force removed an old run here (the user's files stayed)
        self._before: dict[str, tuple[int, int, int]] = {}

    @classmethod
    def claim(cls, folder: Path, task: str, *, resume: bool, force: bool, command: Sequence[str] = (), config: Any = None) -> RunFolder:
        """Check ``folder`` for a new run (``force``: remove the old run's files, never one the
        ``command`` line or a string of the ``config`` names) or for ``resume`` (its checkpoint
        already checked by the trainer); errors change nothing."""
        self = cls(folder, task, resume=resume)
        d = self.folder
        manifest = Manifest.read(d, "run") if d.is_dir() else None
        if resume:
            if manifest is None:
                print(f"langnav: warning: --resume: {d} has no {MARKER} (a run written before langnav recorded its files); continuing it and writing one", file=sys.stderr)
            elif manifest.task != task:
                raise LangnavError(f"{manifest.marker}: the folder holds a {manifest.task!r} run, not a {task!r} one")
            self.manifest = manifest
            return self
        if is_empty(d):
            return self
        is_run = manifest is not None or looks_like_run(d)
        if not force:
            hint = "continue it with --resume, or replace it with --force" if is_run else "choose a new or empty folder"
            raise LangnavError(f"{d}: folder is not empty ({'it holds a run' if is_run else 'not a langnav run'}); {hint}")
        if manifest is None:
            why = (
                "it looks like a run written before langnav recorded its files: continue it once with --resume (that writes the marker), or remove it yourself"
                if is_run else "remove its files yourself or choose a new folder"
            )  # fmt: skip
            raise LangnavError(f"{d}: --force replaces only a folder langnav made (no {MARKER}); {why}")
        for path in _command_files(command) + _config_files(config):
            if manifest.owns(path):
                raise LangnavError(f"{path}: --force would remove this input of the command (a file of the run in {d}); copy it out of the run folder first")
        print(f"langnav: --force: replacing the run in {d}", file=sys.stderr)
        try:
            manifest.clear(note="--force")
        except OSError as err:
            raise path_error(d, err, "cannot remove the old run") from None
        self.replaced = True
        return self

    def begin(self) -> None:
        """The folder exists: snapshot it and (a new run) write the marker before anything else."""
        self._before = Manifest(self.folder, "run", self.task).snapshot()
        if not self.resume:
            self.manifest = Manifest(self.folder, "run", self.task)
            self.manifest.save()

    def commit(self, stages: Sequence[Any], splits: Iterable[str]) -> None:
        """After set-up: record what it wrote and the names the trainer writes later."""
        if self.manifest is None:  # a legacy run's first resume
            self.manifest = Manifest(self.folder, "run", self.task)
        self.manifest.record_changes(self._before)
        self.manifest.add(*trainer_files(stages, splits))
        self.manifest.add_folder(*TRAINER_FOLDERS)
        self.manifest.patterns.add(TENSORBOARD_FILES)
        self.manifest.save()

    def abandon(self, created: bool) -> None:
        """Set-up failed: a new run's files go again (and the folder, when this call made it);
        a resumed run is left as it was. A folder that ``--force`` emptied of its run keeps an empty
        marker, so that the same command may be run again once the error is fixed."""
        if self.resume or self.manifest is None:
            return
        self.manifest.record_changes(self._before)
        try:
            self.manifest.clear(quiet=True)
            if created:
                self.folder.rmdir()
            elif self.replaced and not is_empty(self.folder):
                Manifest(self.folder, "run", self.task).save()
        except OSError:
            pass  # what is left is listed in nothing and removed by nothing; the error that got us here matters more


def _command_files(command: Sequence[str]) -> list[str]:
    """Existing files named on the command line (``--flag PATH``, ``--flag=PATH``, ``key=PATH``)."""
    out = []
    for token in command[1:]:
        for candidate in (token, token.partition("=")[2]):
            if candidate and os.path.isfile(candidate):
                out.append(candidate)
    return out


def _config_files(config: Any) -> list[str]:
    """Existing files named by the strings of a config (as a dict)."""
    if isinstance(config, dict):
        return [p for v in config.values() for p in _config_files(v)]
    if isinstance(config, (list, tuple)):
        return [p for v in config for p in _config_files(v)]
    return [config] if isinstance(config, str) and config and os.path.isfile(config) else []
