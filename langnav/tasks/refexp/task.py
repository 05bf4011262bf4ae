"""The referring-expression listener as a trainer plug-in: ``langnav train refexp`` / ``langnav eval refexp``.

Data: scenes of the procedural houses (:mod:`langnav.tasks.refexp.data`; ``scenes.kinds``:
sparse, dense or both), ``train`` from the training houses, ``val`` and ``test`` from unseen houses
(``world``); the vocabulary is the training expressions' words seen ``text.min_count`` times (default
1; other words are ``<UNK>``), expressions are cut to ``text.max_length`` tokens (default 24) and
the word embeddings are learned or start from GloVe (``text.embeddings``). Model:
:class:`~langnav.models.listener.Listener`. Loss (``loss.kind``, or ``--loss``): ``ce`` — the
softmax cross-entropy over each scene's candidates (term ``softmax``); ``hinge`` — the triplet loss
with visual and language negatives (terms ``visual_hinge`` and ``language_hinge``, each already
multiplied by ``loss.visual_weight`` / ``loss.language_weight``); ``both`` — all three
(:mod:`langnav.tasks.refexp.losses`). A batch holds distinct scenes of any candidate counts, padded
and masked. Metrics per split: ``n``, ``accuracy`` (the top-scored candidate is the target),
``accuracy_sparse``, ``accuracy_dense`` (where the split has that kind).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from langnav.world.houses.priors import resolve_priors
from langnav.errors import LangnavError
from langnav.models.listener import Listener
from langnav.tasks.base import Task, register_task
from langnav.tasks.refexp.config import OPTION_RULES, RefexpConfig, check_embeddings
from langnav.tasks.refexp.data import KINDS, LOCATION_DIM, Scenes, house_scenes, to_arrays, visual_dim
from langnav.tasks.refexp.losses import hinge_loss, softmax_loss, visual_negatives
from langnav.tasks.stages import StageConfig
from langnav.text.vocab import Tokenizer
from langnav.world.config import synth_config

SPLITS = ("train", "val", "test")
EVAL_BATCH = 512


@register_task
class RefexpTask(Task[RefexpConfig]):
    """The listener plug-in (see the module docstring)."""

    name = "refexp"
    description = 'referring expressions: pick the object "the small red mug left of the sink" means (listener; CE or hinge loss)'
    eval_help = "evaluate a listener checkpoint (accuracy, on sparse and dense scenes)"
    config_class = RefexpConfig
    option_rules = OPTION_RULES

    def __init__(self, config: RefexpConfig | None = None) -> None:
        super().__init__(config)
        check_embeddings(self.config)
        self.splits: dict[str, Scenes] = {}
        self.tokens: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.tokenizer: Tokenizer | None = None
        self.visual_dim = 0

    # ----- data -------------------------------------------------------------------------------
    def setup(self, run_dir: Path | None) -> None:
        """Build the scenes of every split and the vocabulary (``vocab.txt`` in ``run_dir``)."""
        from langnav.world.houses.priors import load_priors
        from langnav.world.houses.synth import build_houses

        cfg = self.config
        priors = load_priors(cfg.world.priors)
        synth = build_houses(synth_config(cfg.world))
        by_name = {h.name: h for h in synth.houses}
        names = {"train": synth.split_houses["train"], "val": synth.split_houses["val_unseen"], "test": synth.split_houses["test"]}
        rng = np.random.default_rng(cfg.scenes.seed)
        for split in SPLITS:
            scenes = [s for n in names[split] for s in house_scenes(by_name[n], cfg.scenes, rng, priors)]
            self.splits[split] = to_arrays(scenes, by_name, cfg.scenes, rng, priors)
        self.visual_dim = visual_dim(priors)
        self.tokenizer = Tokenizer.build(self.splits["train"].expressions, min_count=cfg.text.min_count)
        self.tokens = {split: self.encode(s.expressions) for split, s in self.splits.items()}
        if run_dir is not None:
            self.tokenizer.save(Path(run_dir) / "vocab.txt")

    def encode(self, expressions: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """Padded token ids (N, L) and lengths (N,) of expressions."""
        ids = [self.tokenizer.encode(e, self.config.text.max_length) for e in expressions]
        lengths = np.array([len(i) for i in ids], dtype=np.int64)
        out = np.zeros((len(ids), max(1, int(lengths.max(initial=1)))), dtype=np.int64)
        for k, i in enumerate(ids):
            out[k, : len(i)] = i
        return out, lengths

    def eval_splits(self) -> list[str]:
        """val (picks the checkpoint)."""
        return ["val"]

    def report_splits(self) -> list[str]:
        """test (unseen houses), evaluated once at the end with best.pt."""
        return ["test"]

    # ----- model ------------------------------------------------------------------------------
    def build_model(self) -> nn.Module:
        """A fresh listener (word embeddings from GloVe with ``text.embeddings: glove``)."""
        embeddings = None
        if self.config.text.embeddings == "glove":
            from langnav.text.embeddings import embedding_matrix, glove_package_vectors

            matrix, _ = embedding_matrix(self.tokenizer, glove_package_vectors())
            embeddings = torch.from_numpy(matrix)
        return Listener(self.config.model, len(self.tokenizer), self.visual_dim, LOCATION_DIM, embeddings=embeddings)

    def input_files(self) -> dict[str, Path]:
        """The prior table the houses are generated from."""
        return {"world.priors": resolve_priors(self.config.world.priors)} if self.config.world.priors else {}

    def checkpoint_extra(self) -> dict[str, Any]:
        """Vocabulary and feature size."""
        return {"vocab_hash": self.tokenizer.hash, "vocab": list(self.tokenizer.tokens), "visual_dim": self.visual_dim}

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Same vocabulary and feature size."""
        self.tokenizer.check(extra.get("vocab_hash", "?"), file=file)
        if extra.get("visual_dim") != self.visual_dim:
            raise LangnavError(f"{file}: built for {extra.get('visual_dim')}-d candidate features, these are {self.visual_dim}-d")

    # ----- training ---------------------------------------------------------------------------
    def loss_names(self, stage: StageConfig) -> list[str]:
        """``softmax`` (ce, both) and ``visual_hinge``, ``language_hinge`` (hinge, both)."""
        kind = self.config.loss.kind
        return (["softmax"] if kind in ("ce", "both") else []) + (["visual_hinge", "language_hinge"] if kind in ("hinge", "both") else [])

    def batch(self, split: str, index: np.ndarray) -> tuple[torch.Tensor, ...]:
        """Tensors of scenes ``index`` of a split, cut to their largest candidate count and length."""
        s = self.splits[split]
        tokens, lengths = self.tokens[split]
        k = int(s.count[index].max())
        length = int(lengths[index].max())
        return (
            torch.from_numpy(tokens[index, :length]),
            torch.from_numpy(lengths[index]),
            torch.from_numpy(s.visual[index, :k]),
            torch.from_numpy(s.location[index, :k]),
            torch.from_numpy(s.mask[index, :k]),
        )

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """The configured terms on a batch of distinct training scenes."""
        s = self.splits["train"]
        index = rng.choice(len(s), size=min(self.config.train.batch_size, len(s)), replace=False)
        tokens, lengths, visual, location, mask = self.batch("train", index)
        e = model.encode_expressions(tokens, lengths)
        v = model.encode_candidates(visual, location)
        scores = torch.einsum("bj,bkj->bk", e, v).masked_fill(~mask, float("-inf"))
        target = torch.from_numpy(s.target[index])
        cfg = self.config.loss
        terms: dict[str, torch.Tensor] = {}
        if cfg.kind in ("ce", "both"):
            terms["softmax"] = softmax_loss(scores, target, cfg.scale)
        if cfg.kind in ("hinge", "both"):
            k = mask.shape[1]
            draws = [visual_negatives(s.category[index, :k], s.mask[index, :k], s.target[index], rng, cfg.same_category_prob) for _ in range(cfg.negatives)]
            vis, lang = hinge_loss(e, v, target, torch.from_numpy(np.stack(draws, 1)), margin=cfg.margin)
            terms["visual_hinge"] = cfg.visual_weight * vis
            terms["language_hinge"] = cfg.language_weight * lang
        return terms, {"train_accuracy": float((scores.argmax(1) == target).float().mean())}

    # ----- evaluation -------------------------------------------------------------------------
    def predict(self, model: nn.Module, split: str) -> np.ndarray:
        """(S,) the candidate the listener picks in each scene of a split."""
        s = self.splits[split]
        was = model.training
        model.eval()
        out = []
        with torch.no_grad():
            for lo in range(0, len(s), EVAL_BATCH):
                index = np.arange(lo, min(lo + EVAL_BATCH, len(s)))
                out.append(model.scores(*self.batch(split, index)).argmax(1).numpy())
        model.train(was)
        return np.concatenate(out)

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """``n``, ``accuracy``, and ``accuracy_<kind>`` for the kinds the split holds. Keeps per
        scene (id: the scene id) ``accuracy`` (1 when the listener picks the target; its mean is
        the summary's) and ``kind``, the scene's kind as an index into :data:`KINDS`
        (``accuracy_<kind>`` is the mean accuracy over the scenes of that kind)."""
        s = self.splits[split]
        pick = self.predict(model, split)
        right = pick == s.target
        out: dict[str, float] = {"n": len(s), "accuracy": float(right.mean())}
        for k, kind in enumerate(KINDS):
            if (s.kind == k).any():
                out[f"accuracy_{kind}"] = float(right[s.kind == k].mean())
        if results_path is not None:
            from langnav.io import write_json

            write_json(results_path, {sid: {"pick": int(p), "target": int(t)} for sid, p, t in zip(s.ids, pick, s.target)})
        self.keep_episodes(split, s.ids, {"accuracy": right, "kind": s.kind})
        return out

    # ----- CLI --------------------------------------------------------------------------------
    @classmethod
    def add_train_options(cls, parser: Any) -> None:
        """``--loss`` and ``--scenes``."""
        parser.add_argument("--loss", choices=("ce", "hinge", "both"), help="the listener's loss (default ce; same as --set loss.kind=...)")
        parser.add_argument("--scenes", choices=("sparse", "dense", "both"), help="which scenes to build (default both)")

    @classmethod
    def apply_train_options(cls, config: RefexpConfig, args: Any) -> None:
        """Apply ``--loss`` and ``--scenes`` (:func:`~langnav.config_rules.apply_flag`: a ``--set``
        of the same key with another value is an error naming both)."""
        from langnav.config_rules import apply_flag

        if getattr(args, "loss", None):
            apply_flag(config, "--loss", {"loss.kind": args.loss})
        if getattr(args, "scenes", None):
            apply_flag(config, "--scenes", {"scenes.kinds": list(KINDS) if args.scenes == "both" else [args.scenes]})
