"""The listener's two losses, on scenes of any candidate count (masking, never grouping by count).

* **cross-entropy** (:func:`softmax_loss`): softmax over each scene's candidates of ``scale ×
  cosine`` (cosines lie in [−1, 1], so a fixed scale sets how peaked the softmax can get), the
  target's negative log-probability, mean over scenes;
* **hinge / triplet** (:func:`hinge_loss`, Yu et al. 2017): for an expression r of target o, with
  margin m,

  - a **visual negative** o' — another candidate of the same scene, of the target's category with
    probability ``same_category_prob`` (0.5) when the scene has one, otherwise any other:
    ``max(0, m + s(r, o') − s(r, o))``;
  - a **language negative** r' — the expression of another scene in the batch (another target):
    ``max(0, m + s(r', o) − s(r, o))``;

  each a mean over scenes (the task weighs them by ``loss.visual_weight`` and
  ``loss.language_weight``). A scene with a single candidate has no visual negative and adds
  nothing to that term.

:func:`visual_negatives` draws o' with a numpy generator, so a batch is reproducible.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def softmax_loss(scores: torch.Tensor, target: torch.Tensor, scale: float) -> torch.Tensor:
    """Mean cross-entropy of the targets (B,) under softmax(scale × scores (B, K)); padding at −inf."""
    return F.cross_entropy(scores * scale, target)


def visual_negatives(category: np.ndarray, mask: np.ndarray, target: np.ndarray, rng: np.random.Generator, same_category_prob: float = 0.5) -> np.ndarray:
    """(B,) a negative candidate per scene (−1 when the scene has no other candidate): of the
    target's category with probability ``same_category_prob`` when the scene has candidates of
    both kinds, else of the only kind it has (as Yu et al.'s loader samples)."""
    B, K = mask.shape
    rows = np.arange(B)
    others = mask.copy()
    others[rows, target] = False
    same = others & (category == category[rows, target][:, None])
    different = others & ~same
    # same category with probability p where both exist; otherwise whichever kind the scene has
    use_same = same.any(1) & (~different.any(1) | (rng.random(B) < same_category_prob))
    pool = np.where(use_same[:, None], same, different)
    counts = pool.cumsum(1)
    total = counts[:, -1]
    pick = (counts > (rng.random(B) * total)[:, None]).argmax(1)
    return np.where(total > 0, pick, -1)


def hinge_loss(expressions: torch.Tensor, candidates: torch.Tensor, target: torch.Tensor, negative: torch.Tensor, *, margin: float, shift: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """The visual and the language hinge terms, each a mean over the scenes (and negatives) it applies to.

    ``expressions`` (B, J) and ``candidates`` (B, K, J) are unit vectors; ``negative`` (B,) or
    (B, n) the visual negatives (−1: none); the language negatives of scene i are the expressions
    of scenes ``(i - shift - j) mod B`` for ``j < n`` (``torch.roll``; a batch of distinct scenes,
    so other targets), as many as there are visual negatives per scene (at most B − 1)."""
    negative = negative[:, None] if negative.dim() == 1 else negative
    rows = torch.arange(len(target))
    pos_vec = candidates[rows, target]
    pos = (expressions * pos_vec).sum(-1)
    has = negative >= 0
    neg_vec = candidates[rows[:, None], negative.clamp(min=0)]  # (B, n, J)
    visual = torch.where(has, F.relu(margin + (expressions[:, None] * neg_vec).sum(-1) - pos[:, None]), torch.zeros_like(has, dtype=pos.dtype))
    visual_term = visual.sum() / has.sum().clamp(min=1)
    if len(target) < 2:
        return visual_term, pos.new_zeros(())
    shifts = range(shift, shift + min(negative.shape[1], len(target) - 1))
    language = [F.relu(margin + (torch.roll(expressions, shifts=k, dims=0) * pos_vec).sum(-1) - pos) for k in shifts]
    return visual_term, torch.stack(language).mean()
