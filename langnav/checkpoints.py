"""Checkpoint files that cannot run code and that notice damage.

A langnav checkpoint is a torch file holding only tensors, numbers, strings, bytes, lists, tuples
and dicts, so it is read with ``torch.load(..., weights_only=True)``: unpickling never imports or
calls anything, and a file whose pickle names a Python object (``os.system``, a class, a numpy
scalar) is refused before anything in it runs. The file wraps its payload::

    {"format": "langnav-checkpoint", "version": 1, "sha256": <hex>, "payload": <uint8 tensor>}

where ``payload`` holds the bytes of the ``torch.save`` serialisation of the checkpoint dict and ``sha256`` their
digest, so a flipped byte anywhere (weights included) is an error on load. The digest lives inside
the file rather than in a sidecar so that a checkpoint passed on alone is still checked.
Numpy arrays (as raw bytes with dtype and shape) and scalars in the payload are stored as plain
values (:func:`plain`) and restored on load. A digest proves only that the bytes are the ones
written; :func:`check_payload` then checks the payload's structure (``task``, ``model``,
``config``, ``extra`` and what ``--resume`` reads), one :class:`CheckpointError` line per fault.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import pickle
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from langnav.errors import LangnavError
from langnav.io import atomic_open

FORMAT = "langnav-checkpoint"
VERSION = 1
_ARRAY = "__ndarray__"


class CheckpointError(LangnavError):
    """A checkpoint that is missing, damaged, unsafe or of another kind."""


def plain(obj: Any, where: str = "checkpoint") -> Any:
    """``obj`` made of the types a weights-only load accepts (numpy arrays as tagged bytes).

    Anything else is a ``TypeError`` naming where in the payload it sits."""
    if isinstance(obj, np.generic):  # before float: np.float64 is a float subclass
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        return obj
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError(f"{where}: object arrays cannot be stored in a checkpoint")
        raw = torch.from_numpy(np.frombuffer(np.ascontiguousarray(obj).tobytes(), dtype=np.uint8).copy())
        return {_ARRAY: raw, "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return plain(dataclasses.asdict(obj), where)
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, (str, int)):
                raise TypeError(f"{where}: key {k!r} is not a string or integer")
            out[k] = plain(v, f"{where}.{k}")
        return out
    if isinstance(obj, tuple):
        return tuple(plain(v, f"{where}[{i}]") for i, v in enumerate(obj))
    if isinstance(obj, list):
        return [plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise TypeError(f"{where}: a {type(obj).__name__} cannot be stored in a checkpoint (tensors, numbers, strings, lists and dicts only)")


def unplain(obj: Any) -> Any:
    """The inverse of :func:`plain` (tagged bytes back to numpy arrays)."""
    if isinstance(obj, dict):
        if _ARRAY in obj and set(obj) == {_ARRAY, "dtype", "shape"}:
            return np.frombuffer(obj[_ARRAY].numpy().tobytes(), dtype=np.dtype(obj["dtype"])).reshape(obj["shape"]).copy()
        return {k: unplain(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [unplain(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(unplain(v) for v in obj)
    return obj


def save_checkpoint(path: str | Path, payload: Mapping[str, Any]) -> str:
    """Write ``payload`` to ``path`` atomically in the safe format; returns its SHA-256."""
    buf = io.BytesIO()
    torch.save(plain(payload), buf)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    with atomic_open(path, "wb") as f:
        # The payload as a uint8 tensor: stored raw in the zip (a bytes object would be pickled as text).
        torch.save({"format": FORMAT, "version": VERSION, "sha256": digest, "payload": torch.frombuffer(bytearray(data), dtype=torch.uint8)}, f)
    return digest


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The payload dict of a checkpoint file, read without running code and checked against its
    digest. Every failure is a :class:`CheckpointError` naming the file and the fault."""
    path = Path(path)
    if path.is_dir():
        raise CheckpointError(f"{path}: is a folder, not a checkpoint file")
    if not path.exists():
        raise CheckpointError(f"{path}: checkpoint not found")
    outer = _safe_load(path, path)
    if isinstance(outer, dict) and outer.get("format") == FORMAT:
        if outer.get("version") != VERSION:
            raise CheckpointError(f"{path}: checkpoint format version {outer.get('version')!r}; this langnav reads version {VERSION}")
        tensor = outer.get("payload")
        if not isinstance(tensor, torch.Tensor) or tensor.dtype != torch.uint8 or not isinstance(outer.get("sha256"), str):
            raise CheckpointError(f"{path}: damaged checkpoint (no payload or digest)")
        data = tensor.numpy().tobytes()
        if hashlib.sha256(data).hexdigest() != outer["sha256"]:
            raise CheckpointError(f"{path}: damaged checkpoint: the payload's SHA-256 does not match the one recorded in the file")
        inner = _safe_load(io.BytesIO(data), path)
    elif isinstance(outer, dict) and "task" in outer and "model" in outer:
        # Written by langnav before checkpoints carried a digest; safe to read, nothing to check.
        print(f"langnav: warning: {path}: checkpoint without a digest (older langnav); damage cannot be detected", file=sys.stderr)
        inner = outer
    else:
        raise CheckpointError(f"{path}: not a langnav checkpoint")
    if not isinstance(inner, dict):
        raise CheckpointError(f"{path}: not a langnav checkpoint (payload is a {type(inner).__name__})")
    return unplain(inner)


