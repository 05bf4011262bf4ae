"""Examples for the success verifier: views that do and do not show the target, from a trained agent.

An example is one view — a (global viewpoint, view index) pair — and a target category, labelled 1
when an instance of the target is truly visible in that view within the success distance (the house
annotations: :func:`~langnav.world.houses.perception.view_boxes` via the failure analysis' ground
truth, the test behind the success viewpoints of :mod:`~langnav.tasks.objectnav.search.data`), else 0.

**Negatives** are the **final observations** of the object-search agent's failed episodes (greedy,
:meth:`~langnav.tasks.objectnav.search.task.ObjectNavTask.rollout`) — all of them, or with ``negatives:
stopped`` only those that ended with STOP (where the agent claimed success; the episodes the step
limit cut mostly end facing nothing of the goal: for the trained agents of ``docs/results/verifier.md``,
73–94 % of their final views carry almost none of its share, against 2–29 % for failed STOPs) —
the final viewpoint and the view the agent attends to there (``view``):

* ``detected`` (default) — the view of the final panorama in which the agent's detector reports the
  largest share of the goal; the view the agent faces when it reports none. In the panoramic action
  space the agent never turns to look at what it stops for: its heading is the direction of its last
  move, and with the trained agents only ~2 % of the successful STOPs face a view that shows the
  goal, against ~96 % for the view of the largest detection (the continuous world's agent turns to
  the goal before it stops);
* ``faced`` — the view the agent faces.

Failed STOPs are never at a success viewpoint, so their final view never shows the target within the
success distance. An episode cut by the step limit can end at one, and its attended view can show
the target: those are left out (counted as ``excluded_in_view``), so no negative is mislabelled.
Each negative records its episode's failure mode (:mod:`~langnav.tasks.objectnav.failures`), so
the false detections among them are counted.

**Positives** are drawn matched to the negatives: for each negative, ``positives_per_negative``
views of the same house that show an instance of the same category within the success distance
(any of the 36 views; without replacement while the house has unused ones). Matching by house and
category keeps the category prior and the house out of what separates the classes: the verifier has
to read the view. With ``positives: stops`` they are instead the final observations of the agent's
**successful** episodes (those whose attended view truly shows the target within the success
distance; the few that do not are left out, ``excluded_success_not_in_view``): the STOPs a gate
has to let through. The agent stops near the edge of the success region, so these are harder
than matched views, which lie anywhere within it; with ``negatives: stopped`` both classes are
the agent's own STOPs, the distribution the gate decides on.

**Splits by house.** ``train`` and ``val_seen`` come from the agent's training houses — its
``train`` split's episodes (all of them by default), their examples split at random into
``val_seen`` (``val_fraction``, which picks the checkpoint) and ``train``. Two splits come from
houses the agent never saw, each on ``unseen_episodes`` episodes drawn afresh like the task's own —
a uniform (start, goal) pair whose nearest success viewpoint is ``min_distance_m``–``max_distance_m``
away, evenly over the houses, uniform heading — from a generator seeded with ``seed`` (so they may
repeat pairs of the task's own episodes there):

* ``val_unseen``, in the task's val_unseen houses: where design choices are made (heads, input
  conversions, inputs). Held-out views of the training houses (val_seen) cannot show a verifier
  that has learnt those houses, and such a verifier is the one to refuse;
* ``unseen``, in the task's test houses: reported, never chosen on.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np

from langnav.config import MAX_EPISODES, Range, Seed
from langnav.errors import LangnavError
from langnav.tasks.objectnav.search.data import ObjectNavEpisode
from langnav.tasks.objectnav.verifier.semantics import CONVERSIONS

if TYPE_CHECKING:
    from torch import nn

    from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
    from langnav.tasks.objectnav.search.task import ObjectNavTask
    from langnav.tasks.objectnav.verifier.semantics import TaskSemantics

SPLITS = ("train", "val_seen", "val_unseen", "unseen")
"""The verifier's splits: training houses (train, val_seen), unseen houses to choose on (val_unseen:
the task's val_unseen houses) and unseen houses to report (unseen: the task's test houses)."""
UNSEEN_PARTS = {"val_unseen": "val_unseen", "unseen": "test"}
"""Each unseen verifier split and the task split whose houses it is drawn in."""
VIEW_RULES = ("detected", "faced")
"""Which view of the final viewpoint is the final observation (module docstring)."""


@dataclass
class VerifierDataConfig:
    """Where the examples come from."""

    agent: str = ""
    """Checkpoint of the object-search agent whose failures are the negatives (``--agent``)."""
    input: Literal["argmax", "sampled", "weighted"] = "weighted"
    """How the detector's probabilities become the input (:mod:`~langnav.tasks.objectnav.verifier.semantics`)."""
    semantics: Literal["agent", "gt"] = "agent"
    """``agent``: the agent's detector (noisy or ground truth, as it was trained); ``gt``: ground truth."""
    view: Literal["detected", "faced"] = "detected"
    """The final observation's view (module docstring)."""
    negatives: Literal["all", "stopped"] = "all"
    """Which failed episodes give negatives: ``all`` — every failed episode, also those cut by the
    step limit; ``stopped`` — only those that ended with STOP, where the agent claimed success
    (what a gate acts on). The step-limit endings' final views mostly show nothing of the goal
    (module docstring), so ``all`` holds many easy negatives; ``scripts/reproduce_verifier.py``
    measures both."""
    depth_readings: bool = True
    """Add to the view's 15 geometry values every category's depth reading there
    (:func:`view_geometry`; the goal's is the goal channel's second value,
    :mod:`langnav.models.verifier`): what tells an object within the success distance from one
    beyond it, and a false positive's surface from the goal."""
    train_episodes: Annotated[int, Range(ge=0, le=MAX_EPISODES)] = 0
    """Episodes of the agent's train split rolled out (0: all of them)."""
    unseen_episodes: Annotated[int, Range(ge=1, le=MAX_EPISODES)] = 1400
    """Episodes rolled out in each of the two unseen parts, val_unseen and unseen (``negatives:
    stopped`` wants more: 4,000 give a trained agent's ~200–500 failed STOPs)."""
    positives: Literal["matched", "stops"] = "matched"
    """``matched`` — views showing the target, drawn per negative from its house and category;
    ``stops`` — the final observations of the agent's successful episodes (module docstring)."""
    positives_per_negative: Annotated[float, Range(gt=0, le=100)] = 1.0
    """``matched``: positives drawn per negative (at most 100: the draw makes that many permutations
    of the negatives)."""
    val_fraction: Annotated[float, Range(gt=0.0, lt=1.0)] = 0.15
    """Share of the training houses' examples held out as ``val_seen``."""
    seed: Seed = 0
    """Seed of the unseen parts' episodes, the positives and the val_seen split."""
    cache: str = ""
    """A folder that keeps the examples (:func:`cached_verifier_data`; data only, ``.npz`` with a
    JSON header, checked against the settings that built it): runs that differ only in
    the head, the input conversion or the training settings read them instead of rolling the agent
    again ("": build them every time). The key holds the package's code digest too, so examples
    built by other code are built again."""


