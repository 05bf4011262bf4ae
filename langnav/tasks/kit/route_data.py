"""The data of the tasks on R2R routes (the follower and the speaker): world, view features,
vocabulary and the episode set of every split.

Worlds (``world.source``): the procedural houses (default; splits train / val_seen / val_unseen /
test, perception features; their routes follow the route keys of ``data``) or real R2R
(``world.connectivity`` + ``data.r2r_dir``; geometry-only features unless ``world.features`` names
a TSV / HDF5 file).

On real R2R, whole buildings of ``R2R_train.json`` are held out (``world.heldout_scans``, or the
``world.heldout_count`` buildings that sort first by the MD5 of their id: :func:`heldout_scans`)
and split in two (:func:`heldout_parts`): taken in the MD5 order of their ids, they go
alternately to the **selection part**, split ``val_unseen`` (evaluated during training; the
checkpoint is chosen on it), and to the **report part**, split ``test`` (evaluated once at the
end, never chosen on), the first to ``val_unseen`` — so ``val_unseen`` has ⌈n/2⌉ of the n
buildings. A list given in ``world.heldout_scans`` is split by the same rule (its order does not
matter). Alternation, not the first half and the rest, so that a larger ``heldout_count`` only adds
buildings to either part and never moves one from the report part into the selection part. With a
single held-out building there is no ``test`` split. ``val_seen`` is ``R2R_val_seen.json`` without
any held-out building. A run folder gets the items of ``R2R_train.json`` of each part,
``data/R2R_val_unseen.json`` and (when there is one) ``data/R2R_test.json``, and
``data/heldout_scans.txt``: every held-out building and its split, in MD5 order.

:class:`RouteData` is a mix-in of a task whose config has ``world``
(:class:`~langnav.world.config.WorldConfig`), ``data`` (:class:`R2RDataConfig`), ``text``
(:class:`~langnav.text.config.TextConfig`) and ``train`` (its seed); :class:`RouteSource` holds
the same data for a task that builds its own split format from it (the speaker's routes).
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from langnav.errors import LangnavError
from langnav.tasks.kit.episodes import EpisodeSet, R2REpisode, episodes_from_items, load_r2r
from langnav.tasks.kit.route_config import R2RDataConfig, data_input_files
from langnav.text.vocab import Tokenizer
from langnav.world import World
from langnav.world.config import WorldConfig, synth_config
from langnav.world.houses.synth import SynthConfig


SHIPPED_VOCABS = {"shipped": "procedural", "homes": "procedural_homes"}
SHIPPED_MIN_COUNT = 5
"""The shipped vocabulary of each shipped prior table's default houses and routes: the words used
at least :data:`SHIPPED_MIN_COUNT` times (``text.min_count``'s default) in their training instructions, in the order
:meth:`Tokenizer.build` gives (``vocab/<name>.txt``)."""


def shipped_vocab(config: SynthConfig) -> str | None:
    """The name of the shipped vocabulary of the houses and routes ``config`` generates, when they
    are a shipped table's defaults (None: the vocabulary is built from the training instructions).
    ``priors: None`` (run configs saved before ``homes`` was the default) is the ``shipped`` table."""
    from dataclasses import replace

    table = "shipped" if config.priors is None else config.priors
    if table in SHIPPED_VOCABS and replace(config, priors=table) == SynthConfig(priors=table):
        return SHIPPED_VOCABS[table]
    return None


class RouteData:
    """The R2R data of a task (see the module docstring): ``world``, ``features`` (V, 36, D) and
    their ``feature_name``, ``tokenizer``, ``splits`` (an :class:`EpisodeSet` each) and, on the
    procedural houses, ``houses`` by scan name. Reads ``self.config.world``, ``.data``, ``.text``
    and ``.train.seed``; call :meth:`clear_routes` in ``__init__``."""

    config: Any

    def clear_routes(self) -> None:
        """No data loaded yet."""
        self.world: World | None = None
        self.tokenizer: Tokenizer | None = None
        self.splits: dict[str, EpisodeSet] = {}
        self.features: np.ndarray | None = None
        self.feature_name = ""
        self.houses: dict[str, Any] = {}
        """The procedural houses by scan name (their object annotations); empty on real R2R."""

    def load_routes(self, run_dir: Path | None, *, splits: list[str] | None = None, tokenizer: Tokenizer | None = None, missing_ok: bool = False) -> None:
        """Load the world, features, vocabulary and episodes (and write split files to ``run_dir``);
        with ``missing_ok`` a split of ``splits`` that the data lacks (a real-R2R run with one held-out
        building has no ``test``) is left out instead of refused."""
        w, d = self.config.world, self.config.data
        if w.source == "procedural":
            raw, world, features, name, houses = _procedural(w, d)
            self.houses = {h.name: h for h in houses}
        elif w.source == "real":
            raw, world, features, name = _real(w, d, run_dir)
        else:
            raise LangnavError(f"world.source must be 'procedural' or 'real', not {w.source!r}")
        self.world, self.features, self.feature_name = world, features, name
        if d.zero_features:
            self.features = np.zeros_like(features)
        self.tokenizer = tokenizer or self._tokenizer(raw.get("train", []), run_dir)
        wanted = splits or list(raw)
        for split in wanted:
            if split not in raw and missing_ok:
                continue
            if split not in raw:
                raise LangnavError(f"no split {split!r}; available: {', '.join(raw)}")
            eps = raw[split]
            if split == "train" and d.train_fraction < 1.0:
                rng = np.random.default_rng(self.config.train.seed)
                keep = rng.permutation(len(eps))[: max(1, int(round(len(eps) * d.train_fraction)))]
                eps = [eps[i] for i in sorted(keep)]
            self.splits[split] = self.episode_set(eps)
        if d.augmented:
            from langnav.provenance import check_record

            check_record(d.augmented, "the augmented data")  # built by today's code (when langnav built it)
            aug = load_r2r(d.augmented, self.world).episodes
            check_augmented_buildings(aug, raw, d.augmented)
            self.splits["augmented"] = self.episode_set(aug)
            if "train" in self.splits:
                self.splits["train+augmented"] = self.episode_set(self.splits["train"].episodes + aug)
        if run_dir is not None:
            self.tokenizer.save(Path(run_dir) / "vocab.txt")

    def load_route_files(self, connectivity: str | Path, r2r_file: str | Path, tokenizer: Tokenizer, *, features: str | None = None, split: str = "eval",
                         features_missing: str = "error") -> None:  # fmt: skip
        """Evaluate-only data from files: a connectivity folder, one R2R file and optional features
        (``features_missing``: :func:`file_features`'s ``missing``)."""
        from langnav.features import GeometryFeatures
        from langnav.world import load_world

        self.world = load_world(connectivity)
        if features:
            self.features, self.feature_name = file_features(str(features), self.world, features_missing)
        else:
            self.features, self.feature_name = GeometryFeatures().table(self.world), "geometry-only (no images)"
        self.tokenizer = tokenizer
        self.splits[split] = self.episode_set(load_r2r(r2r_file, self.world).episodes)

    def _tokenizer(self, train: list[R2REpisode], run_dir: Path | None) -> Tokenizer:
        t = self.config.text
        if t.vocab:
            return Tokenizer.load(t.vocab)
        world = self.config.world
        shipped = shipped_vocab(synth_config(world, self.config.data)) if world.source == "procedural" and t.min_count == SHIPPED_MIN_COUNT else None
        if shipped is not None:
            from langnav.resources import vocab_file

            return Tokenizer.load(vocab_file(shipped))
        if not train:
            raise LangnavError("no training instructions to build a vocabulary from; pass text.vocab")
        return Tokenizer.build([e.instruction for e in train], min_count=t.min_count)

    def episode_set(self, eps: list[R2REpisode]) -> EpisodeSet:
        """Episodes as token and index arrays for batched rollouts."""
        w = self.world
        tokens, lengths = self.encode_texts([e.instruction for e in eps])
        starts = np.array([w.global_index(e.scan, e.path[0]) for e in eps], dtype=np.int64)
        goals = np.array([w.global_index(e.scan, e.path[-1]) for e in eps], dtype=np.int64)
        headings = np.array([e.heading for e in eps], dtype=np.float64)
        return EpisodeSet(eps, tokens, lengths, starts, headings, goals=goals)

    def encode_texts(self, texts: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Padded token ids (N, L) and lengths (N,) of instructions, as episode sets hold them."""
        tok = self.tokenizer
        ids = [tok.encode(t, self.config.text.max_length) for t in texts]
        if self.config.data.unk_instructions:
            ids = [[tok.unk_id] * (len(s) - 1) + [tok.eos_id] for s in ids]
        lengths = np.array([len(s) for s in ids], dtype=np.int64)
        tokens = np.zeros((len(ids), max(1, int(lengths.max(initial=1)))), dtype=np.int64)
        for i, s in enumerate(ids):
            tokens[i, : len(s)] = s
        return tokens, lengths

    def embeddings(self) -> tuple[torch.Tensor | None, bool]:
        """Initial word embeddings for this vocabulary (None when learned) and whether to freeze them."""
        from langnav.text.embeddings import embedding_matrix, glove_package_vectors, load_vectors, train_word2vec

        t = self.config.text
        if t.embeddings == "learned":
            return None, False
        if t.embeddings == "glove":
            vectors = glove_package_vectors()
        elif t.embeddings == "word2vec":
            train = self.splits.get("train")
            texts = [e.instruction for e in train.episodes] if train else []
            vectors = train_word2vec(texts, seed=self.config.train.seed)
        else:
            vectors = load_vectors(t.embeddings)
        matrix, coverage = embedding_matrix(self.tokenizer, vectors, seed=self.config.train.seed)
        print(f"embeddings {t.embeddings}: {100 * coverage:.1f}% of the {len(self.tokenizer)}-word vocabulary found")
        return torch.from_numpy(matrix), t.freeze_embeddings

    def input_files(self) -> dict[str, Path]:
        """World, episode, feature, augmented-data, vocabulary and vector files (:func:`data_input_files`)."""
        return data_input_files(self.config.world, self.config.data, self.config.text)

    def checkpoint_extra(self) -> dict[str, Any]:
        """Vocabulary (hash and tokens) and the feature store used."""
        return {"vocab_hash": self.tokenizer.hash, "vocab": list(self.tokenizer.tokens), "features": self.feature_name, "feature_dim": int(self.features.shape[2])}

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """A checkpoint must use this vocabulary and feature size."""
        self.tokenizer.check(extra.get("vocab_hash", "?"), file=file)
        if extra.get("feature_dim") != int(self.features.shape[2]):
            raise LangnavError(f"{file}: built for {extra.get('feature_dim')}-d features ({extra.get('features')}), these are {self.features.shape[2]}-d ({self.feature_name})")


class RouteFollower(Protocol):
    """What a task that uses a route follower reads of it (the speaker's round trip and pragmatic
    inference take the ``r2r`` task of a follower run, :func:`~langnav.tasks.base.load_run`)."""

    world: World
    features: np.ndarray
    env: Any
    splits: dict[str, EpisodeSet]
    config: Any

    def agent(self, model: nn.Module, tokens: np.ndarray, lengths: np.ndarray, *, drop: np.ndarray | None = None, repeat: int = 1) -> Any:
        """A runner agent of the follower on these instructions."""

    def episode_set(self, eps: list[R2REpisode]) -> EpisodeSet:
        """Episodes as arrays for batched rollouts."""

    def predict(self, model: nn.Module, data: EpisodeSet, batch: int = 256) -> dict[str, list]:
        """Greedy trajectories keyed by instr_id."""


class RouteSource(RouteData):
    """The R2R data of a config with ``world``, ``data``, ``text`` and ``train`` sections, on its own."""

    def __init__(self, config: Any) -> None:
        self.config = config
        self.clear_routes()


def _procedural(w: WorldConfig, d: R2RDataConfig):
    from langnav.features.procedural import ProceduralFeatures
    from langnav.world.houses.synth import build

    data = build(synth_config(w, d))
    world = data.world
    if w.features:
        features, name = file_features(w.features, world, w.features_missing)
    else:
        features, name = ProceduralFeatures(data.houses).table(world), "procedural perception"
    raw = {}
    for split, items in data.items.items():
        raw[split] = episodes_from_items(items)
    return raw, world, features, name, data.houses


HELDOUT_SPLITS = ("val_unseen", "test")
"""The splits of real R2R's held-out buildings: the selection part, then the report part."""


def md5_order(scans: Iterable[str]) -> list[str]:
    """Distinct scan ids sorted by the MD5 of their id (a fixed, seed-free order)."""
    return sorted(set(scans), key=lambda s: hashlib.md5(s.encode()).hexdigest())


def check_augmented_buildings(aug: list[R2REpisode], raw: dict[str, list[R2REpisode]], path: str) -> None:
    """Refuse augmented routes in a building the task holds out (its val_unseen or test houses):
    training on them would leak the evaluation into the training data."""
    train = {e.scan for e in raw.get("train", [])}
    held = {s: {e.scan for e in eps} - train for s, eps in raw.items() if s != "train"}
    leaked = sorted({e.scan for e in aug} - train)
    if leaked:
        where = {b: next((s for s, scans in held.items() if b in scans), "no split of this world") for b in leaked}
        shown = ", ".join(f"{b} ({where[b]})" for b in leaked[:4])
        raise LangnavError(f"{path}: augmented routes in {len(leaked)} building(s) that are not training buildings of this config: {shown}{' …' if len(leaked) > 4 else ''}; build the augmented data with a speaker of this world and split")


def heldout_scans(scans: list[str], count: int) -> list[str]:
    """The ``count`` scans that sort first by the MD5 of their id (a fixed, seed-free choice), by name."""
    return sorted(md5_order(scans)[:count])


def heldout_parts(held: Iterable[str]) -> tuple[list[str], list[str]]:
    """Held-out buildings as (selection part, ``val_unseen``; report part, ``test``), each in MD5
    order: in the MD5 order of their ids, alternately one and the other, the first to the selection
    part (see the module docstring for why)."""
    order = md5_order(held)
    return order[0::2], order[1::2]


def _real(w: WorldConfig, d: R2RDataConfig, run_dir: Path | None):
    from langnav.world import load_world

    if not w.connectivity or not d.r2r_dir:
        raise LangnavError("real R2R needs --connectivity DIR and --r2r-dir DIR")
    world = load_world(w.connectivity)
    r2r = Path(d.r2r_dir)
    train = load_r2r(r2r / "R2R_train.json", world).episodes
    scans = {e.scan for e in train}
    held = w.heldout_scans or heldout_scans([e.scan for e in train], w.heldout_count)
    held_set = set(held)
    unknown = sorted(held_set - scans)
    if unknown:
        raise LangnavError(f"world.heldout_scans: {unknown[0]!r} is not a building of {r2r / 'R2R_train.json'} ({len(scans)} buildings)")
    if scans and held_set >= scans:
        raise LangnavError(f"{_what_held(w)}: holds out all {len(scans)} buildings of {r2r / 'R2R_train.json'}, which leaves none to train on")
    parts = dict(zip(HELDOUT_SPLITS, heldout_parts(held)))
    if not parts["test"]:
        del parts["test"]
        if parts["val_unseen"]:
            print(f"{_what_held(w)}: one held-out building ({parts['val_unseen'][0]}), the val_unseen split; no test split to report (hold out two or more)")
    part_of = {scan: split for split, part in parts.items() for scan in part}
    raw = {"train": [e for e in train if e.scan not in held_set]}
    seen_file = r2r / "R2R_val_seen.json"
    if seen_file.exists():
        raw["val_seen"] = [e for e in load_r2r(seen_file, world).episodes if e.scan not in held_set]
    for split in parts:
        raw[split] = [e for e in train if part_of.get(e.scan) == split]
    if run_dir is not None:
        from langnav.io import make_parents, write_text

        split_dir = Path(run_dir) / "data"
        items = json.loads((r2r / "R2R_train.json").read_text())
        make_parents(split_dir / "heldout_scans.txt")
        for split in parts:
            write_text(split_dir / f"R2R_{split}.json", json.dumps([it for it in items if part_of.get(it["scan"]) == split]))
        write_text(split_dir / "heldout_scans.txt", _heldout_listing(parts, _what_held(w)))
    if w.features:
        features, name = file_features(w.features, world, w.features_missing)
    else:
        from langnav.features import GeometryFeatures

        features, name = GeometryFeatures().table(world), "geometry-only (no images)"
    return raw, world, features, name


def _what_held(w: WorldConfig) -> str:
    """The setting that chose the held-out buildings, for messages."""
    return "world.heldout_scans" if w.heldout_scans else f"world.heldout_count {w.heldout_count}"


def _heldout_listing(parts: dict[str, list[str]], chosen_by: str) -> str:
    """The text of ``RUN/data/heldout_scans.txt``: a comment saying how the buildings were chosen
    and split, then one ``<scan> <split>`` line per held-out building, in MD5 order."""
    order = md5_order(s for scans in parts.values() for s in scans)
    split_of = {s: split for split, scans in parts.items() for s in scans}
    head = (
        f"# buildings of R2R_train.json held out by {chosen_by}, in the MD5 order of their id, split alternately\n"
        "# into val_unseen (selection: evaluated during training, the checkpoint is chosen on it) and test (report only)\n"
    )
    return head + "".join(f"{s} {split_of[s]}\n" for s in order)


def file_features(path: str, world: World, missing: str = "error") -> tuple[np.ndarray, str]:
    """A TSV / HDF5 view-feature file as a (V, 36, D) table of the world, and its name; a viewpoint
    the file lacks is an error or zeros (``missing``, :data:`~langnav.features.base.MissingPolicy`:
    the name then says how many viewpoints have features, and a warning too)."""
    if path.endswith((".h5", ".hdf5")):
        from langnav.features.hdf5 import HDF5Features

        store, kind = HDF5Features(path), "HDF5"
    else:
        from langnav.features.tsv import TSVFeatures

        store, kind = TSVFeatures(path), "TSV"
    table = store.table(world, missing)
    name = f"{kind} {path}"
    if store.covered < world.num_viewpoints:
        name += f" (at {store.covered} of {world.num_viewpoints} viewpoints; zeros at the others)"
        print(f"langnav: warning: view features {name}", file=sys.stderr)
    return table, name
