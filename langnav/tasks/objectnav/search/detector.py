"""A simulated object detector over the procedural houses' views, ground truth or noisy.

Ground truth (:func:`true_detections`): per view and category, the square root of the image share
of that category's boxes (the perception's object channels, :func:`~langnav.world.houses.perception.raw_features`),
0 where none is visible. Its goal channel is **GoalSeg**: the goal category's share of each view.

Noisy (:func:`noisy_detections`, :class:`DetectorConfig`), per (viewpoint, view):

* a **miss** — each visible category is dropped with probability ``miss_rate``;
* a **false positive** — with probability ``false_positive_rate`` a category that is not visible is
  reported with a share drawn uniformly in [0.05, 0.3]: with probability ``confusion_share`` the
  confusable partner of a visible category (``confusable``: pairs such as sofa / couch, sink /
  toilet, so false detections look like real ones), otherwise any category;
* a visible category kept is reported with its share times a factor in [0.7, 1.3].

**Distances** (:func:`true_distances`, :func:`detected_distances`): the depth sensor's reading at a
detection — the distance from the camera to the nearest visible instance of the category in the
view (ground truth), times a factor in [0.85, 1.15] for a kept detection of the noisy detector, and
the view's mean depth (times the same factor) for a false positive, which lies on whatever surface
the detector mistook. This is what depth + a goal mask give an agent in the continuous world: how
far the detected goal is.

Every draw comes from a generator seeded by (``seed``, house seed, viewpoint), so a house's
detections are the same in training and evaluation and independent of the batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from langnav.config import Probability, Seed
from langnav.errors import InvalidArgumentError
from langnav.world.houses.house import House, priors_of
from langnav.world.houses.perception import NUM_VIEWS, ViewBoxes
from langnav.world.houses.priors import Priors, load_priors

DEFAULT_CONFUSABLE = (
    "sofa/couch", "sink/toilet", "bathtub/shower", "cup/bowl", "cup/wine glass", "chair/stool",
    "cabinet/shelf", "desk/dining table", "oven/microwave", "tv/laptop", "remote/cell phone",
    "fork/knife", "knife/spoon", "apple/orange", "handbag/backpack", "bed/couch",
)  # fmt: skip
"""Category pairs a detector mistakes for each other."""


@dataclass
class DetectorConfig:
    """The noisy detector."""

    miss_rate: Probability = 0.2
    """Probability of missing a visible category in a view."""
    false_positive_rate: Probability = 0.1
    """Probability per view of reporting one category that is not visible."""
    confusion_share: Probability = 0.7
    """Share of false positives that are the confusable partner of a visible category."""
    confusable: list[str] = field(default_factory=lambda: list(DEFAULT_CONFUSABLE))
    """Confusable pairs as ``"a/b"``."""
    seed: Seed = 0
    """Seed of the detector's noise."""


def confusion_partners(pairs: Sequence[str], categories: Sequence[str]) -> list[list[int]]:
    """For each category index, the indices it is confused with; a pair naming an unknown category
    is an error naming it and listing the categories."""
    index = {c: k for k, c in enumerate(categories)}
    out: list[list[int]] = [[] for _ in categories]
    for pair in pairs:
        parts = [p.strip() for p in str(pair).split("/")]
        if len(parts) != 2:
            raise InvalidArgumentError(f"detector confusable pair {pair!r}: write two categories as 'a/b'")
        for p in parts:
            if p not in index:
                raise InvalidArgumentError(f"detector confusable pair {pair!r}: unknown category {p!r}; categories: {', '.join(categories)}")
        a, b = index[parts[0]], index[parts[1]]
        out[a].append(b)
        out[b].append(a)
    return out


def true_detections(raw: np.ndarray, priors: Priors | None = None) -> np.ndarray:
    """(n, 36, C) ground-truth category shares from a house's raw perception (n, 36, raw_dim)."""
    priors = priors or load_priors()
    T = len(priors.room_types)
    return np.ascontiguousarray(raw[..., T + 15 : T + 15 + len(priors.categories)], dtype=np.float32)


def true_distances(house: House, boxes: ViewBoxes, priors: Priors | None = None) -> np.ndarray:
    """(n, 36, C) distance (m) from each view's camera to the nearest visible instance of each
    category, ``inf`` where none is visible."""
    priors = priors or priors_of(house)
    index = {c: k for k, c in enumerate(priors.categories)}
    C = len(index)
    n = boxes.num_viewpoints
    out = np.full(n * NUM_VIEWS * C, np.inf)
    if len(boxes.objects):
        cat = np.array([index[o.category] for o in house.objects], dtype=np.int64)
        np.minimum.at(out, boxes.owners() * C + cat[boxes.objects], boxes.distance.astype(np.float64))
    return out.reshape(n, NUM_VIEWS, C).astype(np.float32)


def detected_distances(house: House, truth: np.ndarray, detections: np.ndarray, distances: np.ndarray, view_depth: np.ndarray, config: DetectorConfig) -> np.ndarray:
    """(n, 36, C) distance (m) the noisy detector reports with each detection (module docstring):
    ``inf`` where it reports nothing. ``truth`` and ``detections`` are the true and detected shares,
    ``distances`` :func:`true_distances`, ``view_depth`` (n, 36) each view's mean depth (m)."""
    out = np.where(truth > 0, distances, view_depth[..., None]).astype(np.float64)
    seed = int(house.seed) % (2**63)
    for i in range(len(out)):
        out[i] *= np.random.default_rng([config.seed, seed, i, 1]).uniform(0.85, 1.15, out[i].shape)
    return np.where(detections > 0, out, np.inf).astype(np.float32)


def noisy_detections(house: House, truth: np.ndarray, config: DetectorConfig, priors: Priors | None = None) -> np.ndarray:
    """(n, 36, C) detections with misses and false positives (module docstring)."""
    from langnav.config import validate

    priors = priors or priors_of(house)
    validate(config)
    categories = list(priors.categories)
    partners = confusion_partners(config.confusable, categories)
    n, V, C = truth.shape
    out = np.zeros_like(truth)
    seed = int(house.seed) % (2**63)
    for i in range(n):
        rng = np.random.default_rng([config.seed, seed, i])
        visible = truth[i] > 0
        keep = visible & (rng.random((V, C)) >= config.miss_rate)
        out[i] = np.where(keep, truth[i] * rng.uniform(0.7, 1.3, (V, C)), 0.0)
        fp = np.flatnonzero(rng.random(V) < config.false_positive_rate)
        for v in fp:
            seen = np.flatnonzero(visible[v])
            options = sorted({p for c in seen for p in partners[c]} - set(seen.tolist()))
            if options and rng.random() < config.confusion_share:
                c = int(rng.choice(options))
            else:
                free = np.flatnonzero(~visible[v])
                c = int(rng.choice(free)) if len(free) else int(rng.integers(C))
            out[i, v, c] = rng.uniform(0.05, 0.3)
    return out.astype(np.float32)
