"""Success verifiers: did the object search really find its target? Two logits (0: no, 1: yes).

Every verifier reads one view — its class shares ``s`` (B, K: the ``K - 1`` categories and
background, square roots of image shares) and its geometry ``g`` (B, G) — and the target category
``t`` (B,):

* **visual features** (concat and dot heads): each class channel ``k`` has a learned 4-d embedding
  ``e_k``; the view is ``[s_1 e_1; …; s_K e_K; g]`` (``4K + G`` values);
* ``concat`` — ``[visual; E_t] → linear → 2 logits`` (``E`` a learned target embedding);
* ``dot`` — ``h = W visual + b`` (one linear compression), logits ``(h · n_t, h · p_t)`` with a
  learned negative and positive embedding of each category;
* ``sge`` / ``sge_single`` (semantic goal exists, the baseline) — logistic regression on the target's
  own channel ``s_t``: logits ``(0, w_t s_t + b_t)``, one ``(w, b)`` per category (``sge``) or one
  shared by every category (``sge_single``). Its weights are fitted outside (scikit-learn) and
  copied in (:meth:`SGEVerifier.set_coefficients`).

The concat head's logits are additive in view and target, so it cannot tie the view's content to
the target; the dot head's are bilinear, so it can.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from langnav.config import PosInt

HEADS = ("dot", "concat", "sge", "sge_single")
"""The verifier heads (module docstring)."""


@dataclass
class VerifierModelConfig:
    """Which head and its sizes."""

    head: Literal["dot", "concat", "sge", "sge_single"] = "dot"
    """``dot``, ``concat``, ``sge`` (per-category logistic regression) or ``sge_single`` (one
    regression over all categories)."""
    channel_dim: PosInt = 4
    """Size of each class channel's learned embedding."""
    compression: PosInt = 32
    """``dot``: size of the compressed view and of the positive / negative category embeddings."""
    target_dim: PosInt = 32
    """``concat``: size of the target embedding."""


class Verifier(nn.Module):
    """The concat or dot head over class shares, geometry and the target (module docstring).

    Args:
        config: the head and sizes (``head`` ``dot`` or ``concat``).
        num_classes: class channels ``K`` (categories + background).
        num_categories: target categories.
        geometry_dim: geometry values per view.
    """

    def __init__(self, config: VerifierModelConfig, num_classes: int, num_categories: int, geometry_dim: int) -> None:
        super().__init__()
        if config.head not in ("dot", "concat"):
            raise ValueError(f"Verifier has heads dot and concat, not {config.head!r} (SGEVerifier for sge)")
        self.head = config.head
        self.channel = nn.Parameter(torch.randn(num_classes, config.channel_dim) * 0.5)
        visual = num_classes * config.channel_dim + geometry_dim
        if self.head == "concat":
            self.target = nn.Embedding(num_categories, config.target_dim)
            self.out = nn.Linear(visual + config.target_dim, 2)
        else:
            self.compress = nn.Linear(visual, config.compression)
            self.positive = nn.Embedding(num_categories, config.compression)
            self.negative = nn.Embedding(num_categories, config.compression)

    def visual(self, shares: torch.Tensor, geometry: torch.Tensor) -> torch.Tensor:
        """(B, 4K + G) the view's features."""
        return torch.cat([(shares[..., None] * self.channel).flatten(1), geometry], 1)

    def forward(self, shares: torch.Tensor, geometry: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """(B, 2) logits: [not found, found]."""
        x = self.visual(shares, geometry)
        if self.head == "concat":
            return self.out(torch.cat([x, self.target(target)], 1))
        h = self.compress(x)
        return torch.stack([(h * self.negative(target)).sum(1), (h * self.positive(target)).sum(1)], 1)


class SGEVerifier(nn.Module):
    """Semantic goal exists: a logistic regression on the target's channel (module docstring).

    Args:
        num_categories: target categories (``sge``: one weight and bias each).
        single: one regression shared by every category (``sge_single``).
    """

    def __init__(self, num_categories: int, single: bool = False) -> None:
        super().__init__()
        self.single = single
        self.weight = nn.Parameter(torch.zeros(num_categories))
        self.bias = nn.Parameter(torch.zeros(num_categories))

    def set_coefficients(self, weight: torch.Tensor, bias: torch.Tensor) -> None:
        """Copy fitted coefficients in ((C,) each; ``single``: every entry the same)."""
        with torch.no_grad():
            self.weight.copy_(weight)
            self.bias.copy_(bias)

    def forward(self, shares: torch.Tensor, geometry: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """(B, 2) logits: [0, w_t s_t + b_t]."""
        x = shares.gather(1, target[:, None]).squeeze(1)
        z = self.weight[target] * x + self.bias[target]
        return torch.stack([torch.zeros_like(z), z], 1)


def build_verifier(config: VerifierModelConfig, num_classes: int, num_categories: int, geometry_dim: int) -> nn.Module:
    """A fresh verifier of ``config.head``."""
    if config.head in ("sge", "sge_single"):
        return SGEVerifier(num_categories, single=config.head == "sge_single")
    return Verifier(config, num_classes, num_categories, geometry_dim)
