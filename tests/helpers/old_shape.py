"""Runs written in the config shape before issue 32 (``synth:`` groups, ``task.max_length``, ...).

The tests of each task's config shape rebuild an old-shape saved config from one saved today (the
task's own ``old_shape`` function, the inverse of its ``moved_keys``), write a checkpoint as an
older langnav would have (its config in the old shape, its input files recorded under the old
keys), and check that it loads, evaluates and refuses old keys as documented.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from langnav.checkpoints import read_checkpoint, save_checkpoint
from langnav.world.config import HOUSE_FIELDS, ROUTE_FIELDS
from langnav.world.houses.synth import SynthConfig

ROUTE_DEFAULTS = {k: getattr(SynthConfig(), k) for k in ROUTE_FIELDS}
"""The route keys of an old ``synth:`` group at the generator's defaults (what a task that never
read them saved)."""


def synth_group(world: Mapping[str, Any], routes: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The old ``synth:`` group of a saved ``world:`` group and the route keys (``routes``: a saved
    ``data:`` group holding them; None: the defaults)."""
    route_values = {k: routes[k] for k in ROUTE_FIELDS} if routes is not None else dict(ROUTE_DEFAULTS)
    return {**{k: world[k] for k in HOUSE_FIELDS}, **route_values}


def old_checkpoint(src: Path, dst: Path, shape: Callable[[dict[str, Any]], dict[str, Any]]) -> Path:
    """A copy of checkpoint ``src`` at ``dst`` as an older langnav wrote it: its config passed
    through ``shape`` and its prior table's digest recorded under ``synth.priors``."""
    ckpt = read_checkpoint(src)
    ckpt["config"] = shape(copy.deepcopy(ckpt["config"]))
    inputs = ckpt["extra"].get("input_files")
    if inputs:
        ckpt["extra"]["input_files"] = {("synth.priors" if k == "world.priors" else k): v for k, v in inputs.items()}
    save_checkpoint(dst, ckpt)
    return dst
