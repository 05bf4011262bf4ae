"""Where a training run is: the trainer's state, saved in every checkpoint (as a plain dict, for
``--resume`` and for readers of the checkpoint format)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any


@dataclass
class TrainState:
    """The progress of a run (checkpoint key ``state``)."""

    iteration: int = 0
    """Optimiser iterations done (over every stage)."""
    stage: int = 0
    """Index of the stage being trained (``len(stages)`` once every stage is done)."""
    stage_progress: list[list[int]] = field(default_factory=list)
    """Per stage: [iterations, env steps] done, so a resumed run whose curriculum was lengthened
    continues the stage it was in."""
    env_steps: int = 0
    """Env steps collected by on-policy stages (every rank's)."""
    best: float = -math.inf
    """The best value of ``train.select_metric`` so far (what picked ``best.pt``)."""
    stale: int = 0
    """Evaluations since the best one (early stopping)."""
    history: list[dict[str, Any]] = field(default_factory=list)
    """Every evaluation's row."""
    nonfinite_skipped: int | None = None
    """Optimiser steps skipped for a non-finite loss (``train.nonfinite: skip``; None otherwise)."""
    other: dict[str, Any] = field(default_factory=dict)
    """Keys of a saved state this version does not know, kept as they were."""

    def to_dict(self) -> dict[str, Any]:
        """The state as the checkpoint holds it (``nonfinite_skipped`` only once counted)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("nonfinite_skipped", "other")}
        if self.nonfinite_skipped is not None:
            out["nonfinite_skipped"] = self.nonfinite_skipped
        return {**out, **self.other}

    @classmethod
    def from_dict(cls, saved: dict[str, Any]) -> TrainState:
        """A checkpoint's state (keys it lacks keep their starting values)."""
        known = {f.name for f in fields(cls)} - {"other"}
        return cls(**{k: v for k, v in saved.items() if k in known}, other={k: v for k, v in saved.items() if k not in known})
