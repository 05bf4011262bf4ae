"""Where a run computes: ``train.device`` (``auto``, ``cpu``, ``cuda`` or ``cuda:N``).

``auto`` is the GPU of this process (``cuda:LOCAL_RANK`` under torchrun) when torch sees one, else
the CPU. The trainer moves the model there; tasks keep building their batches as CPU tensors from
numpy, and :class:`OnDevice` carries them across: every tensor passed to a model method moves to
the device, every tensor it returns comes back to the CPU (differentiably, so the losses a task
computes from them train the weights on the device). On the CPU nothing is wrapped, so CPU runs
are exactly what they were. Distributed runs use NCCL between GPUs and gloo between CPUs.
Checkpoints hold CPU tensors and load onto any device (:mod:`langnav.checkpoints` reads them to
the CPU; ``load_state_dict`` copies them to wherever the model is).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from langnav.errors import LangnavError
from langnav.tasks.stages import device_fault

def resolve_device(spec: str, *, local_rank: int | None = None) -> torch.device:
    """The device of ``train.device`` for this process (``local_rank``: the process's GPU under
    torchrun; default ``LOCAL_RANK`` or 0). A CUDA device that is not there is an error naming it."""
    fault = device_fault(spec)
    if fault:
        raise LangnavError(f"train.device {fault}")
    if local_rank is None:
        local_rank = int(os.environ.get("LOCAL_RANK", "0") or 0)
    if spec == "cpu" or (spec == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise LangnavError(f"train.device {spec}: torch sees no CUDA device here (torch.cuda.is_available() is false); use cpu or auto")
    count = torch.cuda.device_count()
    index = local_rank if spec in ("auto", "cuda") else int(spec.partition(":")[2])
    if index >= count:
        raise LangnavError(f"train.device {spec}: no GPU {index} (this machine has {count}, cuda:0 to cuda:{count - 1})")
    return torch.device("cuda", index)


def process_group_backend(device: torch.device) -> str:
    """NCCL between GPUs, gloo between CPUs."""
    return "nccl" if device.type == "cuda" else "gloo"


def move(value: Any, device: torch.device) -> Any:
    """``value`` with every tensor in it (through tuples, lists, dicts and dataclasses) on ``device``."""
    if isinstance(value, torch.Tensor):
        return value.to(device)
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # a named tuple
        return type(value)(*(move(v, device) for v in value))
    if isinstance(value, (tuple, list)):
        return type(value)(move(v, device) for v in value)
    if isinstance(value, dict):
        return {k: move(v, device) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(value, **{f.name: move(getattr(value, f.name), device) for f in dataclasses.fields(value) if f.init})
    return value


class OnDevice:
    """A model on ``device`` that tasks call as if it were on the CPU (see the module docstring).

    Methods of the model (``forward`` through a call, and ``encode``, ``step``, … by name) take
    CPU tensors and return CPU tensors; attributes that are not methods (its config, its
    submodules) are the model's own; ``module`` is the model itself (what is saved and averaged)."""

    def __init__(self, module: nn.Module, device: torch.device) -> None:
        object.__setattr__(self, "module", module)
        object.__setattr__(self, "device", device)

    def _wrap(self, method: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            out = method(*move(args, self.device), **move(kwargs, self.device))
            return self if out is self.module else move(out, torch.device("cpu"))

        call.__name__ = getattr(method, "__name__", "call")
        call.__doc__ = getattr(method, "__doc__", None)
        return call

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._wrap(self.module)(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name in ("module", "device"):  # not set yet (a copy under construction)
            raise AttributeError(name)
        attr = getattr(self.module, name)
        if callable(attr) and not isinstance(attr, (nn.Module, torch.Tensor, type)) and name not in _DIRECT:
            return self._wrap(attr)
        return attr

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.module, name, value)


_DIRECT = frozenset({"parameters", "named_parameters", "buffers", "named_buffers", "modules", "named_modules", "children", "named_children", "zero_grad", "apply", "register_forward_hook", "register_forward_pre_hook"})
"""Model methods passed through untouched (they hand out the model's own tensors and modules)."""


def place(model: nn.Module, device: torch.device) -> nn.Module | OnDevice:
    """``model`` moved to ``device``; on a GPU wrapped in :class:`OnDevice` for the tasks."""
    if device.type == "cpu":
        return model
    return OnDevice(model.to(device), device)


def unwrap(model: Any) -> nn.Module:
    """The ``nn.Module`` behind :class:`OnDevice` (itself otherwise)."""
    return model.module if isinstance(model, OnDevice) else model
