"""Check that a refactor reproduces the documented figures bit for bit against a base commit.

Trains the five deterministic figures of the docs — the procedural R2R follower (``langnav train
r2r``), PointNav PPO, RoomNav (the full Semantically Grounded Navigator, with its test-split
evaluation without and with SIL), object search (with its val_seen / test evaluation) and the
referring-expression listener, all seed 0 — once with the code of ``--base`` (a ``git worktree``
in a temporary folder, removed at the end, also on an error or Ctrl-C) and once with this
checkout's working tree as it is (uncommitted changes included), and compares the two run folders
of each job file by file:

* every checkpoint (``RUN/checkpoints/*.pt``): the model weights, the optimiser state and the rest
  of the payload (training state, generator states, extras, config), tensors bit for bit;
* ``log.csv`` and ``eval.csv``: every column but the timing ones (:func:`is_timing`, e.g.
  ``train_steps_per_s``), every row, as written;
* ``metrics/*.json`` (metrics and results files), ``config.yaml``, ``vocab.txt`` and any other
  file the run writes: exact equality of every number; ``meta.json`` only in its ``config``
  (its other fields are the git SHA, the torch build and the host).

Not compared: ``command.txt`` and ``.langnav-run.json`` (they hold the run folder's path, id and
creation time), plots (``*.png``, drawn from the CSVs) and TensorBoard files.

Each side runs as ``python -c BOOTSTRAP`` with ``PYTHONPATH`` and the working folder set to its tree,
one torch thread (``--set train.threads=1``, ``OMP_NUM_THREADS=1``, ``MKL_NUM_THREADS=1``) and a
graph cache of its own; the bootstrap points ``langnav.resources._editable_root`` at its tree (so
presets and vocabularies come from that tree, not from the editable install) and reports where
``langnav`` and the presets were imported from, which is checked. The base and the new run of a
job go side by side (two processes at most: the machine has two cores), one job after another.

``--quick`` runs the same commands with small budgets (fewer iterations or env steps, evaluation
and checkpoints every quarter of the run), so the five jobs take about 5-8 minutes on two cores
and still train, evaluate, checkpoint and write the final metrics; without it a job is the
documented command and takes minutes (R2R about 6-11).

``--jobs`` picks jobs by name: besides the five documented figures, ``speaker``, ``prior``,
``r2r_il_rl`` (the follower's IL + RL stage) and ``thda`` (object search with inserted objects)
cover code paths those five do not train; ``all`` runs every job.

``--upgrade-configs``: the change moved config keys (issue 32's ``world:`` and ``text:`` groups), so
the base's saved configs (``config.yaml``, ``meta.json``'s config, every checkpoint's ``config`` and
the keys of its recorded input files) are compared after the new tree's upgrade of them — what the
new code does when it loads an old run — and must then equal the new run's exactly.

``--new REV`` runs a commit instead of the working tree as the new side (in a second worktree),
so a check is not disturbed by edits made while it runs; ``--new-setting KEY`` declares a config
setting the change adds (e.g. ``train.device``): present only in the new configs, it is not a
difference, while any other config difference still is.

    python scripts/same_figures.py --base HEAD --quick
    python scripts/same_figures.py --base cc38d37 --jobs r2r,pointnav --keep runs/same_figures
    python scripts/same_figures.py --base cc38d37 --new HEAD --new-setting train.device

Prints one row per job (files compared, ``same`` or ``differs: <file> <key>``, the wall time of
the base and of the new run) and the other differing files below it; exits 0 when every job is
the same, 1 when one differs or fails to run (its log's last lines are shown), 2 for bad
arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
"""The checkout this script lives in: the "new" tree."""

RUN = "{run}"
"""Stands for the job's run folder in an evaluation command."""

STOP_GRACE_S = 20.0
"""How long a run stopped by Ctrl-C may take to finish its iteration before it is killed."""

LOG_TAIL_LINES = 15
"""Lines of a failed run's log shown."""

