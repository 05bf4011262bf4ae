"""A recurrent actor-critic over navigation candidates, for goal-directed tasks trained on-policy.

Per step every candidate (its relative geometry, the visited flag and its bearing relative to the
goal) is embedded by an MLP; the goal (distance and bearing relative to the agent, or any goal vector) and the
embedding of the action taken last enter a GRU or LSTM cell. Actions are scored against its state:

* panoramic — a bilinear score of each candidate's embedding; STOP from the state and the goal;
* low-level — a linear layer over the six actions (the candidates still inform the state).

The critic is a linear head on the state. Invalid actions are masked to −inf.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn
from torch.nn import functional as F

from langnav.config import Width
from langnav.models.outputs import StepOutput
from langnav.models.recurrent_scan import scan


@dataclass
class CandidatePolicyConfig:
    """Sizes of :class:`CandidatePolicy`."""

    hidden: Width = 128
    """GRU state and embedding size."""
    action_space: Literal["panoramic", "low_level"] = "panoramic"
    """``"panoramic"`` or ``"low_level"``."""
    recurrent: Literal["gru", "lstm"] = "gru"
    """The recurrent cell. An LSTM's (h, c) travel as one (B, 2·hidden) tensor, so rollouts keep
    one state tensor either way; the heads read h."""


class CandidatePolicy(nn.Module):
    """Recurrent actor-critic over candidates (see the module docstring).

    Args:
        config: sizes and action space.
        cand_dim: size of one candidate's features; goal_dim: size of the goal vector.
        num_actions: 6 for the low-level space (ignored for panoramic).
    """

    def __init__(self, config: CandidatePolicyConfig, cand_dim: int, goal_dim: int, num_actions: int = 6) -> None:
        super().__init__()
        self.config = config
        h = config.hidden
        self.cand = nn.Sequential(nn.Linear(cand_dim, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU())
        self.goal = nn.Sequential(nn.Linear(goal_dim, h), nn.ReLU())
        self.cell = nn.LSTMCell(3 * h, h) if config.recurrent == "lstm" else nn.GRUCell(3 * h, h)
        self.stop_prev = nn.Parameter(torch.zeros(h))
        self.start_prev = nn.Parameter(torch.zeros(h))
        self.query = nn.Linear(h, h)
        self.stop = nn.Sequential(nn.Linear(2 * h, h), nn.ReLU(), nn.Linear(h, 1))
        self.low_level = nn.Linear(2 * h, num_actions) if config.action_space == "low_level" else None
        self.action_embedding = nn.Embedding(num_actions, h) if self.low_level is not None else None
        self.critic = nn.Sequential(nn.Linear(2 * h, h), nn.ReLU(), nn.Linear(h, 1))

    def initial_state(self, batch: int) -> torch.Tensor:
        """The recurrent state before an episode's first step (B, hidden; LSTM: B, 2·hidden)."""
        return torch.zeros(batch, self.config.hidden * (2 if self.config.recurrent == "lstm" else 1), device=self.start_prev.device)

    def initial_prev(self, batch: int) -> torch.Tensor:
        """The previous-action input of an episode's first step (B, hidden)."""
        return self.start_prev.expand(batch, -1)

    def forward(self, hidden: torch.Tensor, prev: torch.Tensor, cand: torch.Tensor, cand_mask: torch.Tensor, goal: torch.Tensor, action_mask: torch.Tensor, **extra: torch.Tensor) -> StepOutput:
        """One decision.

        Args:
            hidden: (B, H) state; prev: (B, H) embedding of the last action (``extras["options"]``
                of the last step, gathered at the action taken, or :meth:`initial_prev`).
            cand: (B, K, cand_dim); cand_mask: (B, K); goal: (B, goal_dim); action_mask: (B, A);
                ``extra``: further inputs a subclass's :meth:`_encode` reads (e.g. scene-graph nodes).

        Returns:
            logits, the new state, the value, and ``extras["options"]`` (B, A, H): each action's
            embedding (STOP first), to feed back as ``prev``.
        """
        c, g, pooled, value_bias = self._encode(cand, cand_mask, goal, **extra)
        h, hidden = self._step(torch.cat([g, pooled, prev], -1), hidden)
        logits, value = self._heads(h, g, c, action_mask, value_bias)
        return StepOutput(logits, hidden, value, {"options": self._options(c)})

    def _step(self, x: torch.Tensor, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One recurrent step: the heads' input h and the new state (an LSTM's (h, c) as one tensor)."""
        return self._recur(self._project(x), hidden)

    def _project(self, x: torch.Tensor) -> torch.Tensor:
        """The cell's input projection ``W_ih x + b_ih``, over any leading dims (a sequence's in one
        matrix product, ahead of its recurrence)."""
        return F.linear(x, self.cell.weight_ih, self.cell.bias_ih)

    def _recur(self, xw: torch.Tensor, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest of one step of ``self.cell`` (torch's gate order and formulas) from the
        projected input ``xw``: the heads' input h and the new state."""
        cell = self.cell
        if self.config.recurrent == "lstm":
            h, c_state = hidden.chunk(2, dim=-1)
            i, f, g, o = (xw + F.linear(h, cell.weight_hh, cell.bias_hh)).chunk(4, dim=-1)
            c_state = torch.sigmoid(f) * c_state + torch.sigmoid(i) * torch.tanh(g)
            h = torch.sigmoid(o) * torch.tanh(c_state)
            return h, torch.cat([h, c_state], -1)
        x_r, x_z, x_n = xw.chunk(3, dim=-1)
        h_r, h_z, h_n = F.linear(hidden, cell.weight_hh, cell.bias_hh).chunk(3, dim=-1)
        r, z = torch.sigmoid(x_r + h_r), torch.sigmoid(x_z + h_z)
        n = torch.tanh(x_n + r * h_n)
        hidden = (1 - z) * n + z * hidden
        return hidden, hidden

    def _encode(self, cand: torch.Tensor, cand_mask: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Candidate embeddings (masked), goal embedding, the mean candidate and a term added to
        the value (None here; subclasses may add one), over any leading dims."""
        c = self._embed_candidates(cand, cand_mask)
        pooled = c.sum(-2) / cand_mask.sum(-1, keepdim=True).clamp(min=1)
        return c, self.goal(goal), pooled, None

    def _embed_candidates(self, cand: torch.Tensor, cand_mask: torch.Tensor) -> torch.Tensor:
        """The candidate MLP over the valid candidates only, zeros in the empty slots (what
        ``self.cand(cand) * mask`` gives, without the MLP on the slots a viewpoint does not fill:
        most of the K, and most of the update's cost besides the recurrent cell)."""
        out = cand.new_zeros(*cand.shape[:-1], self.config.hidden)
        out[cand_mask] = self.cand(cand[cand_mask])
        return out

    def _heads(self, h: torch.Tensor, g: torch.Tensor, c: torch.Tensor, action_mask: torch.Tensor, value_bias: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Masked action logits and the value from the state (plus ``value_bias``), over any leading dims."""
        hg = torch.cat([h, g], -1)
        if self.low_level is None:
            scores = (c * self.query(h).unsqueeze(-2)).sum(-1)
            logits = torch.cat([self.stop(hg), scores], -1)
        else:
            logits = self.low_level(hg)
        value = self.critic(hg).squeeze(-1)
        return logits.masked_fill(~action_mask, float("-inf")), value if value_bias is None else value + value_bias

    def _options(self, c: torch.Tensor) -> torch.Tensor:
        """Each action's embedding (STOP first), the next step's ``prev`` once gathered."""
        if self.action_embedding is None:
            return torch.cat([self.stop_prev.expand(*c.shape[:-2], 1, -1), c], -2)
        return self.action_embedding.weight.expand(*c.shape[:-2], -1, -1)

    def forward_sequence(
        self, hidden: torch.Tensor, prev: torch.Tensor, actions: torch.Tensor, starts: torch.Tensor, *, cand: torch.Tensor, cand_mask: torch.Tensor, goal: torch.Tensor, action_mask: torch.Tensor,
        **extra: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Logits (T, n, A) and values (T, n) of ``T`` steps of ``n`` agents taking ``actions``, as
        :meth:`forward` step by step gives them, with the state and previous action reset where
        ``starts`` (T, n) is set. Everything but the recurrent cell runs batched over the steps.

        Args:
            hidden, prev: the state and previous-action input before step 0.
            actions, starts: (T, n); the inputs as :meth:`forward`'s with a leading T.
        """
        c, g, pooled, value_bias = self._encode(cand, cand_mask, goal, **extra)
        options = self._options(c)
        taken = options.gather(2, actions[..., None, None].expand(-1, -1, 1, options.shape[-1])).squeeze(2)
        prevs = torch.cat([prev.unsqueeze(0), taken[:-1]], 0)
        first = starts.unsqueeze(-1)
        prevs = torch.where(first, self.initial_prev(1), prevs)
        xw = self._project(torch.cat([g, pooled, prevs], -1))
        states = scan(self.config.recurrent, xw, hidden, starts, self.cell.weight_hh, self.cell.bias_hh)  # zero state at starts
        return self._heads(states, g, c, action_mask, value_bias)
