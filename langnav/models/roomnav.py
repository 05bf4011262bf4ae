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
features to feed back), ``state`` (the LSTM's new hidden state) and ``visual`` (the sector input
after its layer), and the outputs of the heads that are switched on.

The heads of the Semantically Grounded Navigator (:mod:`langnav.models.room_heads`; each a config
switch, all off in the baseline) make a step **two-staged**:

1. stage 1 runs the LSTM cell on the base inputs with the *head slot* zeroed — the slot that holds
   the recognizer's beliefs (RE, ``4T`` values) and the next-room prediction (CP_Nxt, ``T``
   values). Its state ``h1`` feeds current-room detection (SG_CRD, ``extras["crd_logits"]``),
   the next-room head (CP_Nxt, from ``h1`` and the instruction, ``extras["next_logits"]``) and,
   at the end of an episode, the passed-room question (SG_PN, :meth:`RoomNavigator.passed_logits`);
   ``extras["stage1"]`` is ``h1``. So the SG heads train the navigator itself to ground what it sees;
2. stage 2 runs the same cell from the same previous state with the slot filled (RE's beliefs
   detached, CP_Nxt's softmax) and gives the state that acts and is carried on.

With no head that fills the slot the two stages coincide and one pass is made. With CP_RS
(:meth:`RoomNavigator.plan`, once per episode) actions are scored from ``[h_t, attention of h_t over
the decoder's states]`` instead of ``h_t``. RE's logits are ``extras["re_logits"]`` (B, 4, T).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import torch
from torch import nn

from langnav.config import DropoutRate, Range, Width
from langnav.models.encoder import InstructionEncoder, SoftAttention
from langnav.models.outputs import StepOutput
from langnav.models.room_heads import PassedRoomQuestion, RoomRecognizer, RoomSequenceDecoder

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
    cp_next: bool = False
    """CP_Nxt: predict the next room type on the shortest path every step and feed it to stage 2."""
    cp_rs: bool = False
    """CP_RS: decode the room sequence backwards from the target; actions attend over its states."""
    re: bool = False
    """RE: the separate room recognizer on the panorama; its beliefs feed stage 2."""
    sg_crd: bool = False
    """SG_CRD: multi-label current-room detection from the stage-1 state, every step."""
    sg_pn: bool = False
    """SG_PN: answer "did you pass a <room>?" from the last stage-1 state."""
    re_hidden: Width = 128
    """Width of the room recognizer's two hidden layers."""
    room_dim: Width = 32
    """Room-token embedding size of the room-sequence decoder."""
    rs_hidden: Width = 64
    """State size of the room-sequence decoder."""
    max_rooms: Annotated[int, Range(ge=2, le=32)] = 8
    """Most rooms the room-sequence decoder writes (longer sequences are cut, keeping the target end)."""
    question_hidden: Width = 64
    """Hidden width of the passed-room question head."""

    @property
    def heads(self) -> list[str]:
        """Names of the heads switched on (the config keys above)."""
        return [h for h in ("cp_next", "cp_rs", "re", "sg_crd", "sg_pn") if getattr(self, h)]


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
        room_tokens: (T, W) token ids of each room type's name (0-padded), needed by the heads:
            T is the number of room types, and SG_PN embeds its question from these words.
    """

    def __init__(
        self,
        config: RoomNavigatorConfig,
        vocab_size: int,
        feature_dim: int,
        candidate_dim: int,
        action_space: Literal["panoramic", "low_level"] = "panoramic",
        room_tokens: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        self.action_space = action_space
        c = config
        if c.heads and room_tokens is None:
            raise ValueError(f"the heads {', '.join(c.heads)} need the room types' tokens (room_tokens)")
        T = 0 if room_tokens is None else int(room_tokens.shape[0])
        self.num_types = T
        if room_tokens is not None:
            self.register_buffer("room_tokens", room_tokens.long().clone(), persistent=False)  # from the vocabulary, not learnt
        self.encoder = InstructionEncoder(vocab_size, c.word_dim, c.instruction_dim, bidirectional=False, dropout=c.dropout)
        self.visual = nn.Sequential(nn.Linear(NUM_SECTORS * feature_dim, c.visual_dim), nn.ReLU())
        self.recognizer = RoomRecognizer(feature_dim, T, c.re_hidden) if c.re else None
        self.decoder = RoomSequenceDecoder(c.instruction_dim + c.visual_dim, T, c.room_dim, c.rs_hidden, c.max_rooms) if c.cp_rs else None
        self.plan_attention = SoftAttention(c.hidden, c.rs_hidden) if c.cp_rs else None
        self.slot_dim = (4 * T if c.re else 0) + (T if c.cp_next else 0)
        self.next_head = nn.Linear(c.hidden + c.instruction_dim, T) if c.cp_next else None
        self.crd_head = nn.Linear(c.hidden, T) if c.sg_crd else None
        self.question = PassedRoomQuestion(c.hidden, c.word_dim, c.question_hidden) if c.sg_pn else None
        score_in = c.hidden + (c.rs_hidden if c.cp_rs else 0)
        if action_space == "panoramic":
            self.cand_proj = nn.Sequential(nn.Linear(feature_dim + candidate_dim, c.cand_dim), nn.ReLU())
            self.stop_embedding = nn.Parameter(torch.zeros(c.cand_dim))
            self.prev_proj = nn.Linear(c.cand_dim, c.prev_action_dim)
            self.cand_score = nn.Linear(score_in, c.cand_dim, bias=False)
        else:
            self.prev_embedding = nn.Embedding(NUM_LOW_LEVEL + 1, c.prev_action_dim)  # + a start token
            self.logits = nn.Linear(score_in, NUM_LOW_LEVEL)
        self.cell = nn.LSTMCell(c.instruction_dim + c.visual_dim + c.prev_action_dim + self.slot_dim, c.hidden)
        self.drop = nn.Dropout(c.dropout)

    def navigator_parameters(self) -> list[nn.Parameter]:
        """What self-supervised imitation (SIL) updates: the words, the instruction encoder, the
        visual layer, the navigator LSTM and the SG heads it trains through — never the recognizer
        (whose predictions are the pseudo-labels) nor the action scoring."""
        parts = [self.encoder, self.visual, self.cell] + [m for m in (self.crd_head, self.question) if m is not None]
        return [p for m in parts for p in m.parameters()]

    def room_embeddings(self) -> torch.Tensor:
        """(T, word_dim) each room type's name embedded as the mean of its words' embeddings."""
        tokens = self.room_tokens
        emb = self.encoder.embedding(tokens)
        mask = (tokens > 0).unsqueeze(-1).to(emb.dtype)
        return (emb * mask).sum(1) / mask.sum(1).clamp(min=1.0)

    def plan(self, instruction: torch.Tensor, panorama: torch.Tensor, rel_heading: torch.Tensor, targets: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """CP_RS once per episode, from the instruction encoding and the first panorama: decoder
        states (B, L, rs_hidden), logits (B, L, T + 1) and mask (B, L); teacher forced on
        ``targets`` (B, L) when given (:meth:`RoomSequenceDecoder.forward`)."""
        if self.decoder is None:
            raise ValueError("plan() needs the room-sequence head (model.cp_rs)")
        visual = self.visual(sector_pool(panorama, rel_heading).flatten(1))
        return self.decoder(torch.cat([instruction, visual], dim=-1), targets)

    def recognize(self, panorama: torch.Tensor, rel_heading: torch.Tensor) -> torch.Tensor:
        """RE's logits (B, 4, T) for a panorama (current room; left, front, right)."""
        if self.recognizer is None:
            raise ValueError("recognize() needs the room recognizer (model.re)")
        return self.recognizer(panorama.mean(1), sector_pool(panorama, rel_heading))

    def passed_logits(self, stage1: torch.Tensor, rooms: torch.Tensor) -> torch.Tensor:
        """SG_PN: logits (B,) of "yes, I passed a <room>" for stage-1 states (B, hidden) and room type ids (B,)."""
        if self.question is None:
            raise ValueError("passed_logits() needs the passed-room question head (model.sg_pn)")
        return self.question(stage1, self.room_embeddings()[rooms])

    def encode(self, tokens: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """Instruction encodings (B, instruction_dim) of padded token ids (B, L)."""
        _, _, (h, _) = self.encoder(tokens, lengths)
        return h

    @property
    def device(self) -> torch.device:
        """Where the weights are (the tensors the navigator makes go there too)."""
        return next(self.parameters()).device

    def initial_state(self, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The LSTM state before an episode's first step."""
        zeros = torch.zeros(batch, self.config.hidden, device=self.device)
        return zeros, zeros.clone()

    def start_action(self, batch: int) -> torch.Tensor:
        """The previous-action input of the first step."""
        if self.action_space == "panoramic":
            return torch.zeros(batch, self.config.cand_dim, device=self.device)
        return torch.full((batch,), NUM_LOW_LEVEL, dtype=torch.long, device=self.device)

    def step(
        self,
        instruction: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor],
        prev_action: torch.Tensor,
        panorama: torch.Tensor,
        rel_heading: torch.Tensor,
        cand: torch.Tensor,
        action_mask: torch.Tensor,
        plan: tuple[torch.Tensor, torch.Tensor] | None = None,
        re_panorama: torch.Tensor | None = None,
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
            plan: CP_RS's (states, mask) from :meth:`plan` (required with ``cp_rs``).
            re_panorama: what the recognizer sees instead of ``panorama`` (e.g. with perception noise).

        Returns:
            logits (B, A) with invalid actions at −inf, the new (h, c), and extras ``options``
            (B, A, cand_dim; empty for low-level), ``state`` (B, hidden), ``visual``, ``stage1``
            and the switched-on heads' ``re_logits``, ``next_logits``, ``crd_logits``.
        """
        visual = self.visual(sector_pool(panorama, rel_heading).flatten(1))
        if self.action_space == "panoramic":
            prev = self.prev_proj(prev_action)
        else:
            prev = self.prev_embedding(prev_action)
        base = torch.cat([instruction, visual, prev], dim=-1)
        extras: dict[str, torch.Tensor] = {"visual": visual}
        if self.slot_dim:
            h1, _ = self.cell(torch.cat([base, base.new_zeros(base.shape[0], self.slot_dim)], dim=-1), state)
            slot = []
            if self.recognizer is not None:
                re_logits = self.recognize(panorama if re_panorama is None else re_panorama, rel_heading)
                extras["re_logits"] = re_logits
                slot.append(RoomRecognizer.beliefs(re_logits).detach())
            if self.next_head is not None:
                next_logits = self.next_head(torch.cat([h1, instruction], dim=-1))
                extras["next_logits"] = next_logits
                slot.append(next_logits.softmax(-1))
            h, c = self.cell(torch.cat([base, *slot], dim=-1), state)
        else:
            h, c = self.cell(base, state)
            h1 = h
        extras["stage1"] = h1
        if self.crd_head is not None:
            extras["crd_logits"] = self.crd_head(h1)
        out = self.drop(h)
        if self.plan_attention is not None:
            if plan is None:
                raise ValueError("the room-sequence head (cp_rs) needs the plan from plan()")
            ctx, _ = self.plan_attention(out, plan[0], plan[1])
            out = torch.cat([out, ctx], dim=-1)
        if self.action_space == "panoramic":
            cands = self.cand_proj(cand)
            options = torch.cat([self.stop_embedding.expand(cands.shape[0], 1, -1), cands], dim=1)
            logits = torch.bmm(options, self.cand_score(out).unsqueeze(2)).squeeze(2)
        else:
            options = torch.empty(0, device=h.device)
            logits = self.logits(out)
        logits = logits.masked_fill(~action_mask, float("-inf"))
        extras.update(options=options, state=h)
        return StepOutput(logits, (h, c), extras=extras)
