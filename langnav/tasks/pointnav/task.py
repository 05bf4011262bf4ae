"""Point-goal navigation on the procedural houses, trained with PPO / DD-PPO: ``langnav train pointnav``.

An episode starts at a viewpoint with a random heading; the goal is a viewpoint of the same house
``data.min_hops``..``data.max_hops`` edges and at least ``data.min_distance_m`` away (the rule of
the R2R routes, so evaluation uses the benchmark's own val_seen / val_unseen routes of the houses of
``world``, and val_unseen houses are never trained in; both in :mod:`~langnav.tasks.pointnav.data`).
The agent sees its candidates (relative geometry, the visited flag, each candidate's bearing and
straight-line distance to the goal) and the goal's straight-line distance, bearing and height
relative to itself (GPS + compass); no view features. It reads no ``text`` key (a point goal has no words).

Success (the one measure, :class:`~langnav.tasks.measures.StopWithin`, shared with evaluation and
the ``langnav/GraphNav-v0`` Gymnasium env) is STOP within ``task.success_radius`` of the goal; an
episode cut by the step limit fails. SPL and SDTW count only such successes. The other metrics (NE, TL,
OSR, nDTW, ...) are the R2R ones of the trajectories.
Rewards are named terms of :mod:`langnav.tasks.measures` weighted by ``task.rewards``. Training
episodes restart per agent as they end (STOP or ``task.max_steps``), so rollouts are continuous.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from langnav.world.houses.priors import resolve_priors
from langnav.env import STOP, BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.models.policy import CandidatePolicy
from langnav.tasks.base import Rollout, Task, register_task
from langnav.tasks.measures import StepMeasures, StopWithin, check_reward_weights, rewards, spl
from langnav.tasks.pointnav.config import OPTION_RULES, PointNavConfig
from langnav.tasks.pointnav.data import GoalEpisodes, goal_episodes, route_episodes, training_pairs
from langnav.world import World
from langnav.world.config import synth_config

GOAL_DIM = 4
"""Goal vector: straight-line distance / 10 m, cos and sin of its bearing, height difference / 3 m."""
CAND_EXTRA = 4
"""Per candidate, beyond the env's features: visited flag, cos and sin of its bearing minus the
goal's, its straight-line distance to the goal / 10 m."""


