"""The object→room prior (thesis ch. 2): which room does a set of objects suggest?

An MLP from a 0/1 object-presence vector over the object categories to logits over the prior's
rooms: ``C → 24 → 12 → R`` by default, ReLU and dropout (0.1) after each hidden layer. One
object alone (a one-hot input) asks "where is a toothbrush?".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

import torch
from torch import nn

from langnav.config import MAX_WIDTH, DropoutRate, Range


@dataclass
class PriorModelConfig:
    """Sizes of the prior MLP."""

    hidden: list[Annotated[int, Range(le=MAX_WIDTH)]] = field(default_factory=lambda: [24, 12])
    """Widths of the hidden layers, each in [1, :data:`~langnav.config.MAX_WIDTH`] (the thesis: 48 → 24
    → 12 → 6 for its 48 categories)."""
    dropout: DropoutRate = 0.1
    """Dropout after each hidden layer."""

    def invalid_fields(self):
        """Every hidden width is positive."""
        if any((not isinstance(h, int)) or h < 1 for h in self.hidden):
            yield "hidden", "must list positive whole numbers"


class ObjectRoomPrior(nn.Module):
    """Presence vectors (B, C) → room logits (B, R)."""

    def __init__(self, config: PriorModelConfig, num_categories: int, num_rooms: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = num_categories
        for h in config.hidden:
            layers += [nn.Linear(width, h), nn.ReLU(), nn.Dropout(config.dropout)]
            width = h
        layers.append(nn.Linear(width, num_rooms))
        self.net = nn.Sequential(*layers)

    def forward(self, presence: torch.Tensor) -> torch.Tensor:
        """Room logits of presence vectors."""
        return self.net(presence)
