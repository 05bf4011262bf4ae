"""The heterogeneous zone graph (HZG): which objects go together where, learned from exploration.

Built by ``langnav data hzg --out hzg.json`` from **exploration logs** of the training houses:
random walks (``walks_per_house`` × ``walk_steps`` panoramic steps from random starts), a trained
object-search agent's greedy episodes on training episodes (``--agent CKPT``: learned
exploration), or any log of (viewpoint, heading) poses (:func:`build_hzg`'s ``poses`` / ``walks``). Every pose of a log yields 12
*observations*, one per heading sector of its panorama (the sector's three elevations together):
the bag of categories the detector reports there (:class:`~langnav.tasks.objectnav.scene_graph.detections.NodeTable`),
the pose, and the room type of the viewpoint (the house annotation).

* **Zones**: per room type, k-means (``k`` clusters) over the binary bags of that room type's
  observations; a zone is its centroid (how often each category is seen in it) and its size. A room
  type with fewer distinct observations than ``k`` is an error naming it; a room type never
  observed has no zones.
* **Object relations** (directed, category a → category b, "b is <rel> of a"), from pairs of
  detections: each detection is placed in 3-D from its view's heading and elevation, its box centre
  and its depth reading. In the same view, in the frame of that view: ``left`` / ``right`` (lateral
  offset beyond 0.3 m), ``front`` / ``behind`` (b nearer / farther by 0.5 m), ``above`` / ``below``
  (0.3 m), and anywhere in the same panorama ``near`` (within ``near_m``). All seven are derivable
  on the graph, because a detection carries a box and a depth reading.
* **Zone relations** (directed, zone a → zone b): at one pose, b in the sector 30–150° clockwise of
  a's is ``right``, counter-clockwise ``left``, opposite ``behind``, the neighbouring sector
  ``near``; a step of the walk from a sector of zone a to the heading it moved in seeing zone b
  is ``front``. ``above`` / ``below`` are not derivable between zones (zones lie on one floor).
* **Adjacency**: one channel per room type — how often two categories are seen in the same
  observation of that room type — plus the self-connection channel (the identity), and, for the
  co-occurrence-only ablation, the same counted over all observations regardless of room.

Every count is kept when seen at least ``min_count`` (3) times and max–min normalised per channel
(over all its entries, whose minimum is the 0 of a pair never seen: a kept edge weighs count / max).

The file names the house set (the training houses) and the categories; a policy built on another
house set or category list gets a :class:`LangnavError` naming both (:func:`check_hzg`).

**What built it.** The file records the settings it was built with (``settings``: these
:class:`HZGConfig` fields; ``built_for``: the world and detector settings of the object-search
config whose houses were explored, :func:`built_for`) and the code that built it (``code``:
:func:`langnav.provenance.code_digest` of :data:`HZG_CODE`). A policy given an HZG file built for
other world or detector settings, or by other code, or an HZG of format version 1 (whose zones
depended on the order of the log), gets a :class:`LangnavError` naming both sides; a checkpoint's
own copy of its HZG is what it was trained with and is not re-judged. ``langnav data hzg --reuse``
keeps an existing file only when all three match.

**Order does not matter.** The file is a function of the *set* of walks: every count is a sum, and
k-means runs on the distinct observations of a room type (sorted, each weighted by how often it
occurs), so its k-means++ draw never sees the order of the rows; zones are then numbered by size
(largest first, ties by centroid). A log given in another order gives the same file, byte for byte
(``langnav data hzg --shuffle-log`` checks it).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from langnav.config import MAX_EPISODE_STEPS, PosFloat, Range, Seed
from langnav.errors import DataError, LangnavError
from langnav.provenance import code_digest
from langnav.world.geometry import NUM_HEADINGS, VIEW_ELEVATIONS, VIEW_HEADINGS

FORMAT = "langnav-hzg"
VERSION = 2
"""2: order-independent zones and a record of what built the file (1: neither)."""
HZG_CODE = (
    "langnav.world",
    "langnav.env",
    "langnav.tasks.objectnav.scene_graph",
    "langnav.tasks.objectnav.search",
    "langnav.tasks.objectnav.hzg_command",
)
"""The code an HZG depends on (its ``code`` digest): the houses, the env the walks step, the
detector and node table, and this builder."""
OBJECT_RELATIONS = ("left", "right", "front", "behind", "above", "below", "near")
"""Directed object relations (b relative to a)."""
ZONE_RELATIONS = ("left", "right", "front", "behind", "near")
"""Directed zone relations (``above`` / ``below`` are not derivable between zones)."""
HFOV = VFOV = math.radians(60.0)
CAMERA_HEIGHT_M = 1.5


@dataclass
class HZGConfig:
    """How ``langnav data hzg`` explores and clusters."""

    k: Annotated[int, Range(ge=1, le=1000)] = 4
    """Zones per room type (at most 1,000)."""
    walks_per_house: Annotated[int, Range(ge=1, le=100_000)] = 16
    """Random walks per training house (at most 100,000)."""
    walk_steps: Annotated[int, Range(ge=1, le=MAX_EPISODE_STEPS - 1)] = 40
    """Panoramic steps per walk (at most :data:`~langnav.config.MAX_EPISODE_STEPS` - 1)."""
    min_count: Annotated[int, Range(ge=1, le=10**9)] = 3
    """Keep a relation or co-occurrence seen at least this often."""
    near_m: PosFloat = 1.5
    """Two detections within this distance (m) are ``near``."""
    seed: Seed = 0
    """Seed of the walks and of k-means."""


# ----- exploration ---------------------------------------------------------------------------------
def random_walk_poses(world, starts: np.ndarray, steps: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(viewpoints, headings), each (steps + 1, B): random panoramic walks (never STOP) from ``starts``."""
    from langnav.env import STOP, BatchNavEnv, EnvConfig

    env = BatchNavEnv(world, None, EnvConfig(action_space="panoramic", max_steps=steps + 1, panorama=False))
    obs = env.reset(starts, rng.uniform(0, 2 * math.pi, len(starts)))
    vps, heads = [env.viewpoint.copy()], [env.heading.copy()]
    for _ in range(steps):
        mask = obs["action_mask"].copy()
        mask[:, STOP] = False
        score = np.where(mask, rng.random(mask.shape), -1.0)
        a = np.where(mask.any(1), score.argmax(1), STOP)
        obs, _, _ = env.step(a)
        vps.append(env.viewpoint.copy())
        heads.append(env.heading.copy())
    return np.stack(vps), np.stack(heads)


