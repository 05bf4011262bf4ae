"""What models return per decision: one dataclass, so new heads attach without changing callers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch


@dataclass
class StepOutput:
    """One decision of a policy for a batch.

    ``logits`` (B, A) have invalid actions at −inf; ``hidden`` is the recurrent state to feed back;
    ``value`` (B,) is the critic's estimate where the model has one; ``extras`` holds named
    intermediate tensors (e.g. the follower's per-action features ``options`` and its attended
    state ``attended``) for auxiliary heads and callers that need them.
    """

    logits: torch.Tensor
    hidden: Any
    value: torch.Tensor | None = None
    extras: dict[str, torch.Tensor] = field(default_factory=dict)