BOOTSTRAP = """\
import atexit, sys
from pathlib import Path
root = Path(sys.argv[1]).resolve()
import langnav
print(f"same_figures: langnav {Path(langnav.__file__).resolve()}", file=sys.stderr, flush=True)
try:
    import langnav.resources as resources
except ImportError:
    resources = None
if hasattr(resources, "_editable_root"):
    resources._editable_root = lambda: root
else:
    print("same_figures: note: no langnav.resources._editable_root to point at the tree", file=sys.stderr, flush=True)

def _report():
    data_dir = getattr(resources, "data_dir", None)
    if data_dir is not None:
        try:
            print(f"same_figures: configs {Path(str(data_dir('configs'))).resolve()}", file=sys.stderr, flush=True)
        except Exception as err:
            print(f"same_figures: configs not found ({err})", file=sys.stderr, flush=True)
    for name, module in sorted(sys.modules.items()):
        path = getattr(module, "__file__", None)
        if name.split(".")[0] == "langnav" and path and not Path(path).resolve().is_relative_to(root):
            print(f"same_figures: stray {name} {Path(path).resolve()}", file=sys.stderr, flush=True)

atexit.register(_report)
from langnav.cli.main import main
sys.exit(main(sys.argv[2:]))
"""
"""Run by each side as ``python -c BOOTSTRAP ROOT langnav-args...``: langnav from ROOT, its shipped
data from ROOT too, and on exit where the presets came from and any langnav module from elsewhere."""


# ----- the jobs ------------------------------------------------------------------------------------
def _sets(*items: str) -> tuple[str, ...]:
    """``--set`` flags, one per ``key=value``."""
    return tuple(arg for item in items for arg in ("--set", item))


def _every(iterations: int) -> tuple[str, ...]:
    """Evaluate and write ``last.pt`` every ``iterations`` (the quick runs: four times per run)."""
    return _sets(f"train.eval_every={iterations}", f"train.checkpoint_every={iterations}")


def _stages(*stages: str) -> str:
    return f"train.stages=[{', '.join(stages)}]"


COMMON = _sets("train.seed=0", "train.threads=1")
"""Seed 0 (every task's default, as the reproduction scripts give it) and one torch thread."""

ROOMNAV_HEADS = "{next_room: 0.5, room_sequence: 0.5, recognizer: 1.0, current_room: 0.5, passed_room: 0.5}"
"""The head weights of ``configs/roomnav/full.yaml``'s stages."""


def _r2r_stages(iterations: int) -> str:
    """The default follower curriculum (teacher forcing, then mixed feedback) with ``iterations`` per stage."""
    return _stages(f"{{name: teacher, iterations: {iterations}, feedback: teacher}}", f"{{name: mix, iterations: {iterations}, feedback: mix, teacher_prob: 0.5}}")


def _pointnav_stage(env_steps: int) -> str:
    """``scripts/reproduce_pointnav.py``'s one-process PPO stage."""
    return _stages(f"{{name: ppo, loop: on_policy, iterations: 0, env_steps: {env_steps}, ppo: {{num_envs: 32, rollout_steps: 32, preempt: false, sync_fraction: 0.5}}}}")


def _roomnav_stages(iterations: int) -> str:
    """``configs/roomnav/full.yaml``'s stages with ``iterations`` per stage."""
    return _stages(
        f"{{name: teacher, iterations: {iterations}, feedback: teacher, loss_weights: {ROOMNAV_HEADS}}}",
        f"{{name: mix, iterations: {iterations}, feedback: mix, teacher_prob: 0.5, loss_weights: {ROOMNAV_HEADS}}}",
    )


def _objectnav_stage(env_steps: int) -> str:
    """The default object-search PPO stage (``langnav/tasks/objectnav/search/config.py``) of ``env_steps``."""
    return _stages(f"{{name: ppo, loop: on_policy, iterations: 0, env_steps: {env_steps}, ppo: {{num_envs: 32, rollout_steps: 64, epochs: 4, minibatches: 2}}}}")


@dataclass(frozen=True)
class Job:
    """One documented figure: its ``langnav train`` arguments (full and quick) and the
    ``langnav eval`` commands the docs run on its best checkpoint (``{run}`` is the run folder)."""

    name: str
    full: tuple[str, ...]
    quick: tuple[str, ...]
    evals: tuple[tuple[str, ...], ...] = ()

    def commands(self, run: Path, quick: bool) -> list[list[str]]:
        """The ``langnav`` argument lists of this job, training first."""
        train = ["train", *(self.quick if quick else self.full), "--out", str(run)]
        return [train, *([arg.replace(RUN, str(run)) for arg in ev] for ev in self.evals)]


