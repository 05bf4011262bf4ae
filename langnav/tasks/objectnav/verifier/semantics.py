"""Per-class probabilities behind the detector's reports, and three ways to turn them into view features.

A segmentation network gives every pixel a probability vector over the categories and background;
the object-search detector (:mod:`~langnav.tasks.objectnav.search.detector`) only reports, per
(viewpoint, view) and category, the square root of the share of the image it labels with that
category. This module models the probabilities those reports would come with, per **region** of a
view, so that the success verifier can be fed the three input conversions of the reference.

**Regions of a view** (shares are image fractions, the squares of the detector's values):

==============================  =============  ==============================================================
region                          share           probability vector over the ``C`` categories + background
==============================  =============  ==============================================================
true detection of ``c``         reported share  ``q ~ U(true_confidence)`` on ``c``; of the rest ``1 - q``, the
(reported, truly visible)                       share ``partner_share`` spread evenly over ``c``'s confusable
                                                partners (``detector.confusable``), the remainder on background
false positive of ``c``         reported share  ``q ~ U(false_confidence)`` on ``c``; of the rest, the share
(reported, not visible)                         ``partner_share`` on the truly visible categories it was
                                                confused with (the visible partners of ``c``, evenly), the
                                                remainder — all of it when no partner is visible — on background
missed instance of ``c``        true share      ``q ~ U(missed_confidence)`` on ``c``, the rest on background
(visible, not reported)
background                      what is left    1 on background
==============================  =============  ==============================================================

So true detections are confident, false positives plausible (a confusable partner's often wins the
argmax, a random one's loses it to background about half the time) and misses weak. When the
regions' shares add up to more than 1 (boxes of different categories overlap) they are scaled to sum
to 1 and the background has none. Every draw comes from a generator seeded by (detector ``seed``,
house seed, viewpoint, 2) — the detector's own seeding (:func:`~langnav.tasks.objectnav.search.detector.noisy_detections`)
with a stream of its own — so a house's probabilities are the same in every run and batch.
**Ground truth**: the regions are the true instances, each one-hot on its category.

**Conversions** (:data:`CONVERSIONS`), each a vector of ``C + 1`` shares per view (background last):

* ``argmax`` — every region labelled with its most probable class: the share of each class in the
  argmax mask;
* ``sampled`` — the mean over ``samples`` (5) masks, each labelling every region with a class drawn
  from its probabilities (generator seeded by (detector seed, house seed, viewpoint, 3)); one
  draw per region, as a segmentation's labels are correlated within an object;
* ``weighted`` — the probability-weighted share ``Σ_regions share · p``: what probability-weighted
  category embeddings average to.

With ground truth all three are the true shares. The verifier reads the square roots of these
shares, as the detector reports its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated

import numpy as np

from langnav.config import Probability, Range
from langnav.errors import LangnavError

if TYPE_CHECKING:
    from langnav.tasks.objectnav.search.task import ObjectNavTask
    from langnav.world.houses.house import House

CONVERSIONS = ("argmax", "sampled", "weighted")
"""The three ways of turning per-region probabilities into per-view class shares (module docstring)."""


@dataclass
class SemanticsConfig:
    """The probability model behind the noisy detector's reports (module docstring)."""

    true_confidence: list[float] = field(default_factory=lambda: [0.75, 0.95])
    """Range of the probability of a true detection's own category."""
    false_confidence: list[float] = field(default_factory=lambda: [0.35, 0.65])
    """Range of the probability of a false positive's reported category."""
    missed_confidence: list[float] = field(default_factory=lambda: [0.1, 0.45])
    """Range of the probability of a missed instance's category (the rest is background)."""
    partner_share: Probability = 0.6
    """Share of the remaining probability that goes to confusable partners (true detections) or to
    the visible category a false positive was confused with."""
    samples: Annotated[int, Range(ge=1, le=1000)] = 5
    """Sampled masks averaged by the ``sampled`` conversion (at most 1,000: each is a mask in memory)."""

    def invalid_fields(self):
        """Each confidence range is two probabilities, low first."""
        for name in ("true_confidence", "false_confidence", "missed_confidence"):
            r = getattr(self, name)
            if len(r) != 2 or not all(0.0 <= float(x) <= 1.0 for x in r) or float(r[0]) > float(r[1]):
                yield name, f"must be [low, high] with 0 <= low <= high <= 1, got {list(r)}"


