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
values (:func:`plain`) and restored on load.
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