JOBS: dict[str, Job] = {
    job.name: job
    for job in (
        # README / docs/results/r2r-procedural.md "R2R follower on the procedural houses": `langnav train r2r --out runs/r2r`
        # (2 x 1,200 iterations); quick: 2 x 150, evaluated and checkpointed every 75.
        Job(
            "r2r",
            full=("r2r", *_sets("train.threads=1")),
            quick=("r2r", *_sets("train.threads=1", _r2r_stages(150), "train.log_every=25"), *_every(75)),
        ),
        # scripts/reproduce_pointnav.py, mode single, seed 0 (400,000 env steps); quick: 96 iterations of 1,024 steps.
        Job(
            "pointnav",
            full=("pointnav", *COMMON, *_sets(_pointnav_stage(400_000))),
            quick=("pointnav", *COMMON, *_sets(_pointnav_stage(96 * 1024)), *_every(24)),
        ),
        # scripts/reproduce_roomnav.py, preset full, seed 0 (2 x 600 iterations), and its Table 1 evaluations
        # of the best checkpoint on the test houses without and with SIL (t = 20); quick: 2 x 200.
        Job(
            "roomnav",
            full=("roomnav", "--preset", "full", *COMMON),
            quick=("roomnav", "--preset", "full", *COMMON, *_sets(_roomnav_stages(200)), *_every(100)),
            evals=tuple(
                ("eval", "roomnav", "--checkpoint", f"{RUN}/checkpoints/best.pt", "--split", "test", "--sil-steps", str(t), "--metrics", f"{RUN}/metrics/test_sil{t}.json")
                for t in (0, 20)
            ),
        ),
        # scripts/reproduce_objectnav.py, row "GoalSeg, noisy detector" (the defaults), seed 0 (600,000 env steps),
        # and its val_seen / test evaluation of the best checkpoint; quick: 48 iterations of 2,048 steps.
        Job(
            "objectnav",
            full=("objectnav", *COMMON),
            quick=("objectnav", *COMMON, *_sets(_objectnav_stage(48 * 2048)), *_every(12)),
            evals=(("eval", "objectnav", "--checkpoint", f"{RUN}/checkpoints/best.pt", "--split", "val_seen", "--split", "test", "--metrics", f"{RUN}/metrics/table_best.json"),),
        ),
        # scripts/reproduce_listener.py, loss ce, seed 0 (3,000 iterations; training writes metrics/test.json);
        # quick: 600 iterations.
        Job(
            "refexp",
            full=("refexp", "--loss", "ce", *COMMON),
            quick=("refexp", "--loss", "ce", *COMMON, *_sets(_stages("{name: listener, iterations: 600}"), "train.log_every=50"), *_every(150)),
        ),
    )
}
"""The five deterministic documented figures (the default ``--jobs``)."""

EXTRA_JOBS: dict[str, Job] = {
    job.name: job
    for job in (
        # The speaker on the procedural houses (3,000 iterations); quick: 300.
        Job(
            "speaker",
            full=("speaker", *COMMON),
            quick=("speaker", *COMMON, *_sets(_stages("{name: speaker, iterations: 300, feedback: teacher}"), "train.log_every=50"), *_every(100)),
        ),
        # The object->room prior (4,000 iterations); quick: 400.
        Job(
            "prior",
            full=("prior", *COMMON),
            quick=("prior", *COMMON, *_sets(_stages("{name: prior, iterations: 400}"), "train.log_every=50"), *_every(100)),
        ),
        # The follower's IL + RL stage (R2R-EnvDrop's recipe, the v2 preset's rewards) on the procedural houses.
        Job(
            "r2r_il_rl",
            full=("r2r", *COMMON, *_sets(_stages("{name: teacher, iterations: 600, feedback: teacher}", "{name: il_rl, iterations: 600, feedback: il_rl, loss_weights: {imitation: 0.2}}"))),
            quick=("r2r", *COMMON, *_sets(_stages("{name: teacher, iterations: 60, feedback: teacher}", "{name: il_rl, iterations: 60, feedback: il_rl, loss_weights: {imitation: 0.2}}"), "train.log_every=10"), *_every(30)),
        ),
        # Object search pre-trained on inserted objects, then fine-tuned (--thda; 600,000 env steps); quick: 48 x 2,048.
        Job(
            "thda",
            full=("objectnav", "--thda", *COMMON),
            quick=("objectnav", "--thda", *COMMON, *_sets(_objectnav_stage(48 * 2048)), *_every(12)),
        ),
    )
}
"""Code paths the documented figures do not train (``--jobs speaker,prior,r2r_il_rl,thda`` or ``all``)."""
ALL_JOBS = {**JOBS, **EXTRA_JOBS}


# ----- comparing two run folders ----------------------------------------------------------------------
TIMING = re.compile(r"(_per_s|(^|[_/])(time|seconds|elapsed|wall|duration)(_s|_min)?|_sec|_ms)$")
"""Names of values measured in wall-clock time (log columns such as ``train_steps_per_s``)."""

