"""The verifier-gated STOP: ``langnav eval objectnav --checkpoint CKPT --verifier VER_CKPT``.

A trained success verifier (:mod:`~langnav.tasks.objectnav.verifier.task`) read from its checkpoint
alone, and the gate that asks it before the greedy policy's STOPs.


**The gate** (``langnav eval objectnav --checkpoint CKPT --verifier VER_CKPT``): when the greedy
policy picks STOP, the verifier reads the view the training data used as final observation (by the
rule of ``data.view``) at the current viewpoint with the evaluated agent's own detector; when it
says no, the STOP becomes the policy's next-best action (``--gate-action next_best``) or the
best-scoring move to a neighbour not yet visited, the next best when every neighbour was
(``explore``; panoramic actions only, else next-best). ``--gate-patience K`` lets the K+1-th
STOP of an episode through whatever the verifier says (0: the verifier always decides);
``--gate-threshold P`` vetoes when the verifier's probability of "found" is below P (0.5, its
argmax, by default). The gate decides on the agent's own STOPs, which lie near the edge of the
success region: a verifier trained on them (``data.negatives=stopped``, ``data.positives=stops``)
suits it better than one trained on matched views, and ``scripts/reproduce_verifier.py`` picks the
gate action and threshold on the val_unseen houses' episodes (unseen, not reported). Each split
reports SR / SPL / SoftSPL / DTS with the gate, the same without it (``*_without_gate``), the
vetoed STOPs, and the false-detection failures of both runs (classified by
:mod:`~langnav.tasks.objectnav.failures`) and their change.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import torch
from torch import nn

from langnav.config import MAX_EPISODE_STEPS, Range, flag_type
from langnav.errors import LangnavError
from langnav.tasks.base import load_run
from langnav.tasks.objectnav.verifier.data import attended_views, view_geometry
from langnav.tasks.objectnav.verifier.semantics import CONVERSIONS, SemanticsConfig
from langnav.tasks.objectnav.verifier.task import VerifierTask, new_verifier

GATE_ACTIONS = ("next_best", "explore")
"""What a vetoed STOP becomes (module docstring)."""


@dataclass
class LoadedVerifier:
    """A trained verifier read from its checkpoint alone (no data)."""

    model: nn.Module
    categories: list[str]
    input: str
    view: str
    semantics: SemanticsConfig
    path: str
    depth_readings: bool = False
    """Its geometry input holds every category's depth reading (``data.depth_readings``)."""


def load_verifier(path: str | Path) -> LoadedVerifier:
    """A verifier checkpoint's model and input layout; errors name the file."""
    run = load_run(path, VerifierTask, "a success-verifier ('verifier')")
    cfg, extra = run.task.config, run.extra
    try:
        categories = [str(c) for c in extra["categories"]]
        model = new_verifier(cfg.model, len(categories), cfg.data.depth_readings)
        model.load_state_dict(run.checkpoint["model"])
        kind, view = str(extra["input"]), str(extra["view"])
    except (KeyError, TypeError, RuntimeError, ValueError) as err:
        raise LangnavError(f"{path}: damaged success-verifier checkpoint ({type(err).__name__}: {' '.join(str(err).split())[:300]})") from None
    if kind not in CONVERSIONS:
        raise LangnavError(f"{path}: unknown input conversion {kind!r}; conversions: {', '.join(CONVERSIONS)}")
    model.eval()
    return LoadedVerifier(model, categories, kind, view, cfg.semantics, str(path), cfg.data.depth_readings)


