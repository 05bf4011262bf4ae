"""The ObjectNav success verifier: ``langnav train verifier --agent AGENT_CKPT`` (the verifier-gated
STOP that uses it: :mod:`~langnav.tasks.objectnav.verifier.gate`).

**Data** (:mod:`~langnav.tasks.objectnav.verifier.data`): the agent is rolled out greedily over its
training houses' episodes and over fresh episodes of the unseen houses; negatives are the final
observations of its failed episodes (or of its failed STOPs only, ``data.negatives=stopped``),
positives views that truly show the target within the success distance, matched to the negatives
by house and category (or the final observations of its successful episodes,
``data.positives=stops``). Inputs come from the agent's detector, turned into class shares by
``data.input`` (``--input``: ``argmax``, ``sampled`` or ``weighted``;
:mod:`~langnav.tasks.objectnav.verifier.semantics`), with the view's 15 geometry values and (``data.depth_readings``,
on by default) every category's depth reading there
(:func:`~langnav.tasks.objectnav.verifier.data.view_geometry`). The class balance and the sources
of the examples go to ``RUN/verifier_data.json`` and the training log; ``data.cache`` keeps the
examples for later runs of the same agent and data settings.

**Models** (:mod:`langnav.models.verifier`, ``--head``): ``dot`` (default), ``concat``, ``sge``
(per-category logistic regression on the target's share, scikit-learn, C = 0.1, class weights
inversely proportional to frequency; a category with a single class among the training examples
uses the pooled regression), ``sge_single`` (one regression over all categories) and ``sge_depth``
(``sge`` on the target's share and depth reading: the control for what depth alone adds). The learned
heads read the goal channel (the target's share and depth reading) through an MLP encoder by
default (``model.inputs``, ``model.encoder``; the model module says why). They train with
cross-entropy weighted by ``1 − class share`` (the training split's), Adam 3e-4,
batches of 128 drawn at random, evaluated every 100 iterations; ``val_seen/balanced_accuracy``
picks the checkpoint and stops training after 10 evaluations without a better one. The SGE heads
are fitted in their one iteration.

The default input is ``weighted``: it is the one that keeps the most of what the detector knows
(``argmax`` drops the weak evidence of misses and throws away how unsure a false positive is, and
``sampled`` adds sampling noise to the same expectation); ``scripts/reproduce_verifier.py`` measures
all three.

**Metrics** per split (``train``, ``val_seen``, ``val_unseen``, ``unseen``; ``metrics/<split>.json``): ``n``,
``n_positive``, ``n_negative``, ``accuracy``, ``positive_accuracy`` (positives accepted),
``negative_accuracy`` (negatives rejected), ``balanced_accuracy`` (their mean),
``false_detection_rejected`` (negatives from false-detection failures rejected), and per category
``<metric>/<category>`` for the four accuracies (a class the category lacks in the split has none;
its balanced accuracy is then the accuracy of the class it has).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.errors import LangnavError
from langnav.models.verifier import HEADS, SGEVerifier, VerifierModelConfig, build_verifier
from langnav.tasks.base import Task, register_task
from langnav.tasks.objectnav.verifier.config import OPTION_RULES, VerifierConfig
from langnav.tasks.objectnav.verifier.data import VerifierExamples, build_verifier_data, cached_verifier_data
from langnav.tasks.objectnav.verifier.semantics import CONVERSIONS
from langnav.tasks.stages import StageConfig

SGE_C = 0.1
"""Inverse L2 strength of the SGE logistic regressions (the reference's)."""


def verifier_metrics(pred: np.ndarray, label: np.ndarray, target: np.ndarray, categories: list[str], modes: list[str] | None = None) -> dict[str, float]:
    """Accuracy, positive / negative / balanced accuracy, overall and per category (module docstring)."""
    pred, label, target = (np.asarray(x, np.int64) for x in (pred, label, target))

    def rates(mask: np.ndarray) -> dict[str, float]:
        pos, neg = mask & (label == 1), mask & (label == 0)
        out = {"accuracy": float((pred[mask] == label[mask]).mean()) if mask.any() else float("nan")}
        out["positive_accuracy"] = float((pred[pos] == 1).mean()) if pos.any() else float("nan")
        out["negative_accuracy"] = float((pred[neg] == 0).mean()) if neg.any() else float("nan")
        present = [out[k] for k, m in (("positive_accuracy", pos), ("negative_accuracy", neg)) if m.any()]
        out["balanced_accuracy"] = float(np.mean(present)) if present else float("nan")
        return out

    every = np.ones(len(label), bool)
    out: dict[str, float] = {"n": int(len(label)), "n_positive": int((label == 1).sum()), "n_negative": int((label == 0).sum()), **rates(every)}
    if modes is not None:
        fd = np.array([m == "false_detection" for m in modes], bool) & (label == 0)
        out["false_detection_rejected"] = float((pred[fd] == 0).mean()) if fd.any() else float("nan")
    for c in np.unique(target).tolist():
        for k, v in rates(target == c).items():
            out[f"{k}/{categories[c]}"] = v
    return out


@register_task
class VerifierTask(Task[VerifierConfig]):
    """The success verifier (see the module docstring)."""

    name = "verifier"
    description = "success verifier for object search: does the final view show the target? (dot / concat heads, SGE baseline)"
    eval_help = "evaluate a success-verifier checkpoint (accuracy, balanced accuracy, per category)"
    config_class = VerifierConfig
    option_rules = OPTION_RULES

    def __init__(self, config: VerifierConfig | None = None) -> None:
        super().__init__(config)
        self.splits: dict[str, VerifierExamples] = {}
        self.stats: dict[str, dict[str, Any]] = {}
        self.categories: list[str] = []
        self._sge_fitted = False

    @classmethod
    def saved_config(cls, ckpt: dict[str, Any]) -> dict[str, Any]:
        """A checkpoint written before the goal channel and the encoder (no ``model.inputs``) is a
        linear head over the whole view; one written before the depth readings had none."""
        config = dict(ckpt["config"])
        if isinstance(config.get("model"), dict) and "inputs" not in config["model"]:
            config["model"] = {**config["model"], "inputs": "view", "encoder": []}
            config["data"] = {"depth_readings": False, **dict(config.get("data") or {})}
        return config

    # ----- data ---------------------------------------------------------------------------------
    def setup(self, run_dir: Path | None) -> None:
        """Roll the agent, build the examples of every split, report the class balance."""
        from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
        from langnav.tasks.objectnav.verifier.semantics import TaskSemantics

        cfg = self.config
        self.agent_task, self.agent = agent_task, agent = load_agent(cfg.data.agent)
        houses = agent_task.build_houses().houses  # the agent's run's world
        semantics = TaskSemantics(agent_task, houses, cfg.semantics, ground_truth=cfg.data.semantics == "gt")
        analysis = FailureAnalysis(agent_task, houses=houses)
        self.splits, self.stats = cached_verifier_data(lambda: build_verifier_data(agent_task, agent, cfg.data, semantics, analysis), cfg.data.agent, cfg.data, cfg.semantics)
        self.categories = list(agent_task.categories)
        self.detector = "gt" if semantics.ground_truth else agent_task.config.task.detector
        self.world = agent_task.world
        share = float(self.splits["train"].label.mean())
        if not 0.0 < share < 1.0:
            raise LangnavError(f"verifier data: the training split's {len(self.splits['train'])} examples are all {'positive' if share else 'negative'}; roll more episodes (data.train_episodes) or lower data.val_fraction")
        self.class_weights = torch.tensor([share, 1.0 - share], dtype=torch.float32)  # 1 − class share: [negative, positive]
        print("verifier data: " + "; ".join(f"{s} {st['n']} ({st['positives']} positive, {st['negatives']} negative: {st['negatives_false_detection']} false detections)" for s, st in self.stats.items()), file=sys.stderr)
        if run_dir is not None:
            from langnav.io import write_json

            write_json(Path(run_dir) / "verifier_data.json", {"agent": str(cfg.data.agent), "detector": self.detector, "input": cfg.data.input, "view": cfg.data.view, "splits": self.stats}, indent=2)

    def eval_splits(self) -> list[str]:
        """train, val_seen (picks the checkpoint) and val_unseen (unseen houses to choose designs on)."""
        return ["train", "val_seen", "val_unseen"]

    def report_splits(self) -> list[str]:
        """unseen (the object-search test houses), evaluated once at the end with best.pt."""
        return ["unseen"]

    def split_definition(self, split: str) -> str | None:
        """None: an example's id (house, viewpoint, view, category, source, episode) defines it;
        its arrays are its encoding, which the input conversion changes (rows of one seed share
        examples, encoded differently, and pair by id)."""
        return None

    # ----- model --------------------------------------------------------------------------------
    def build_model(self) -> nn.Module:
        """A fresh verifier of ``model.head``."""
        return new_verifier(self.config.model, len(self.categories), self.config.data.depth_readings)

    def input_files(self) -> dict[str, Path]:
        """The object-search agent's checkpoint (the source of every example)."""
        return {"data.agent": Path(self.config.data.agent)} if self.config.data.agent else {}

    def checkpoint_extra(self) -> dict[str, Any]:
        """Categories and the input layout (what the gate needs to read the checkpoint alone)."""
        return {
            "categories": list(self.categories), "input": self.config.data.input, "view": self.config.data.view,
            "head": self.config.model.head, "detector": getattr(self, "detector", ""), "agent": str(self.config.data.agent),
        }  # fmt: skip

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Same categories."""
        if list(extra.get("categories", [])) != list(self.categories):
            raise LangnavError(f"{file}: a verifier of other goal categories ({len(extra.get('categories', []))}) than this agent's ({len(self.categories)})")

    def inputs(self, ex: VerifierExamples, index: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(shares, geometry, target) tensors of examples (all, or at ``index``)."""
        sel = slice(None) if index is None else index
        return (
            torch.from_numpy(ex.shares[self.config.data.input][sel]),
            torch.from_numpy(ex.geometry[sel]),
            torch.from_numpy(ex.target[sel]),
        )

    # ----- training -----------------------------------------------------------------------------
    def loss_names(self, stage: StageConfig) -> list[str]:
        """``cross_entropy`` (dot, concat) or ``sge`` (the fit; no gradient)."""
        return ["sge"] if self.config.model.head.startswith("sge") else ["cross_entropy"]

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """A random batch's class-weighted cross-entropy, or the SGE fit (once)."""
        train = self.splits["train"]
        if isinstance(model, SGEVerifier):
            if not self._sge_fitted:
                fit_sge(model, train, self.config.data.input, len(self.categories))
                self._sge_fitted = True
            return {"sge": sum((p * 0.0).sum() for p in model.parameters())}, {}
        index = rng.integers(len(train), size=self.config.train.batch_size)
        logits = model(*self.inputs(train, index))
        y = torch.from_numpy(train.label[index])
        loss = F.cross_entropy(logits, y, weight=self.class_weights)
        return {"cross_entropy": loss}, {"train_accuracy": float((logits.argmax(1) == y).float().mean())}

    def state_dict(self) -> dict[str, Any]:
        """Whether the SGE head has been fitted (it is, once, in its first iteration). Nothing else
        carries over: batches come from the trainer's generator, the examples from :meth:`setup`."""
        return {"sge_fitted": self._sge_fitted}

    def load_state_dict(self, state: dict[str, Any], model: nn.Module) -> None:
        """A resumed SGE run is already fitted (its weights come from the checkpoint; a checkpoint
        without the flag comes after the fit, which is the first iteration)."""
        self._sge_fitted = bool(state.get("sge_fitted", isinstance(model, SGEVerifier)))

    # ----- evaluation ---------------------------------------------------------------------------
    def predict(self, model: nn.Module, ex: VerifierExamples) -> np.ndarray:
        """(N, 2) probabilities [not found, found]."""
        was = model.training
        model.eval()
        with torch.no_grad():
            p = model(*self.inputs(ex)).softmax(1).numpy()
        model.train(was)
        return p

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """The metrics of a split (module docstring); ``results_path`` gets every example's prediction.

        Keeps per example (id: :func:`example_ids`) ``accuracy`` (1 when the prediction is right;
        its mean is the summary's), ``label`` (1 for a positive: ``positive_accuracy`` and
        ``negative_accuracy`` are the mean accuracy over each class), ``target`` (the category's
        index in the task's categories) and ``found`` (the predicted probability that the target is
        in view)."""
        ex = self.splits[split]
        prob = self.predict(model, ex)
        pred = prob.argmax(1)
        viewpoints = self.world.viewpoint_ids(ex.viewpoint)
        if results_path is not None:
            from langnav.io import write_json

            write_json(results_path, [
                {"viewpoint": v, "view": int(k), "house": h, "target": self.categories[int(t)], "label": int(y), "found": float(p), "source": s, "episode": e, "mode": m}
                for v, k, h, t, y, p, s, e, m in zip(viewpoints, ex.view, ex.house, ex.target, ex.label, prob[:, 1], ex.source, ex.episode, ex.mode)
            ])  # fmt: skip
        per = {"accuracy": pred == ex.label, "label": ex.label, "target": ex.target, "found": prob[:, 1]}
        self.keep_episodes(split, example_ids(ex, viewpoints, self.categories), per)
        return verifier_metrics(pred, ex.label, ex.target, self.categories, ex.mode)

    def report(self, results: dict[str, dict[str, Any]], run_dir: Path) -> str:
        """Balanced accuracy of every split and the class balance."""
        lines = [f"{s}: balanced accuracy {m.get('balanced_accuracy', float('nan')):.3f} (positives {m.get('positive_accuracy', float('nan')):.3f}, negatives {m.get('negative_accuracy', float('nan')):.3f}; n {m.get('n')}) -> {run_dir / 'metrics' / (s + '.json')}" for s, m in results.items()]
        return "\n".join(lines + [f"class balance: {run_dir / 'verifier_data.json'}"])

    # ----- CLI ----------------------------------------------------------------------------------
    @classmethod
    def add_train_options(cls, parser: Any) -> None:
        """``--agent``, ``--head``, ``--input``, ``--view``."""
        parser.add_argument("--agent", type=Path, metavar="AGENT_CKPT", help="checkpoint of the object-search agent whose failures are the negatives (RUN/checkpoints/best.pt of langnav train objectnav)")
        parser.add_argument("--head", choices=HEADS, help="verifier head (default dot)")
        parser.add_argument("--input", choices=CONVERSIONS, help="how the detector's probabilities become the input (default weighted)")
        parser.add_argument("--view", choices=("detected", "faced"), help="the final observation: the view of the largest detection of the goal (default) or the faced view")

    @classmethod
    def apply_train_options(cls, config: VerifierConfig, args: Any) -> None:
        """Apply the flags; ``--head sge``/``sge_single`` make the curriculum one fitting iteration.
        Each key gets its flag as the source (:func:`~langnav.config_rules.apply_flag`): a ``--set``
        or ``--config`` of the same key with another value is an error naming both, and so are
        stages given with an SGE head (they would be replaced by the fit)."""
        from langnav.config_rules import apply_flag, user_source

        for flag, key in (("agent", "data.agent"), ("head", "model.head"), ("input", "data.input"), ("view", "data.view")):
            if getattr(args, flag, None):
                apply_flag(config, f"--{flag}", {key: str(getattr(args, flag))})
        if config.model.head.startswith("sge"):
            by = "--head" if getattr(args, "head", None) else user_source(config, "model.head") or "model.head"
            apply_flag(config, f"{by} (model.head {config.model.head!r})", {"train.stages": [StageConfig(name="sge_fit", iterations=1)]}, source=by,
                       shown="one fitting iteration ([{name: sge_fit, iterations: 1}]; the SGE head is fitted, not trained)")


def example_ids(ex: VerifierExamples, viewpoints: list[str], categories: list[str]) -> list[str]:
    """A stable id per example, from what defines it: ``<house>/<viewpoint id>/view<k>/<target
    category>/<source>``, then ``/<episode id>`` for an example of an agent's episode; a repeat
    of the same (a matched positive drawn again) gets ``#2``, ``#3``, … in the order of the split."""
    seen: dict[str, int] = {}
    out = []
    for h, v, k, t, s, e in zip(ex.house, viewpoints, ex.view, ex.target, ex.source, ex.episode or [""] * len(ex)):
        key = f"{h}/{v}/view{int(k)}/{categories[int(t)]}/{s}" + (f"/{e}" if e else "")
        seen[key] = seen.get(key, 0) + 1
        out.append(key if seen[key] == 1 else f"{key}#{seen[key]}")
    return out


def new_verifier(config: VerifierModelConfig, num_categories: int, depth_readings: bool) -> nn.Module:
    """A fresh verifier over the categories plus background, with the view's geometry values and,
    with ``depth_readings``, every category's depth reading (:func:`view_geometry`)."""
    from langnav.tasks.objectnav.search.task import GEOMETRY_DIM

    return build_verifier(config, num_categories + 1, num_categories, GEOMETRY_DIM + (num_categories if depth_readings else 0), depth_readings)


def fit_sge(model: SGEVerifier, train: VerifierExamples, kind: str, num_categories: int) -> None:
    """Fit the SGE logistic regressions (scikit-learn; module docstring) and copy them into ``model``."""
    from sklearn.linear_model import LogisticRegression

    with torch.no_grad():
        x = model.features(torch.from_numpy(train.shares[kind].astype(np.float32)), torch.from_numpy(train.geometry.astype(np.float32)),
                           torch.from_numpy(train.target)).double().numpy()
    y = train.label

    def fit(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, float]:
        # sge_depth's features are standardised for the fit (the L2 penalty then weighs them
        # alike; the band needs large weights on the reading and its square), then folded back.
        mu, sd = (xs.mean(0), np.maximum(xs.std(0), 1e-6)) if xs.shape[1] > 1 else (np.zeros(1), np.ones(1))
        lr = LogisticRegression(C=SGE_C, class_weight="balanced", max_iter=1000)
        lr.fit((xs - mu) / sd, ys)
        w = lr.coef_[0] / sd
        return w, float(lr.intercept_[0] - w @ mu)

    if len(np.unique(y)) < 2:
        raise LangnavError(f"SGE: the training examples are all {'positive' if y.all() else 'negative'}; nothing to fit")
    pooled = fit(x, y)
    weight, bias = np.tile(pooled[0], (num_categories, 1)), np.full(num_categories, pooled[1])
    if not model.single:
        for c in range(num_categories):
            m = train.target == c
            if len(np.unique(y[m])) == 2:
                weight[c], bias[c] = fit(x[m], y[m])
    model.set_coefficients(torch.tensor(weight, dtype=torch.float32), torch.tensor(bias, dtype=torch.float32))


def load_agent(path: str | Path) -> tuple[Any, nn.Module]:
    """An object-search agent's task (set up) and policy; a clear error for a missing file or
    another task's checkpoint."""
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    if not str(path):
        raise LangnavError("langnav train verifier needs the object-search agent whose failures are the negatives: give --agent AGENT_CKPT (config data.agent)")
    return ObjectNavTask.from_checkpoint(path, "an object-search agent ('objectnav')")