SKIP_FILES = frozenset({"command.txt", ".langnav-run.json"})
"""Files holding the run folder's path, its id or its creation time."""
SKIP_SUFFIXES = frozenset({".png"})
"""Plots, drawn from the CSVs that are compared."""
SKIP_FOLDERS = frozenset({"tb"})
"""TensorBoard event files (wall-clock stamps)."""
FILE_ORDER = ("config.yaml", "vocab.txt", "log.csv", "eval.csv", "checkpoints/", "metrics/")
"""Which difference is reported first: where a divergence shows earliest, then what follows from it."""
CHECKPOINT_ORDER = ("model", "optim")
NEW_SETTINGS: set[str] = set()
"""Config settings the change adds (``--new-setting``): present only in the new run's config, they
are not a difference (everything else of the config still is)."""
"""Payload sections compared first (then the rest in file order)."""


def is_timing(name: str) -> bool:
    """Whether a column or key holds a wall-clock measurement (ignored when comparing)."""
    return bool(TIMING.search(name))


def compare_values(base: Any, new: Any, where: str = "") -> str | None:
    """The path of the first value that differs between two nested structures (None if none):
    exact numbers of the same type, tensors and arrays bit for bit, timing keys ignored."""
    import numpy as np
    import torch

    if type(base) is not type(new):
        return f"{where or '(top)'} ({type(base).__name__} != {type(new).__name__})"
    if isinstance(base, Mapping):
        keys = [k for k in base if not is_timing(str(k))]
        extra = [k for k in new if k not in base and not is_timing(str(k))]
        for key in keys + extra:
            path = f"{where}.{key}" if where else str(key)
            if key not in base and any(path == s or path.endswith(f".{s}") for s in NEW_SETTINGS):
                continue  # a setting the change adds, declared with --new-setting
            if key not in new or key not in base:
                return f"{path} (only in {'base' if key in base else 'new'})"
            found = compare_values(base[key], new[key], path)
            if found:
                return found
        return None
    if isinstance(base, (list, tuple)):
        if len(base) != len(new):
            return f"{where} (length {len(base)} != {len(new)})"
        for i, (a, b) in enumerate(zip(base, new)):
            found = compare_values(a, b, f"{where}[{i}]")
            if found:
                return found
        return None
    if isinstance(base, torch.Tensor):
        return None if _same_tensor(base, new) else where
    if isinstance(base, np.ndarray):
        same = base.dtype == new.dtype and base.shape == new.shape and base.tobytes() == new.tobytes()
        return None if same else where
    if isinstance(base, float):
        return None if base.hex() == new.hex() else where  # the same bits (NaN equal to NaN, -0.0 not to 0.0)
    return None if base == new else where


def _same_tensor(a: Any, b: Any) -> bool:
    """Same dtype, shape and bits (NaNs and signed zeros included)."""
    import torch

    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.is_floating_point() or a.is_complex():
        return torch.equal(a.detach().contiguous().reshape(-1).view(torch.uint8), b.detach().contiguous().reshape(-1).view(torch.uint8))
    return torch.equal(a, b)


class ConfigUpgrade:
    """The new tree's upgrade of a saved config of one task (``--upgrade-configs``): what its
    ``load_run`` and ``--resume`` do to a config saved in an older shape — the keys moved
    (:mod:`langnav.config_moves`) and the result applied over the new defaults, so keys the new
    shape adds (``world.source`` of a task that had none) hold their defaults — and the input-file
    keys of checkpoints renamed; run in a process of the new tree."""

    SCRIPT = (
        "import json, sys\n"
        "from langnav.config_moves import upgrade_keys\n"
        "from langnav.tasks.base import get_task\n"
        "task = get_task(sys.argv[1]); req = json.load(sys.stdin)\n"
        "moves = getattr(task.config_class, 'moved_keys', ())\n"
        "from langnav.config import apply_overrides, to_dict\n"
        "from langnav.config_rules import saved_source\n"
        "config = to_dict(apply_overrides(task.config_class(), task.upgraded_config(req['config'], 'base'), source=saved_source('base')))\n"
        "json.dump({'config': config, 'keys': upgrade_keys(req['keys'], moves)}, sys.stdout)\n"
    )

    def __init__(self, root: Path, task: str) -> None:
        self.root, self.task = root, task
        self._done: dict[str, Any] = {}  # request -> answer: a run's files mostly hold one config

    def __call__(self, config: Any, keys: Mapping[str, Any] | None = None) -> tuple[Any, Any]:
        """``(config, keys)`` upgraded (``keys``: a checkpoint's ``extra.input_files``)."""
        request = json.dumps({"config": config, "keys": dict(keys or {})}, sort_keys=True)
        if request not in self._done:
            env = {**os.environ, "PYTHONPATH": str(self.root), "OMP_NUM_THREADS": "1"}
            done = subprocess.run([sys.executable, "-c", self.SCRIPT, self.task], input=request, capture_output=True, text=True, cwd=self.root, env=env, check=True)
            self._done[request] = json.loads(done.stdout)
        out = self._done[request]
        return out["config"], (out["keys"] if keys is not None else None)