@dataclass
class VerifierExamples:
    """Examples of one split (arrays of length N)."""

    shares: dict[str, np.ndarray]
    """Per conversion, (N, C + 1) square roots of the view's class shares (background last)."""
    geometry: np.ndarray
    """(N, 15) the view's geometry values (task.geometry), then with ``depth_readings`` the depth
    reading of each category's detection there (N, 15 + C; :func:`view_geometry`)."""
    target: np.ndarray
    """(N,) target category index."""
    label: np.ndarray
    """(N,) 1: the target is truly visible within the success distance, 0: not."""
    viewpoint: np.ndarray
    view: np.ndarray
    house: list[str]
    source: list[str]
    """``positive`` (a matched view), ``successful_stop``, ``failed_stop`` or ``truncated`` (how
    the example's episode ended)."""
    episode: list[str] = field(default_factory=list)
    """The episode id of a negative ("" for positives)."""
    mode: list[str] = field(default_factory=list)
    """A negative's failure mode ("" for positives)."""

    def __len__(self) -> int:
        return len(self.label)

    def subset(self, index: np.ndarray) -> VerifierExamples:
        """The examples at ``index``."""
        index = np.asarray(index, np.int64)
        pick = lambda xs: [xs[i] for i in index]  # noqa: E731
        return VerifierExamples(
            {k: v[index] for k, v in self.shares.items()}, self.geometry[index], self.target[index], self.label[index],
            self.viewpoint[index], self.view[index], pick(self.house), pick(self.source), pick(self.episode), pick(self.mode),
        )  # fmt: skip

    @staticmethod
    def concat(parts: Sequence[VerifierExamples]) -> VerifierExamples:
        """The parts one after the other."""
        cat = lambda name: [x for p in parts for x in getattr(p, name)]  # noqa: E731
        return VerifierExamples(
            {k: np.concatenate([p.shares[k] for p in parts]) for k in parts[0].shares},
            np.concatenate([p.geometry for p in parts]), np.concatenate([p.target for p in parts]), np.concatenate([p.label for p in parts]),
            np.concatenate([p.viewpoint for p in parts]), np.concatenate([p.view for p in parts]),
            cat("house"), cat("source"), cat("episode"), cat("mode"),
        )  # fmt: skip

    def balance(self) -> dict[str, Any]:
        """Class balance and where the negatives come from."""
        neg = [i for i, y in enumerate(self.label) if y == 0]
        sources = [self.source[i] for i in neg]
        modes = [self.mode[i] for i in neg]
        return {
            "n": len(self), "positives": int(self.label.sum()), "negatives": len(neg),
            "positive_share": float(self.label.mean()) if len(self) else math.nan,
            "houses": len(set(self.house)), "categories": int(len(np.unique(self.target))),
            "negatives_failed_stop": sources.count("failed_stop"), "negatives_truncated": sources.count("truncated"),
            "negatives_false_detection": modes.count("false_detection"),
        }  # fmt: skip


