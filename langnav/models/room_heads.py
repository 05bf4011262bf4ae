"""The heads of the Semantically Grounded Navigator (SGN) beside its base navigator.

Common sense (CP, about house layouts):

* :class:`RoomSequenceDecoder` (**CP_RS**) — an LSTM that writes the room sequence of the route
  *backwards*, target room first ("kitchen, hallway, living room"), then an end token. Its first
  state comes from the instruction encoding and the first step's visual input (it has to know
  where the agent starts to end there). Trained teacher-forced on the shortest path's room
  sequence; at evaluation it decodes greedily. The navigator attends over its states.
* the next-room head (**CP_Nxt**) — a linear layer that predicts, every step, the type of the next
  room on the shortest path (part of :class:`~langnav.models.roomnav.RoomNavigator`).

Semantic grounding (SG, what the agent sees):

* :class:`RoomRecognizer` (**RE**) — a separate MLP on the panorama: the mean of all 36 views and
  the left / front / right sector means (:func:`~langnav.models.roomnav.sector_pool`), two hidden
  layers, then four heads over the room types: the current room (one label) and the room types
  seen to the left, to the front and to the right (several labels each). It is trained by its own
  loss only: what it feeds the navigator is detached.
* current-room detection (**SG_CRD**) — multi-label room types of where the agent stands, from the
  navigator's stage-1 state (:class:`~langnav.models.roomnav.RoomNavigator`).
* :class:`PassedRoomQuestion` (**SG_PN**) — "did you pass a <room>?" answered yes / no from the
  last stage-1 state and the question's room name, embedded with the navigator's own word
  embeddings (mean over the name's words), so answering it shapes the room words' embeddings.
"""

from __future__ import annotations

import torch
from torch import nn

SECTORS = ("left", "front", "right")
"""The sectors the room recognizer labels beside the current room."""


class RoomRecognizer(nn.Module):
    """RE: panorama features → logits (B, 4, T): current room, then the left / front / right sectors.

    Args:
        feature_dim: size D of a view's feature.
        num_types: room types T.
        hidden: width of the two hidden layers.
        dropout: dropout after each hidden layer.
    """

    def __init__(self, feature_dim: int, num_types: int, hidden: int, dropout: float = 0.1) -> None:
        super().__init__()
        self.num_types = num_types
        self.body = nn.Sequential(
            nn.Linear(4 * feature_dim, hidden), nn.ReLU(), nn.Dropout(dropout),
            nn.Linear(hidden, hidden), nn.ReLU(), nn.Dropout(dropout),
        )  # fmt: skip
        self.heads = nn.Linear(hidden, 4 * num_types)

    def forward(self, whole: torch.Tensor, sectors: torch.Tensor) -> torch.Tensor:
        """Logits (B, 4, T) from the mean of all views (B, D) and the sector means (B, 3, D)."""
        x = torch.cat([whole, sectors.flatten(1)], dim=-1)
        return self.heads(self.body(x)).view(-1, 4, self.num_types)

    @staticmethod
    def beliefs(logits: torch.Tensor) -> torch.Tensor:
        """What the navigator reads (B, 4T): softmax over the current room, sigmoid per sector label."""
        return torch.cat([logits[:, 0].softmax(-1), logits[:, 1:].sigmoid().flatten(1)], dim=-1)


class RoomSequenceDecoder(nn.Module):
    """CP_RS: the route's room sequence, target first, written by an LSTM (see the module docstring).

    Token ids: room type ids ``0..T-1``, ``T`` = end of sequence, ``T + 1`` = start (input only).

    Args:
        context_dim: size of the conditioning vector (instruction encoding and first visual input).
        num_types: room types T.
        room_dim: size of the room-token embedding.
        hidden: LSTM state size (also the size of the states the navigator attends over).
        max_length: most rooms written (the end token not counted).
    """

    def __init__(self, context_dim: int, num_types: int, room_dim: int, hidden: int, max_length: int) -> None:
        super().__init__()
        self.num_types = num_types
        self.end = num_types
        self.start = num_types + 1
        self.max_length = max_length
        self.embedding = nn.Embedding(num_types + 2, room_dim)
        self.init_h = nn.Linear(context_dim, hidden)
        self.init_c = nn.Linear(context_dim, hidden)
        self.cell = nn.LSTMCell(room_dim, hidden)
        self.out = nn.Linear(hidden, num_types + 1)

    def forward(self, context: torch.Tensor, targets: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Decode from ``context`` (B, context_dim).

        With ``targets`` (B, L) token ids (rooms then the end token, ``-1`` padding) the decoder
        is teacher forced for L steps; without, it decodes greedily for ``max_length + 1`` steps.

        Returns states (B, L, hidden), logits (B, L, T + 1) and a mask (B, L) of the positions up
        to and including each sequence's end token (what the navigator may attend over)."""
        h = torch.tanh(self.init_h(context))
        c = torch.tanh(self.init_c(context))
        batch = context.shape[0]
        token = torch.full((batch,), self.start, dtype=torch.long, device=context.device)
        steps = targets.shape[1] if targets is not None else self.max_length + 1
        states, logits = [], []
        for k in range(steps):
            h, c = self.cell(self.embedding(token), (h, c))
            step_logits = self.out(h)
            states.append(h)
            logits.append(step_logits)
            token = targets[:, k].clamp(min=0) if targets is not None else step_logits.argmax(-1)
        states_t, logits_t = torch.stack(states, 1), torch.stack(logits, 1)
        if targets is not None:
            mask = targets >= 0
        else:
            ended = logits_t.argmax(-1) == self.end
            # a position is kept up to and including the first end token
            mask = (ended.long().cumsum(1) - ended.long()) == 0
        return states_t, logits_t, mask


class PassedRoomQuestion(nn.Module):
    """SG_PN: logit of "yes" to "did you pass a <room>?" from a state and the room name's embedding."""

    def __init__(self, state_dim: int, word_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(state_dim + word_dim, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, state: torch.Tensor, question: torch.Tensor) -> torch.Tensor:
        """Logits (B,) from states (B, state_dim) and question embeddings (B, word_dim)."""
        return self.net(torch.cat([state, question], dim=-1)).squeeze(-1)