def compare_checkpoints(base: Path, new: Path, upgrade: ConfigUpgrade | None = None) -> str | None:
    """The first differing key of two checkpoints' payloads (``model...``, ``optim...``, then the
    rest); with ``upgrade`` the base's config and input-file keys are upgraded first."""
    from langnav.checkpoints import read_checkpoint

    a, b = read_checkpoint(base), read_checkpoint(new)
    if upgrade is not None and isinstance(a.get("config"), Mapping):
        extra = dict(a.get("extra") or {})
        a["config"], keys = upgrade(a["config"], extra.get("input_files") if isinstance(extra.get("input_files"), Mapping) else None)
        if keys is not None:
            a["extra"] = {**extra, "input_files": keys}
    order = [*CHECKPOINT_ORDER, *(k for k in {**a, **b} if k not in CHECKPOINT_ORDER)]
    return compare_values({k: a[k] for k in order if k in a}, {k: b[k] for k in order if k in b})


def compare_csv(base: Path, new: Path) -> str | None:
    """The first differing cell of two CSV logs as ``row N (iteration I) column C`` (timing columns ignored)."""
    with open(base, newline="") as f:
        a = list(csv.reader(f))
    with open(new, newline="") as f:
        b = list(csv.reader(f))
    if not a or not b:
        return None if a == b else "empty file"
    head_a, head_b = a[0], b[0]
    cols_a = [c for c in head_a if not is_timing(c)]
    cols_b = [c for c in head_b if not is_timing(c)]
    if cols_a != cols_b:
        only = [f"{c} only in base" for c in cols_a if c not in cols_b] + [f"{c} only in new" for c in cols_b if c not in cols_a]
        return f"columns ({', '.join(only) or 'in another order'})"
    if len(a) != len(b):
        return f"rows ({len(a) - 1} != {len(b) - 1})"
    index_a = [head_a.index(c) for c in cols_a]
    index_b = [head_b.index(c) for c in cols_b]
    for n, (row_a, row_b) in enumerate(zip(a[1:], b[1:]), start=1):
        for col, i, j in zip(cols_a, index_a, index_b):
            cell_a = row_a[i] if i < len(row_a) else None
            cell_b = row_b[j] if j < len(row_b) else None
            if cell_a != cell_b:
                label = f" (iteration {row_a[0]})" if head_a[0] == "iteration" and row_a else ""
                return f"row {n}{label} column {col}"
    return None


def compare_json(base: Path, new: Path) -> str | None:
    """The first differing key of two JSON files (exact numbers, timing keys ignored)."""
    return compare_values(json.loads(base.read_text()), json.loads(new.read_text()))


def compare_meta(base: Path, new: Path, upgrade: ConfigUpgrade | None = None) -> str | None:
    """``meta.json``: only its ``config`` (the rest is the git SHA, the torch build, the host)."""
    a, b = json.loads(base.read_text()), json.loads(new.read_text())
    config = a.get("config")
    if upgrade is not None and isinstance(config, Mapping):
        config = upgrade(config)[0]
    return compare_values({"config": config}, {"config": b.get("config")})


def compare_yaml(base: Path, new: Path, upgrade: ConfigUpgrade | None = None) -> str | None:
    """The first differing key of two YAML files (``config.yaml``, the base's upgraded with ``upgrade``)."""
    import yaml

    a = yaml.safe_load(base.read_text())
    if upgrade is not None and base.name == "config.yaml" and isinstance(a, Mapping):
        a = upgrade(a)[0]
    return compare_values(a, yaml.safe_load(new.read_text()))


def compare_bytes(base: Path, new: Path) -> str | None:
    """``line N`` of the first differing line of two files ("content" for binary ones)."""
    a, b = base.read_bytes(), new.read_bytes()
    if a == b:
        return None
    for n, (la, lb) in enumerate(zip(a.splitlines(), b.splitlines()), start=1):
        if la != lb:
            return f"line {n}"
    return "length"


def comparer(relative: str, upgrade: ConfigUpgrade | None = None) -> Callable[[Path, Path], str | None]:
    """The comparison for a run-folder file, by its path relative to the run folder (``upgrade``:
    the base's saved configs are upgraded first, for the files that hold one)."""
    name = Path(relative).name
    if name == "meta.json":
        return lambda a, b: compare_meta(a, b, upgrade)
    suffix = Path(relative).suffix
    if suffix == ".pt":
        return lambda a, b: compare_checkpoints(a, b, upgrade)
    if suffix == ".yaml":
        return lambda a, b: compare_yaml(a, b, upgrade)
    return {".csv": compare_csv, ".json": compare_json}.get(suffix, compare_bytes)


