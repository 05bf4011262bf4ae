"""A recurrent actor-critic over navigation candidates that reads a request in words: the
end-to-end baseline of the ``find`` task (:mod:`langnav.tasks.find.policy`).

It is :class:`~langnav.models.policy.CandidatePolicy` with the goal given as words instead of a
category: a GRU over the request's token embeddings gives one vector ``r``, which

* conditions every candidate's embedding (FiLM: ``c · (1 + γ(r)) + β(r)``), so that what a view
  shows (the categories and colours in it) can be matched against what was asked for, and
* conditions the goal embedding the same way (the pose relative to the start and what the whole
  panorama shows), then joins it; it enters the recurrent state and the STOP and value heads.

Everything else — the recurrent cell, the bilinear candidate scores, STOP, the critic, the
previous-action input — is the base class's, so the on-policy trainer and the rollout code run it
unchanged; the tokens travel as the extra inputs ``tokens`` (…, L) and ``lengths`` (…). Each step
returns the request vector as ``extras["request"]``; a caller that steps the same requests again
(the imitation loss) passes it back as ``request`` instead of the tokens, so that each request is
read once per episode and its gradient flows through the reader once.
"""

from __future__ import annotations

import torch
from torch import nn

from langnav.models.policy import CandidatePolicy, CandidatePolicyConfig


class RequestPolicy(CandidatePolicy):
    """:class:`CandidatePolicy` conditioned on a request in words (module docstring).

    Args:
        config: sizes and action space; cand_dim, goal_dim, num_actions as the base class.
        vocab_size: tokens of the request vocabulary (``<PAD>`` = 0); word_dim: their embedding size.
    """

    def __init__(self, config: CandidatePolicyConfig, cand_dim: int, goal_dim: int, vocab_size: int, num_actions: int = 6, word_dim: int = 64) -> None:
        super().__init__(config, cand_dim, goal_dim, num_actions)
        h = config.hidden
        self.words = nn.Embedding(vocab_size, word_dim, padding_idx=0)
        self.reader = nn.GRU(word_dim, h, batch_first=True)
        self.film = nn.Linear(h, 4 * h)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)
        self.to_goal = nn.Sequential(nn.Linear(h, h), nn.ReLU())

    def read(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """(…, hidden) the request vector of token ids (…, L) whose first ``lengths`` are words."""
        lead, L = tokens.shape[:-1], tokens.shape[-1]
        flat = torch.cat([tokens.reshape(-1, L), lengths.reshape(-1, 1).to(tokens.dtype)], -1)
        # A request stays the same through its episode: each distinct one is read once.
        unique, inverse = torch.unique(flat, dim=0, return_inverse=True)
        out, _ = self.reader(self.words(unique[:, :L]))
        last = (unique[:, L].clamp(min=1, max=L) - 1).long()
        return out[torch.arange(len(unique), device=out.device), last][inverse].reshape(*lead, -1)

    def forward(self, hidden, prev, cand, cand_mask, goal, action_mask, tokens=None, lengths=None, request=None):
        """The base class's step, reading the request from ``tokens`` and ``lengths`` or taking the
        vector ``request`` (B, hidden) a previous step returned; ``extras["request"]`` is that vector."""
        request = self._request(tokens, lengths, request)
        out = super().forward(hidden, prev, cand, cand_mask, goal, action_mask, request=request)
        out.extras["request"] = request
        return out

    def _request(self, tokens, lengths, request):
        """``request`` if given, else the tokens read (:meth:`read`)."""
        if request is not None:
            return request
        if tokens is None or lengths is None:
            raise ValueError("RequestPolicy reads the request: give tokens and lengths (or the request vector of an earlier step)")
        return self.read(tokens, lengths)

    def _encode(self, cand, cand_mask, goal, tokens=None, lengths=None, request=None):
        r = self._request(tokens, lengths, request)
        gamma, beta, gamma_g, beta_g = self.film(r).chunk(4, dim=-1)
        c = self.cand(cand)
        c = (c * (1 + gamma.unsqueeze(-2)) + beta.unsqueeze(-2)) * cand_mask.unsqueeze(-1)
        pooled = c.sum(-2) / cand_mask.sum(-1, keepdim=True).clamp(min=1)
        return c, self.goal(goal) * (1 + gamma_g) + beta_g + self.to_goal(r), pooled, None
