"""The speaker as a trainer plug-in: routes of the R2R splits → their instructions.

It reads the same worlds, features and vocabulary as the follower (the kit's R2R route data,
:class:`~langnav.tasks.kit.route_data.RouteSource`, loads them). Training
is teacher-forced word cross-entropy; evaluation decodes one instruction per route greedily and
scores corpus BLEU-4 (sacrebleu) against all of that route's reference instructions.

On the procedural houses the speaker also has a landmark head, trained on the house annotations:
per route step, the object categories the landmark check (:mod:`langnav.tasks.speaker.landmarks`)
would accept there. Evaluation then also reports the share of named objects that are on or beside
the route (``landmarks``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.errors import LangnavError
from langnav.models.speaker import Speaker
from langnav.tasks.base import Run, Task, load_run, register_task
from langnav.tasks.kit.episodes import EpisodeSet
from langnav.tasks.kit.route_config import data_input_files
from langnav.tasks.kit.route_data import RouteFollower, RouteSource
from langnav.tasks.kit.world_flags import WorldFlags
from langnav.tasks.speaker.config import OPTION_RULES, SpeakerTaskConfig
from langnav.tasks.speaker.landmarks import LandmarkCheck, check_landmarks, landmark_labels, landmark_words
from langnav.tasks.speaker.metrics import bleu4
from langnav.tasks.speaker.pragmatic import ScoredCandidates, rerank, score_candidates
from langnav.tasks.speaker.routes import panorama_views, route_features, step_dim, view_dim
from langnav.tasks.stages import StageConfig
from langnav.text.vocab import Tokenizer


@dataclass
class RouteSet:
    """One split for the speaker: unique routes and, per instruction, its route and tokens."""

    path_ids: list[str]
    paths: list[np.ndarray]
    route: np.ndarray
    route_len: np.ndarray
    step_vp: np.ndarray
    step_heading: np.ndarray
    references: list[list[str]]
    instr_route: np.ndarray
    tokens: np.ndarray
    lengths: np.ndarray

    def __len__(self) -> int:
        return len(self.instr_route)


@register_task
class SpeakerTask(WorldFlags, Task[SpeakerTaskConfig]):
    """The speaker plug-in (see the module docstring)."""

    name = "speaker"
    description = "speaker: route -> instruction (for augmentation and pragmatic re-ranking)"
    config_class = SpeakerTaskConfig
    option_rules = OPTION_RULES
    feedback_modes = ("teacher",)

    def __init__(self, config: SpeakerTaskConfig | None = None) -> None:
        super().__init__(config)
        self.data: RouteSource | None = None
        self.splits: dict[str, RouteSet] = {}
        self.categories: list[str] = []
        self.colours: list[str] = []
        self.exclude: list[str] = []
        """Colour and room-type names: words that never start a landmark mention (see landmark_words)."""
        self.near: np.ndarray | None = None
        """(V, C) bool: object categories on or beside a route step at each viewpoint (procedural)."""
        self.stop: np.ndarray | None = None
        """(V, C) bool: the same for the goal step."""

    # ----- command line -----------------------------------------------------------------------
    eval_help = "score a trained speaker: BLEU-4, landmarks, round trip through a follower"
    eval_commands = "langnav.tasks.speaker.commands"

    @classmethod
    def saved_config(cls, ckpt: dict[str, Any]) -> dict[str, Any]:
        """The checkpoint's config, upgraded from older versions (:func:`_upgrade_config`); a
        speaker saved without a landmark head gets ``model.landmark_head = false`` so it is rebuilt
        without one."""
        config = _upgrade_config(ckpt["config"])
        if not any(k.startswith("landmark_head.") for k in ckpt["model"]):
            config = {**config, "model": {**config.get("model", {}), "landmark_head": False}}
        return config

    @property
    def tokenizer(self) -> Tokenizer:
        """The shared vocabulary."""
        return self.data.tokenizer

    def setup(self, run_dir: Path | None, *, splits: list[str] | None = None, tokenizer: Tokenizer | None = None, missing_ok: bool = False) -> None:
        """Load world, features, vocabulary and episodes as the follower does; build route features
        (``missing_ok``: a split of ``splits`` the data lacks is left out)."""
        c = self.config
        self.data = RouteSource(c)
        self.data.load_routes(run_dir, splits=splits, tokenizer=tokenizer, missing_ok=missing_ok)
        for name, eps in self.data.splits.items():
            self.splits[name] = self.route_set(eps.episodes)
        if self.data.houses:
            self._landmark_tables()

    def _landmark_tables(self) -> None:
        from langnav.world.houses.priors import load_priors

        priors = load_priors(self.config.world.priors)
        self.categories, self.colours = list(priors.categories), list(priors.colours)
        self.exclude = self.colours + priors.room_types
        w = self.data.world
        self.near = np.zeros((w.num_viewpoints, len(self.categories)), dtype=bool)
        self.stop = np.zeros_like(self.near)
        for scan in w.scans:
            house = self.data.houses[scan.name]
            near, stop = landmark_labels(house, self.categories)
            rows = np.array([w.global_index(scan.name, v) for v in house.scan.viewpoints], dtype=np.int64)
            self.near[rows], self.stop[rows] = near, stop

    def landmark_targets(self, data: RouteSet, r: np.ndarray, steps: int) -> torch.Tensor:
        """(B, T, C) float targets of routes ``r``: ``near`` at every step, ``stop`` at the goal."""
        vp = np.maximum(data.step_vp[r, :steps], 0)
        out = self.near[vp].copy()
        last = data.route_len[r] - 1
        rows = np.arange(len(r))
        out[rows, last] = self.stop[vp[rows, last]]
        return torch.from_numpy(out.astype(np.float32))

    def route_set(self, episodes) -> RouteSet:
        """Routes (one per path_id) and instructions of R2R episodes."""
        w = self.data.world
        by_path: dict[str, int] = {}
        paths, headings, refs, instr_route = [], [], [], []
        for e in episodes:
            if e.path_id not in by_path:
                by_path[e.path_id] = len(paths)
                paths.append(np.array([w.global_index(e.scan, v) for v in e.path], dtype=np.int64))
                headings.append(e.heading)
                refs.append([])
            k = by_path[e.path_id]
            refs[k].append(e.instruction)
            instr_route.append(k)
        route, route_len, step_vp, step_heading = route_features(w, self.data.features, paths, np.array(headings, dtype=np.float64))
        tok = self.tokenizer
        ids = [tok.encode(e.instruction, self.config.text.max_length) for e in episodes]
        lengths = np.array([len(s) for s in ids], dtype=np.int64)
        tokens = np.zeros((len(ids), int(lengths.max(initial=1))), dtype=np.int64)
        for i, s in enumerate(ids):
            tokens[i, : len(s)] = s
        return RouteSet(list(by_path), paths, route, route_len, step_vp, step_heading, refs, np.array(instr_route, dtype=np.int64), tokens, lengths)

    def build_model(self) -> nn.Module:
        """A fresh speaker for this vocabulary and feature size."""
        emb, freeze = self.data.embeddings()
        tok = self.tokenizer
        d = self.data.features.shape[2]
        classes = len(self.categories) if self.has_landmarks else 0
        words = landmark_words(tok.tokens, self.categories, self.exclude) if classes else None
        return Speaker(self.config.model, len(tok), step_dim(d), view_dim(d), bos_id=tok.bos_id, eos_id=tok.eos_id, embeddings=emb,
                       freeze_embeddings=freeze, landmark_classes=classes, landmark_words=words, max_words=self.config.text.max_length)

    def input_files(self) -> dict[str, Path]:
        """World, episode, feature, augmented-data, vocabulary and vector files, as the follower's."""
        return data_input_files(self.config.world, self.config.data, self.config.text)

    def checkpoint_extra(self) -> dict[str, Any]:
        """Vocabulary and feature store (as the follower's)."""
        return self.data.checkpoint_extra()

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Same vocabulary and feature size."""
        self.data.check_checkpoint(extra, file)

    # ----- training / evaluation ---------------------------------------------------------------
    def routes(self, data: RouteSet, r: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Step features, lengths and panorama views of routes ``r``."""
        steps = int(data.route_len[r].max())
        views = panorama_views(self.data.features, data.step_vp[r, :steps], data.step_heading[r, :steps])
        return torch.from_numpy(data.route[r, :steps]), torch.from_numpy(data.route_len[r]), torch.from_numpy(views)

    def batch(self, data: RouteSet, index: np.ndarray) -> tuple[torch.Tensor, ...]:
        """Route features, route lengths, tokens, token lengths and views of instructions ``index``."""
        route, route_len, views = self.routes(data, data.instr_route[index])
        words = int(data.lengths[index].max())
        return route, route_len, torch.from_numpy(data.tokens[index, :words]), torch.from_numpy(data.lengths[index]), views

    def loss_names(self, stage: StageConfig) -> list[str]:
        """``words`` (word cross-entropy) and, with a landmark head, ``landmark`` (its BCE)."""
        return ["words", "landmark"] if self.has_landmarks else ["words"]

    @property
    def has_landmarks(self) -> bool:
        """Whether the speaker gets a landmark head (worlds with object annotations)."""
        return self.config.model.landmark_head and self.near is not None

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Mean word cross-entropy of a random batch of training instructions (plus the landmark
        head's binary cross-entropy over the route steps, where the world has annotations)."""
        data = self.splits[stage.data]
        index = rng.integers(0, len(data), size=min(self.config.train.batch_size, len(data)))
        route, route_len, tokens, _, views = self.batch(data, index)
        logits = model(route, route_len, tokens, views)
        terms = {"words": F.cross_entropy(logits.reshape(-1, logits.shape[2]), tokens.reshape(-1), ignore_index=0)}
        if getattr(model, "landmark_head", None) is None or not self.has_landmarks:
            return terms, {}
        r = data.instr_route[index]
        target = self.landmark_targets(data, r, views.shape[1])
        live = (torch.arange(views.shape[1])[None, :] < route_len[:, None]).float()
        bce = F.binary_cross_entropy_with_logits(model.landmark_logits(views), target, reduction="none").mean(2)
        terms["landmark"] = (bce * live).sum() / live.sum()
        return terms, {}

    def eval_splits(self) -> list[str]:
        """Validation splits present."""
        return [s for s in ("val_seen", "val_unseen") if s in self.splits]

    def report_splits(self) -> list[str]:
        """``test`` (the procedural test houses, or the report part of real R2R's held-out
        buildings), evaluated once at the end with best.pt."""
        return [s for s in ("test",) if s in self.splits]

    def describe(self, model: nn.Module, data: RouteSet, *, batch: int = 256, beam: int = 0, grounding: float | None = None) -> list[str]:
        """One instruction per route of ``data`` (greedy, or beam search when ``beam`` > 0;
        ``grounding``: the landmark bias, default the model config's)."""
        was = model.training
        model.eval()
        out: list[str] = []
        with torch.no_grad():
            for lo in range(0, len(data.paths), batch):
                idx = np.arange(lo, min(lo + batch, len(data.paths)))
                route, route_len, views = self.routes(data, idx)
                if beam > 0:
                    seqs = [hyps[0][0] for hyps in model.beam_search(route, route_len, views, beam=beam, grounding=grounding)]
                else:
                    seqs = model.generate(route, route_len, views, grounding=grounding)
                out += [self.tokenizer.decode(s) for s in seqs]
        model.train(was)
        return out

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy BLEU-4 against all references and the held-out word loss (per token).

        Keeps per route (the episode of this task; id: its ``path_id``) ``length`` (words of the
        instruction written; its mean is the summary's), ``nll`` and ``words`` (the summed negative
        log-likelihood of the route's reference instructions and their tokens: ``word_loss`` is
        Σ nll / Σ words) and, on the procedural houses, ``landmarks_named`` and
        ``landmarks_grounded`` (``landmarks`` is Σ grounded / Σ named, 1 when none is named).
        Corpus BLEU is a figure of the whole split, not a mean over routes: it has no column."""
        data = self.splits[split]
        hyps = self.describe(model, data)
        if results_path is not None:
            from langnav.io import make_parents, write_json

            rows = [{"path_id": p, "instruction": h, "references": r} for p, h, r in zip(data.path_ids, hyps, data.references)]
            write_json(make_parents(results_path), rows, indent=1)
        was = model.training
        model.eval()
        nll, words = 0.0, 0
        route_nll, route_words = np.zeros(len(data.paths)), np.zeros(len(data.paths))
        with torch.no_grad():
            for lo in range(0, len(data), 512):
                idx = np.arange(lo, min(lo + 512, len(data)))
                route, route_len, tokens, lengths, views = self.batch(data, idx)
                log_prob = model.sequence_log_prob(route, route_len, tokens, lengths, views)
                nll -= float(log_prob.sum())
                words += int(lengths.sum())
                np.add.at(route_nll, data.instr_route[idx], -log_prob.double().numpy())
                np.add.at(route_words, data.instr_route[idx], lengths.numpy())
        model.train(was)
        length = [len(h.split()) for h in hyps]
        out = {"n": len(data.paths), "BLEU": bleu4(hyps, data.references), "word_loss": nll / max(1, words), "length": float(np.mean(length))}
        per: dict[str, Any] = {"length": length, "nll": route_nll, "words": route_words}
        if self.data.houses:
            out["landmarks"] = self.landmark_share(data, hyps)
            checks = [self.landmark_check([p], [h]) for p, h in zip(data.paths, hyps)]
            per["landmarks_named"] = [c.mentioned for c in checks]
            per["landmarks_grounded"] = [c.grounded for c in checks]
        self.keep_episodes(split, data.path_ids, per)
        return out

    # ----- pragmatic inference: a follower's routes re-ranked (langnav eval r2r --pragmatic) -----------
    def score_routes(self, run: Run, follower_task: RouteFollower, follower: nn.Module, data: EpisodeSet, *, k: int, seed: int = 0) -> ScoredCandidates:
        """K routes the follower proposes for every episode of ``data``, scored by both models
        (:func:`~langnav.tasks.speaker.pragmatic.score_candidates`); the speaker is ``run``'s,
        rebuilt from its checkpoint alone (no data set-up, no landmark words)."""
        dim = int(follower_task.features.shape[2])
        if run.extra.get("feature_dim") != dim:
            raise LangnavError(f"{run.path}: speaker built for {run.extra.get('feature_dim')}-d features, the follower's are {dim}-d")
        tok = run.tokenizer()
        head = run.checkpoint["model"].get("landmark_head.weight")  # scoring needs no landmark words
        speaker = run.load_model(Speaker(self.config.model, len(tok), step_dim(dim), view_dim(dim), bos_id=tok.bos_id, eos_id=tok.eos_id,
                                         landmark_classes=0 if head is None else int(head.shape[0]), max_words=self.config.text.max_length))
        return score_candidates(follower_task, follower, speaker, tok, data, k=k, seed=seed)

    @staticmethod
    def rerank(world, data: EpisodeSet, scored: ScoredCandidates, lam: float, *, mu: float = 0.0) -> tuple[dict[str, list], dict[str, list]]:
        """Trajectories of one λ (and progress weight μ): :func:`~langnav.tasks.speaker.pragmatic.rerank`."""
        return rerank(world, data, scored, lam, mu=mu)

    def landmark_share(self, data: RouteSet, texts: list[str], *, with_colour: bool = False) -> float:
        """Share of the objects named in ``texts`` (one per route) that are on or beside the route."""
        return self.landmark_check(data.paths, texts, with_colour=with_colour).share

    def landmark_check(self, paths: list[np.ndarray], texts: list[str], *, with_colour: bool = False) -> LandmarkCheck:
        """Named and grounded object counts of ``texts``, each describing the global path beside it."""
        w = self.data.world
        items = []
        for path, text in zip(paths, texts):
            scan = w.scan_name_of(int(path[0]))
            items.append((scan, path - int(w.offsets[w.scan_index(scan)]), text))
        return check_landmarks(self.data.houses, items, self.categories, self.colours, with_colour=with_colour)


def load_speaker(checkpoint: str | Path) -> tuple[SpeakerTaskConfig, Tokenizer, dict[str, Any]]:
    """Config, tokenizer and raw checkpoint of a speaker run (errors name the file;
    :meth:`SpeakerTask.saved_config` upgrades older configs)."""
    run = load_run(checkpoint, SpeakerTask, "a speaker")
    return run.task.config, run.tokenizer(), run.checkpoint


DEFAULT_EVAL_SPLITS = ("val_seen", "val_unseen", "test")
"""The splits a speaker evaluation reads by default: the eval splits and the report split, those
that the run's data has."""


def load_speaker_task(checkpoint: str | Path, splits: list[str] | None) -> tuple[SpeakerTask, Speaker]:
    """A speaker task set up on ``splits`` (None: those of :data:`DEFAULT_EVAL_SPLITS` its data
    has) with the trained model of ``checkpoint`` (eval mode)."""
    run = load_run(checkpoint, SpeakerTask, "a speaker")
    task = run.task
    task.check_inputs(run.extra, str(checkpoint))  # the run's world, episode and feature files, before set-up reads them
    task.setup(None, splits=list(splits or DEFAULT_EVAL_SPLITS), tokenizer=run.tokenizer(), missing_ok=not splits)
    task.check_checkpoint(run.extra, str(checkpoint))
    return task, run.load_model(task.build_model())


def _upgrade_config(config: dict[str, Any]) -> dict[str, Any]:
    """Configs saved before the landmark weight moved to ``loss_weights``: ``model.landmark_weight``
    becomes ``model.landmark_head`` (weight > 0) and the weight of every stage's ``landmark`` term."""
    model = dict(config.get("model", {}))
    if "landmark_weight" not in model:
        return config
    weight = float(model.pop("landmark_weight"))
    model["landmark_head"] = weight > 0
    train = dict(config.get("train", {}))
    train["stages"] = [{**st, "loss_weights": {**st.get("loss_weights", {}), **({"landmark": weight} if weight > 0 else {})}} for st in train.get("stages", [])]
    return {**config, "model": model, "train": train}
