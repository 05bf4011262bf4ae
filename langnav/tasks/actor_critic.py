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
    minibatch of a rollout, and diagnostics (approximate KL, clip fraction):
    :func:`actor_critic_terms` with the rollout's advantages, returns, and collect-time values
    and log-probabilities."""
    return actor_critic_terms(log_prob, value, entropy, advantages=batch.advantages, returns=batch.returns,
                              old_log_prob=batch.log_probs, old_value=batch.values, cfg=cfg)


def actor_critic_terms(
    log_prob: torch.Tensor, value: torch.Tensor, entropy: torch.Tensor, *, advantages: torch.Tensor, returns: torch.Tensor,
    old_log_prob: torch.Tensor, old_value: torch.Tensor, cfg: PPOConfig,
) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """The actor-critic loss terms of the module docstring over matching tensors of decisions (any
    shape): ``policy`` (PPO's clipped ratio, or A2C's log π · A with ``cfg.algo == "a2c"``),
    ``value`` and ``entropy``, their coefficients applied; and diagnostics. ``old_log_prob`` and
    ``old_value`` are the collect-time values (the ratio and the value clip; for one A2C pass on
    fresh decisions, ``log_prob.detach()`` and ``value.detach()``). Every on-policy learner of the
    package (the trainer's PPO / A2C update, the R2R follower's IL + RL stage) computes its loss here."""
    adv = advantages
    if cfg.normalize_advantage and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    log_ratio = log_prob - old_log_prob
    ratio = log_ratio.exp()
    if cfg.algo == "a2c":
        policy = -(log_prob * adv).mean()
    else:
        clipped = ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)
        policy = -torch.min(ratio * adv, clipped * adv).mean()
    err = (returns - value) ** 2
    if cfg.value_clip and cfg.algo != "a2c":
        v_clip = old_value + (value - old_value).clamp(-cfg.clip, cfg.clip)
        err = torch.max(err, (returns - v_clip) ** 2)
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


def discounted_returns(rewards: torch.Tensor, active: torch.Tensor, bootstrap: torch.Tensor, gamma: float) -> torch.Tensor:
    """(T, B) Monte Carlo returns of each agent's active steps, ``G_t = r_t + γ G_{t+1}`` backwards
    from ``bootstrap`` (B,) after its last active step (0 for an episode that ended): GAE's returns
    with λ = 1, summed directly over episodes that end at different steps (the R2R follower's IL +
    RL stage, whose rollouts are whole episodes)."""
    out = torch.zeros_like(rewards)
    g = bootstrap.clone()
    for t in range(len(rewards) - 1, -1, -1):
        g = torch.where(active[t], rewards[t] + gamma * g, g)
        out[t] = g
    return out


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float:
    """1 − Var(R − V) / Var(R): how much of the returns the value head explains (1 is perfect)."""
    var = float(returns.var())
    return float("nan") if var == 0 else 1.0 - float((returns - values).var()) / var