def geometry_dim(task: ObjectNavTask, depth_readings: bool = False) -> int:
    """Values per view of :func:`view_geometry`."""
    return task.geometry.shape[-1] + (task.proximity.shape[-1] if depth_readings else 0)


def view_geometry(task: ObjectNavTask, viewpoints: np.ndarray, views: np.ndarray, depth_readings: bool = False) -> np.ndarray:
    """(B, 15) the geometry of each view — surfaces, door gaps, depth histogram, mean and minimum
    depth — and with ``depth_readings`` (B, 15 + C), per category, the depth reading of the
    detector's detection there as a proximity ``1 / (1 + d)`` (0: none): the depth under each
    category's mask."""
    viewpoints, views = np.asarray(viewpoints, np.int64), np.asarray(views, np.int64)
    if not len(viewpoints):
        return np.zeros((0, geometry_dim(task, depth_readings)), np.float32)
    parts = [task.geometry[viewpoints, views]] + ([task.proximity[viewpoints, views]] if depth_readings else [])
    return np.concatenate(parts, -1).astype(np.float32)


def attended_views(task: ObjectNavTask, viewpoints: np.ndarray, goals: np.ndarray, faced: np.ndarray, rule: str) -> np.ndarray:
    """(B,) the view of each viewpoint that is the observation under ``rule`` (:data:`VIEW_RULES`):
    the largest detected share of the goal (the faced view where none is reported) or the faced view."""
    if rule not in VIEW_RULES:
        raise LangnavError(f"unknown final-observation view {rule!r}; views: {', '.join(VIEW_RULES)}")
    faced = np.asarray(faced, np.int64)
    if rule == "faced":
        return faced
    share = task.goal_shares(np.asarray(viewpoints, np.int64), np.asarray(goals, np.int64))
    return np.where(share.max(1) > 0, share.argmax(1), faced)


