"""R2R instruction following as a trainer plug-in: follower factory, rollouts, losses, metrics.

The worlds, features, vocabulary and episode splits are the R2R route data of the kit
(:mod:`langnav.tasks.kit.route_data`: procedural houses by default, or real R2R)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from langnav.env import BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.models.follower import Follower
from langnav.models.outputs import StepOutput
from langnav.tasks.base import EpisodeView, Task, load_run, register_task
from langnav.tasks.kit.episodes import EpisodeSet
from langnav.tasks.kit.evaluate import evaluate_results
from langnav.tasks.kit.model_inputs import follower_inputs
from langnav.tasks.kit.results import write_results
from langnav.tasks.kit.route_data import RouteData
from langnav.tasks.kit.world_flags import WorldFlags
from langnav.tasks.measures import StopWithin
from langnav.tasks.r2r.config import OPTION_RULES, R2RFollowerConfig
from langnav.tasks.stages import StageConfig
from langnav.text.vocab import Tokenizer


@register_task
class R2RFollowerTask(WorldFlags, RouteData, Task[R2RFollowerConfig]):
    """The R2R follower plug-in (see the module docstring)."""

    name = "r2r"
    description = "R2R instruction follower (procedural houses, or real R2R with --connectivity / --r2r-dir)"
    config_class = R2RFollowerConfig
    option_rules = OPTION_RULES
    feedback_modes = ("teacher", "student", "mix", "il_rl")

    def __init__(self, config: R2RFollowerConfig | None = None) -> None:
        super().__init__(config)
        self.clear_routes()
        self.last_progress: torch.Tensor | None = None
        """The progress monitor's loss of the last training rollout (None without the monitor)."""

    # ----- command line -----------------------------------------------------------------------
    eval_help = "score an R2R results file, run a baseline agent, or evaluate a follower checkpoint"
    eval_commands = "langnav.tasks.r2r.commands"

    def report(self, results: dict[str, dict[str, Any]], run_dir: Path) -> str:
        """The R2R metrics table of every split."""
        from langnav.tasks.kit.evaluate import format_table

        return "\n".join(format_table(m, f"{split} (best checkpoint) -> {run_dir / 'metrics' / (split + '.json')}") for split, m in results.items())

    # ----- data -------------------------------------------------------------------------------
    def setup(self, run_dir: Path | None, *, splits: list[str] | None = None, tokenizer: Tokenizer | None = None) -> None:
        """Load the world, features, vocabulary and episodes (:meth:`~langnav.tasks.kit.route_data.RouteData.load_routes`)
        and build the env."""
        self.load_routes(run_dir, splits=splits, tokenizer=tokenizer)
        self.env = self.make_env()

    def make_env(self) -> BatchNavEnv:
        """The batched env of this task's world and features (a :class:`~langnav.env.graph_map.GraphMapEnv`
        with ``model.graph_map``)."""
        m = self.config.model
        config = EnvConfig(action_space=m.action_space, max_steps=self.config.task.max_steps, known_graph=m.known_graph, seen_beyond=m.seen_beyond)
        if m.graph_map:
            from langnav.env.graph_map import GraphMapEnv

            if m.action_space != "panoramic":
                raise LangnavError("model.graph_map needs model.action_space: panoramic (map nodes are chosen like panoramic candidates)")
            if m.map_size < self.world.max_degree:
                raise LangnavError(f"model.map_size {m.map_size} is below the largest degree of this world ({self.world.max_degree}); every neighbour must fit")
            return GraphMapEnv(self.world, self.features, config, map_size=m.map_size)
        return BatchNavEnv(self.world, self.features, config)

    def setup_files(self, connectivity: str | Path, r2r_file: str | Path, tokenizer: Tokenizer, *, features: str | None = None, split: str = "eval",
                    features_missing: str = "error") -> None:  # fmt: skip
        """Evaluate-only set-up from files: a connectivity folder, one R2R file and optional features."""
        self.load_route_files(connectivity, r2r_file, tokenizer, features=features, split=split, features_missing=features_missing)
        self.env = self.make_env()

    # ----- model ------------------------------------------------------------------------------
    def build_model(self) -> nn.Module:
        """A fresh follower sized for this task's vocabulary and features."""
        emb, freeze = self.embeddings()
        from langnav.env import CANDIDATE_DIM
        from langnav.env.known_graph import BEYOND_DIM

        m = self.config.model
        cand_dim = CANDIDATE_DIM + int(m.visited_flag) + int(m.graph_map) + BEYOND_DIM * (int(m.known_graph) + int(m.seen_beyond))
        return Follower(self.config.model, len(self.tokenizer), self.features.shape[2], cand_dim, embeddings=emb, freeze_embeddings=freeze, critic=self.reinforced)

    @property
    def reinforced(self) -> bool:
        """Whether a stage trains with IL + RL (the follower then has a critic head)."""
        return any(s.feedback == "il_rl" for s in self.config.train.stages)

    # ----- rollouts ---------------------------------------------------------------------------
    def agent(self, model: nn.Module, tokens: np.ndarray, lengths: np.ndarray, *, drop: np.ndarray | None = None, repeat: int = 1) -> FollowerAgent:
        """A follower driving :func:`~langnav.tasks.runner.run_episodes` on these instructions
        (each ``repeat`` times, encoded once: agents ``i + k·N`` read instruction ``i``)."""
        return FollowerAgent(model, tokens, lengths, drop=drop, active_only=self.config.task.active_only, repeat=repeat)

    def rollout(self, model: nn.Module, data: EpisodeSet, index: np.ndarray, *, feedback: str, teacher_prob: float = 0.5, rng: np.random.Generator | None = None) -> tuple[torch.Tensor, int, BatchNavEnv]:
        """Run a batch of episodes; returns (summed imitation loss, decisions, env with trajectories).

        ``feedback``: ``teacher``, ``student`` (samples), ``mix`` or ``argmax`` (no loss). With the
        progress monitor, ``self.last_progress`` holds the rollout's progress loss afterwards.
        Training rollouts see environmental dropout when ``data.env_dropout`` is set."""
        from langnav.tasks import runner
        from langnav.tasks.r2r.reinforce import ProgressTargets

        core = model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model
        rng = rng or np.random.default_rng()
        goals = data.goals[index]
        choose = runner.feedback_chooser(feedback, goals, teacher_prob=teacher_prob, rng=rng)
        drop = self.feature_drop(len(index), rng) if feedback != "argmax" and core.training else None
        agent = self.agent(core, data.tokens[index], data.lengths[index], drop=drop)
        loss = {"total": torch.zeros(()), "decisions": 0}
        progress = ProgressTargets(self.world, data.starts[index], goals) if core.progress is not None and feedback != "argmax" else None

        def imitation(out, act, obs, env) -> None:
            if feedback == "argmax":
                return
            known = getattr(choose, "target", None)  # the teacher's actions, when the chooser has them
            target = torch.from_numpy(known if known is not None else env.shortest_path_actions(goals))  # -1 for ended agents
            loss["total"] = loss["total"] + F.cross_entropy(out.logits, target, ignore_index=-1, reduction="sum")
            loss["decisions"] += int((~env.done).sum())
            if progress is not None:
                progress.add(out, env.viewpoint, ~env.done)

        env = runner.run_episodes(self.env, agent, choose, data.starts[index], data.headings[index], on_step=imitation)
        self.last_progress = progress.loss() if progress is not None else None
        return loss["total"], loss["decisions"], env

    def feature_drop(self, n: int, rng: np.random.Generator) -> np.ndarray | None:
        """An environmental-dropout mask (n, 1, D) for ``n`` episodes (None when ``data.env_dropout`` is 0)."""
        p = self.config.data.env_dropout
        if p <= 0:
            return None
        keep = rng.random((n, 1, self.features.shape[2])) >= p
        return (keep / (1.0 - p)).astype(np.float32)

    def loss_names(self, stage: StageConfig) -> list[str]:
        """``imitation`` (cross-entropy against the teacher's action per decision); in ``il_rl``
        stages also ``policy``, ``value`` and ``entropy``; with the progress monitor ``progress``."""
        names = ["imitation"]
        if stage.feedback == "il_rl":
            names += ["policy", "value", "entropy"]
        if self.config.model.progress_monitor:
            names.append("progress")
        return names

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """The named loss terms on a random batch of training episodes (``il_rl``: a teacher-forced
        and a sampled rollout of the same episodes in the same dropped-out features)."""
        data = self.split_for(stage)
        index = self.batch_index(data, rng)
        core = model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model
        if stage.feedback != "il_rl":
            total, decisions, env = self.rollout(model, data, index, feedback=stage.feedback, teacher_prob=stage.teacher_prob, rng=rng)
            reached = float(np.mean(self.success(self.world, env.viewpoint, data.goals[index])))
            terms = {"imitation": total / max(1, decisions)}
            if self.last_progress is not None:
                terms["progress"] = self.last_progress
            return terms, {"train_SR": reached}
        from langnav.tasks.r2r.reinforce import il_rl_terms

        return il_rl_terms(self, core, data, index, stage.ppo, rng, drop=self.feature_drop(len(index), rng))

    def batch_index(self, data: EpisodeSet, rng: np.random.Generator) -> np.ndarray:
        """A random batch of episode indices of ``data`` (``train.batch_size`` of them; from
        ``train+augmented`` with ``data.augmented_share`` of them augmented when that is set)."""
        n = min(self.config.train.batch_size, len(data))
        share = self.config.data.augmented_share
        if share is None or data is not self.splits.get("train+augmented"):
            return rng.integers(0, len(data), size=n)
        real = len(self.splits["train"])
        n_aug = int(round(share * n))
        return np.concatenate([rng.integers(0, real, size=n - n_aug), rng.integers(real, len(data), size=n_aug)])

    @property
    def success(self) -> StopWithin:
        """R2R's success measure: the trajectory ends within ``task.success_radius`` of the goal."""
        return StopWithin(self.config.task.success_radius)

    def split_for(self, stage: StageConfig) -> EpisodeSet:
        """The training data a stage draws from (the error lists the splits there are)."""
        if stage.data not in self.splits:
            raise LangnavError(f"stage {stage.name!r}: no data {stage.data!r}; available: {', '.join(self.splits)}")
        return self.splits[stage.data]

    def eval_splits(self) -> list[str]:
        """Validation splits present (val_seen, val_unseen)."""
        return [s for s in ("val_seen", "val_unseen") if s in self.splits]

    def report_splits(self) -> list[str]:
        """``test`` (the procedural test houses, or the report part of real R2R's held-out
        buildings), evaluated once at the end with best.pt."""
        return [s for s in ("test",) if s in self.splits]

    def episode_views(self, split: str) -> dict[str, EpisodeView]:
        """Each instruction with its reference path, whose last viewpoint is the goal."""
        data = self.splits.get(split)
        return {} if data is None else {e.instr_id: EpisodeView(e.instruction, tuple(e.path), tuple(e.path[-1:])) for e in data.episodes}

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy decoding on a split; the R2R metrics (and its results file when asked). Keeps
        per episode (id: the R2R ``instr_id``) every R2R metric, NE … CLS, whose means are the summary."""
        data = self.splits[split]
        results = self.predict(model, data)
        if results_path is not None:
            write_results(results_path, results)
        ev = evaluate_results(self.world, data.episodes, results, success_radius=self.config.task.success_radius, file=f"<{split} rollouts>")
        self.keep_episodes(split, ev.instr_ids, ev.per_episode)
        return ev.summary

    def predict(self, model: nn.Module, data: EpisodeSet, batch: int = 256) -> dict[str, list]:
        """Greedy trajectories of every episode, keyed by instr_id (R2R results format)."""
        was = model.training
        model.eval()
        out: dict[str, list] = {}
        with torch.no_grad():
            for lo in range(0, len(data), batch):
                index = np.arange(lo, min(lo + batch, len(data)))
                _, _, env = self.rollout(model, data, index, feedback="argmax")
                for i, traj in zip(index, env.trajectories()):
                    out[data.episodes[i].instr_id] = traj
        model.train(was)
        return out


class FollowerAgent:
    """A follower as a runner agent: instructions encoded once, recurrent state and previous action
    kept. With ``repeat`` k the N instructions drive kN agents (agent ``i + j·N`` reads instruction
    ``i``; one encoder pass). With ``active_only`` each decision runs the model on the agents still
    acting only; the others keep their state and get STOP-only logits, zero values and zero extras."""

    def __init__(self, model: nn.Module, tokens: np.ndarray, lengths: np.ndarray, *, drop: np.ndarray | None = None, active_only: bool = False, repeat: int = 1) -> None:
        self.model = model
        tokens, lengths = torch.from_numpy(tokens), torch.from_numpy(lengths)
        ctx, ctx_mask, (h, c) = model.encode(tokens[:, : int(lengths.max())], lengths)
        if repeat > 1:
            ctx, ctx_mask, h, c = (x.repeat(repeat, *([1] * (x.dim() - 1))) for x in (ctx, ctx_mask, h, c))
        self.ctx, self.ctx_mask, self.state = ctx, ctx_mask, (h, c)
        self.prev = model.start_action(len(h))
        self.rows = torch.arange(len(h))
        self.drop = drop
        self.active_only = active_only
        self._subset: tuple[bytes, torch.Tensor, torch.Tensor] | None = None

    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> StepOutput:
        """Logits of this step (extras: ``options``, ``attended``)."""
        cfg = self.model.config
        pano, angles, cand, mask = follower_inputs(obs, visited=cfg.visited_flag, drop=self.drop, adjacent=cfg.graph_map, beyond=cfg.known_graph or cfg.seen_beyond)
        if not self.active_only or active is None or active.all() or not active.any():
            return self.model.step(self.ctx, self.ctx_mask, self.state, self.prev, pano, angles, cand, mask)
        rows = torch.from_numpy(np.flatnonzero(active))
        key = active.tobytes()
        if self._subset is None or self._subset[0] != key:  # the instruction context of the acting agents, kept while they are the same
            self._subset = (key, self.ctx[rows], self.ctx_mask[rows])
        _, ctx, ctx_mask = self._subset
        h, c = self.state
        sub = self.model.step(ctx, ctx_mask, (h[rows], c[rows]), self.prev[rows], pano[rows], angles[rows], cand[rows], mask[rows])
        return _scatter(sub, rows, self.state)

    def advance(self, out: StepOutput, actions: np.ndarray) -> None:
        """Keep the new state; the chosen action's feature becomes the previous-action input."""
        self.state = out.hidden
        a_t = torch.from_numpy(np.maximum(actions, 0))
        options = out.extras["options"]
        self.prev = options[self.rows, a_t] if options.numel() else a_t