def run_files(run: Path) -> set[str]:
    """The files of a run folder that are compared, relative to it."""
    out = set()
    for path in run.rglob("*"):
        rel = path.relative_to(run)
        if path.is_file() and rel.parts[0] not in SKIP_FOLDERS and path.name not in SKIP_FILES and path.suffix not in SKIP_SUFFIXES:
            out.add(rel.as_posix())
    return out


def _rank(relative: str) -> tuple[int, str]:
    for i, prefix in enumerate(FILE_ORDER):
        if relative == prefix or (prefix.endswith("/") and relative.startswith(prefix)):
            return i, relative
    return len(FILE_ORDER), relative


@dataclass
class Comparison:
    """Base against new for one job: the files compared and each difference as ``(file, key)``."""

    files: int = 0
    differences: list[tuple[str, str]] = field(default_factory=list)

    @property
    def same(self) -> bool:
        """Whether nothing differs."""
        return not self.differences

    def summary(self) -> str:
        """``same`` or ``differs: <file> <key>`` of the first difference."""
        return "same" if self.same else f"differs: {self.differences[0][0]} {self.differences[0][1]}"


def compare_runs(base: Path, new: Path, upgrade: ConfigUpgrade | None = None) -> Comparison:
    """Compare every file of two run folders (see the module docstring; ``upgrade``: the base's
    saved configs are upgraded to the new shape first)."""
    files_a, files_b = run_files(base), run_files(new)
    result = Comparison()
    for rel in sorted(files_a | files_b, key=_rank):
        if rel not in files_b or rel not in files_a:
            result.differences.append((rel, "only in base" if rel in files_a else "only in new"))
            continue
        result.files += 1
        try:
            found = comparer(rel, upgrade)(base / rel, new / rel)
        except Exception as err:  # noqa: BLE001  (a file one side cannot read is a difference, reported as such)
            found = f"unreadable ({type(err).__name__}: {err})"[:200]
        if found:
            result.differences.append((rel, found))
    return result


# ----- running both trees -------------------------------------------------------------------------
@dataclass(frozen=True)
class Side:
    """A source tree to run: its name (``base`` or ``new``), root and graph cache."""

    name: str
    root: Path
    cache: Path


@dataclass
class Outcome:
    """What running one side of a job gave: wall time (s) and, on failure, why."""

    wall_s: float
    error: str | None = None


class Runner:
    """Runs ``langnav`` commands in a tree; :meth:`stop` ends the running ones."""

    STOPPED = "stopped"
    """The error of a run that :meth:`stop` ended."""

    def __init__(self) -> None:
        self._live: dict[subprocess.Popen, Path] = {}  # running process -> the log it writes
        self._stopped: set[Path | None] = set()  # logs whose runs are stopped (None: every run)
        self._lock = threading.Lock()

    def environment(self, side: Side) -> dict[str, str]:
        """The process environment of ``side``: its tree first on the path, one thread, its own cache."""
        env = {k: v for k, v in os.environ.items() if k not in ("WORLD_SIZE", "RANK", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")}
        env.update(PYTHONPATH=str(side.root), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", LANGNAV_CACHE_DIR=str(side.cache))
        return env

    def run_job(self, side: Side, commands: Sequence[Sequence[str]], log: Path) -> Outcome:
        """Run ``commands`` one after the other in ``side``'s tree, output to ``log``."""
        t0 = time.monotonic()
        for args in commands:
            start = log.stat().st_size if log.exists() else 0
            with open(log, "ab") as out:
                out.write(f"$ langnav {' '.join(args)}\n".encode())
                out.flush()
                with self._lock:
                    if log in self._stopped or None in self._stopped:
                        return Outcome(time.monotonic() - t0, self.STOPPED)
                    proc = subprocess.Popen([sys.executable, "-c", BOOTSTRAP, str(side.root), *args], cwd=side.root, env=self.environment(side), stdout=out, stderr=subprocess.STDOUT)
                    self._live[proc] = log
                try:
                    code = proc.wait()
                finally:
                    with self._lock:
                        self._live.pop(proc, None)
                        stopped = log in self._stopped or None in self._stopped
            if stopped:
                return Outcome(time.monotonic() - t0, self.STOPPED)
            with open(log, "rb") as f:
                f.seek(start)
                text = f.read().decode(errors="replace")
            if code != 0:
                return Outcome(time.monotonic() - t0, f"langnav {args[0]} {args[1]} exited with {code}")
            fault = origin_fault(text, side.root)
            if fault:
                return Outcome(time.monotonic() - t0, fault)
        return Outcome(time.monotonic() - t0)

    def stop(self, logs: Sequence[Path] | None = None) -> None:
        """Stop the runs writing ``logs`` (default: every run) and start none of their commands
        again: SIGTERM (langnav finishes the iteration and writes ``last.pt``), then SIGKILL."""
        with self._lock:
            self._stopped.update(logs if logs is not None else [None])
            procs = [proc for proc, log in self._live.items() if logs is None or log in logs]
        for proc in procs:
            with contextlib.suppress(OSError):
                proc.terminate()
        deadline = time.monotonic() + STOP_GRACE_S
        for proc in procs:
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def origin_fault(output: str, root: Path) -> str | None:
    """What is wrong with where a run imported langnav and its presets from (its bootstrap lines), or None."""
    root = root.resolve()
    lines = [line for line in output.splitlines() if line.startswith("same_figures: ")]
    imported = [line.split(" ", 2)[2] for line in lines if line.startswith("same_figures: langnav ")]
    if not imported:
        return "the bootstrap did not report where langnav came from"
    if not Path(imported[0]).is_relative_to(root):
        return f"langnav was imported from {imported[0]}, not from {root}"
    for line in lines:
        _, what, rest = line.split(" ", 2)
        if what == "stray":
            return f"module from another tree: {rest}"
        if what == "configs" and not Path(rest).is_relative_to(root):
            return f"presets read from {rest}, not from {root}"
    return None


@contextlib.contextmanager
def worktree(commit: str, path: Path) -> Iterator[Path]:
    """A detached ``git worktree`` of ``commit`` at ``path``, removed on exit."""
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(path), commit], check=True, capture_output=True, text=True)
    try:
        yield path
    finally:
        done = subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(path)], capture_output=True, text=True)
        if done.returncode != 0:
            shutil.rmtree(path, ignore_errors=True)
            subprocess.run(["git", "-C", str(REPO), "worktree", "prune"], capture_output=True)


