"""The on-policy update: GAE returns and the clipped PPO / A2C loss over a task's :class:`Rollout`.

Formulas (Schulman et al. 2016, 2017), per environment and step t, with discount γ and λ:

* δ_t = r_t + γ · V(s_{t+1}) − V(s_t), where V(s_{t+1}) is 0 after a terminal step, the value of the
  cut state after a truncated one, and the rollout's ``last_values`` after the last step;
* A_t = δ_t + γλ · (1 − done_t) · A_{t+1};  returns R_t = A_t + V(s_t);
* PPO: L_policy = −mean(min(ρ_t A_t, clip(ρ_t, 1 − ε, 1 + ε) A_t)), ρ_t = π(a_t|s_t) / π_old(a_t|s_t);
  A2C: L_policy = −mean(log π(a_t|s_t) · A_t);
* L_value = ½ mean((R_t − V(s_t))²) (clipped: the larger of that and the loss of the value clipped
  to ±ε around the collect-time value); L_entropy = −mean(H(π(·|s_t))).

The step's loss is policy + value_coef · value + entropy_coef · entropy, each term also multiplied
by the stage's ``loss_weights`` (default 1).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch

from langnav.tasks.base import Rollout
from langnav.tasks.stages import PPOConfig


def compute_gae(rollout: Rollout, gamma: float, lam: float) -> Rollout:
    """Fill ``rollout.advantages`` and ``rollout.returns`` (see the module docstring); returns it."""
    rewards, values, dones = rollout.rewards.float(), rollout.values.float(), rollout.dones.bool()
    t_len = rewards.shape[0]
    cut = rollout.truncated_values if rollout.truncated_values is not None else torch.zeros_like(values)
    trunc = rollout.truncated.bool() if rollout.truncated is not None else torch.zeros_like(dones)
    adv = torch.zeros_like(values)
    next_value = rollout.last_values.float()
    next_adv = torch.zeros_like(next_value)
    for t in range(t_len - 1, -1, -1):
        bootstrap = torch.where(dones[t], torch.where(trunc[t], cut[t].float(), torch.zeros_like(next_value)), next_value)
        delta = rewards[t] + gamma * bootstrap - values[t]
        next_adv = delta + gamma * lam * (~dones[t]).float() * next_adv
        adv[t] = next_adv
        next_value = values[t]
    rollout.advantages = adv
    rollout.returns = adv + values
    return rollout


def ppo_terms(batch: Rollout, log_prob: torch.Tensor, value: torch.Tensor, entropy: torch.Tensor, cfg: PPOConfig) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """The on-policy loss terms ``policy``, ``value``, ``entropy`` (coefficients applied) of one
    minibatch, and diagnostics (approximate KL, clip fraction)."""
    adv = batch.advantages
    if cfg.normalize_advantage and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    log_ratio = log_prob - batch.log_probs
    ratio = log_ratio.exp()
    if cfg.algo == "a2c":
        policy = -(log_prob * adv).mean()
    else:
        clipped = ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)
        policy = -torch.min(ratio * adv, clipped * adv).mean()
    err = (batch.returns - value) ** 2
    if cfg.value_clip and cfg.algo != "a2c":
        v_clip = batch.values + (value - batch.values).clamp(-cfg.clip, cfg.clip)
        err = torch.max(err, (batch.returns - v_clip) ** 2)
    value_loss = 0.5 * err.mean()
    terms = {"policy": policy, "value": cfg.value_coef * value_loss, "entropy": -cfg.entropy_coef * entropy.mean()}
    with torch.no_grad():
        logs = {
            "approx_kl": float(((ratio - 1) - log_ratio).mean()),
            "clip_fraction": float(((ratio - 1).abs() > cfg.clip).float().mean()),
            "entropy": float(entropy.mean()),
            "value_error": float(value_loss),
        }
    return terms, logs


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float:
    """1 − Var(R − V) / Var(R): how much of the returns the value head explains (1 is perfect)."""
    var = float(returns.var())
    return float("nan") if var == 0 else 1.0 - float((returns - values).var()) / var


def preemption_rule(store: Any, key: str, world_size: int, cfg: PPOConfig) -> Callable[[int], bool]:
    """DD-PPO's straggler rule for one collect: after step t, stop once ``ceil(sync_fraction ·
    world_size)`` ranks have added 1 to ``key`` in the torch.distributed ``store`` (each rank does
    when its rollout ends), but never before ``min_collect`` of the rollout is done."""
    need = max(1, math.ceil(cfg.sync_fraction * world_size - 1e-9))
    least = max(1, int(cfg.min_collect * cfg.rollout_steps))

    def should_stop(t: int) -> bool:
        return t + 1 >= least and int(store.add(key, 0)) >= need

    return should_stop
