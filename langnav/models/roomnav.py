"""The RoomNav base navigator ("go to the kitchen"): the baseline of the Semantically Grounded Navigator.

Per step an LSTM cell reads three inputs, concatenated:

* the **instruction encoding**: word embeddings and an LSTM over the words of the command ("go to
  the kitchen"), its final state projected (:class:`~langnav.models.encoder.InstructionEncoder`,
  unidirectional), computed once per episode;
* the **visual input**: the 36 view features of the panorama mean-pooled into three sectors
  relative to the agent's heading, left ``[-90°, -30°)``, front ``[-30°, 30°)`` and right
  ``[30°, 90°)`` (:func:`sector_pool`; the half behind the agent is not pooled), concatenated
  and passed through one linear layer with a ReLU;
* the **previous action**: the projected feature of the candidate chosen last (panoramic) or a
  learned embedding of the last action id (low-level), as the follower feeds it back.

Actions are scored from the (dropped-out) LSTM state:

* panoramic — a dot product between a projection of the state and each candidate's projected
  feature (its view's feature, its relative geometry and optionally the visited flag), as the
  follower scores candidates; STOP is a learned candidate;
* low-level — a linear layer over the six actions.

Invalid actions are masked to −inf. :meth:`RoomNavigator.step` returns a
:class:`~langnav.models.outputs.StepOutput` whose ``extras`` hold ``options`` (the per-action
features to feed back) and ``state`` (the LSTM's new hidden state, what auxiliary heads such as
current-room detection will read) and ``visual`` (the sector input after its layer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn

from langnav.config import DropoutRate, Width
from langnav.models.encoder import InstructionEncoder
from langnav.models.outputs import StepOutput

NUM_LOW_LEVEL = 6
"""Actions of the low-level action space (STOP, LEFT, RIGHT, UP, DOWN, FORWARD)."""
SECTOR_EDGES_RAD = (-math.pi / 2, -math.pi / 6, math.pi / 6, math.pi / 2)
"""Boundaries of the left / front / right sectors, relative heading in radians (positive = right)."""
NUM_SECTORS = len(SECTOR_EDGES_RAD) - 1


@dataclass
class RoomNavigatorConfig:
    """Sizes of the base navigator (small by default: it trains in minutes on a CPU)."""

    word_dim: Width = 32
    """Word embedding size."""
    instruction_dim: Width = 64
    """Size of the instruction encoding (the encoder LSTM's state)."""
    visual_dim: Width = 64
    """Size of the visual input after its layer over the three pooled sectors."""
    prev_action_dim: Width = 16
    """Size of the previous-action embedding."""
    cand_dim: Width = 64
    """Size candidates are projected to (panoramic)."""
    hidden: Width = 128
    """Navigator LSTM state size."""
    dropout: DropoutRate = 0.2
    """Dropout on words and on the state that scores actions."""
    visited_flag: bool = True
    """Add to each candidate a flag for "already stood there in this episode"."""


def sector_pool(panorama: torch.Tensor, rel_heading: torch.Tensor) -> torch.Tensor:
    """Mean view feature of each sector: panorama (B, 36, D), relative view headings (B, 36) in
    radians wrapped to [-π, π) → (B, 3, D), left / front / right (:data:`SECTOR_EDGES_RAD`).

    With views every 30° each 60° sector holds exactly two headings (six views); an empty sector
    would pool to zeros."""
    edges = torch.tensor(SECTOR_EDGES_RAD, dtype=rel_heading.dtype, device=rel_heading.device)
    member = (rel_heading[:, None, :] >= edges[:-1, None]) & (rel_heading[:, None, :] < edges[1:, None])  # (B, 3, 36)
    weights = member.to(panorama.dtype)
    weights = weights / weights.sum(-1, keepdim=True).clamp(min=1.0)
    return torch.bmm(weights, panorama)


class RoomNavigator(nn.Module):
    """The base navigator (see the module docstring).

    Args:
        config: sizes.
        vocab_size: tokens of the vocabulary (id 0 is padding).
        feature_dim: size of one view's feature.
        candidate_dim: size of one candidate's features beyond its view feature (panoramic).
        action_space: ``"panoramic"`` or ``"low_level"``.
    """

    def __init__(self, config: RoomNavigatorConfig, vocab_size: int, feature_dim: int, candidate_dim: int, action_space: Literal["panoramic", "low_level"] = "panoramic") -> None:
        super().__init__()
        self.config = config
        self.action_space = action_space
        c = config
        self.encoder = InstructionEncoder(vocab_size, c.word_dim, c.instruction_dim, bidirectional=False, dropout=c.dropout)
        self.visual = nn.Sequential(nn.Linear(NUM_SECTORS * feature_dim, c.visual_dim), nn.ReLU())
        if action_space == "panoramic":
            self.cand_proj = nn.Sequential(nn.Linear(feature_dim + candidate_dim, c.cand_dim), nn.ReLU())
            self.stop_embedding = nn.Parameter(torch.zeros(c.cand_dim))
            self.prev_proj = nn.Linear(c.cand_dim, c.prev_action_dim)
            self.cand_score = nn.Linear(c.hidden, c.cand_dim, bias=False)
        else:
            self.prev_embedding = nn.Embedding(NUM_LOW_LEVEL + 1, c.prev_action_dim)  # + a start token
            self.logits = nn.Linear(c.hidden, NUM_LOW_LEVEL)
        self.cell = nn.LSTMCell(c.instruction_dim + c.visual_dim + c.prev_action_dim, c.hidden)
        self.drop = nn.Dropout(c.dropout)

    def encode(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """Instruction encodings (B, instruction_dim) of padded token ids (B, L)."""
        _, _, (h, _) = self.encoder(tokens, lengths)
        return h

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The LSTM state before an episode's first step."""
        zeros = torch.zeros(batch, self.config.hidden)
        return zeros, zeros.clone()

    def start_action(self, batch: int) -> torch.Tensor:
        """The previous-action input of the first step."""
        if self.action_space == "panoramic":
            return torch.zeros(batch, self.config.cand_dim)
        return torch.full((batch,), NUM_LOW_LEVEL, dtype=torch.long)

    def step(
        self,
        instruction: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
        prev_action: torch.Tensor,
        panorama: torch.Tensor,
        rel_heading: torch.Tensor,
        cand: torch.Tensor,
        action_mask: torch.Tensor,
    ) -> StepOutput:
        """One decision.

        Args:
            instruction: (B, instruction_dim) from :meth:`encode`.
            state: the LSTM's (h, c), each (B, hidden).
            prev_action: (B, cand_dim) feature of the last candidate (``extras["options"]`` at the
                action taken) or (B,) last action id; :meth:`start_action` at the first step.
            panorama: (B, 36, D) view features; rel_heading: (B, 36) view headings relative to
                the agent's, radians in [-π, π).
            cand: (B, K, D + C) candidate features (panoramic; ignored for low-level).
            action_mask: (B, A) valid actions; A = K + 1 (STOP first) or 6.

        Returns:
            logits (B, A) with invalid actions at −inf, the new (h, c), and extras ``options``
            (B, A, cand_dim; empty for low-level), ``state`` (B, hidden) and ``visual``.
        """
        visual = self.visual(sector_pool(panorama, rel_heading).flatten(1))
        if self.action_space == "panoramic":
            prev = self.prev_proj(prev_action)
        else:
            prev = self.prev_embedding(prev_action)
        h, c = self.cell(torch.cat([instruction, visual, prev], dim=-1), state)
        out = self.drop(h)
        if self.action_space == "panoramic":
            cands = self.cand_proj(cand)
            options = torch.cat([self.stop_embedding.expand(cands.shape[0], 1, -1), cands], dim=1)
            logits = torch.bmm(options, self.cand_score(out).unsqueeze(2)).squeeze(2)
        else:
            options = torch.empty(0, device=h.device)
            logits = self.logits(out)
        logits = logits.masked_fill(~action_mask, float("-inf"))
        return StepOutput(logits, (h, c), extras={"options": options, "state": h, "visual": visual})