def unseen_episodes(task: ObjectNavTask, count: int, rng: np.random.Generator, part: str = "val_unseen") -> list[ObjectNavEpisode]:
    """``count`` episodes in the houses of the task's split ``UNSEEN_PARTS[part]``, drawn as the task
    draws its own (module docstring); the same (start, goal) pair may recur once a house's pairs
    are used up."""
    cfg = task.config.data
    w = task.world
    houses = list(task.data.split_houses[UNSEEN_PARTS[part]])
    quota = np.full(len(houses), count // len(houses), dtype=np.int64)
    quota[: count % len(houses)] += 1
    out: list[ObjectNavEpisode] = []
    for name, q in zip(houses, quota.tolist()):
        s = w.scan_index(name)
        lo, n = int(w.offsets[s]), int(w.sizes[s])
        d = task.dts_table[lo : lo + n]  # (n, C)
        ok = np.isfinite(d) & (d >= cfg.min_distance_m) & (d <= cfg.max_distance_m)
        starts, cats = np.nonzero(ok)
        if not len(starts):
            raise LangnavError(f"house {name} has no (start, goal) pair {cfg.min_distance_m:g}..{cfg.max_distance_m:g} m from a success viewpoint")
        take = rng.choice(len(starts), size=q, replace=q > len(starts))
        for k in take:
            out.append(ObjectNavEpisode(
                episode_id=f"verifier_{part}_{len(out)}", split=f"verifier_{part}", scan=name, start=int(starts[k] + lo),
                heading=round(float(rng.uniform(0.0, 2 * math.pi)), 3), category=task.categories[int(cats[k])], start_dts_m=float(d[starts[k], cats[k]]),
            ))  # fmt: skip
    return out


@dataclass
class Rolled:
    """The agent's greedy episodes and how they ended."""

    episodes: list[ObjectNavEpisode]
    goals: np.ndarray
    trajectories: list[np.ndarray]
    final: np.ndarray
    """(n,) final global viewpoint."""
    faced: np.ndarray
    """(n,) view faced at the end."""
    stopped: np.ndarray
    success: np.ndarray


def roll(task: ObjectNavTask, model: nn.Module, episodes: list[ObjectNavEpisode]) -> Rolled:
    """Greedy episodes of the agent (one batch)."""
    import torch

    starts, goals, heads = task.episode_arrays(episodes)
    with torch.no_grad():
        env, stopped = task.rollout(starts, goals, heads, task.greedy(model, len(episodes)))
    final = env.viewpoint.copy()
    return Rolled(episodes, goals, env.trajectory_indices(), final, env.observe()["view_index"].astype(np.int64), stopped, stopped & task.is_success(final, goals))


class ExampleBuilder:
    """Turns views into examples: labels from the house annotations, inputs from the semantics.

    Args:
        task: the agent's set-up task.
        semantics: the class shares of every view.
        analysis: the failure analysis of the task (its ground truth labels the views).
    """

    def __init__(self, task: ObjectNavTask, semantics: TaskSemantics, analysis: FailureAnalysis, depth_readings: bool = False) -> None:
        self.task, self.semantics, self.analysis, self.depth_readings = task, semantics, analysis, depth_readings
        self.radius = task.config.data.success_distance_m

    def near(self, viewpoints: np.ndarray, views: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(B,) bool: an instance of the target is truly in the view within the success distance."""
        w = self.task.world
        out = np.zeros(len(viewpoints), bool)
        for i, (v, k, c) in enumerate(zip(viewpoints.tolist(), views.tolist(), targets.tolist())):
            truth = self.analysis.truth(int(w.scan_of[v]))
            out[i] = truth.distance[v - truth.offset, k, c] <= self.radius
        return out

    def positive_pool(self, scan: int, category: int) -> np.ndarray:
        """(M, 2) global viewpoint and view of every view of the scan that shows the category within the success distance."""
        truth = self.analysis.truth(scan)
        local, view = np.nonzero(truth.distance[:, :, category] <= self.radius)
        return np.stack([local + truth.offset, view], 1).astype(np.int64)

    def examples(self, viewpoints: np.ndarray, views: np.ndarray, targets: np.ndarray, labels: np.ndarray, source: list[str], episode: list[str], mode: list[str]) -> VerifierExamples:
        """Examples of these views (inputs of every conversion)."""
        viewpoints, views, targets = (np.asarray(x, np.int64) for x in (viewpoints, views, targets))
        shares = {k: np.sqrt(np.maximum(self.semantics.views(viewpoints, views, k), 0.0)).astype(np.float32) for k in CONVERSIONS}
        names = self.task.world.scan_names
        house = [names[int(s)] for s in self.task.world.scan_of[viewpoints]]
        geometry = view_geometry(self.task, viewpoints, views, self.depth_readings)
        return VerifierExamples(shares, geometry, targets, np.asarray(labels, np.int64), viewpoints, views, house, list(source), list(episode), list(mode))

    def from_failures(self, rolled: Rolled, rule: str, negatives: str = "all") -> tuple[VerifierExamples, dict[str, Any]]:
        """Negatives: the final observations of the failed episodes (those that ended with STOP, or
        ``negatives="all"`` of them; module docstring), with their modes."""
        task = self.task
        failed = np.flatnonzero(~rolled.success & (rolled.stopped if negatives == "stopped" else True))
        views = attended_views(task, rolled.final[failed], rolled.goals[failed], rolled.faced[failed], rule)
        in_view = self.near(rolled.final[failed], views, rolled.goals[failed])
        keep = failed[~in_view]
        traces = self.analysis.traces([rolled.episodes[i] for i in keep], [rolled.trajectories[i] for i in keep], rolled.stopped[keep])
        modes = [self.analysis.classify(t).mode for t in traces]
        ex = self.examples(
            rolled.final[keep], views[~in_view], rolled.goals[keep], np.zeros(len(keep)),
            ["failed_stop" if rolled.stopped[i] else "truncated" for i in keep], [rolled.episodes[i].episode_id for i in keep], modes,
        )  # fmt: skip
        stats = {
            "episodes": len(rolled.episodes), "agent_SR": float(rolled.success.mean()), "failed": int((~rolled.success).sum()),
            "failed_stop": int((~rolled.success & rolled.stopped).sum()), "excluded_in_view": int(in_view.sum()),
        }  # fmt: skip
        return ex, stats

    def from_successes(self, rolled: Rolled, rule: str) -> tuple[VerifierExamples, int]:
        """Positives: the final observations of the successful episodes whose attended view shows
        the target within the success distance, and how many were left out (module docstring)."""
        won = np.flatnonzero(rolled.success)
        views = attended_views(self.task, rolled.final[won], rolled.goals[won], rolled.faced[won], rule)
        ok = self.near(rolled.final[won], views, rolled.goals[won])
        keep = won[ok]
        k = len(keep)
        return self.examples(rolled.final[keep], views[ok], rolled.goals[keep], np.ones(k), ["successful_stop"] * k, [rolled.episodes[i].episode_id for i in keep], [""] * k), int((~ok).sum())

    def matched_positives(self, negatives: VerifierExamples, per_negative: float, rng: np.random.Generator) -> VerifierExamples:
        """Positives matched to the negatives by house and category (module docstring)."""
        w = self.task.world
        n = int(round(per_negative * len(negatives)))
        order = np.concatenate([rng.permutation(len(negatives)) for _ in range(math.ceil(per_negative))])[:n] if len(negatives) else np.zeros(0, np.int64)
        pools: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        picks = []
        for i in order.tolist():
            key = (int(w.scan_of[negatives.viewpoint[i]]), int(negatives.target[i]))
            if key not in pools:
                pool = self.positive_pool(*key)
                pools[key] = (pool, rng.permutation(len(pool)))
            pool, perm = pools[key]
            if not len(pool):
                continue
            if not len(perm):  # every view used: draw again
                perm = rng.permutation(len(pool))
            picks.append((*pool[perm[0]], key[1]))
            pools[key] = (pool, perm[1:])
        p = np.array(picks, np.int64).reshape(-1, 3)
        k = len(p)
        return self.examples(p[:, 0], p[:, 1], p[:, 2], np.ones(k), ["positive"] * k, [""] * k, [""] * k)


def _key_parts(agent: str | Path, config: VerifierDataConfig, semantics: Any) -> tuple[str, str, dict[str, Any]]:
    """(:func:`cache_key`, the agent checkpoint's SHA-256, the settings the key digests)."""
    import dataclasses
    import hashlib
    import json

    from langnav.provenance import code_digest

    h = hashlib.sha256()
    with open(agent, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    agent_sha256 = h.copy().hexdigest()
    settings = {k: v for k, v in dataclasses.asdict(config).items() if k not in ("agent", "input", "cache")}
    keyed = {"data": settings, "semantics": dataclasses.asdict(semantics), "format": 1, "code": code_digest()}
    h.update(json.dumps(keyed, sort_keys=True).encode())
    return h.hexdigest()[:20], agent_sha256, keyed


def cache_key(agent: str | Path, config: VerifierDataConfig, semantics: Any) -> str:
    """A digest of what the examples depend on: the agent checkpoint's bytes, the data settings
    but ``agent``, ``input`` and ``cache`` (every conversion is built), the semantics settings and
    the code that builds them (:func:`langnav.provenance.code_digest` of the package: a cache built
    by other code is built again)."""
    return _key_parts(agent, config, semantics)[0]


# ----- the example cache: one .npz of plain arrays, its structure in a JSON header -----------------------
CACHE_FORMAT = "langnav-verifier-data"
"""The ``format`` of a cache file's header."""
CACHE_VERSION = 2
"""Layout of the cache file (1 was a pickle, ``verifier_data_<key>.pkl``: never read, never unpickled)."""
ARRAY_FIELDS = ("geometry", "target", "label", "viewpoint", "view")
"""The array fields of :class:`VerifierExamples` besides ``shares`` (one per conversion)."""
LIST_FIELDS = ("house", "source", "episode", "mode")
"""The string-list fields of :class:`VerifierExamples`, kept in the header."""
_NUMERIC_KINDS = "biuf"  # bool, signed and unsigned integers, floats: no objects, no strings


class _CacheFault(Exception):
    """Why a cache file cannot be used; ``built_otherwise``: it is whole, but of another key."""

    def __init__(self, reason: str, built_otherwise: bool = False) -> None:
        super().__init__(reason)
        self.built_otherwise = built_otherwise


def _encode_cache(out: tuple[dict[str, VerifierExamples], dict[str, dict[str, Any]]], header: dict[str, Any]) -> dict[str, np.ndarray]:
    """The arrays of a cache file (``header`` completed with the splits' structure and the statistics)."""
    import json

    splits, stats = out
    arrays: dict[str, np.ndarray] = {}
    layout: dict[str, Any] = {}
    for split, ex in splits.items():
        named = {f"{split}.shares.{k}": v for k, v in ex.shares.items()} | {f"{split}.{f}": getattr(ex, f) for f in ARRAY_FIELDS}
        for name, a in named.items():
            if not isinstance(a, np.ndarray) or a.dtype.kind not in _NUMERIC_KINDS:
                raise TypeError(f"verifier-data cache: {name} is not a numeric array ({type(a).__name__} {getattr(a, 'dtype', '')})")
        arrays |= named
        layout[split] = {
            "n": len(ex), "conversions": list(ex.shares),
            "arrays": {name: [a.dtype.str, list(a.shape)] for name, a in named.items()},
            **{f: list(getattr(ex, f)) for f in LIST_FIELDS},
        }  # fmt: skip
    text = json.dumps({**header, "splits": layout, "stats": stats})
    arrays["header"] = np.frombuffer(text.encode("utf-8"), np.uint8)
    return arrays


def _decode_cache(path: Path, header_expected: dict[str, Any]) -> tuple[dict[str, VerifierExamples], dict[str, dict[str, Any]]]:
    """The examples and statistics of the cache file ``path``; :class:`_CacheFault` when it is not
    exactly a cache of ``header_expected`` (format, version, key, agent, settings) as written."""
    import json
    import zipfile

    with open(path, "rb") as f:
        magic = f.read(4)
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise _CacheFault(f"not an .npz archive: it begins {magic!r} (a pickle is never unpickled)")
    z = np.load(path, allow_pickle=False)  # and should it have become a pickle since: refused, never run
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise _CacheFault("a single .npy array, not an .npz archive")
    with z:
        for info in z.zip.infolist():  # stored as np.savez writes them: what is read is no larger than the file
            if info.compress_type != zipfile.ZIP_STORED or info.file_size != info.compress_size:
                raise _CacheFault(f"member {info.filename} is compressed (np.savez stores its arrays)")
        if "header" not in z.files:
            raise _CacheFault("no header")
        raw = z["header"]
        if raw.dtype != np.uint8 or raw.ndim != 1:
            raise _CacheFault(f"header of dtype {raw.dtype} and shape {raw.shape}, expected UTF-8 bytes")
        try:
            header = json.loads(raw.tobytes().decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError) as err:
            raise _CacheFault(f"header is not JSON ({type(err).__name__})") from None
        if not isinstance(header, dict):
            raise _CacheFault("header is not a JSON object")
        for name, want in header_expected.items():
            if header.get(name) != want:
                raise _CacheFault(f"its {name} does not match this run's", built_otherwise=name not in ("format", "version"))
        layout, stats = header.get("splits"), header.get("stats")
        if not isinstance(layout, dict) or not isinstance(stats, dict):
            raise _CacheFault("header without the splits' layout and statistics")
        members = {"header"}
        splits: dict[str, VerifierExamples] = {}
        for split, lay in layout.items():
            if not isinstance(lay, dict) or not isinstance(lay.get("n"), int) or not isinstance(lay.get("arrays"), dict) or not isinstance(lay.get("conversions"), list):
                raise _CacheFault(f"split {split}: malformed layout")
            n = lay["n"]
            for f in LIST_FIELDS:
                values = lay.get(f)
                if not isinstance(values, list) or len(values) != n or not all(isinstance(v, str) for v in values):
                    raise _CacheFault(f"split {split}: {f} is not {n} strings")
            names = [f"{split}.shares.{k}" for k in lay["conversions"]] + [f"{split}.{f}" for f in ARRAY_FIELDS]
            if sorted(names) != sorted(lay["arrays"]):
                raise _CacheFault(f"split {split}: arrays {sorted(lay['arrays'])}, expected {sorted(names)}")
            loaded: dict[str, np.ndarray] = {}
            for name in names:
                if name not in z.files:
                    raise _CacheFault(f"no array {name}")
                a = z[name]
                dtype, shape = lay["arrays"][name]
                if a.dtype.kind not in _NUMERIC_KINDS or a.dtype.str != dtype or list(a.shape) != shape:
                    raise _CacheFault(f"{name} is {a.dtype.str} {list(a.shape)}, the header says {dtype} {shape}")
                two_d = name.startswith(f"{split}.shares.") or name == f"{split}.geometry"
                if a.ndim != (2 if two_d else 1) or a.shape[0] != n:
                    raise _CacheFault(f"{name} has shape {list(a.shape)} for {n} examples")
                loaded[name] = a
            members |= set(names)
            splits[split] = VerifierExamples(
                {k: loaded[f"{split}.shares.{k}"] for k in lay["conversions"]}, *(loaded[f"{split}.{f}"] for f in ARRAY_FIELDS),
                *(list(lay[f]) for f in LIST_FIELDS),
            )  # fmt: skip
        extra = sorted(set(z.files) - members)
        if extra:
            raise _CacheFault(f"unexpected arrays {', '.join(extra)}")
    return splits, stats


def cached_verifier_data(build: Any, agent: str | Path, config: VerifierDataConfig, semantics_config: Any) -> tuple[dict[str, VerifierExamples], dict[str, dict[str, Any]]]:
    """``build()`` (:func:`build_verifier_data`), kept in ``config.cache`` as
    ``verifier_data_<key>.npz`` (:func:`cache_key`) and read back by a later call with the same key;
    no cache: ``build()``.

    The file holds data only — numeric arrays, read with ``allow_pickle=False``, and a JSON header
    with the strings, the statistics and what built it (:data:`CACHE_FORMAT`, :data:`CACHE_VERSION`,
    the key, the agent checkpoint's SHA-256, the settings) — so reading it never runs code. As with
    the graph cache (:mod:`langnav.world.cache`), the cache only ever costs or saves time: a file that
    is not exactly what this call would write (damaged, truncated, compressed, arrays of another shape
    or dtype, built with another key, an old or planted pickle) is reported in one warning line naming
    it, and the examples are built again and replace it. Something other than a file where the cache
    belongs (a folder, a FIFO) is reported the same way and left alone; a folder that cannot be written
    is reported and the examples are used uncached."""
    import json

    from langnav.io import atomic_open
    from langnav.world.cache import warn

    if not config.cache:
        return build()
    folder = Path(config.cache)
    key, agent_sha256, settings = _key_parts(agent, config, semantics_config)
    path = folder / f"verifier_data_{key}.npz"
    header = json.loads(json.dumps({"format": CACHE_FORMAT, "version": CACHE_VERSION, "key": key, "agent_sha256": agent_sha256, "settings": settings}))
    if os.path.lexists(path) and not path.is_file():
        warn(f"{path}: not a file where the verifier-data cache belongs; building the examples uncached (remove it to cache them)")
        return build()
    if path.exists():
        try:
            return _decode_cache(path, header)
        except _CacheFault as fault:
            what = "built otherwise" if fault.built_otherwise else "damaged"
            reason = str(fault)
        except OSError as err:
            what, reason = "damaged", f"cannot read it ({err.strerror or err})"
        except Exception as err:  # noqa: BLE001  (whatever np.load makes of damaged bytes: BadZipFile, EOFError, ValueError, zlib.error, ...)
            what, reason = "damaged", f"not a readable .npz ({type(err).__name__}: {err})"
        warn(f"{path}: {what} verifier-data cache ({reason[:200]}); building the examples again")
    out = build()
    arrays = _encode_cache(out, header)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_open(path, "wb") as f:
            np.savez(f, allow_pickle=False, **arrays)
    except (OSError, LangnavError) as err:
        warn(f"{folder}: cannot write the verifier-data cache ({getattr(err, 'strerror', None) or err}); continuing without it")
    return out


def build_verifier_data(task: ObjectNavTask, model: nn.Module, config: VerifierDataConfig, semantics: TaskSemantics, analysis: FailureAnalysis) -> tuple[dict[str, VerifierExamples], dict[str, dict[str, Any]]]:
    """The examples of every split (:data:`SPLITS`) and their statistics (class balance, episodes,
    the agent's SR on them, negatives left out)."""
    rng = np.random.default_rng(config.seed)
    builder = ExampleBuilder(task, semantics, analysis, config.depth_readings)
    train_eps = list(task.splits["train"])
    if config.train_episodes:
        train_eps = train_eps[: config.train_episodes]
    stats: dict[str, dict[str, Any]] = {}
    out: dict[str, VerifierExamples] = {}
    parts = [("seen", train_eps), *((part, unseen_episodes(task, config.unseen_episodes, rng, part)) for part in UNSEEN_PARTS)]
    for part, episodes in parts:
        where = "training houses" if part == "seen" else f"{UNSEEN_PARTS[part]} houses (the verifier's {part} split)"
        rolled = roll(task, model, episodes)
        negatives, rolled_stats = builder.from_failures(rolled, config.view, config.negatives)
        if not len(negatives):
            raise LangnavError(f"verifier data: the agent failed no episode of the {where} ({len(episodes)} episodes), so there are no negatives; roll more episodes")
        if config.positives == "stops":
            positives, rolled_stats["excluded_success_not_in_view"] = builder.from_successes(rolled, config.view)
            if not len(positives):
                raise LangnavError(f"verifier data: the agent succeeded in no episode of the {where} ({len(episodes)} episodes), so data.positives=stops has no positives; roll more episodes or use data.positives=matched")
        else:
            positives = builder.matched_positives(negatives, config.positives_per_negative, rng)
        both = VerifierExamples.concat([negatives, positives])
        if part in UNSEEN_PARTS:
            out[part] = both
            stats[part] = {**rolled_stats, "houses_of": UNSEEN_PARTS[part]}
            continue
        perm = rng.permutation(len(both))
        k = max(1, int(round(config.val_fraction * len(both))))
        out["val_seen"], out["train"] = both.subset(np.sort(perm[:k])), both.subset(np.sort(perm[k:]))
        stats["train"] = dict(rolled_stats)
        stats["val_seen"] = {"held_out_from": "train"}
    for split in SPLITS:
        stats[split] = {**out[split].balance(), **stats[split]}
    return {s: out[s] for s in SPLITS}, stats
