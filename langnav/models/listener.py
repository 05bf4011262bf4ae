"""The referring-expression listener: which candidate object does an expression mean?

Two branches into one joint space (Mao et al. 2016; Yu et al. 2017's listener without context):

* **language**: word embeddings (learned, or initialised from given vectors such as GloVe's), a 2-layer LSTM over the
  expression, its top layer's state after the last word, then Dense–ReLU–Dense;
* **vision**: per candidate its visual feature and its 5-d location ``[x1/W, y1/H, x2/W, y2/H,
  wh/WH]`` concatenated, then Dense–ReLU–Dense.

Both are L2-normalised; the score of a candidate is their cosine. :meth:`Listener.scores` returns
(B, K) cosines for scenes of any candidate count padded to K (padding at −inf); the losses in
:mod:`langnav.tasks.refexp.losses` scale them (softmax cross-entropy) or compare them (hinge).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from langnav.config import DropoutRate, Width


@dataclass
class ListenerConfig:
    """Sizes of the listener."""

    word_dim: Width = 64
    """Word embedding size (with pretrained embeddings, e.g. the refexp task's ``text.embeddings: glove``,
    their size: 50)."""
    lstm_dim: Width = 128
    """State size of each of the two LSTM layers."""
    joint_dim: Width = 128
    """Size of the joint space (and of each branch's hidden layer)."""
    dropout: DropoutRate = 0.2
    """Dropout on the words and inside each branch."""


class Listener(nn.Module):
    """Expression and candidates → cosine scores (see the module docstring)."""

    def __init__(self, config: ListenerConfig, vocab_size: int, visual_dim: int, location_dim: int = 5, embeddings: torch.Tensor | None = None) -> None:
        super().__init__()
        c = config
        word_dim = embeddings.shape[1] if embeddings is not None else c.word_dim
        self.embedding = nn.Embedding(vocab_size, word_dim, padding_idx=0)
        if embeddings is not None:
            with torch.no_grad():
                self.embedding.weight.copy_(embeddings)
        self.lstm = nn.LSTM(word_dim, c.lstm_dim, num_layers=2, batch_first=True, dropout=c.dropout)
        self.drop = nn.Dropout(c.dropout)
        self.language = nn.Sequential(nn.Linear(c.lstm_dim, c.joint_dim), nn.ReLU(), nn.Dropout(c.dropout), nn.Linear(c.joint_dim, c.joint_dim))
        self.vision = nn.Sequential(nn.Linear(visual_dim + location_dim, c.joint_dim), nn.ReLU(), nn.Dropout(c.dropout), nn.Linear(c.joint_dim, c.joint_dim))

    def encode_expressions(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """(B, J) unit vectors of padded expressions (B, L) with their lengths (B,)."""
        out, _ = self.lstm(self.drop(self.embedding(tokens)))
        last = out[torch.arange(len(lengths), device=out.device), (lengths - 1).clamp(min=0)]
        return F.normalize(self.language(last), dim=-1)

    def encode_candidates(self, visual: torch.Tensor, location: torch.Tensor) -> torch.Tensor:
        """(B, K, J) unit vectors of candidates (B, K, Dv) at locations (B, K, 5)."""
        return F.normalize(self.vision(torch.cat([visual, location], dim=-1)), dim=-1)

    def scores(self, tokens: torch.Tensor, lengths: torch.Tensor, visual: torch.Tensor, location: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, K) cosine of each candidate with its scene's expression, −inf at padding."""
        e = self.encode_expressions(tokens, lengths)
        v = self.encode_candidates(visual, location)
        return torch.einsum("bj,bkj->bk", e, v).masked_fill(~mask, float("-inf"))