@register_task
class PointNavTask(Task[PointNavConfig]):
    """Point-goal navigation (see the module docstring)."""

    name = "pointnav"
    description = "point-goal navigation on the procedural houses, trained on-policy (PPO / DD-PPO)"
    config_class = PointNavConfig
    option_rules = OPTION_RULES

    def __init__(self, config: PointNavConfig | None = None) -> None:
        super().__init__(config)
        self.world: World | None = None
        self.splits: dict[str, GoalEpisodes] = {}
        self.success = StopWithin(self.config.task.success_radius)
        self._live: dict[str, Any] | None = None

    # ----- data ---------------------------------------------------------------------------------
    def setup(self, run_dir: Path | None) -> None:
        """Build the houses, the training start/goal pairs and the evaluation episodes."""
        from langnav.world.houses.synth import build

        t = self.config.task
        check_reward_weights(t.rewards)
        data = build(synth_config(self.config.world, self.config.data))
        self.world = w = data.world
        self.pairs = training_pairs(w, self.config.data, data.split_houses["train"])
        for split in ("val_seen", "val_unseen", "test"):
            self.splits[split] = goal_episodes(w, data.items[split])
        self.episodes = {s: route_episodes(items) for s, items in data.items.items() if s in self.splits}
        self.env_config = EnvConfig(action_space=t.action_space, max_steps=t.max_steps, panorama=False)

    def input_files(self) -> dict[str, Path]:
        """The prior table the houses are generated from."""
        return {"world.priors": resolve_priors(self.config.world.priors)} if self.config.world.priors else {}

    def eval_splits(self) -> list[str]:
        """val_seen (training houses, new routes) and val_unseen (unseen houses: picks the checkpoint)."""
        return ["val_seen", "val_unseen"]

    def report_splits(self) -> list[str]:
        """test (the unseen test houses), evaluated once at the end with best.pt."""
        return ["test"]

    # ----- model and inputs ---------------------------------------------------------------------
    def build_model(self) -> nn.Module:
        """A fresh recurrent actor-critic."""
        from langnav.env import CANDIDATE_DIM

        cfg = dataclasses.replace(self.config.model, action_space=self.config.task.action_space)
        return CandidatePolicy(cfg, CANDIDATE_DIM + CAND_EXTRA, GOAL_DIM)

    def inputs(self, obs: dict[str, np.ndarray], goals: np.ndarray) -> dict[str, torch.Tensor]:
        """Policy inputs of an observation: candidates, their mask, the goal vector, the action mask."""
        w = self.world
        here = w.positions[obs["viewpoint"]]
        delta = w.positions[goals] - here
        bearing = np.arctan2(delta[:, 0], delta[:, 1]) - obs["heading"]
        flat = np.hypot(delta[:, 0], delta[:, 1])
        goal = np.stack([np.sqrt(flat**2 + delta[:, 2] ** 2) / 10.0, np.cos(bearing), np.sin(bearing), delta[:, 2] / 3.0], 1)
        cf = obs["cand_features"]
        cand_bearing = np.arctan2(cf[..., 1], cf[..., 0])
        rel = cand_bearing - bearing[:, None]
        cpos = w.positions[np.maximum(obs["cand_viewpoint"], 0)]
        cdist = np.linalg.norm(w.positions[goals][:, None, :] - cpos, axis=-1) / 10.0
        mask = obs["cand_mask"]
        extra = np.stack([obs["cand_visited"], np.cos(rel), np.sin(rel), cdist], -1) * mask[..., None]
        cand = np.concatenate([cf, extra.astype(np.float32)], -1)
        return {
            "cand": torch.from_numpy(cand.astype(np.float32)),
            "cand_mask": torch.from_numpy(mask),
            "goal": torch.from_numpy(goal.astype(np.float32)),
            "action_mask": torch.from_numpy(obs["action_mask"]),
        }

    # ----- on-policy ----------------------------------------------------------------------------
    def reward_names(self) -> list[str]:
        """The weighted reward terms."""
        return list(self.config.task.rewards)

    def _sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pick = self.pairs[rng.integers(len(self.pairs), size=n)]
        return pick[:, 0], pick[:, 1], rng.uniform(0, 2 * math.pi, n)

    def _start(self, model: CandidatePolicy, envs: int, rng: np.random.Generator) -> None:
        env = BatchNavEnv(self.world, None, self.env_config)
        starts, goals, heads = self._sample(envs, rng)
        obs = env.reset(starts, heads)
        self._live = {
            "env": env, "obs": obs, "goals": goals, "hidden": model.initial_state(envs), "prev": model.initial_prev(envs).detach().clone(),
            "first": np.ones(envs, dtype=bool), "dist": self.world.distance(starts, goals), "start_dist": self.world.distance(starts, goals),
            "walked": np.zeros(envs),
        }

    def state_dict(self) -> dict[str, Any]:
        """The episodes in progress, which continue across collects (env, recurrent state, goals)."""
        if self._live is None:
            return {}
        return {**{k: v for k, v in self._live.items() if k != "env"}, "env": self._live["env"].state_dict()}

    def load_state_dict(self, state: dict[str, Any], model: nn.Module) -> None:
        """Continue the episodes of :meth:`state_dict`."""
        if not state:
            self._live = None
            return
        env = BatchNavEnv(self.world, None, self.env_config)
        env.load_state_dict(state["env"])
        self._live = {**{k: v for k, v in state.items() if k != "env"}, "env": env}

    def collect(self, model: nn.Module, steps: int, rng: np.random.Generator, *, envs: int = 32, should_stop: Callable[[int], bool] | None = None, data: str = "train") -> Rollout:
        """``steps`` steps of ``envs`` agents; episodes carry over between calls (see module docstring)."""
        from langnav.tasks import candidate_rollout

        if data != "train":
            raise LangnavError(f"pointnav: no training data {data!r}; available: train")
        live = self._live
        if live is None or live["env"].batch_size != envs:
            self._start(model, envs, rng)
            live = self._live
        env, weights = live["env"], self.config.task.rewards

        def step(here: np.ndarray, stopped: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
            d_after = self.world.distance(env.viewpoint, live["goals"])
            ok = self.success.within(d_after)
            r, terms = rewards(weights, StepMeasures(live["dist"], d_after, stopped, ok, np.ones(envs, dtype=bool)))
            live["dist"] = d_after
            return r, {k: float(weights[k]) * v for k, v in terms.items()}, stopped & ok  # logged weighted

        def restart(idx: np.ndarray) -> None:
            starts, goals, heads = self._sample(len(idx), rng)
            env.reset_agents(idx, starts, heads, observe=False)
            live["goals"][idx] = goals
            live["dist"][idx] = live["start_dist"][idx] = self.world.distance(starts, goals)
            live["walked"][idx] = 0.0

        return candidate_rollout.collect(
            model, live, steps, self.world, inputs=lambda obs: self.inputs(obs, live["goals"]), step=step, restart=restart,
            reward_names=list(weights), should_stop=should_stop,
        )

    def evaluate_actions(self, model: nn.Module, batch: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Re-run the recurrent policy over the batch's sequences (state reset at episode starts)."""
        from langnav.tasks.candidate_rollout import evaluate_actions

        return evaluate_actions(model, batch)

    # ----- evaluation ---------------------------------------------------------------------------
    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy episodes of a split; the R2R metrics (SR counts :attr:`success`). Keeps per
        episode (id: ``"<path_id>_0"`` of its route) every metric but ``n``, whose means are the
        summary: the R2R ones, with SR, SPL and SDTW counting STOP, and ``stopped``."""
        from langnav.tasks.kit.evaluate import evaluate_results
        from langnav.tasks.kit.results import write_results

        from langnav.tasks import runner
        from langnav.tasks.candidate_rollout import PolicyAgent

        data = self.splits[split]
        n = len(data.starts)
        stopped = np.zeros(n, dtype=bool)

        def record(out, act, obs, env) -> None:  # the agents that choose STOP end their episodes with it
            stopped[act == STOP] = True

        was = model.training
        model.eval()
        with torch.no_grad():
            agent = PolicyAgent(model, n, lambda obs: self.inputs(obs, data.goals))
            env = runner.run_episodes(BatchNavEnv(self.world, None, self.env_config), agent, runner.argmax, data.starts, data.headings, on_step=record)
        model.train(was)
        results = dict(zip(data.ids, env.trajectories()))
        if results_path is not None:
            write_results(results_path, results)
        ev = evaluate_results(self.world, self.episodes[split], results, success_radius=self.success.radius, file=f"<{split} rollouts>")
        # Success needs STOP (a walk cut by the step limit fails), unlike R2R's final-position rule.
        win = self.success(self.world, env.viewpoint, data.goals, stopped).astype(np.float64)
        shortest = self.world.distance(data.starts, data.goals)
        tl = np.asarray(ev.per_episode["TL"], dtype=np.float64)
        ndtw = np.asarray(ev.per_episode["nDTW"], dtype=np.float64)
        per = {**ev.per_episode, "SR": win, "SPL": spl(win, shortest, tl), "SDTW": win * ndtw, "stopped": stopped}
        self.keep_episodes(split, ev.instr_ids, per)
        return {**ev.summary, "SR": float(win.mean()), "SPL": float(per["SPL"].mean()), "SDTW": float(np.mean(per["SDTW"])), "stopped": float(stopped.mean())}