def partner_matrix(partners: Sequence[Sequence[int]], num_categories: int) -> np.ndarray:
    """(C, C) 0/1: category a is confusable with b (``partners`` as from
    :func:`~langnav.tasks.objectnav.search.detector.confusion_partners`, restricted to the categories)."""
    m = np.zeros((num_categories, num_categories), np.float64)
    for a, bs in enumerate(partners):
        for b in bs:
            m[a, b] = 1.0
    return m


def region_probabilities(truth: np.ndarray, detections: np.ndarray, partners: np.ndarray, config: SemanticsConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Regions of the 36 views of one viewpoint: (36, C) region shares (the (view, category) cell
    of a detection or missed instance; 0: no region) and (36, C, C + 1) their probability vectors.

    ``truth`` and ``detections`` are (36, C) square-root shares (true, reported); ``partners`` the
    (C, C) :func:`partner_matrix`. The background region is left to :func:`convert`."""
    V, C = truth.shape
    true_share, shown = truth.astype(np.float64) ** 2, detections.astype(np.float64) ** 2
    visible, reported = true_share > 0, shown > 0
    u = rng.random((V, C))  # one draw per cell, whether or not it holds a region: batch-independent
    lo_t, hi_t = config.true_confidence
    lo_f, hi_f = config.false_confidence
    lo_m, hi_m = config.missed_confidence
    hit = reported & visible
    false = reported & ~visible
    missed = visible & ~reported
    q = np.where(hit, lo_t + (hi_t - lo_t) * u, np.where(false, lo_f + (hi_f - lo_f) * u, lo_m + (hi_m - lo_m) * u))
    rest = 1.0 - q
    p = np.zeros((V, C, C + 1), np.float64)
    eye = np.eye(C)
    p[..., :C] = q[..., None] * eye
    # where the rest goes: the category's partners (true detections), the visible categories it was
    # confused with (false positives), background (misses, and what partner_share leaves)
    degree = partners.sum(1)
    spread_true = np.divide(partners, degree[:, None], out=np.zeros_like(partners), where=degree[:, None] > 0)  # (C, C)
    vis_partners = partners[None] * visible[:, None, :]  # (V, C, C): partners of c visible in the view
    vis_degree = vis_partners.sum(-1)
    spread_false = np.divide(vis_partners, vis_degree[..., None], out=np.zeros_like(vis_partners), where=vis_degree[..., None] > 0)
    share = config.partner_share
    to_partners = np.where(hit, share * (degree > 0)[None], np.where(false, share * (vis_degree > 0), 0.0)) * rest
    spread = np.where(hit[..., None], spread_true[None], spread_false)
    p[..., :C] += to_partners[..., None] * spread
    p[..., C] = rest - to_partners
    area = np.where(reported, shown, np.where(missed, true_share, 0.0))
    return area, p


def convert(area: np.ndarray, probs: np.ndarray, kind: str, *, samples: int = 5, rng: np.random.Generator | None = None) -> np.ndarray:
    """(36, C + 1) class shares of the views of one viewpoint under conversion ``kind``
    (:data:`CONVERSIONS`) from :func:`region_probabilities`; background (the last class) gets what
    the regions leave, and regions that overlap past the whole image are scaled to fit."""
    if kind not in CONVERSIONS:
        raise LangnavError(f"unknown input conversion {kind!r}; conversions: {', '.join(CONVERSIONS)}")
    V, C = area.shape
    total = area.sum(1, keepdims=True)
    area = area / np.maximum(total, 1.0)
    if kind == "weighted":
        out = np.einsum("vc,vck->vk", area, probs)
    elif kind == "argmax":
        label = probs.argmax(-1)  # (V, C)
        out = np.zeros((V, C + 1))
        np.add.at(out, (np.repeat(np.arange(V), C), label.ravel()), area.ravel())
    else:
        if rng is None:
            raise LangnavError("the sampled conversion needs a generator")
        cum = np.cumsum(probs, -1)
        u = rng.random((samples, V, C, 1))
        label = np.minimum((u > cum[None]).sum(-1), C)  # (S, V, C)
        out = np.zeros((V, C + 1))
        np.add.at(out, (np.tile(np.repeat(np.arange(V), C), samples), label.ravel()), np.tile(area.ravel(), samples) / samples)
    out[:, C] += np.maximum(0.0, 1.0 - area.sum(1))
    return out


def house_semantics(truth: np.ndarray, detections: np.ndarray | None, partners: np.ndarray, config: SemanticsConfig, *, detector_seed: int, house_seed: int) -> dict[str, np.ndarray]:
    """Every conversion's (n, 36, C + 1) class shares of one house's views.

    ``truth`` and ``detections`` are (n, 36, C) square-root shares; ``detections`` None means
    ground truth (one-hot regions: every conversion gives the true shares)."""
    n, V, C = truth.shape
    if detections is None:
        shares = truth.astype(np.float64) ** 2
        total = shares.sum(-1, keepdims=True)
        shares = shares / np.maximum(total, 1.0)
        gt = np.concatenate([shares, np.maximum(0.0, 1.0 - shares.sum(-1, keepdims=True))], -1).astype(np.float32)
        return {k: gt for k in CONVERSIONS}
    if detections.shape != truth.shape:
        raise LangnavError(f"detections of shape {detections.shape} for ground truth of shape {truth.shape}")
    out = {k: np.zeros((n, V, C + 1), np.float32) for k in CONVERSIONS}
    seed = int(house_seed) % (2**63)
    for i in range(n):
        area, probs = region_probabilities(truth[i], detections[i], partners, config, np.random.default_rng([detector_seed, seed, i, 2]))
        out["weighted"][i] = convert(area, probs, "weighted")
        out["argmax"][i] = convert(area, probs, "argmax")
        out["sampled"][i] = convert(area, probs, "sampled", samples=config.samples, rng=np.random.default_rng([detector_seed, seed, i, 3]))
    return out


class TaskSemantics:
    """The class shares of every view of a set-up object-search task's houses, per conversion,
    computed per house on first use.

    Args:
        task: a set-up :class:`~langnav.tasks.objectnav.search.task.ObjectNavTask` (its categories, world
            and detector outputs ``task.detections``).
        houses: the task's houses (``task.build_houses().houses``).
        config: the probability model.
        ground_truth: one-hot regions of the true instances instead of the task's detector (which
            is ground truth anyway when ``task.config.task.detector`` is ``gt``).
    """

    def __init__(self, task: ObjectNavTask, houses: Sequence[House], config: SemanticsConfig | None = None, *, ground_truth: bool = False) -> None:
        from langnav.config import validate
        from langnav.tasks.objectnav.search.detector import confusion_partners
        from langnav.world.houses.priors import load_priors

        self.task = task
        self.config = validate(config or SemanticsConfig())
        self.ground_truth = ground_truth or task.config.task.detector == "gt"
        self.houses = {h.name: h for h in houses}
        self.priors = load_priors(task.config.world.priors)
        names = list(self.priors.categories)
        self.keep = [names.index(c) for c in task.categories]
        settings = task.config.task.detector_settings
        every = confusion_partners(settings.confusable, names)
        local = {g: k for k, g in enumerate(self.keep)}
        self.partners = partner_matrix([[local[b] for b in every[g] if b in local] for g in self.keep], len(self.keep))
        self._cache: dict[int, dict[str, np.ndarray]] = {}

    @property
    def num_classes(self) -> int:
        """Categories plus background."""
        return len(self.keep) + 1

    def scan(self, s: int) -> dict[str, np.ndarray]:
        """Every conversion's (n, 36, C + 1) shares of scan ``s`` of the task's world."""
        if s not in self._cache:
            from langnav.features.procedural import ProceduralFeatures
            from langnav.tasks.objectnav.search.detector import true_detections

            task = self.task
            name = task.world.scan_names[s]
            house = self.houses.get(name)
            if house is None:
                raise LangnavError(f"house {name}: not among the houses given for its semantics")
            truth = true_detections(ProceduralFeatures([house], self.priors).raw(name), self.priors)[..., self.keep]
            lo = int(task.world.offsets[s])
            det = None if self.ground_truth else task.detections[lo : lo + truth.shape[0]]
            self._cache[s] = house_semantics(truth, det, self.partners, self.config, detector_seed=task.config.task.detector_settings.seed, house_seed=house.seed)
        return self._cache[s]

    def views(self, viewpoints: np.ndarray, views: np.ndarray, kind: str) -> np.ndarray:
        """(B, C + 1) shares of conversion ``kind`` of view ``views[i]`` of global viewpoint ``viewpoints[i]``."""
        if kind not in CONVERSIONS:
            raise LangnavError(f"unknown input conversion {kind!r}; conversions: {', '.join(CONVERSIONS)}")
        viewpoints, views = np.asarray(viewpoints, np.int64), np.asarray(views, np.int64)
        out = np.zeros((len(viewpoints), self.num_classes), np.float32)
        scans = self.task.world.scan_of[viewpoints]
        for s in np.unique(scans):
            rows = np.flatnonzero(scans == s)
            table = self.scan(int(s))[kind]
            out[rows] = table[viewpoints[rows] - int(self.task.world.offsets[s]), views[rows]]
        return out
