"""Probes of the properties of a set of houses that the seeds' claims depend on (issue 34), measured
from the ground truth (what each view shows), so that they describe the world, not a model.

**Relation transfer** (:func:`relation_transfer`; RTNet's precondition): in every panorama
heading sector of every viewpoint, each pair of visible objects of two categories gives the sign
of b's lateral offset from a in that view's frame (right when b lies more than ``lateral_m`` to
the right of a, left when more than that to the left; nearer pairs count neither). The unit is
the house, since one house's many views of one arrangement are not independent: a house *votes*
right for a pair (a, b) when it sees b right of a more often than left. A pair has a direction in
the training houses when their votes reject a coin at the ``decisive`` level (0.01, a two-sided
sign test: 8 houses of 8, 10 of 11, 14 of 17; strict, since about a thousand pairs are tested for
50 places). Over the ``top`` (50) such pairs seen most often in training (each unordered pair
counted once, as a → b with a before b in the priors' order) on which at least ``min_houses`` (5)
unseen houses vote, the probe is the share whose direction the unseen houses' majority agrees with
(a tie does not agree), and the correlation of the share of houses voting right between the two
sets. Independent placement gives about 0.5; furniture arranged as homes arrange it gives more.

A pair without a direction in training (the chairs and plates around a dining table are as often
left as right of each other) predicts nothing, in real homes as here, so it is not asked to: the
issue's "50 most frequent pairs" are taken among the pairs that have one. The choice uses the
training houses alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from langnav.world.geometry import NUM_HEADINGS, VIEW_HEADINGS
from langnav.world.houses.house import House, shared_priors
from langnav.world.houses.perception import view_boxes
from langnav.world.houses.priors import Priors, load_priors

TOP_PAIRS = 50
"""Category pairs the relation-transfer probe compares (issue 34: the 50 most frequent)."""
DECISIVE = 0.01
"""A pair has a direction in training when the houses' votes reject "either side, as a coin" at this
level (a two-sided sign test: 8 houses of 8, 10 of 11, 14 of 17, 19 of 25): strict, because about a
thousand pairs are tested and 50 are kept."""
MIN_HOUSES = 5
"""A pair is judged on at least this many houses (that see it, and whose sightings do not tie) in each set."""
LATERAL_M = 0.3
"""Smallest lateral offset (m) counted as left or right (as the zone graph's object relations)."""


def _pairs_within(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every ordered pair (i, j), i != j, of entries in the same group of a CSR ``offsets``."""
    sizes = np.diff(offsets)
    owner = np.repeat(np.arange(len(sizes)), sizes)
    per = sizes[owner]
    first = np.repeat(np.arange(len(owner)), per)
    start = np.repeat(np.cumsum(per) - per, per)
    second = offsets[owner[first]] + (np.arange(len(first)) - start)
    keep = first != second
    return first[keep], second[keep]


def lateral_counts(houses: list[House], priors: Priors | None = None, *, lateral_m: float = LATERAL_M) -> np.ndarray:
    """(H, C, C, 2) int64: per house, how often category b is seen right (0) / left (1) of
    category a in the same heading sector of a viewpoint (C: the priors' categories)."""
    priors = priors or shared_priors(houses)
    cats = {c: i for i, c in enumerate(priors.categories)}
    C = len(cats)
    counts = np.zeros((len(houses), C, C, 2), np.int64)
    for k, house in enumerate(houses):
        boxes = view_boxes(house, priors)
        flat = boxes.owners()
        vp, sector = flat // 36, (flat % 36) % NUM_HEADINGS
        key = vp * NUM_HEADINGS + sector
        # one entry per (viewpoint, sector, object): the three elevations of a sector see the same scene
        _, first = np.unique(np.stack([key, boxes.objects.astype(np.int64)], 1), axis=0, return_index=True)
        key, obj = key[first], boxes.objects[first].astype(np.int64)
        order = np.argsort(key, kind="stable")
        key, obj = key[order], obj[order]
        offsets = np.concatenate([[0], np.cumsum(np.bincount(key, minlength=house.scan.num_viewpoints * NUM_HEADINGS))])
        i, j = _pairs_within(offsets)
        cat = np.array([cats[o.category] for o in house.objects], np.int64)
        centre = np.array([(o.x, o.y) for o in house.objects], np.float64).reshape(-1, 2)
        a, b = cat[obj[i]], cat[obj[j]]
        ok = a != b
        h = VIEW_HEADINGS[key[i] % NUM_HEADINGS]
        d = centre[obj[j]] - centre[obj[i]]
        lat = d[:, 0] * np.cos(h) - d[:, 1] * np.sin(h)
        for side, hit in ((0, ok & (lat > lateral_m)), (1, ok & (lat < -lateral_m))):
            np.add.at(counts[k], (a[hit], b[hit], side), 1)
    return counts


@dataclass
class RelationTransfer:
    """The relation-transfer probe's figures (see the module docstring)."""

    agreement: float
    """Share of the compared pairs whose direction the unseen houses agree with (chance 0.5)."""
    correlation: float
    """Correlation of the share of houses where b is right of a, training vs unseen (nan with fewer than 3 pairs)."""
    pairs: int
    """Pairs compared (at most ``top``)."""
    top: int
    min_houses: int

    def as_dict(self) -> dict:
        """JSON-ready figures."""
        return {"agreement": self.agreement, "correlation": self.correlation, "pairs": self.pairs, "top": self.top, "min_houses": self.min_houses}


def house_votes(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per unordered category pair (a < b, ``np.triu_indices`` order): how many houses see b mostly
    right of a, how many mostly left, and how often the pair is seen in all (``counts``: from
    :func:`lateral_counts`). A house whose sightings tie casts no vote."""
    C = counts.shape[1]
    iu = np.triu_indices(C, 1)
    right = counts[..., 0] + np.swapaxes(counts[..., 1], 1, 2)  # b right of a, or a left of b
    left = counts[..., 1] + np.swapaxes(counts[..., 0], 1, 2)
    r, l = right[:, iu[0], iu[1]], left[:, iu[0], iu[1]]
    return (r > l).sum(0), (l > r).sum(0), (r + l).sum(0)


def relation_transfer(
    train: list[House], unseen: list[House], priors: Priors | None = None, *, top: int = TOP_PAIRS, min_houses: int = MIN_HOUSES, decisive: float = DECISIVE
) -> RelationTransfer:
    """Whether left / right relations of the ``top`` most frequent category pairs with a
    direction in ``train`` hold in ``unseen`` (see the module docstring)."""
    priors = priors or shared_priors([*train, *unseen])
    ra, la, freq = house_votes(lateral_counts(train, priors))
    rb, lb, _ = house_votes(lateral_counts(unseen, priors))
    va, vb = ra + la, rb + lb
    share_a = ra / np.maximum(va, 1)
    share_b = rb / np.maximum(vb, 1)
    from scipy.stats import binom

    p_value = np.minimum(1.0, 2 * binom.sf(np.maximum(ra, la) - 1, va, 0.5))  # two-sided sign test of the votes
    has_direction = (va >= min_houses) & (p_value < decisive)
    ranked = [k for k in np.argsort(-freq, kind="stable") if has_direction[k] and vb[k] >= min_houses][:top]
    if not ranked:
        return RelationTransfer(float("nan"), float("nan"), 0, top, min_houses)
    a, b = share_a[ranked], share_b[ranked]
    agree = float(np.mean(((a > 0.5) & (b > 0.5)) | ((a < 0.5) & (b < 0.5))))  # a tie in the unseen houses does not agree
    corr = float(np.corrcoef(a, b)[0, 1]) if len(ranked) > 2 and a.std() > 0 and b.std() > 0 else float("nan")
    return RelationTransfer(agree, corr, len(ranked), top, min_houses)


# ----- what the views tell apart: the room type and the house ------------------------------------
APPEARANCE_SHIFT = 0.10
"""Issue 34's threshold: a room recogniser loses at least this much from training to unseen houses."""
HOUSE_IDENTITY_FULL, HOUSE_IDENTITY_GOALSEG = 0.90, 0.30
"""Issue 34's thresholds: a view's house is named from its full features at least this often, from
the GoalSeg channels alone at most that often."""


def _view_rows(houses: list[House], priors: Priors, what: str, *, panorama: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(X, room type, house, viewpoint) of the 12 level views of every viewpoint inside a room
    (one row per view; ``panorama``: one row per viewpoint, its 12 views side by side): ``what`` is
    ``"full"`` (the perception vector a model reads, without the room-type channels a camera does
    not have) or ``"goalseg"`` (the per-category image shares alone)."""
    from langnav.world.houses.house import NO_ROOM, inside_room
    from langnav.world.houses.perception import perception_features, raw_features

    types = {t: i for i, t in enumerate(priors.room_types)}
    T, C = len(priors.room_types), len(priors.categories)
    level = np.arange(NUM_HEADINGS, 2 * NUM_HEADINGS)  # elevation 0
    xs, ys, hs, vs = [], [], [], []
    for k, house in enumerate(houses):
        room = inside_room(house)
        keep = np.flatnonzero(room != NO_ROOM)
        raw = raw_features(house, priors=priors)
        feats = perception_features(house, priors=priors, room_types=False, raw=raw) if what == "full" else raw[..., T + 15 : T + 15 + C]
        x = feats[keep][:, level]  # (m, 12, D)
        per = 1 if panorama else NUM_HEADINGS
        xs.append(x.reshape(len(keep) * per, -1))
        ys.append(np.repeat([types[house.rooms[r].type] for r in room[keep]], per))
        hs.append(np.full(len(keep) * per, k))
        vs.append(np.repeat(keep, per))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(hs), np.concatenate(vs)


def _linear_probe(x_train: np.ndarray, y_train: np.ndarray) -> object:
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000, C=1.0)).fit(x_train, y_train)


def _recogniser(x_train: np.ndarray, y_train: np.ndarray, seed: int) -> object:
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return make_pipeline(StandardScaler(), MLPClassifier((256,), alpha=1e-3, max_iter=400, random_state=seed)).fit(x_train, y_train)


def appearance_shift(train: list[House], unseen: list[House], priors: Priors | None = None, *, seed: int = 0) -> dict:
    """How much a room recogniser trained on the training houses loses on unseen houses: a
    recogniser as models are (standardised features, one hidden layer of 256, sklearn's
    ``MLPClassifier``, which fits its training views), from a viewpoint's level panorama (its 12
    perception vectors side by side) to its room type, fit on the odd viewpoints of ``train``;
    accuracy on their even viewpoints (``seen``: places it has not stood at, in houses it knows)
    against every viewpoint of ``unseen``; ``drop`` = seen - unseen (issue 34: at least
    :data:`APPEARANCE_SHIFT`). A linear probe would not show the shift: it cannot learn the
    houses' own looks, and so it cannot lose them either."""
    priors = priors or shared_priors([*train, *unseen])
    x, y, _, v = _view_rows(train, priors, "full", panorama=True)
    xu, yu, _, _ = _view_rows(unseen, priors, "full", panorama=True)
    fit = v % 2 == 1
    probe = _recogniser(x[fit], y[fit], seed)
    seen = float(np.mean(probe.predict(x[~fit]) == y[~fit]))
    other = float(np.mean(probe.predict(xu) == yu))
    return {"seen": seen, "unseen": other, "drop": seen - other, "views": int(len(y) + len(yu))}


def house_identity(houses: list[House], priors: Priors | None = None) -> dict:
    """How well one view names its house: a linear probe from a level view to the house it was
    taken in, fit on the odd viewpoints of every house and scored on the even ones, from the full
    perception vector (``full``; issue 34: at least :data:`HOUSE_IDENTITY_FULL`) and from the
    GoalSeg channels alone (``goalseg``; at most :data:`HOUSE_IDENTITY_GOALSEG`); ``chance`` is
    one over the number of houses."""
    priors = priors or shared_priors(houses)
    out = {"houses": len(houses), "chance": 1.0 / len(houses)}
    for what in ("full", "goalseg"):
        x, _, h, v = _view_rows(houses, priors, what)
        fit = v % 2 == 1
        out[what] = float(np.mean(_linear_probe(x[fit], h[fit]).predict(x[~fit]) == h[~fit]))
    return out


def world_probes(data, *, seed: int = 0) -> dict:
    """Every ground-truth probe of a procedural set (a :class:`~langnav.world.houses.synth.SynthData`):
    the training houses against every held-out one (val_unseen and test)."""
    by_name = {h.name: h for h in data.houses}
    train = [by_name[n] for n in data.split_houses["train"]]
    unseen = [by_name[n] for n in data.split_houses["val_unseen"] + data.split_houses["test"]]
    priors = load_priors(data.config.priors)
    rel = relation_transfer(train, unseen, priors)
    shift = appearance_shift(train, unseen, priors, seed=seed)
    ident = house_identity(train, priors)
    return {
        "relation_pairs": rel.pairs, "relation_transfer": rel.agreement, "relation_correlation": rel.correlation,
        "appearance_shift": shift["drop"], "recogniser_seen": shift["seen"], "recogniser_unseen": shift["unseen"],
        "identity_full": ident["full"], "identity_goalseg": ident["goalseg"], "identity_chance": ident["chance"],
    }  # fmt: skip