def resolve_commit(base: str) -> str:
    """The full SHA of ``base`` (``ValueError`` when it names no commit)."""
    done = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet", f"{base}^{{commit}}"], capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"--base {base!r} is not a commit of {REPO}")
    return done.stdout.strip()


def minutes(seconds: float) -> str:
    """``3m07s``."""
    return f"{int(seconds // 60)}m{int(seconds % 60):02d}s"


def log_tail(log: Path) -> str:
    """The last lines of a run's log, progress bars dropped."""
    lines = [line for line in log.read_text(errors="replace").replace("\r", "\n").splitlines() if line.strip() and "it/s]" not in line and "s/it]" not in line]
    return "\n".join("    " + line for line in lines[-LOG_TAIL_LINES:])


@dataclass
class JobResult:
    """One row of the table."""

    job: str
    comparison: Comparison | None
    base: Outcome
    new: Outcome
    error: str | None = None

    @property
    def same(self) -> bool:
        """Whether both runs ran and nothing differs."""
        return self.error is None and self.comparison is not None and self.comparison.same


def run_pair(job: Job, sides: tuple[Side, Side], folder: Path, quick: bool, runner: Runner, pool: ThreadPoolExecutor, *, upgrade: bool = False) -> JobResult:
    """Train ``job`` in both trees side by side and compare the run folders (``upgrade``: the
    base's saved configs through the new tree's upgrade, :class:`ConfigUpgrade`)."""
    folder.mkdir(parents=True, exist_ok=True)
    logs = [folder / f"{side.name}.log" for side in sides]
    futures = [pool.submit(runner.run_job, side, job.commands(folder / side.name, quick), log) for side, log in zip(sides, logs)]
    done, _ = wait(futures, return_when=FIRST_COMPLETED)
    if any(f.result().error for f in done):  # nothing to compare: do not wait for the other side
        runner.stop([log for f, log in zip(futures, logs) if f not in done])
    base, new = (f.result() for f in futures)
    errors = [f"{side.name}: {o.error} (log: {log})\n{log_tail(log)}" for side, o, log in zip(sides, (base, new), logs) if o.error and o.error != Runner.STOPPED]
    if errors:
        return JobResult(job.name, None, base, new, "\n".join(errors))
    upgrader = ConfigUpgrade(sides[1].root, job.full[0]) if upgrade else None
    return JobResult(job.name, compare_runs(folder / "base", folder / "new", upgrader), base, new)