def _safe_load(source: Any, path: Path) -> Any:
    try:
        return torch.load(source, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        found = re.search(r"GLOBAL ([\w.]+)", str(err))
        if not found:
            detail = re.search(r"WeightsUnpickler error: \s*(.+)", str(err))
            reason = detail.group(1).strip() if detail else str(err).splitlines()[0]
            raise CheckpointError(f"{path}: not a langnav checkpoint: damaged, or not a torch file ({reason})") from None
        what = f" ({found.group(1)})" if found else ""
        raise CheckpointError(
            f"{path}: refused: the file holds a Python object{what} that only full unpickling could rebuild, "
            "and full unpickling can run arbitrary code; langnav checkpoints hold only tensors, numbers, strings, lists and dicts"
        ) from None
    except OSError as err:
        raise CheckpointError(f"{path}: cannot read ({err.strerror or err})") from None
    except Exception as err:  # torch raises RuntimeError, EOFError, zipfile errors... for damaged files
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise CheckpointError(f"{path}: not a langnav checkpoint: damaged, or not a torch file ({reason})") from None


# ----- the payload's structure ---------------------------------------------------------------------
def _kind(value: Any) -> str:
    if isinstance(value, torch.Tensor):
        return f"a {str(value.dtype).removeprefix('torch.')} tensor"
    if value is _MISSING:
        return "missing"
    name = type(value).__name__
    return f"{'an' if name[0] in 'aeiou' else 'a'} {name}"


_MISSING = object()


def check_payload(payload: Mapping[str, Any], path: str | Path, *, resume: bool = False, config: Any = None) -> None:
    """Refuse a checkpoint whose payload (digest valid) has the wrong structure: one
    :class:`CheckpointError` naming the file and the key, before any of it is used.

    Every checkpoint has ``task`` (a str), ``model`` (parameter name → tensor) and ``config``
    (a nested mapping); ``extra`` is a mapping. What the trainer's ``--resume`` reads is checked
    where present (and required with ``resume``): ``optim`` (an optimiser state), ``state``
    (iteration, stage, stage progress, env steps, best, stale, history), ``ranks`` (one mapping per
    rank with the generators' states, each tried on a scratch generator), ``ema`` and
    ``train_model`` (weights). With ``config`` (today's config of the task, a dataclass), every
    saved section that is a section today must be a mapping (a task's config upgrade reads them
    before :func:`~langnav.config.apply_overrides` could name the fault)."""
    fault = _payload_fault(payload, resume) or (_sections_fault(config, payload["config"], "'config'") if config is not None else None)
    if fault:
        raise CheckpointError(f"{path}: damaged checkpoint: {fault}")


def _payload_fault(p: Mapping[str, Any], resume: bool) -> str | None:
    task = p.get("task", _MISSING)
    if not isinstance(task, str):
        return f"'task' is {_kind(task)}, expected the task's name (a str)"
    for key in ("model", "train_model") + (("ema",) if "ema" in p else ()):
        if key == "model" or key in p:
            fault = _weights_fault(p.get(key, _MISSING), repr(key))
            if fault:
                return fault
    config = p.get("config", _MISSING)
    if not isinstance(config, Mapping):
        return f"'config' is {_kind(config)}, expected a mapping of settings"
    fault = _keys_fault(config, "'config'")
    if fault:
        return fault
    extra = p.get("extra", {})
    if not isinstance(extra, Mapping):
        return f"'extra' is {_kind(extra)}, expected a mapping"
    if not all(isinstance(k, str) for k in extra):
        return "'extra' has a key that is not a str"
    for key, (ok, expected) in _EXTRAS.items():
        if key in extra and not ok(extra[key]):
            return f"'extra'.{key} is {_kind(extra[key])}, expected {expected}"
    for key, check in (("optim", _optim_fault), ("state", _state_fault), ("ranks", _ranks_fault)):
        if key in p or (resume and key != "ranks"):
            fault = check(p.get(key, _MISSING))
            if fault:
                return fault
    return None


def _strings(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


_EXTRAS = {
    "vocab": (_strings, "a list of tokens"),
    "vocab_hash": (lambda v: isinstance(v, str), "the vocabulary's hash (a str)"),
    "categories": (_strings, "a list of category names"),
    "rooms": (_strings, "a list of room type names"),
    "feature_dim": (lambda v: _count(v) and v > 0, "a positive int"),
    "visual_dim": (lambda v: _count(v) and v > 0, "a positive int"),
    "hzg": (lambda v: isinstance(v, Mapping), "a zone graph (a mapping)"),
}
"""The values of ``extra`` that the shared kit and several tasks read, with their types."""


def _weights_fault(w: Any, name: str) -> str | None:
    if not isinstance(w, Mapping):
        return f"{name} is {_kind(w)}, expected a mapping of parameter names to tensors"
    for k, v in w.items():
        if not isinstance(k, str):
            return f"{name} has a parameter name {k!r} that is not a str"
        if not isinstance(v, torch.Tensor):
            return f"{name}[{k!r}] is {_kind(v)}, expected a tensor"
    return None


def _keys_fault(m: Mapping[Any, Any], name: str) -> str | None:
    """A nested mapping whose every key is a str."""
    for k, v in m.items():
        if not isinstance(k, str):
            return f"{name} has a key {k!r} that is not a str"
        if isinstance(v, Mapping):
            fault = _keys_fault(v, f"{name}.{k}")
            if fault:
                return fault
    return None


def _sections_fault(config: Any, saved: Mapping[str, Any], name: str) -> str | None:
    for key, value in saved.items():
        current = getattr(config, key, None)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, Mapping):
                return f"{name}.{key} is {_kind(value)}, expected a mapping (the {key!r} section)"
            fault = _sections_fault(current, value, f"{name}.{key}")
            if fault:
                return fault
    return None


def _optim_fault(o: Any) -> str | None:
    if not isinstance(o, Mapping):
        return f"'optim' is {_kind(o)}, expected an optimiser state (a mapping)"
    if not o:  # written by tests and tools that carry no optimiser; --resume then fails to fit it
        return None
    state, groups = o.get("state", _MISSING), o.get("param_groups", _MISSING)
    if not isinstance(state, Mapping):
        return f"'optim'.state is {_kind(state)}, expected a mapping of parameter index to its state"
    for k, v in state.items():
        if not isinstance(k, int) or isinstance(k, bool) or not isinstance(v, Mapping):
            return f"'optim'.state[{k!r}] is not a parameter index with a mapping of its state"
    if not isinstance(groups, list) or not groups:
        return f"'optim'.param_groups is {_kind(groups)}, expected a non-empty list of parameter groups"
    for i, g in enumerate(groups):
        if not isinstance(g, Mapping) or not isinstance(g.get("params"), list) or not all(isinstance(x, int) and not isinstance(x, bool) for x in g["params"]):
            return f"'optim'.param_groups[{i}] is not a mapping with 'params' a list of parameter indices"
        for key in ("lr", "weight_decay"):
            if key in g and (isinstance(g[key], bool) or not isinstance(g[key], (int, float))):
                return f"'optim'.param_groups[{i}].{key} is {_kind(g[key])}, expected a number"
    return None


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _state_fault(s: Any) -> str | None:
    if not isinstance(s, Mapping):
        return f"'state' is {_kind(s)}, expected the trainer's state (a mapping)"
    for key in ("iteration", "stage", "env_steps", "stale"):
        if key in s and not _count(s[key]):
            return f"'state'.{key} is {s[key]!r}, expected a non-negative int"
    if "best" in s and (isinstance(s["best"], bool) or not isinstance(s["best"], (int, float)) or s["best"] != s["best"]):
        return f"'state'.best is {s['best']!r}, expected a number"
    progress = s.get("stage_progress", [])
    if not isinstance(progress, list):
        return f"'state'.stage_progress is {_kind(progress)}, expected a list of [iterations, env steps] pairs"
    for i, pair in enumerate(progress):
        if not isinstance(pair, list) or len(pair) != 2 or not all(_count(x) for x in pair):
            return f"'state'.stage_progress[{i}] is {pair!r}, expected [iterations, env steps] (two non-negative ints)"
    history = s.get("history", [])
    if not isinstance(history, list) or not all(isinstance(r, Mapping) for r in history):
        return "'state'.history is not a list of mappings (the evaluations so far)"
    return None


def _ranks_fault(ranks: Any) -> str | None:
    import random

    if not isinstance(ranks, list):
        return f"'ranks' is {_kind(ranks)}, expected a list with one mapping per rank"
    for r, mine in enumerate(ranks):
        where = f"'ranks'[{r}]"
        if not isinstance(mine, Mapping):
            return f"{where} is {_kind(mine)}, expected a mapping"
        if not isinstance(mine.get("task_state", {}), Mapping):
            return f"{where}.task_state is {_kind(mine['task_state'])}, expected a mapping"
        gens = mine.get("generators", _MISSING)
        if not isinstance(gens, Mapping):
            return f"{where}.generators is {_kind(gens)}, expected a mapping of generator states"
        # Each state is set on a scratch generator exactly as the trainer sets the live one.
        trials = {
            "numpy": lambda s: setattr(np.random.default_rng(0).bit_generator, "state", s),
            "numpy_global": lambda s: np.random.RandomState(0).set_state(s),
            "python": lambda s: random.Random(0).setstate((s[0], tuple(s[1]), s[2])),
            "torch": lambda s: torch.Generator().set_state(s),
        }
        for name, trial in trials.items():
            state = gens.get(name, _MISSING)
            if state is _MISSING:
                return f"{where}.generators.{name} is missing"
            if name == "python" and not (isinstance(state, (list, tuple)) and len(state) == 3 and isinstance(state[1], (list, tuple))):
                return f"{where}.generators.python is not a Python random state (version, internal state, gauss)"
            if name == "torch" and not (isinstance(state, torch.Tensor) and state.dtype == torch.uint8):
                return f"{where}.generators.torch is {_kind(state)}, expected a uint8 tensor"
            try:
                trial(state)
            except Exception as err:  # noqa: BLE001 - every malformed state, whatever the generator raises
                reason = str(err).splitlines()[0] if str(err) else type(err).__name__
                return f"{where}.generators.{name} is not a valid generator state ({reason})"
    return None