def house_walks(world, houses: list[str], config: HZGConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(viewpoints, headings), each (walk_steps + 1, walks_per_house × houses): random walks from
    random starts in each of ``houses``."""
    scan_index = {sc.name: i for i, sc in enumerate(world.scans)}
    starts = [int(world.offsets[scan_index[name]]) + rng.integers(int(world.sizes[scan_index[name]]), size=config.walks_per_house) for name in houses]
    return random_walk_poses(world, np.concatenate(starts), config.walk_steps, rng)


def relation_transfer(task, config: HZGConfig, *, split: str = "test", min_count: int = 20) -> dict[str, Any]:
    """Whether the directed object relations of the training houses hold in unseen houses — the
    property RTNet's relations need to be worth learning. Random walks (``config``) in the training
    houses and in the ``split`` houses count, per ordered category pair, how often b is right / left
    (above / below) of a; over the pairs seen at least ``min_count`` times on that axis in both, it
    gives the share whose dominant direction agrees (``left_right_agreement``, chance 0.5) and the
    correlation of the share "right" between the two (``left_right_correlation``; likewise
    ``above_below_*``)."""
    rng = np.random.default_rng(config.seed)
    counts = []
    for houses in (list(task.data.split_houses["train"]), list(task.data.split_houses[split])):
        vps, _ = house_walks(task.world, houses, config, rng)
        counts.append(object_relation_counts(task.nodes, task.world, vps.ravel(), len(task.categories), config.near_m))
    out: dict[str, Any] = {"split": split, "min_count": min_count}
    for axis, (pos, neg) in (("left_right", ("right", "left")), ("above_below", ("above", "below"))):
        i, j = OBJECT_RELATIONS.index(pos), OBJECT_RELATIONS.index(neg)
        tot = [c[..., i] + c[..., j] for c in counts]
        keep = (tot[0] >= min_count) & (tot[1] >= min_count)
        share = [c[..., i][keep] / t[keep] for c, t in zip(counts, tot)]
        n = int(keep.sum())
        out[f"{axis}_pairs"] = n
        out[f"{axis}_agreement"] = float(np.mean((share[0] > 0.5) == (share[1] > 0.5))) if n else float("nan")
        out[f"{axis}_correlation"] = float(np.corrcoef(share[0], share[1])[0, 1]) if n > 2 and share[0].std() > 0 and share[1].std() > 0 else float("nan")
    return out


def _sector_bags(nodes, viewpoints: np.ndarray, num_categories: int) -> np.ndarray:
    """(P, 12, C) bool: category detected in each heading sector of each viewpoint."""
    cat, view, mask = nodes.category[viewpoints], nodes.view[viewpoints], nodes.mask[viewpoints]
    bags = np.zeros((len(viewpoints), NUM_HEADINGS, num_categories), bool)
    p, k = np.nonzero(mask)
    bags[p, view[p, k] % NUM_HEADINGS, cat[p, k]] = True
    return bags


def node_points(nodes, world, viewpoints: np.ndarray) -> np.ndarray:
    """(P, N, 3) 3-D position of every node of the panoramas of ``viewpoints`` (box centre at its
    depth reading, seen from the camera)."""
    view, box, prox = nodes.view[viewpoints], nodes.box[viewpoints], nodes.proximity[viewpoints]
    depth = np.where(prox > 0, 1.0 / np.maximum(prox, 1e-6) - 1.0, 0.0)
    cx, cy = (box[..., 0] + box[..., 2]) / 2, (box[..., 1] + box[..., 3]) / 2
    head = VIEW_HEADINGS[view] + (cx - 0.5) * HFOV
    elev = VIEW_ELEVATIONS[view] - (cy - 0.5) * VFOV
    flat = depth * np.cos(elev)
    offset = np.stack([flat * np.sin(head), flat * np.cos(head), depth * np.sin(elev)], -1)
    cam = world.positions[viewpoints][:, None, :] + np.array([0.0, 0.0, CAMERA_HEIGHT_M])
    return cam + offset


def pair_relations(offset: np.ndarray, same_view: np.ndarray, heading: np.ndarray, near_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The :data:`OBJECT_RELATIONS` of object b relative to object a, for pairs whose 3-D offset
    ``b − a`` is ``offset`` (…, 3), seen in one view or not (``same_view`` …), a's view facing
    ``heading`` (…, radians): ``(holds, known)``, each (…, 7) bool. ``near`` is known for every
    pair; the six directions only for two objects of one view (left / right across the view's
    axis beyond 0.3 m, front / behind along it beyond 0.5 m, above / below beyond 0.3 m)."""
    d = np.asarray(offset, np.float64)
    fwd = d[..., 0] * np.sin(heading) + d[..., 1] * np.cos(heading)
    lat = d[..., 0] * np.cos(heading) - d[..., 1] * np.sin(heading)
    by_name = {"left": lat < -0.3, "right": lat > 0.3, "front": fwd < -0.5, "behind": fwd > 0.5, "above": d[..., 2] > 0.3, "below": d[..., 2] < -0.3,
               "near": np.linalg.norm(d, axis=-1) < near_m}
    holds = np.stack([by_name[r] for r in OBJECT_RELATIONS], -1)
    same = np.broadcast_to(np.asarray(same_view, bool), holds.shape[:-1])
    known = np.stack([np.ones_like(same) if r == "near" else same for r in OBJECT_RELATIONS], -1)
    return holds, known


def object_relation_counts(nodes, world, viewpoints: np.ndarray, num_categories: int, near_m: float) -> np.ndarray:
    """(C, C, 7) counts of each directed relation (b relative to a) over the panoramas of ``viewpoints``."""
    C = num_categories
    counts = np.zeros((C, C, len(OBJECT_RELATIONS)), np.int64)
    pts = node_points(nodes, world, viewpoints)
    cat, view, mask = nodes.category[viewpoints], nodes.view[viewpoints], nodes.mask[viewpoints]
    N = cat.shape[1]
    ia, ib = np.nonzero(~np.eye(N, dtype=bool))
    ok = mask[:, ia] & mask[:, ib] & (cat[:, ia] != cat[:, ib])
    p, e = np.nonzero(ok)
    a, b = cat[p, ia[e]], cat[p, ib[e]]
    holds, known = pair_relations(pts[p, ib[e]] - pts[p, ia[e]], view[p, ia[e]] == view[p, ib[e]], VIEW_HEADINGS[view[p, ia[e]]], near_m)
    k, r = np.nonzero(holds & known)
    np.add.at(counts, (a[k], b[k], r), 1)
    return counts


def normalise(counts: np.ndarray, min_count: int) -> np.ndarray:
    """Counts below ``min_count`` dropped, then each channel (last axis) max–min normalised over
    all its entries: the minimum is the 0 of an unseen pair, so a kept count weighs count / max."""
    kept = np.where(counts >= min_count, counts, 0).astype(np.float64)
    hi = kept.reshape(-1, kept.shape[-1]).max(0) if kept.size else np.zeros(kept.shape[-1])
    return (kept / np.where(hi > 0, hi, 1.0)).astype(np.float32)


def build_hzg(
    task, config: HZGConfig, poses: tuple[np.ndarray, np.ndarray] | None = None, walks: list[tuple[np.ndarray, np.ndarray]] | None = None, *, shuffle: bool = False
) -> dict[str, Any]:
    """The HZG (a JSON-ready dict) of a set-up object-search task's training houses, from random
    walks, or ``poses`` = (viewpoints, headings) of shape (T, B) (B walks of T poses), or ``walks``
    = a list of (viewpoints, headings) of any lengths (e.g. an agent's episodes). ``shuffle``
    permutes the walks first (a check: the graph is the same)."""
    w, nodes = task.world, task.nodes
    exploration = "random walks" if walks is None and poses is None else "given poses" if walks is None else "agent episodes"
    rng = np.random.default_rng(config.seed)
    houses = list(task.data.split_houses["train"])
    if walks is None:
        if poses is None:
            poses = house_walks(w, houses, config, rng)
        walks = [(poses[0][:, b], poses[1][:, b]) for b in range(poses[0].shape[1])]
    if shuffle:
        walks = [walks[i] for i in np.random.default_rng(config.seed + 1).permutation(len(walks))]
    if not walks or not sum(len(v) for v, _ in walks):
        raise LangnavError("hzg: the exploration log is empty")
    flat = np.concatenate([np.asarray(v, np.int64) for v, _ in walks])
    heads = np.concatenate([np.asarray(h, np.float64) for _, h in walks])
    walk_id = np.repeat(np.arange(len(walks)), [len(v) for v, _ in walks])
    C, rooms = len(task.categories), list(task.room_types)
    bags = _sector_bags(nodes, flat, C)  # (P, 12, C)
    room = task.viewpoint_room[flat]  # (P,) room type index (-1: none)
    obs_bag = bags.reshape(-1, C)
    obs_room = np.repeat(room, NUM_HEADINGS)
    # zones
    zones: dict[str, list[dict[str, Any]]] = {}
    zone_of = np.full(len(obs_bag), -1, np.int64)  # global zone id per observation
    zone_ids: list[tuple[str, int]] = []
    for r, name in enumerate(rooms):
        sel = np.flatnonzero(obs_room == r)
        if not len(sel):
            continue
        X = obs_bag[sel].astype(np.float32)
        distinct = len(np.unique(X, axis=0))
        if config.k > distinct:
            raise LangnavError(
                f"hzg: k={config.k} zones per room type, but room type {name!r} has only {distinct} distinct observations "
                f"({len(sel)} in all) in the exploration log of houses {', '.join(houses)}; lower --k or explore more (--walks, --steps)"
            )
        labels, centroids = _zones(X, config.k, config.seed)
        base = len(zone_ids)
        zone_of[sel] = base + labels
        zones[name] = [{"centroid": [round(float(x), 4) for x in centroids[z]], "count": int((labels == z).sum())} for z in range(config.k)]
        zone_ids += [(name, z) for z in range(config.k)]
    Z = len(zone_ids)
    zrel = np.zeros((max(Z, 1), max(Z, 1), len(ZONE_RELATIONS)), np.int64)
    zs = zone_of.reshape(-1, NUM_HEADINGS)  # (P, 12)
    for d in range(1, NUM_HEADINGS):
        a, b = zs, np.roll(zs, -d, axis=1)  # b: d sectors clockwise of a
        rel = "near" if d in (1, NUM_HEADINGS - 1) else "right" if d <= 5 else "behind" if d == 6 else "left"
        ok = (a >= 0) & (b >= 0)
        np.add.at(zrel, (a[ok], b[ok], ZONE_RELATIONS.index(rel)), 1)
        if rel == "near":  # neighbouring sectors are also left / right of each other
            np.add.at(zrel, (a[ok], b[ok], ZONE_RELATIONS.index("right" if d == 1 else "left")), 1)
    # front: the sector faced before a move of a walk -> the sector faced after it
    sector = np.round(np.mod(heads, 2 * math.pi) / (2 * math.pi / NUM_HEADINGS)).astype(np.int64) % NUM_HEADINGS
    step = np.flatnonzero((walk_id[1:] == walk_id[:-1]) & (flat[1:] != flat[:-1]))
    before, after = zs[step, sector[step]], zs[step + 1, sector[step + 1]]
    ok = (before >= 0) & (after >= 0)
    np.add.at(zrel, (before[ok], after[ok], ZONE_RELATIONS.index("front")), 1)
    # object relations and adjacency
    orel = object_relation_counts(nodes, w, flat, C, config.near_m)
    pair = obs_bag[:, :, None] & obs_bag[:, None, :]
    adjacency: dict[str, list] = {}
    for r, name in enumerate(rooms):
        sel = obs_room == r
        if not sel.any():
            continue
        cnt = pair[sel].sum(0)
        np.fill_diagonal(cnt, 0)
        adjacency[name] = _edges(normalise(cnt[..., None], config.min_count)[..., 0])
    co = pair.sum(0)
    np.fill_diagonal(co, 0)
    return {
        "format": FORMAT, "version": VERSION, "categories": list(task.categories), "room_types": rooms, "houses": houses,
        "settings": asdict(config), "built_for": built_for(task.config), "code": code_digest(*HZG_CODE), "exploration": exploration, "observations": int(len(obs_bag)), "poses": int(len(flat)),
        "object_relations": list(OBJECT_RELATIONS), "zone_relations": list(ZONE_RELATIONS),
        "zones": zones,
        "zone_edges": [[*zone_ids[a], *zone_ids[b], ZONE_RELATIONS[k], v] for a, b, k, v in _edges3(normalise(zrel, config.min_count)[:Z, :Z])],
        "object_edges": [[task.categories[a], task.categories[b], OBJECT_RELATIONS[k], v] for a, b, k, v in _edges3(normalise(orel, config.min_count))],
        "adjacency": {room_name: [[task.categories[a], task.categories[b], v] for a, b, v in e] for room_name, e in adjacency.items()},
        "cooccurrence": [[task.categories[a], task.categories[b], v] for a, b, v in _edges(normalise(co[..., None], config.min_count)[..., 0])],
    }


def _zones(X: np.ndarray, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(labels (n,), centroids (k, C)) of k-means over the rows of ``X``, independent of their
    order: clustered are the distinct rows (np.unique sorts them), each weighted by its count, and
    the zones are numbered largest first (ties by centroid)."""
    from sklearn.cluster import KMeans

    distinct, inverse, counts = np.unique(X, axis=0, return_inverse=True, return_counts=True)
    km = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(distinct, sample_weight=counts.astype(np.float64))
    labels = km.labels_[inverse.ravel()]
    sizes = np.bincount(labels, minlength=k)
    # the means of the rows themselves (exact sums of 0/1 values), not k-means' own centres, whose
    # last bits (and the sign of a zero) depend on its thread count
    sums = np.zeros((k, X.shape[1]))
    np.add.at(sums, labels, X.astype(np.float64))
    centroids = sums / np.maximum(sizes, 1)[:, None]
    order = np.lexsort((*np.round(centroids, 4).T[::-1], -sizes))  # size descending, then centroid
    rank = np.empty(k, np.int64)
    rank[order] = np.arange(k)
    return rank[labels], centroids[order]


def built_for(config: Any) -> dict[str, Any]:
    """The settings of an object-search config that an HZG of its houses depends on: the world
    (houses, seed, shares, priors) and the detector (the observations the graph is counted from)."""
    return {
        "world": json.loads(json.dumps(asdict(config.world))),
        "detector": config.task.detector,
        "detector_settings": json.loads(json.dumps(asdict(config.task.detector_settings))),
    }


def _edges(m: np.ndarray) -> list:
    a, b = np.nonzero(m > 0)
    return [[int(i), int(j), round(float(m[i, j]), 4)] for i, j in zip(a, b)]


def _edges3(m: np.ndarray) -> list:
    a, b, k = np.nonzero(m > 0)
    return [[int(i), int(j), int(r), round(float(m[i, j, r]), 4)] for i, j, r in zip(a, b, k)]


# ----- files -------------------------------------------------------------------------------------
def save_hzg(graph: dict[str, Any], path: str | Path) -> None:
    """Write the HZG as JSON."""
    from langnav.io import make_parents

    make_parents(Path(path)).write_text(json.dumps(graph))


def load_hzg(path: str | Path) -> dict[str, Any]:
    """Read an HZG file; a file that is not one is a :class:`DataError` naming it and the fault."""
    p = Path(path)
    try:
        graph = json.loads(p.read_text())
    except FileNotFoundError:
        raise DataError("no such HZG file (build one with `langnav data hzg --out FILE`)", file=str(p)) from None
    except IsADirectoryError:
        raise DataError("not an HZG JSON file (it is a folder)", file=str(p)) from None
    except OSError as err:
        raise DataError(f"cannot read the HZG file ({err.strerror or err})", file=str(p)) from None
    except UnicodeDecodeError as err:
        raise DataError(f"not an HZG JSON file (not UTF-8 text: {err.reason} at byte {err.start})", file=str(p)) from None
    except json.JSONDecodeError as err:
        raise DataError(f"not an HZG JSON file ({err})", file=str(p)) from None
    except ValueError as err:  # an integer literal past Python's 4,300-digit limit
        raise DataError(f"not an HZG JSON file ({str(err).split(';')[0]})", file=str(p)) from None
    except (RecursionError, MemoryError):
        raise DataError("not an HZG JSON file (nested too deeply or too large to read)", file=str(p)) from None
    validate_hzg(graph, str(p))
    return graph


def validate_hzg(graph: Any, source: str) -> None:
    """Refuse a dict that is not a well-formed HZG (a file's or one a checkpoint carries): a
    :class:`DataError` naming ``source`` and the fault (record and key)."""
    if not isinstance(graph, dict) or graph.get("format") != FORMAT:
        raise DataError(f"not an HZG file (no \"format\": {FORMAT!r}; build one with `langnav data hzg`)", file=source)
    missing = [k for k in ("categories", "room_types", "houses", "zones", "zone_edges", "object_edges", "adjacency", "cooccurrence") if k not in graph]
    if missing:
        raise DataError(f"HZG file lacks {', '.join(missing)}", file=source)
    fault = _fault(graph)
    if fault:
        raise DataError(f"not a valid HZG: {fault}", file=source)


def _fault(graph: dict[str, Any]) -> str | None:
    """What is wrong inside an HZG dict (None: nothing)."""
    cats, rooms = graph["categories"], graph["room_types"]
    if not (isinstance(cats, list) and cats and all(isinstance(c, str) for c in cats)):
        return "'categories' must be a non-empty list of names"
    if not (isinstance(rooms, list) and all(isinstance(r, str) for r in rooms)):
        return "'room_types' must be a list of names"
    if not (isinstance(graph["houses"], list) and all(isinstance(h, str) for h in graph["houses"])):
        return "'houses' must be a list of house names"
    for key, names in (("categories", cats), ("room_types", rooms)):
        twice = sorted(n for n, times in Counter(names).items() if times > 1)
        if twice:
            return f"{key!r} names {twice[0]!r} twice"
    known, room_set = set(cats), set(rooms)

    def weight(v) -> bool:  # NaN and infinities fail the comparison; no float() of a huge int
        return isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0

    for key in ("zones", "adjacency"):
        if not isinstance(graph[key], dict):
            return f"{key!r} must map room types to lists"
        extra = sorted(set(graph[key]) - room_set)
        if extra:
            return f"{key!r} names room type {extra[0]!r}, which is not in 'room_types'"
    for room, zones in graph["zones"].items():
        for z, zone in enumerate(zones if isinstance(zones, list) else [None]):
            if not isinstance(zone, dict) or not isinstance(zone.get("centroid"), list) or len(zone["centroid"]) != len(cats):
                return f"zone {z} of {room!r} needs a 'centroid' of {len(cats)} values (one per category)"
            bad = next((i for i, v in enumerate(zone["centroid"]) if not weight(v)), None)
            if bad is not None:
                return f"zone {z} of {room!r} has centroid value {zone['centroid'][bad]!r} for {cats[bad]!r}, not a number in [0, 1] (a share of observations)"
            count = zone.get("count", 0)
            if isinstance(count, bool) or not isinstance(count, int) or count < 0:
                return f"zone {z} of {room!r} has count {count!r}, not a non-negative integer"
    zone_edges = graph["zone_edges"]
    if not isinstance(zone_edges, list):
        return "'zone_edges' must be a list of edges"
    for i, e in enumerate(zone_edges):
        if not isinstance(e, list) or len(e) != 6:
            return f"zone_edges edge {i} must be [room a, zone a, room b, zone b, relation, weight], got {e!r}"
        for room, z in ((e[0], e[1]), (e[2], e[3])):
            zones = graph["zones"].get(room) if isinstance(room, str) else None
            if not isinstance(zones, list):
                return f"zone_edges edge {i} names room type {room!r}, which has no zones"
            if isinstance(z, bool) or not isinstance(z, int) or not 0 <= z < len(zones):
                return f"zone_edges edge {i} names zone {z!r} of {room!r}, which has zones 0..{len(zones) - 1}"
        if e[4] not in ZONE_RELATIONS:
            return f"zone_edges edge {i} has relation {e[4]!r}; relations: {', '.join(ZONE_RELATIONS)}"
        if not weight(e[5]):
            return f"zone_edges edge {i} has weight {e[5]!r}, not a number in [0, 1]"
    checks = [("object_edges", graph["object_edges"], 4, OBJECT_RELATIONS)] + [(f"adjacency[{r!r}]", e, 3, None) for r, e in graph["adjacency"].items()] + [("cooccurrence", graph["cooccurrence"], 3, None)]
    for name, edges, width, relations in checks:
        if not isinstance(edges, list):
            return f"{name!r} must be a list of edges"
        for i, e in enumerate(edges):
            if not isinstance(e, list) or len(e) != width:
                return f"{name} edge {i} must be [a, b, {'relation, ' if relations else ''}weight], got {e!r}"
            if not (isinstance(e[0], str) and e[0] in known and isinstance(e[1], str) and e[1] in known):
                return f"{name} edge {i} names category {e[0] if not (isinstance(e[0], str) and e[0] in known) else e[1]!r}, which is not in 'categories'"
            if relations and e[2] not in relations:
                return f"{name} edge {i} has relation {e[2]!r}; relations: {', '.join(relations)}"
            if not weight(e[-1]):
                return f"{name} edge {i} has weight {e[-1]!r}, not a number in [0, 1]"
    return None


def check_hzg(graph: dict[str, Any], categories: list[str], houses: list[str], source: str, room_types: list[str] | None = None, config: Any = None) -> None:
    """The HZG was built for these categories, room types and training houses, else an error naming
    both; given the object-search ``config`` that reads it (a file, not a checkpoint's copy), also
    for its world and detector settings and by today's code (:func:`check_fresh`)."""
    if list(graph["categories"]) != list(categories):
        theirs, ours = list(graph["categories"]), list(categories)
        diff = sorted(set(theirs) ^ set(ours))
        detail = f"differing: {', '.join(diff[:6])}" if diff else "same names in another order"
        raise LangnavError(f"{source}: the HZG was built for {len(theirs)} categories and this task has {len(ours)} ({detail}); rebuild it with `langnav data hzg` for this config")
    if room_types is not None and list(graph["room_types"]) != list(room_types):
        raise LangnavError(f"{source}: the HZG was built for room types {', '.join(graph['room_types'])} and this task has {', '.join(room_types)}; rebuild it with `langnav data hzg` for this config")
    if list(graph["houses"]) != list(houses):
        raise LangnavError(
            f"{source}: the HZG was built from houses {', '.join(graph['houses'][:4])}{' …' if len(graph['houses']) > 4 else ''} "
            f"but this task trains in {', '.join(houses[:4])}{' …' if len(houses) > 4 else ''}: another house set; rebuild it with `langnav data hzg` for this config"
        )
    if config is not None:
        check_fresh(graph, config, source)


REBUILD = "rebuild it with `langnav data hzg --out FILE` (with the --preset / --set of this config)"


def stale(graph: dict[str, Any], config: Any) -> str | None:
    """Why an HZG was not built for ``config`` by today's code (None: it was)."""
    if graph.get("version", 1) < 2 or "built_for" not in graph or "code" not in graph:
        return "it is an HZG of format version 1, whose zones depended on the order of the exploration log and which does not record what built it"
    theirs = _flat(graph["built_for"])
    differ = [f"{key}: {theirs.get(key)!r} there, {value!r} here" for key, value in _flat(built_for(config)).items() if theirs.get(key) != value]
    if differ:
        return f"it was built for other settings ({'; '.join(differ[:4])}{' …' if len(differ) > 4 else ''})"
    code = code_digest(*HZG_CODE)
    if graph["code"] != code:
        return f"it was built by other code (code digest {graph['code']}; today's code is {code})"
    return None


def check_fresh(graph: dict[str, Any], config: Any, source: str) -> None:
    """Refuse an HZG file not built for ``config`` by today's code (:func:`stale`), naming both."""
    why = stale(graph, config)
    if why:
        raise LangnavError(f"{source}: {why}; {REBUILD}")


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in d.items():
        if isinstance(value, dict) and value:
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


@dataclass
class GraphArrays:
    """The dense arrays a scene-graph policy holds, over the goal vocabulary (inserted categories
    have no edges)."""

    adjacency: np.ndarray
    """(R + 1, V, V) one channel per room type, then the self connection."""
    relations: np.ndarray
    """(V, V, 7) object relations (b relative to a)."""
    zones: np.ndarray
    """(Z, V) zone centroids."""
    zone_room: np.ndarray
    """(Z,) room type index of each zone."""
    zone_relations: np.ndarray
    """(5, Z, Z) the zone relations' normalised strengths (zone b relative to zone a), one
    channel per :data:`ZONE_RELATIONS`."""


def graph_arrays(graph: dict[str, Any], vocabulary: list[str], room_types: list[str], *, source: str = "hzg", fraction: float = 1.0, seed: int = 0) -> GraphArrays:
    """Dense arrays of an HZG. ``source="cooccurrence"`` keeps one room-blind co-occurrence channel
    (and the self channel), no relations and no zones; ``fraction`` < 1 keeps that share of every
    edge set (the same seeded draw, so a smaller share is a subset of a larger one)."""
    index = {c: i for i, c in enumerate(vocabulary)}
    V, R = len(vocabulary), len(room_types)
    keep = (lambda n: np.random.default_rng(seed).random(n) < fraction) if fraction < 1 else (lambda n: np.ones(n, bool))
    adj = np.zeros((R + 1, V, V), np.float32)
    rel = np.zeros((V, V, len(OBJECT_RELATIONS)), np.float32)
    zones = np.zeros((0, V), np.float32)
    zone_room = np.zeros(0, np.int64)
    zone_rel = np.zeros((len(ZONE_RELATIONS), 0, 0), np.float32)
    if source == "cooccurrence":
        edges = graph["cooccurrence"]
        for (a, b, v), k in zip(edges, keep(len(edges))):
            if k:
                adj[:R, index[a], index[b]] = v
    else:
        for r, name in enumerate(room_types):
            edges = graph["adjacency"].get(name, [])
            for (a, b, v), k in zip(edges, keep(len(edges))):
                if k:
                    adj[r, index[a], index[b]] = v
        edges = graph["object_edges"]
        for (a, b, name, v), k in zip(edges, keep(len(edges))):
            if k:
                rel[index[a], index[b], OBJECT_RELATIONS.index(name)] = v
        cats = [index[c] for c in graph["categories"]]
        z, zr = [], []
        for r, name in enumerate(room_types):
            for zone in graph["zones"].get(name, []):
                row = np.zeros(V, np.float32)
                row[cats] = zone["centroid"]
                z.append(row)
                zr.append(r)
        if z:
            zones, zone_room = np.stack(z), np.array(zr, np.int64)
        ids = {(name, k): i for i, (name, k) in enumerate((name, k) for name in room_types for k in range(len(graph["zones"].get(name, []))))}
        zone_rel = np.zeros((len(ZONE_RELATIONS), len(ids), len(ids)), np.float32)
        edges = graph["zone_edges"]
        for (ra, za, rb, zb, name, v), k in zip(edges, keep(len(edges))):
            if k and (ra, za) in ids and (rb, zb) in ids:
                zone_rel[ZONE_RELATIONS.index(name), ids[(ra, za)], ids[(rb, zb)]] = v
    adj[R] = np.eye(V, dtype=np.float32)
    return GraphArrays(adj, rel, zones, zone_room, zone_rel)


def draw_room_graph(graph: dict[str, Any], room: str, path: str | Path, *, top: int = 40) -> None:
    """A picture of one room type's graph: its ``top`` strongest co-occurrence edges between
    categories, each category coloured by the zone it is most frequent in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import networkx as nx

    if room not in graph["adjacency"]:
        raise LangnavError(f"hzg picture: room type {room!r} has no graph; room types observed: {', '.join(sorted(graph['adjacency']))}")
    edges = sorted((e for e in graph["adjacency"][room] if e[0] < e[1]), key=lambda e: -e[2])[:top]  # co-occurrence is symmetric
    g = nx.Graph()
    for a, b, v in edges:
        if g.has_edge(a, b):
            g[a][b]["weight"] = max(g[a][b]["weight"], v)
        else:
            g.add_edge(a, b, weight=v)
    cats = graph["categories"]
    zones = graph["zones"].get(room, [])
    colour = {}
    for n in g.nodes:
        i = cats.index(n)
        colour[n] = int(np.argmax([z["centroid"][i] for z in zones])) if zones else 0
    fig, ax = plt.subplots(figsize=(8, 7))
    pos = nx.spring_layout(g, seed=0, weight="weight")
    nx.draw_networkx_edges(g, pos, ax=ax, width=[1 + 3 * g[a][b]["weight"] for a, b in g.edges], alpha=0.5)
    nx.draw_networkx_nodes(g, pos, ax=ax, node_color=[colour[n] for n in g.nodes], cmap="tab10", vmin=0, vmax=9, node_size=500)
    nx.draw_networkx_labels(g, pos, ax=ax, font_size=8)
    ax.set_title(f"HZG, {room}: its {len(zones)} zones (colour: the zone an object is most frequent in)\nand its {len(edges)} strongest co-occurrences (width: strength)", fontsize=10)
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