def table(results: Sequence[JobResult]) -> str:
    """The result table, with every difference beyond the first listed below it."""
    rows = [("job", "files", "result", "base", "new")]
    for r in results:
        result = "failed to run" if r.error else r.comparison.summary()
        rows.append((r.job, str(r.comparison.files) if r.comparison else "-", result, minutes(r.base.wall_s), minutes(r.new.wall_s)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    for r in results:
        if r.error:
            lines += ["", f"{r.job}:", r.error]
        elif len(r.comparison.differences) > 1:
            lines += ["", f"{r.job}: also differ:"] + [f"  {rel} {key}" for rel, key in r.comparison.differences[1:]]
    return "\n".join(lines)


def parse_jobs(text: str) -> list[Job]:
    """``r2r,pointnav`` → those jobs, ``all`` → every job (``ValueError`` listing the known ones
    for an unknown name)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["all"]:
        names = list(ALL_JOBS)
    unknown = [n for n in names if n not in ALL_JOBS]
    if unknown or not names:
        raise ValueError(f"--jobs: unknown job {', '.join(unknown) or '(none given)'}; known: {', '.join(ALL_JOBS)}, or all")
    return [ALL_JOBS[n] for n in dict.fromkeys(names)]


def _terminate(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; 0 when every job reproduces bit for bit, 1 when one differs or fails to run,
    2 for bad arguments or a failed ``git worktree``, 130 when interrupted."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", required=True, help="commit to compare against (e.g. HEAD); the new side is this checkout's working tree")
    p.add_argument("--jobs", default=",".join(JOBS), help=f"comma-separated jobs (default, the documented figures: {','.join(JOBS)}; also {','.join(EXTRA_JOBS)}; or all)")
    p.add_argument("--quick", action="store_true", help="small budgets (about 5-8 minutes for the five jobs on 2 cores)")
    p.add_argument("--keep", type=Path, default=None, metavar="DIR", help="keep the run folders in DIR/<job>/{base,new} (default: a temporary folder, deleted)")
    p.add_argument("--new", default=None, metavar="REV", help="run this commit as the new side (default: the working tree as it is)")
    p.add_argument("--new-setting", action="append", default=[], metavar="KEY", help="a config setting the change adds (e.g. train.device): only in the new config, it is no difference (repeatable)")
    p.add_argument("--upgrade-configs", action="store_true", help="the change moved config keys: compare the base's saved configs after the new tree's upgrade of them (what loading an old run does)")
    args = p.parse_args(argv)
    NEW_SETTINGS.update(args.new_setting)
    try:
        jobs = parse_jobs(args.jobs)
        commit = resolve_commit(args.base)
        new_commit = resolve_commit(args.new) if args.new else None
    except ValueError as err:
        p.error(str(err))
    if args.keep is not None and (args.keep.is_file() or (args.keep.is_dir() and any(args.keep.iterdir()))):
        p.error(f"--keep {args.keep} is not an empty folder; give a new or empty one")

    signal.signal(signal.SIGTERM, _terminate)
    runner = Runner()
    pool = ThreadPoolExecutor(max_workers=2)  # the base and the new run of one job, side by side
    tmp = Path(tempfile.mkdtemp(prefix="same_figures-"))
    results: list[JobResult] = []
    t0 = time.monotonic()
    try:
        with worktree(commit, tmp / "base-tree") as base_root, (worktree(new_commit, tmp / "new-tree") if new_commit else contextlib.nullcontext(REPO)) as new_root:
            try:
                sides = (Side("base", base_root, tmp / "cache-base"), Side("new", new_root, tmp / "cache-new"))
                runs = args.keep.resolve() if args.keep is not None else tmp / "runs"
                print(f"base {commit[:12]} (worktree {base_root}) against {f'{new_commit[:12]} (worktree {new_root})' if new_commit else f'the working tree of {REPO}'}; {'quick' if args.quick else 'full'} budgets; runs in {runs}", flush=True)
                print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
                for job in jobs:
                    print(f"[{job.name}] running base and new ...", flush=True)
                    result = run_pair(job, sides, runs / job.name, args.quick, runner, pool, upgrade=args.upgrade_configs)
                    status = "failed to run" if result.error else result.comparison.summary()
                    print(f"[{job.name}] {status} (base {minutes(result.base.wall_s)}, new {minutes(result.new.wall_s)})", flush=True)
                    results.append(result)
            finally:
                # stop the runs before the worktree they run in goes; a second Ctrl-C must not skip this
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                runner.stop()
                pool.shutdown(wait=True, cancel_futures=True)
    except KeyboardInterrupt:
        print("same_figures: interrupted; the runs were stopped and the worktree removed", file=sys.stderr)
        return 130
    except subprocess.CalledProcessError as err:
        print(f"same_figures: {' '.join(err.cmd)} failed:\n{err.stderr}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        shutil.rmtree(tmp, ignore_errors=True)
    print()
    print(table(results))
    print(f"\ntotal wall time {minutes(time.monotonic() - t0)}; load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0 if all(r.same for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
