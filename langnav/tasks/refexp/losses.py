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
    """The visual and the language hinge terms, each a mean over the scenes it applies to.

    ``expressions`` (B, J) and ``candidates`` (B, K, J) are unit vectors; ``negative`` (B,) the
    visual negatives (−1: none); the language negative of scene i is the expression of scene
    ``(i - shift) mod B`` (``torch.roll``; a batch of distinct scenes, so another target)."""
    rows = torch.arange(len(target))
    pos_vec = candidates[rows, target]
    pos = (expressions * pos_vec).sum(-1)
    has = negative >= 0
    neg_vec = candidates[rows, negative.clamp(min=0)]
    visual = torch.where(has, F.relu(margin + (expressions * neg_vec).sum(-1) - pos), torch.zeros_like(pos))
    visual_term = visual.sum() / has.sum().clamp(min=1)
    other = torch.roll(expressions, shifts=shift, dims=0)
    language_term = F.relu(margin + (other * pos_vec).sum(-1) - pos).mean() if len(target) > 1 else pos.new_zeros(())
    return visual_term, language_term
