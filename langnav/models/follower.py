"""The follower: seq2seq LSTM with attention (Anderson et al. 2018; Fried et al. 2018; thesis ch. 3).

Per step the decoder attends over the 36-view panorama with its previous state, feeds the attended
view feature and the *previous-action embedding* to an LSTM cell, attends over the instruction and
scores actions:

* panoramic — a dot product between the attended state and each candidate's projected feature
  (its view's feature + its relative geometry); STOP is a learned candidate;
* low-level — a linear layer over the six actions of :class:`~langnav.env.LowLevelAction`.

The previous-action embedding (size ``prev_action_dim``) is the projected feature of the candidate
chosen last (panoramic) or a learned embedding of the last action id (low-level).
Invalid actions are masked to −inf.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import torch
from torch import nn

from langnav.config import DropoutRate, Range, Width
from langnav.models.encoder import InstructionEncoder, SoftAttention
from langnav.models.outputs import StepOutput

NUM_LOW_LEVEL = 6


@dataclass
class FollowerConfig:
    """Architecture of the follower."""

    action_space: Literal["panoramic", "low_level"] = "panoramic"
    """``"panoramic"`` or ``"low_level"``."""
    word_dim: Width = 128
    """Word embedding size (overridden by pretrained vectors' size)."""
    hidden: Width = 256
    """Encoder context and decoder state size."""
    bidirectional: bool = True
    """Bidirectional instruction encoder."""
    prev_action_dim: Width = 32
    """Size of the previous-action embedding (the thesis compares 32, 200, 500, 800)."""
    view_dim: Width = 128
    """Size views and candidates are projected to."""
    dropout: DropoutRate = 0.5
    """Dropout on words, context and the attended state."""
    feature_dropout: DropoutRate = 0.2
    """Dropout on visual features."""
    visited_flag: bool = True
    """Add to each candidate a flag for "already stood there in this episode" (the agent's own
    memory of its path; it helps most when the features cannot tell places apart)."""
    graph_map: bool = False
    """Global action space over a map of the explored graph (:class:`~langnav.env.graph_map.GraphMapEnv`):
    the candidates are every viewpoint visited or seen so far (the current neighbours first), the
    env walks the shortest known path to the chosen one, and each candidate carries a flag "a
    neighbour of where I stand" (its distance is the known-path distance)."""
    map_size: Annotated[int, Range(ge=1, le=256)] = 32
    """Most map candidates per decision with ``graph_map`` (at least the world's largest degree)."""
    known_graph: bool = False
    """The pre-explored setting: the building's navigation graph is known, and each candidate also
    carries what lies beyond it (:mod:`langnav.env.known_graph`). Results with it are not
    single-run results of an agent that knows only what it has seen."""
    seen_beyond: bool = False
    """Each candidate also carries what lies beyond it among the viewpoints visible from where the
    agent stands (:mod:`langnav.env.seen_beyond`); still an agent that knows only what it has seen."""
    progress_monitor: bool = False
    """A progress-monitor head (Ma et al. 2019): from the instruction-attended context and the
    state it predicts the normalised progress towards the goal, 1 − d_t / d_0, in [−1, 1]
    (``extras["progress"]``); trained as the ``progress`` loss term."""


class Follower(nn.Module):
    """Instruction follower over a feature store's panorama and candidates (see module docstring)."""

    def __init__(
        self,
        config: FollowerConfig,
        vocab_size: int,
        feature_dim: int,
        candidate_dim: int,
        *,
        embeddings: torch.Tensor | None = None,
        freeze_embeddings: bool = False,
        critic: bool = False,
    ) -> None:
        super().__init__()
        self.config = config
        c = config
        word_dim = embeddings.shape[1] if embeddings is not None else c.word_dim
        self.encoder = InstructionEncoder(
            vocab_size, word_dim, c.hidden, bidirectional=c.bidirectional, dropout=c.dropout,
            embeddings=embeddings, freeze_embeddings=freeze_embeddings,
        )
        angle_dim = 4
        self.view_proj = nn.Sequential(nn.Linear(feature_dim + angle_dim, c.view_dim), nn.ReLU())
        self.cand_proj = nn.Sequential(nn.Linear(feature_dim + candidate_dim, c.view_dim), nn.ReLU())
        self.feat_drop = nn.Dropout(c.feature_dropout)
        self.view_attn = SoftAttention(c.hidden, c.view_dim)
        if c.action_space == "panoramic":
            self.prev_proj = nn.Linear(c.view_dim, c.prev_action_dim)
            self.stop_embedding = nn.Parameter(torch.zeros(c.view_dim))
        else:
            self.prev_embedding = nn.Embedding(NUM_LOW_LEVEL + 1, c.prev_action_dim)  # + start token
            self.logits = nn.Linear(c.hidden, NUM_LOW_LEVEL)
        self.cell = nn.LSTMCell(c.prev_action_dim + c.view_dim, c.hidden)
        self.text_attn = SoftAttention(c.hidden, c.hidden)
        self.attn_out = nn.Linear(2 * c.hidden, c.hidden)
        self.drop = nn.Dropout(c.dropout)
        self.cand_score = nn.Linear(c.hidden, c.view_dim, bias=False)
        # A value head (IL + RL stages) and the progress monitor read the attended state.
        self.critic = nn.Sequential(nn.Linear(c.hidden, c.hidden // 2), nn.ReLU(), nn.Linear(c.hidden // 2, 1)) if critic else None
        self.progress = nn.Linear(2 * c.hidden, 1) if c.progress_monitor else None

    def encode(self, tokens: torch.Tensor, lengths: torch.Tensor):
        """Encode instructions: (context, mask, initial state)."""
        return self.encoder(tokens, lengths)

    def start_action(self, batch: int, device: torch.device | None = None) -> torch.Tensor:
        """The previous-action input of the first step."""
        if self.config.action_space == "panoramic":
            return torch.zeros(batch, self.config.view_dim, device=device)
        return torch.full((batch,), NUM_LOW_LEVEL, dtype=torch.long, device=device)

    def step(
        self,
        ctx: torch.Tensor,
        ctx_mask: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
        prev_action: torch.Tensor,
        panorama: torch.Tensor,
        view_angles: torch.Tensor,
        cand: torch.Tensor,
        action_mask: torch.Tensor,
    ) -> StepOutput:
        """One decoding step.

        Args:
            panorama: (B, 36, D) view features; view_angles: (B, 36, 4) relative view directions.
            cand: (B, K, D + C) candidate features (panoramic; ignored for low-level).
            action_mask: (B, A) valid actions; A = K + 1 (STOP first) or 6.
            prev_action: projected feature of the last candidate (B, view_dim) or last action id (B,).

        Returns:
            logits (B, A) with invalid actions at −inf, the new (h, c) state, and extras
            ``options``: the per-action projected features (B, A, view_dim) to feed back as the
            next previous action (panoramic; an empty tensor for low-level), ``attended``: the
            instruction-attended state (B, hidden) that auxiliary heads read, and with the
            progress monitor ``progress`` (B,) in [−1, 1]. ``value`` (B,) when built with a critic.
        """
        h, c = state
        views = self.view_proj(torch.cat([panorama, view_angles], dim=-1))
        seen, _ = self.view_attn(h, views)
        seen = self.feat_drop(seen)  # dropping the attended view, not all 36, is as regularising and far cheaper
        if self.config.action_space == "panoramic":
            prev = self.prev_proj(prev_action)
        else:
            prev = self.prev_embedding(prev_action)
        h, c = self.cell(torch.cat([prev, seen], dim=-1), (h, c))
        attended, _ = self.text_attn(h, ctx, ctx_mask)
        h_tilde = self.drop(torch.tanh(self.attn_out(torch.cat([attended, h], dim=-1))))
        if self.config.action_space == "panoramic":
            cands = self.feat_drop(self.cand_proj(cand))
            stop = self.stop_embedding.expand(cands.shape[0], 1, -1)
            options = torch.cat([stop, cands], dim=1)
            logits = torch.bmm(options, self.cand_score(h_tilde).unsqueeze(2)).squeeze(2)
        else:
            options = torch.empty(0, device=h.device)
            logits = self.logits(h_tilde)
        logits = logits.masked_fill(~action_mask, float("-inf"))
        extras = {"options": options, "attended": h_tilde}
        if self.progress is not None:
            extras["progress"] = torch.tanh(self.progress(torch.cat([attended, h], dim=-1))).squeeze(1)
        value = self.critic(h_tilde).squeeze(1) if self.critic is not None else None
        return StepOutput(logits, (h, c), value=value, extras=extras)
