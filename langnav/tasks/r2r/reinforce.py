"""Reinforcement and progress terms of the R2R follower (the second-generation recipe).

* :func:`il_rl_terms` — a teacher-forced and a sampled rollout of a batch of episodes, run as one
  batch: the ``imitation`` cross-entropy of the first and the advantage actor-critic terms
  ``policy``, ``value`` and ``entropy`` of the second (R2R-EnvDrop, Tan et al. 2019): the
  reward of a move is the reduction of the shortest-path distance to the goal (its sign, or in
  metres), a STOP earns ``success_reward`` within the success radius and ``−failure_penalty``
  elsewhere, and a truncated episode's return is bootstrapped from the critic's value of the state
  the step limit cut. Returns are discounted Monte-Carlo returns over each episode, and the loss
  terms are the package's one actor-critic (:func:`langnav.tasks.actor_critic.actor_critic_terms`,
  A2C), as the trainer's on-policy stages use.
* :class:`ProgressTargets` — the progress monitor's targets (Ma et al. 2019): at every decision
  ``1 − d_t / d_0`` clipped to [−1, 1], d the shortest-path distance to the goal.

"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
import torch.nn.functional as F

from langnav.env import STOP
from langnav.tasks.measures import StepMeasures, rewards
from langnav.tasks.stages import PPOConfig
from langnav.tasks.actor_critic import actor_critic_terms, discounted_returns


class ProgressTargets:
    """The progress monitor's squared error, summed over the decisions of one rollout.

    ``add(out, obs_viewpoints, active)`` is called once per decision with the step's output (its
    ``extras["progress"]``), where each agent stands and which agents still act."""

    def __init__(self, world, starts: np.ndarray, goals: np.ndarray) -> None:
        self.world, self.goals = world, goals
        self.d0 = np.maximum(world.distance(starts, goals), 1e-6)
        self.total = torch.zeros(())
        self.decisions = 0

    def targets(self, viewpoints: np.ndarray) -> np.ndarray:
        """``1 − d_t / d_0`` in [−1, 1] for agents at ``viewpoints``."""
        return np.clip(1.0 - self.world.distance(viewpoints, self.goals) / self.d0, -1.0, 1.0).astype(np.float32)

    def add(self, out, viewpoints: np.ndarray, active: np.ndarray) -> None:
        """Accumulate this decision's squared error over the ``active`` agents."""
        pred = out.extras["progress"]
        err = (pred - torch.from_numpy(self.targets(viewpoints))) ** 2
        self.total = self.total + (err * torch.from_numpy(active.astype(np.float32))).sum()
        self.decisions += int(active.sum())

    def loss(self) -> torch.Tensor:
        """Mean squared error per decision."""
        return self.total / max(1, self.decisions)


ROUTE_TERMS = ("distance_progress_sign", "distance_progress", "success", "failure", "walked")
"""The reward terms of the follower's IL + RL stages."""


def step_rewards(
    world,
    viewpoints: np.ndarray,
    actions: np.ndarray,
    active: np.ndarray,
    goals: np.ndarray,
    *,
    radius: float,
    kind: str,
    success: float,
    failure: float,
    walked: np.ndarray | None = None,
    walk_penalty: float = 0.0,
) -> np.ndarray:
    """(T, B) rewards of a rollout: ``viewpoints`` (T + 1, B) where each agent stood before each
    decision and at the end, ``actions`` (T, B), ``active`` (T, B) (see the module docstring);
    ``walked`` (T, B) the metres each decision walked, charged ``walk_penalty`` per metre. The
    terms are those of :data:`langnav.tasks.measures.REWARD_TERMS`: ``distance_progress_sign``
    (``kind`` ``sign``) or ``distance_progress`` (``distance``) weighted 1, ``success`` weighted
    ``success``, ``failure`` weighted −``failure`` and ``walked`` weighted −``walk_penalty``."""
    d = world.distance(viewpoints.ravel(), np.tile(goals, len(viewpoints))).reshape(viewpoints.shape)
    measures = StepMeasures(d[:-1], d[1:], active & (actions == STOP), d[:-1] <= radius, active, walked=walked)
    weights = reward_weights(kind, success=success, failure=failure, walk_penalty=walk_penalty if walked is not None else 0.0)
    total, _ = rewards(weights, measures, terms=ROUTE_TERMS)
    return total.astype(np.float32)


def reward_weights(kind: str, *, success: float, failure: float, walk_penalty: float = 0.0) -> dict[str, float]:
    """The follower's reward recipe as term weights (the ``task`` settings of an IL + RL stage)."""
    weights = {"distance_progress_sign" if kind == "sign" else "distance_progress": 1.0, "success": float(success), "failure": -float(failure)}
    if walk_penalty:
        weights["walked"] = -float(walk_penalty)
    return weights