class VerifierGate:
    """A ``gate`` for :meth:`~langnav.tasks.objectnav.search.task.ObjectNavTask.greedy`: vetoes the STOPs the
    verifier rejects (module docstring).

    Args:
        task: the evaluated agent's set-up task.
        verifier: the loaded verifier (same categories as the task).
        action: ``next_best`` or ``explore``.
        patience: vetoes per episode before a STOP goes through unchecked (0: no limit).
        n: the batch size of the rollout.
    """

    def __init__(self, task: Any, verifier: LoadedVerifier, *, action: str = "next_best", patience: int = 0, threshold: float = 0.5, n: int, houses: Any = None) -> None:
        from langnav.tasks.objectnav.verifier.semantics import TaskSemantics

        if action not in GATE_ACTIONS:
            raise LangnavError(f"unknown gate action {action!r}; gate actions: {', '.join(GATE_ACTIONS)}")
        if list(verifier.categories) != list(task.categories):
            raise LangnavError(f"{verifier.path}: a verifier of other goal categories ({len(verifier.categories)}: {', '.join(verifier.categories[:3])}, …) than the agent's ({len(task.categories)}: {', '.join(task.categories[:3])}, …); train it with this agent's checkpoint (langnav train verifier --agent)")
        if houses is None:
            houses = task.build_houses().houses
        if not 0.0 < threshold < 1.0:
            raise LangnavError(f"--gate-threshold must lie strictly between 0 and 1, got {threshold:g}")
        self.task, self.verifier, self.action, self.patience, self.threshold = task, verifier, action, patience, threshold
        self.semantics = TaskSemantics(task, houses, verifier.semantics)
        self.vetoes = np.zeros(n, np.int64)
        """Vetoed STOPs per episode."""

    def accepts(self, viewpoints: np.ndarray, views: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(B,) bool: the verifier's probability that the goal is found in these views is at least
        the threshold (0.5: its argmax)."""
        shares = np.sqrt(np.maximum(self.semantics.views(viewpoints, views, self.verifier.input), 0.0)).astype(np.float32)
        geometry = view_geometry(self.task, viewpoints, views, self.verifier.depth_readings)
        with torch.no_grad():
            logits = self.verifier.model(torch.from_numpy(shares), torch.from_numpy(geometry), torch.from_numpy(np.asarray(goals, np.int64)))
        return (logits.softmax(1)[:, 1] >= self.threshold).numpy()

    def __call__(self, obs: dict[str, np.ndarray], live: dict[str, Any], logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The actions with every rejected STOP replaced."""
        from langnav.env import STOP

        stop = actions.numpy() == STOP
        own = live["goals"] < len(self.task.categories)  # inserted (THDA) goals: the verifier knows no such category
        ask = stop & own
        if self.patience:
            ask &= self.vetoes < self.patience
        idx = np.flatnonzero(ask)
        if not len(idx):
            return actions
        vp, goals = obs["viewpoint"][idx], live["goals"][idx]
        views = attended_views(self.task, vp, goals, obs["view_index"][idx], self.verifier.view)
        reject = idx[~self.accepts(vp, views, goals)]
        if not len(reject):
            return actions
        alt = logits[reject].clone()
        alt[:, STOP] = float("-inf")
        if self.action == "explore" and self.task.config.task.action_space == "panoramic":
            fresh = alt.clone()
            fresh[:, 1:][torch.from_numpy(obs["cand_visited"][reject])] = float("-inf")
            alt = torch.where(torch.isfinite(fresh.max(1, keepdim=True).values), fresh, alt)
        ok = torch.isfinite(alt.max(1).values).numpy()  # a STOP with nowhere to go stays
        out = actions.clone()
        out[torch.from_numpy(reject[ok])] = alt[torch.from_numpy(ok)].argmax(1)
        self.vetoes[reject[ok]] += 1
        return out


def keep_gated_episodes(task: Any, split: str, base: Any, gate: VerifierGate) -> None:
    """The per-episode results of a gated split (the task keeps them; ``--episodes``): the gated
    run's, ``<metric>_without_gate`` of the run without the gate (the same episodes, so the two
    pair episode by episode) and ``stop_vetoes``, the STOPs the gate vetoed in the episode."""
    gated = task.last_episodes(split)
    if gated is None or base is None or gated.ids != base.ids:
        return
    without = {f"{k}_without_gate": base.metrics[k] for k in ("SR", "SPL", "SoftSPL", "DTS") if k in base.metrics}
    task.keep_episodes(split, gated.ids, {**gated.metrics, **without, "stop_vetoes": gate.vetoes})


def add_gate_options(parser: Any) -> None:
    """``--verifier``, ``--gate-action``, ``--gate-patience`` of ``langnav eval objectnav``."""
    parser.add_argument("--verifier", type=Path, metavar="VER_CKPT", help="gate the greedy policy's STOP with a success verifier (RUN/checkpoints/best.pt of langnav train verifier); reports SR / SPL with and without the gate")
    parser.add_argument("--gate-action", choices=GATE_ACTIONS, help="what a vetoed STOP becomes: the policy's next-best action (default) or its best move to an unvisited neighbour")
    parser.add_argument("--gate-patience", type=flag_type(Annotated[int, Range(ge=0, le=MAX_EPISODE_STEPS)]), help="vetoes per episode before a STOP goes through unchecked (default 0: no limit)")
    parser.add_argument("--gate-threshold", type=flag_type(Annotated[float, Range(gt=0, lt=1)]), help="veto a STOP when the verifier's probability that the goal is found is below this (default 0.5: its argmax)")


def gated_eval_setup(cls: Any, args: Any) -> tuple[Any, Callable[[str], dict[str, float]]]:
    """``langnav eval objectnav --checkpoint CKPT --verifier VER_CKPT``: every split evaluated
    without and with the gate, with the false-detection failures of both (module docstring)."""
    from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
    from langnav.tasks.objectnav.failures.cli import check_report_paths, eval_output_settings
    from langnav.tasks.objectnav.failures.report import FailureReport, summary_line

    if not args.checkpoint or getattr(args, "agent", None):
        raise LangnavError("--verifier gates a checkpoint's greedy policy: give --checkpoint CKPT (not --agent)")
    if getattr(args, "failures_from", None):
        raise LangnavError("--verifier runs the agent; --failures-from reads a results file instead: give one of them")
    patience = 0 if args.gate_patience is None else int(args.gate_patience)
    if patience < 0:
        raise LangnavError(f"--gate-patience must be 0 or more, got {patience}")
    action = args.gate_action or "next_best"
    threshold = 0.5 if args.gate_threshold is None else float(args.gate_threshold)
    settings = eval_output_settings(args)
    verifier = load_verifier(args.verifier)  # before the agent: a wrong file fails fast
    task, model = cls.from_checkpoint(args.checkpoint)
    houses = task.build_houses().houses
    VerifierGate(task, verifier, action=action, patience=patience, threshold=threshold, n=0, houses=houses)  # checks the settings and categories before any rollout
    analysis = FailureAnalysis(task, settings, houses=houses)
    report = FailureReport(analysis, args.failures, args.split or [*task.eval_splits(), *task.report_splits()], f"checkpoint {args.checkpoint} (greedy, STOP gated by verifier {args.verifier}, {action})") if settings else None
    if report is not None:
        check_report_paths(report, args)

    def evaluate(split: str) -> dict[str, float]:
        n = len(task.splits[split])
        env0, stopped0 = task.rollout_split(split, task.greedy(model, n))
        base = task.score(split, env0, stopped0)
        base_episodes = task.last_episodes(split)
        gate = VerifierGate(task, verifier, action=action, patience=patience, threshold=threshold, n=n, houses=houses)
        env, stopped = task.rollout_split(split, task.greedy(model, n, gate=gate))
        gated = task.score(split, env, stopped, args.results)
        keep_gated_episodes(task, split, base_episodes, gate)
        fd = [sum(v.mode == "false_detection" for v in analysis.analyse_split(split, e.trajectory_indices(), s).verdicts) for e, s in ((env0, stopped0), (env, stopped))]
        failed = [int(round(base["n"] * (1 - base["SR"]))), int(round(gated["n"] * (1 - gated["SR"])))]
        out = dict(gated)
        out.update({f"{k}_without_gate": base[k] for k in ("SR", "SPL", "SoftSPL", "DTS")})
        out.update({
            "vetoes": int(gate.vetoes.sum()), "vetoed_episodes": int((gate.vetoes > 0).sum()),
            "false_detections": fd[1], "false_detections_without_gate": fd[0], "false_detection_change": fd[1] - fd[0],
            "false_detection_share": fd[1] / failed[1] if failed[1] else 0.0, "false_detection_share_without_gate": fd[0] / failed[0] if failed[0] else 0.0,
        })  # fmt: skip
        print(f"{split}: SR {base['SR']:.3f} -> {gated['SR']:.3f} with the gate, SPL {base['SPL']:.3f} -> {gated['SPL']:.3f}; false detections {fd[0]} -> {fd[1]}; {out['vetoes']} STOPs vetoed")
        if report is not None:
            print(summary_line(report.add(split, env.trajectory_indices(), stopped)))
            print(f"wrote the failure report to {report.folder / 'failures.md'}")
        return out

    return task, evaluate
