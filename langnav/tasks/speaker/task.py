"""The speaker as a trainer plug-in: routes of the R2R splits → their instructions.

It reads the same worlds, features and vocabulary as the follower (the R2R data set-up is shared
by composition: a :class:`~langnav.tasks.r2r.follower_task.R2RFollowerTask` loads them). Training
is teacher-forced word cross-entropy; evaluation decodes one instruction per route greedily and
scores corpus BLEU-4 (sacrebleu) against all of that route's reference instructions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.models.speaker import Speaker, SpeakerConfig
from langnav.tasks.r2r.config import R2RTaskConfig
from langnav.tasks.r2r.follower_task import R2RDataConfig, R2RFollowerConfig, R2RFollowerTask, TextConfig, load_task_checkpoint
from langnav.tasks.speaker.metrics import bleu4
from langnav.tasks.speaker.routes import panorama_views, route_features, step_dim, view_dim
from langnav.text.vocab import Tokenizer
from langnav.training.config import StageConfig, TrainConfig
from langnav.training.plugin import TaskPlugin, register_task


def _default_train() -> TrainConfig:
    return TrainConfig(
        batch_size=64,
        stages=[StageConfig(name="speaker", iterations=3000, feedback="teacher")],
        eval_every=500,
        checkpoint_every=500,
        select_metric="val_unseen/BLEU",
    )


@dataclass
class SpeakerTaskConfig:
    """Everything ``langnav train speaker`` reads."""

    train: TrainConfig = field(default_factory=_default_train)
    model: SpeakerConfig = field(default_factory=SpeakerConfig)
    task: R2RTaskConfig = field(default_factory=R2RTaskConfig)
    data: R2RDataConfig = field(default_factory=R2RDataConfig)
    text: TextConfig = field(default_factory=TextConfig)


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


@register_task("speaker")
class SpeakerTask(TaskPlugin):
    """The speaker plug-in (see the module docstring)."""

    name = "speaker"

    def __init__(self, config: SpeakerTaskConfig | None = None) -> None:
        self._config = config or SpeakerTaskConfig()
        self.data: R2RFollowerTask | None = None
        self.splits: dict[str, RouteSet] = {}

    @property
    def config(self) -> SpeakerTaskConfig:
        """The full config."""
        return self._config

    @property
    def tokenizer(self) -> Tokenizer:
        """The shared vocabulary."""
        return self.data.tokenizer

    def setup(self, run_dir: Path | None, *, splits: list[str] | None = None, tokenizer: Tokenizer | None = None) -> None:
        """Load world, features, vocabulary and episodes as the follower does; build route features."""
        c = self.config
        self.data = R2RFollowerTask(R2RFollowerConfig(train=c.train, task=c.task, data=c.data, text=c.text))
        self.data.setup(run_dir, splits=splits, tokenizer=tokenizer)
        for name, eps in self.data.splits.items():
            self.splits[name] = self.route_set(eps.episodes)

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
        ids = [tok.encode(e.instruction, self.config.model.max_words) for e in episodes]
        lengths = np.array([len(s) for s in ids], dtype=np.int64)
        tokens = np.zeros((len(ids), int(lengths.max(initial=1))), dtype=np.int64)
        for i, s in enumerate(ids):
            tokens[i, : len(s)] = s
        return RouteSet(list(by_path), paths, route, route_len, step_vp, step_heading, refs, np.array(instr_route, dtype=np.int64), tokens, lengths)

    def build_model(self) -> nn.Module:
        """A fresh speaker for this vocabulary and feature size."""
        emb, freeze = self.data._embeddings()
        tok = self.tokenizer
        d = self.data.features.shape[2]
        return Speaker(self.config.model, len(tok), step_dim(d), view_dim(d), bos_id=tok.bos_id, eos_id=tok.eos_id, embeddings=emb, freeze_embeddings=freeze)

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

    def loss(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[torch.Tensor, dict[str, float]]:
        """Mean word cross-entropy of a random batch of training instructions."""
        data = self.splits[stage.data]
        index = rng.integers(0, len(data), size=min(self.config.train.batch_size, len(data)))
        route, route_len, tokens, _, views = self.batch(data, index)
        logits = model(route, route_len, tokens, views)
        loss = F.cross_entropy(logits.reshape(-1, logits.shape[2]), tokens.reshape(-1), ignore_index=0)
        return loss, {}

    def eval_splits(self) -> list[str]:
        """Validation splits present."""
        return [s for s in ("val_seen", "val_unseen") if s in self.splits]

    def describe(self, model: nn.Module, data: RouteSet, *, batch: int = 256, beam: int = 0) -> list[str]:
        """One instruction per route of ``data`` (greedy, or beam search when ``beam`` > 0)."""
        was = model.training
        model.eval()
        out: list[str] = []
        with torch.no_grad():
            for lo in range(0, len(data.paths), batch):
                idx = np.arange(lo, min(lo + batch, len(data.paths)))
                route, route_len, views = self.routes(data, idx)
                if beam > 0:
                    seqs = [hyps[0][0] for hyps in model.beam_search(route, route_len, views, beam=beam)]
                else:
                    seqs = model.generate(route, route_len, views)
                out += [self.tokenizer.decode(s) for s in seqs]
        model.train(was)
        return out

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy BLEU-4 against all references and the held-out word loss (per token)."""
        data = self.splits[split]
        hyps = self.describe(model, data)
        if results_path is not None:
            results_path.parent.mkdir(parents=True, exist_ok=True)
            rows = [{"path_id": p, "instruction": h, "references": r} for p, h, r in zip(data.path_ids, hyps, data.references)]
            results_path.write_text(json.dumps(rows, indent=1) + "\n")
        was = model.training
        model.eval()
        nll, words = 0.0, 0
        with torch.no_grad():
            for lo in range(0, len(data), 512):
                idx = np.arange(lo, min(lo + 512, len(data)))
                route, route_len, tokens, lengths, views = self.batch(data, idx)
                nll -= float(model.sequence_log_prob(route, route_len, tokens, lengths, views).sum())
                words += int(lengths.sum())
        model.train(was)
        return {"n": len(data.paths), "BLEU": bleu4(hyps, data.references), "word_loss": nll / max(1, words), "length": float(np.mean([len(h.split()) for h in hyps]))}


def load_speaker(checkpoint: str | Path) -> tuple[SpeakerTaskConfig, Tokenizer, dict[str, Any]]:
    """Config, tokenizer and raw checkpoint of a speaker run (errors name the file)."""
    return load_task_checkpoint(checkpoint, "speaker", SpeakerTaskConfig(), "a speaker")