def _scatter(sub: StepOutput, rows: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]) -> StepOutput:
    """A decision of the agents ``rows`` as one of the whole batch (see :class:`FollowerAgent`)."""
    batch = state[0].shape[0]

    def full(x: torch.Tensor) -> torch.Tensor:
        return x.new_zeros((batch, *x.shape[1:])).index_copy(0, rows, x)

    ended = torch.full((batch, sub.logits.shape[1]), float("-inf"))
    ended[:, 0] = 0.0  # STOP only, so a distribution over an ended agent's actions stays defined
    logits = ended.index_copy(0, rows, sub.logits)
    hidden = tuple(s.index_copy(0, rows, x) for s, x in zip(state, sub.hidden))
    extras = {k: full(v) if v.dim() and v.shape[0] == len(rows) else v for k, v in sub.extras.items()}
    return StepOutput(logits, hidden, value=None if sub.value is None else full(sub.value), extras=extras)


def load_follower(checkpoint: str | Path) -> tuple[R2RFollowerConfig, Tokenizer, dict[str, Any]]:
    """Config, tokenizer and raw checkpoint of a follower run (errors name the file)."""
    run = load_run(checkpoint, R2RFollowerTask, "an R2R follower")
    return run.task.config, run.tokenizer(), run.checkpoint