def walked_metres(world, viewpoints: np.ndarray, walked: list[np.ndarray] | None) -> np.ndarray:
    """(T, B) metres walked by each decision: from the env's running count ``walked`` (T + 1
    snapshots of (B,); the graph map counts every hop of a jump), else the shortest-path distance
    between consecutive viewpoints (T + 1, B), which a move along one edge walks."""
    if walked is not None:
        return np.diff(np.stack(walked), axis=0)
    return world.distance(viewpoints[:-1].ravel(), viewpoints[1:].ravel()).reshape(len(viewpoints) - 1, -1)


def il_rl_terms(task, model, data, index: np.ndarray, ppo: PPOConfig, rng: np.random.Generator, *, drop: np.ndarray | None = None) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """The terms of one IL + RL iteration on episodes ``index`` of ``data``: ``imitation``
    (teacher forcing), ``policy`` / ``value`` / ``entropy`` (a sampled rollout; coefficients of
    ``ppo`` applied) and, with the progress monitor, ``progress`` over both; and logs (the sampled
    rollout's SR, its mean return).

    Both rollouts run as one batch of 2B agents (the first B follow the teacher, the others sample),
    so each decision is one forward pass, and the instructions are encoded once for both (the
    same word dropout); both see the same dropped-out features ``drop``."""
    from langnav.tasks import runner

    cfg = task.config.task
    n = len(index)
    both = np.concatenate([index, index])
    goals = data.goals[both]
    gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
    agent = task.agent(model, data.tokens[index], data.lengths[index], drop=None if drop is None else np.concatenate([drop, drop]), repeat=2)
    teacher, draw = runner.Teacher(goals), runner.sample(generator=gen)
    progress = ProgressTargets(task.world, data.starts[both], goals) if model.progress is not None else None
    imitation = {"total": torch.zeros(()), "decisions": 0}
    logps, values, entropies, actives, vps, acts = [], [], [], [], [], []
    walks: list[np.ndarray] | None = [] if cfg.walk_penalty and hasattr(task.env, "walked") else None  # the graph map's running count

    def choose(out, env) -> np.ndarray:
        return np.concatenate([teacher(out, env)[:n], draw(out, env)[n:]])

    def record(out, act, obs, env) -> None:
        active = ~env.done
        target = torch.from_numpy(teacher.target[:n])  # -1 for ended agents
        imitation["total"] = imitation["total"] + F.cross_entropy(out.logits[:n], target, ignore_index=-1, reduction="sum")
        imitation["decisions"] += int(active[:n].sum())
        dist = torch.distributions.Categorical(logits=out.logits[n:])
        logps.append(dist.log_prob(torch.from_numpy(np.maximum(act[n:], 0))))
        entropies.append(dist.entropy())
        values.append(out.value[n:])
        actives.append(active[n:])
        vps.append(env.viewpoint[n:].copy())
        acts.append(act[n:].copy())
        if walks is not None:
            walks.append(env.walked[n:].copy())
        if progress is not None:
            progress.add(out, env.viewpoint, active)

    env = runner.run_episodes(task.env, agent, choose, data.starts[both], data.headings[both], on_step=record)
    active = np.stack(actives)
    actions = np.stack(acts)
    vp = np.concatenate([np.stack(vps), env.viewpoint[None, n:]])
    walked = walked_metres(task.world, vp, None if walks is None else walks + [env.walked[n:].copy()]) if cfg.walk_penalty else None
    rewards = step_rewards(
        task.world, vp, actions, active, goals[n:], radius=cfg.success_radius, kind=cfg.step_reward,
        success=cfg.success_reward, failure=cfg.failure_penalty, walked=walked, walk_penalty=cfg.walk_penalty,
    )
    stopped = (active & (actions == STOP)).any(0)
    bootstrap = torch.zeros(n)
    if not stopped.all():  # truncated episodes: the critic's value of the state the step limit cut
        with torch.no_grad():
            bootstrap = torch.where(torch.from_numpy(stopped), bootstrap, agent.act(env.observe()).value[n:])
    mask = torch.from_numpy(active)
    returns = discounted_returns(torch.from_numpy(rewards), mask, bootstrap, ppo.gamma)
    value, log_prob = torch.stack(values)[mask], torch.stack(logps)[mask]
    # A2C on the sampled half: one pass over fresh decisions, so the collect-time values are these.
    ac, _ = actor_critic_terms(log_prob, value, torch.stack(entropies)[mask], advantages=(returns[mask] - value).detach(), returns=returns[mask],
                               old_log_prob=log_prob.detach(), old_value=value.detach(), cfg=replace(ppo, algo="a2c"))
    terms = {"imitation": imitation["total"] / max(1, imitation["decisions"]), **ac}
    if progress is not None:
        terms["progress"] = progress.loss()
    reached = task.success(task.world, env.viewpoint[n:], goals[n:])
    return terms, {"train_SR_sampled": float(np.mean(reached)), "return": float(returns[0].mean())}
