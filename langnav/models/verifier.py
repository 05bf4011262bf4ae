"""Success verifiers: did the object search really find its target? Two logits (0: no, 1: yes).

Every verifier reads one view — its class shares ``s`` (B, K: the ``K - 1`` categories and
background, square roots of image shares) and its geometry ``g`` (B, G: 15 values, then with depth
readings each category's depth reading ``r_c``, a proximity ``1 / (1 + d)``, 0 where none) — and
the target category ``t`` (B,).

**The visual features** ``x`` are chosen by ``inputs``:

* ``view`` — the whole view as the issue writes it: each class channel ``k`` has a learned 4-d
  embedding ``e_k``; ``x = [s_1 e_1; …; s_K e_K; g]`` (``4K + G`` values);
* ``goal`` (default) — the **goal channel**: the target's own share ``s_t`` and, with depth
  readings, its depth reading ``r_t`` (what GoalSeg and the depth under the goal's mask give; the
  object-search agent reads the same channel);
* ``goal_view`` — both, concatenated.

**The encoder** (``encoder``, default two layers of 64): an MLP ``x → h`` with ReLUs; ``[]`` keeps
``h = x``, a linear verifier. The reference's visual features come out of a CNN over the frame;
the MLP plays its part here. It is not optional in effect: what separates a success is a *band*
(a detection of the goal within the success distance — a false positive reads the depth of
whatever surface it lies on, often near, a far true detection reads far), and no linear function of
``(s_t, r_t)`` is a band.

**Heads** on the visual features ``h``:

* ``concat`` — ``[h; E_t] → linear → 2 logits`` (``E`` a learned target embedding);
* ``dot`` — ``z = W h + b`` (one linear compression), logits ``(z · n_t, z · p_t)`` with a learned
  negative and positive embedding of each category;
* ``sge`` / ``sge_single`` (semantic goal exists, the baseline) — logistic regression on the target's
  own channel ``s_t``: logits ``(0, w_t s_t + b_t)``, one ``(w, b)`` per category (``sge``) or one
  shared by every category (``sge_single``). Its weights are fitted outside (scikit-learn) and
  copied in (:meth:`SGEVerifier.set_coefficients`);
* ``sge_depth`` — the control for the depth reading: SGE per category with the target's depth
  reading too, ``w_t · (s_t, r_t, r_t², s_t r_t) + b_t`` (the square and the product let one
  regression draw the band a success lies in). What a learned head gains over it is not the depth
  reading alone. Needs ``data.depth_readings``.

The concat head's logits are additive in view and target, so over the whole view it cannot tie
the view's content to the target; the dot head's are bilinear, so it can. Over the goal channel
the target is tied in already (the channel *is* the target's).

**Why ``goal`` is the default.** With the object-search agent's 8 training houses, every input
that holds the other categories' channels lets a head learn the training houses' views instead of
the rule. Over ``goal_view`` the heads reach 94 % balanced accuracy on held-out views of the
training houses and 82–84 % on unseen houses; over ``goal`` 93–96 % and 93–94 %
(``docs/results/verifier.md``, the verifier section).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

import torch
from torch import nn

from langnav.config import MAX_WIDTH, Range, Width
from langnav.errors import LangnavError

HEADS = ("dot", "concat", "sge", "sge_single", "sge_depth")
"""The verifier heads (module docstring)."""
INPUTS = ("goal", "goal_view", "view")
"""What the learned heads read of the view (module docstring)."""


@dataclass
class VerifierModelConfig:
    """Which head and its sizes."""

    head: Literal["dot", "concat", "sge", "sge_single", "sge_depth"] = "dot"
    """``dot``, ``concat``, ``sge`` (per-category logistic regression), ``sge_single`` (one
    regression over all categories) or ``sge_depth`` (``sge`` with the goal's depth reading)."""
    channel_dim: Width = 4
    """Size of each class channel's learned embedding."""
    compression: Width = 32
    """``dot``: size of the compressed view and of the positive / negative category embeddings."""
    target_dim: Width = 32
    """``concat``: size of the target embedding."""
    inputs: Literal["goal", "goal_view", "view"] = "goal"
    """What the learned heads read: the goal channel, it and the whole view, or the whole view (module docstring)."""
    encoder: list[Annotated[int, Range(le=MAX_WIDTH)]] = field(default_factory=lambda: [64, 64])
    """Hidden sizes of the MLP encoder of the visual features, each in [1, :data:`~langnav.config.MAX_WIDTH`]
    (``[]``: none, a linear verifier)."""

    def invalid_fields(self):
        """Positive encoder sizes."""
        if any(int(h) < 1 for h in self.encoder):
            yield "encoder", f"hidden sizes must be positive, got {list(self.encoder)}"


class Verifier(nn.Module):
    """The concat or dot head over the visual features of ``inputs`` (module docstring).

    Args:
        config: the head, inputs, encoder and sizes (``head`` ``dot`` or ``concat``).
        num_classes: class channels ``K`` (categories + background).
        num_categories: target categories.
        geometry_dim: geometry values per view (with ``depth_readings``, its last
            ``num_categories`` are the depth readings the goal channel reads).
        depth_readings: the geometry ends with every category's depth reading.
    """

    def __init__(self, config: VerifierModelConfig, num_classes: int, num_categories: int, geometry_dim: int, depth_readings: bool = False) -> None:
        super().__init__()
        if config.head not in ("dot", "concat"):
            raise ValueError(f"Verifier has heads dot and concat, not {config.head!r} (SGEVerifier for sge)")
        if config.inputs not in INPUTS:
            raise ValueError(f"unknown verifier inputs {config.inputs!r}; inputs: {', '.join(INPUTS)}")
        self.head, self.inputs = config.head, config.inputs
        if depth_readings and geometry_dim < num_categories:
            raise ValueError(f"geometry of {geometry_dim} values cannot end with {num_categories} depth readings")
        self.depth_offset = geometry_dim - num_categories if depth_readings else -1
        """Where the depth readings start in the geometry (-1: none)."""
        width = 0
        if self.inputs != "view":
            width += 1 + (self.depth_offset >= 0)
        if self.inputs != "goal":
            self.channel = nn.Parameter(torch.randn(num_classes, config.channel_dim) * 0.5)
            width += num_classes * config.channel_dim + geometry_dim
        layers: list[nn.Module] = []
        for h in config.encoder:
            layers += [nn.Linear(width, int(h)), nn.ReLU()]
            width = int(h)
        self.encoder = nn.Sequential(*layers)
        if self.head == "concat":
            self.target = nn.Embedding(num_categories, config.target_dim)
            self.out = nn.Linear(width + config.target_dim, 2)
        else:
            self.compress = nn.Linear(width, config.compression)
            self.positive = nn.Embedding(num_categories, config.compression)
            self.negative = nn.Embedding(num_categories, config.compression)

    def visual(self, shares: torch.Tensor, geometry: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """(B, D) the encoded visual features of ``inputs``."""
        parts = []
        if self.inputs != "view":
            rows = torch.arange(len(target), device=target.device)
            parts.append(shares[rows, target][:, None])
            if self.depth_offset >= 0:
                parts.append(geometry[rows, self.depth_offset + target][:, None])
        if self.inputs != "goal":
            parts += [(shares[..., None] * self.channel).flatten(1), geometry]
        return self.encoder(torch.cat(parts, 1))

    def forward(self, shares: torch.Tensor, geometry: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """(B, 2) logits: [not found, found]."""
        x = self.visual(shares, geometry, target)
        if self.head == "concat":
            return self.out(torch.cat([x, self.target(target)], 1))
        h = self.compress(x)
        return torch.stack([(h * self.negative(target)).sum(1), (h * self.positive(target)).sum(1)], 1)


class SGEVerifier(nn.Module):
    """Semantic goal exists: a logistic regression on the target's channel (module docstring).

    Args:
        num_categories: target categories (``sge``: one weight and bias each).
        single: one regression shared by every category (``sge_single``).
        depth_at: with the depth reading (``sge_depth``): where the geometry's per-category depth
            readings begin (the reading of category c is ``geometry[:, depth_at + c]``).
    """

    def __init__(self, num_categories: int, single: bool = False, depth_at: int | None = None) -> None:
        super().__init__()
        self.single, self.depth_at = single, depth_at
        self.weight = nn.Parameter(torch.zeros(num_categories))
        self.bias = nn.Parameter(torch.zeros(num_categories))
        if depth_at is not None:
            self.depth_weight = nn.Parameter(torch.zeros(num_categories, len(SGE_DEPTH_FEATURES) - 1))

    def features(self, shares: torch.Tensor, geometry: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """(B, F) what the regression reads: ``s_t`` (F = 1), or :data:`SGE_DEPTH_FEATURES`."""
        s = shares.gather(1, target[:, None])
        if self.depth_at is None:
            return s
        r = geometry.gather(1, self.depth_at + target[:, None])
        return torch.cat([s, r, r * r, s * r], 1)

    def set_coefficients(self, weight: torch.Tensor, bias: torch.Tensor) -> None:
        """Copy fitted coefficients in ((C,) or, with depth, (C, F) weights; (C,) biases;
        ``single``: every row the same)."""
        with torch.no_grad():
            weight = weight.reshape(len(self.bias), -1)
            self.weight.copy_(weight[:, 0])
            if self.depth_at is not None:
                self.depth_weight.copy_(weight[:, 1:])
            self.bias.copy_(bias)

    def forward(self, shares: torch.Tensor, geometry: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """(B, 2) logits: [0, w_t · x + b_t]."""
        x = self.features(shares, geometry, target)
        w = self.weight[target, None] if self.depth_at is None else torch.cat([self.weight[target, None], self.depth_weight[target]], 1)
        z = (w * x).sum(1) + self.bias[target]
        return torch.stack([torch.zeros_like(z), z], 1)


SGE_DEPTH_FEATURES = ("share", "reading", "reading²", "share × reading")
"""What ``sge_depth`` regresses on, of the target's channel."""


def build_verifier(config: VerifierModelConfig, num_classes: int, num_categories: int, geometry_dim: int, depth_readings: bool = False) -> nn.Module:
    """A fresh verifier of ``config.head``."""
    if config.head in ("sge", "sge_single", "sge_depth"):
        if config.head == "sge_depth" and not depth_readings:
            raise LangnavError("model.head 'sge_depth' regresses on the goal's depth reading: keep data.depth_readings on")
        return SGEVerifier(num_categories, single=config.head == "sge_single", depth_at=geometry_dim - num_categories if config.head == "sge_depth" else None)
    return Verifier(config, num_classes, num_categories, geometry_dim, depth_readings)
