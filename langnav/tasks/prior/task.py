"""The object→room prior as a trainer plug-in: ``langnav train prior`` / ``langnav eval prior``
(``langnav prior OBJECT``, rooms ranked for one object, is :mod:`langnav.tasks.prior.commands`).

Data (:mod:`langnav.tasks.prior.data`): object-presence examples of the procedural houses' views (or
rooms) — train from the training houses, ``val`` from the unseen validation houses, ``test`` from
the unseen test houses (``world``) — or, with ``data.csv``, the rows of a user CSV split at random
80 / 10 / 10 (seeded); the object categories are those of the prior table (``world.priors``) either
way. The prior reads no ``text`` key (the zero-shot GloVe prior of ``langnav prior`` is a fixed
baseline). Model: :class:`~langnav.models.prior.ObjectRoomPrior`. Training: batches of 32 drawn
balanced by room (a room, uniformly, then one of its examples), Adam 1e-3, cross-entropy (term
``room``), evaluation every 100 iterations, early stopping after 10 evaluations without a better
``val/accuracy`` (the best checkpoint is kept). Metrics per split: ``n``, ``accuracy``,
``balanced_accuracy`` (mean of the per-room accuracies) and ``accuracy_<room>``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.world.houses.priors import resolve_priors
from langnav.errors import LangnavError
from langnav.models.prior import ObjectRoomPrior
from langnav.tasks.base import Task, register_task
from langnav.tasks.prior.config import OPTION_RULES, PriorConfig
from langnav.tasks.prior.data import PRIOR_ROOMS, PriorExamples, house_examples, nearest_names, read_csv
from langnav.tasks.stages import StageConfig
from langnav.world.config import synth_config

SPLITS = ("train", "val", "test")


@register_task
class PriorTask(Task[PriorConfig]):
    """The object→room prior plug-in (see the module docstring)."""

    name = "prior"
    description = 'object→room prior ("where is a toothbrush?"): an MLP from object presence to the room'
    eval_help = "evaluate an object→room prior checkpoint (accuracy, balanced accuracy, per room)"
    config_class = PriorConfig
    option_rules = OPTION_RULES

    def __init__(self, config: PriorConfig | None = None) -> None:
        super().__init__(config)
        self.splits: dict[str, PriorExamples] = {}
        self.categories: tuple[str, ...] = ()
        self.rooms: tuple[str, ...] = PRIOR_ROOMS
        self.csv_digest = ""
        """SHA-256 of the CSV the examples came from ("" for the houses): a checkpoint evaluated
        on an edited CSV would score a different split."""

    def setup(self, run_dir: Path | None) -> None:
        """Build the examples of every split."""
        from langnav.world.houses.priors import load_priors

        cfg = self.config
        priors = load_priors(cfg.world.priors)
        self.categories = tuple(priors.categories)
        if cfg.data.csv:
            rows = read_csv(cfg.data.csv, categories=self.categories, rooms=self.rooms)
            rng = np.random.default_rng(cfg.data.seed)
            order = rng.permutation(len(rows))
            k = int(round(cfg.data.csv_val_fraction * len(rows)))
            parts = {"val": order[:k], "test": order[k : 2 * k], "train": order[2 * k :]}
            if not k:
                raise LangnavError(f"{cfg.data.csv}: data.csv_val_fraction {cfg.data.csv_val_fraction:g} of {len(rows)} rows holds out no row for val and test (raise it or add rows)")
            if not len(parts["train"]):
                raise LangnavError(f"{cfg.data.csv}: {len(rows)} rows are too few to hold out {cfg.data.csv_val_fraction:g} of them for val and for test and keep some to train on")
            self.csv_digest = hashlib.sha256(Path(cfg.data.csv).read_bytes()).hexdigest()
            self.splits = {s: rows.subset(i) for s, i in parts.items()}
        else:
            from langnav.world.houses.synth import build_houses

            synth = build_houses(synth_config(cfg.world))
            by_name = {h.name: h for h in synth.houses}
            houses = {"train": synth.split_houses["train"], "val": synth.split_houses["val_unseen"], "test": synth.split_houses["test"]}
            self.splits = {s: house_examples([by_name[n] for n in names], unit=cfg.data.unit, rooms=self.rooms, priors=priors) for s, names in houses.items()}
        for split, ex in self.splits.items():
            if not len(ex):
                raise LangnavError(f"prior: the {split} split has no example (no view of a {', '.join(self.rooms)} sees an object)")
        self._by_room = [np.flatnonzero(self.splits["train"].y == r) for r in range(len(self.rooms))]

    def eval_splits(self) -> list[str]:
        """train and val (picks the checkpoint)."""
        return ["train", "val"]

    def report_splits(self) -> list[str]:
        """test, evaluated once at the end with best.pt."""
        return ["test"]

    def build_model(self) -> nn.Module:
        """A fresh prior MLP."""
        return ObjectRoomPrior(self.config.model, len(self.categories), len(self.rooms))

    def input_files(self) -> dict[str, Path]:
        """The prior table and the CSV of examples."""
        files = {"world.priors": resolve_priors(self.config.world.priors)} if self.config.world.priors else {}
        if self.config.data.csv:
            files["data.csv"] = Path(self.config.data.csv)
        return files

    def checkpoint_extra(self) -> dict[str, Any]:
        """Category and room names (the input and output layout)."""
        return {"categories": list(self.categories), "rooms": list(self.rooms), "csv_sha256": self.csv_digest}

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """The checkpoint must use these categories and rooms."""
        if list(extra.get("categories", [])) != list(self.categories) or list(extra.get("rooms", [])) != list(self.rooms):
            raise LangnavError(f"{file}: built for other object categories or rooms than this prior's ({len(self.categories)} categories, rooms {', '.join(self.rooms)})")
        if extra.get("csv_sha256", "") != self.csv_digest:
            raise LangnavError(f"{file}: trained on {self.config.data.csv or 'the houses'} as it was then; the file has changed since, so its val / test split would not be the one held out")

    def loss_names(self, stage: StageConfig) -> list[str]:
        """``room``: cross-entropy of the room."""
        return ["room"]

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """One room-balanced batch: a room uniformly among those with examples, then one of its examples."""
        rooms = [r for r, idx in enumerate(self._by_room) if len(idx)]
        picked = rng.choice(rooms, size=self.config.train.batch_size)
        index = np.array([self._by_room[r][rng.integers(len(self._by_room[r]))] for r in picked])
        ex = self.splits["train"]
        logits = model(torch.from_numpy(ex.x[index]))
        y = torch.from_numpy(ex.y[index])
        return {"room": F.cross_entropy(logits, y)}, {"train_accuracy": float((logits.argmax(1) == y).float().mean())}

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Accuracy, balanced accuracy and per-room accuracy on a split. Keeps per example (id:
        what defines it, :class:`~langnav.tasks.prior.data.PriorExamples`) ``accuracy`` (1 when the
        room is right; its mean is the summary's) and ``room``, the true room as an index into
        the task's rooms (``accuracy_<room>`` is the mean over that room's examples,
        ``balanced_accuracy`` the mean of those)."""
        ex = self.splits[split]
        was = model.training
        model.eval()
        with torch.no_grad():
            pred = model(torch.from_numpy(ex.x)).argmax(1).numpy()
        model.train(was)
        out: dict[str, float] = {"n": len(ex), "accuracy": float((pred == ex.y).mean())}
        per = {}
        for r, room in enumerate(self.rooms):
            mask = ex.y == r
            if mask.any():
                per[room] = float((pred[mask] == r).mean())
        out["balanced_accuracy"] = float(np.mean(list(per.values())))
        out.update({f"accuracy_{room.replace(' ', '_')}": v for room, v in per.items()})
        self.keep_episodes(split, ex.ids, {"accuracy": pred == ex.y, "room": ex.y})
        return out

    @classmethod
    def for_ranking(cls, checkpoint: str | Path) -> tuple[PriorTask, nn.Module]:
        """The task and trained model of a checkpoint without its data (categories and rooms come
        from the checkpoint): what ranking rooms for objects needs, however the prior was trained."""
        from langnav.tasks.base import load_run

        run = load_run(checkpoint, cls, "an object→room prior")
        task, extra = run.task, run.extra
        try:
            task.categories, task.rooms = tuple(str(c) for c in extra["categories"]), tuple(str(r) for r in extra["rooms"])
            model = run.load_model(task.build_model())
        except (KeyError, TypeError, RuntimeError) as err:
            raise LangnavError(f"{checkpoint}: damaged object→room prior checkpoint ({type(err).__name__}: {' '.join(str(err).split())[:300]})") from None
        model.eval()
        return task, model

    def rank(self, model: nn.Module, objects: list[str]) -> np.ndarray:
        """Room probabilities (R,) for a set of objects present together."""
        x = np.zeros((1, len(self.categories)), np.float32)
        x[0, [self.object_index(o) for o in objects]] = 1.0
        model.eval()
        with torch.no_grad():
            return model(torch.from_numpy(x)).softmax(1)[0].numpy()

    def object_index(self, name: str) -> int:
        """Category index of an object name; an error listing the known ones, nearest first, when unknown."""
        name = name.strip().lower()
        if name in self.categories:
            return self.categories.index(name)
        raise LangnavError(f"unknown object {name!r}; known objects (nearest first): {', '.join(nearest_names(name, self.categories, len(self.categories)))}")
