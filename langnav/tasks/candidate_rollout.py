"""The on-policy rollout of a recurrent candidate policy (:class:`~langnav.models.policy.CandidatePolicy`),
shared by the goal-directed tasks trained with PPO / DD-PPO (point-goal navigation, object search).

:func:`collect` runs ``steps`` steps of the agents of a task's *live* state — a dict holding at least
``env`` (the :class:`~langnav.env.BatchNavEnv`), ``obs`` (its last observation), ``hidden`` and
``prev`` (the policy's state and previous-action input), ``first`` (this step starts an
episode), ``walked`` (metres walked this episode) and ``start_dist`` (the shortest distance to
success at the start, SPL's denominator) — and calls back into the task for what differs:

* ``inputs(obs)`` — the policy's inputs of an observation;
* ``step(here, stopped)`` — after the env step from viewpoints ``here``: the weighted reward, every
  reward term's value and which agents succeeded (each (B,));
* ``restart(idx)`` — put agents ``idx`` on new episodes (env and the task's own bookkeeping; the
  policy state is reset here).

Episodes carry over between calls; a truncated episode's return is bootstrapped from the value of
the state the step limit cut. :func:`evaluate_actions` re-runs the policy over a rollout's
sequences for the PPO update. :class:`PolicyAgent` drives the policy through the episodic runner
(:func:`langnav.tasks.runner.run_episodes`) for evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from langnav.models.policy import CandidatePolicy
from langnav.tasks.base import Rollout

OBS_KEYS = ("cand", "cand_mask", "goal", "action_mask")
"""The policy inputs every task gives; a rollout keeps these and any further ones ``inputs``
returns (e.g. a scene-graph policy's nodes) per step."""


def collect(
    model: CandidatePolicy,
    live: dict[str, Any],
    steps: int,
    world,
    *,
    inputs: Callable[[dict[str, np.ndarray]], dict[str, torch.Tensor]],
    step: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]],
    restart: Callable[[np.ndarray], None],
    reward_names: list[str],
    should_stop: Callable[[int], bool] | None = None,
) -> Rollout:
    """``steps`` steps of every agent of ``live`` (module docstring); logs the mean of each reward
    term per step and the episodes that ended, their SR and SPL."""
    env = live["env"]
    envs = env.batch_size
    state0 = (live["hidden"].clone(), live["prev"].clone())
    rows = torch.arange(envs)
    obs_steps: dict[str, list] = {}
    acts, logps, vals, rews, dones, firsts, truncs, cut_vals = [], [], [], [], [], [], [], []
    with torch.inference_mode():  # no autograd records; the rollout's tensors are copied out below
        term_sums = dict.fromkeys(reward_names, 0.0)
        ended = succeeded = 0
        spl_sum = 0.0
        for t in range(steps):
            x = inputs(live["obs"])
            out = model(live["hidden"], live["prev"], **x)
            dist = torch.distributions.Categorical(logits=out.logits)
            a = dist.sample()
            for k, v in x.items():
                obs_steps.setdefault(k, []).append(v)
            acts.append(a)
            logps.append(dist.log_prob(a))
            vals.append(out.value)
            firsts.append(torch.from_numpy(live["first"].copy()))
            here = env.viewpoint.copy()
            _, stopped, truncated = env.step(a.numpy(), observe=False)  # one observation per step, restarts folded in
            live["walked"] += np.where(env.viewpoint != here, world.distance(here, env.viewpoint), 0.0)
            r, terms, win = step(here, stopped)
            for k, v in terms.items():
                term_sums[k] += float(v.sum())
            done = stopped | truncated
            cut = torch.zeros(envs)
            if truncated.any():  # bootstrap from the state the step limit cut
                idx = np.flatnonzero(truncated)
                xt = inputs(env.observe())
                prev_t = out.extras["options"][rows, a]
                cut[idx] = model(out.hidden[idx], prev_t[idx], **{k: v[idx] for k, v in xt.items()}).value
            rews.append(torch.from_numpy(r.astype(np.float32)))
            dones.append(torch.from_numpy(done))
            truncs.append(torch.from_numpy(truncated))
            cut_vals.append(cut)
            live["hidden"] = out.hidden
            live["prev"] = out.extras["options"][rows, a]
            live["first"] = done.copy()
            if done.any():
                idx = np.flatnonzero(done)
                ok = win[idx]
                ended += len(idx)
                succeeded += int(ok.sum())
                spl_sum += float(np.sum(ok * live["start_dist"][idx] / np.maximum(live["walked"][idx], live["start_dist"][idx])))
                restart(idx)
                h = live["hidden"].clone()
                h[idx] = model.initial_state(len(idx))
                p = live["prev"].clone()
                p[idx] = model.initial_prev(len(idx))
                live["hidden"], live["prev"] = h, p
            live["obs"] = env.observe()
            if should_stop is not None and should_stop(t):
                break
        last = model(live["hidden"], live["prev"], **inputs(live["obs"])).value
    n_steps = len(acts) * envs
    logs = {f"reward/{k}": v / n_steps for k, v in term_sums.items()}
    logs.update({"train/episodes": float(ended), "train/SR": succeeded / ended if ended else float("nan"), "train/SPL": spl_sum / ended if ended else float("nan")})
    stack = torch.stack  # outside inference mode: ordinary tensors, which the update may save for backward
    return Rollout(
        obs={k: stack(v) for k, v in obs_steps.items()}, actions=stack(acts), log_probs=stack(logps), values=stack(vals),
        rewards=stack(rews), dones=stack(dones), episode_starts=stack(firsts), last_values=last.clone(), hidden=state0,
        env_steps=n_steps, logs=logs, truncated=stack(truncs), truncated_values=stack(cut_vals),
    )


class PolicyAgent:
    """A candidate policy as an agent of :func:`~langnav.tasks.runner.run_episodes`: recurrent
    state and previous-action input carried over the steps, inputs from ``inputs(obs)``."""

    def __init__(self, model: CandidatePolicy, n: int, inputs: Callable[[dict[str, np.ndarray]], dict[str, torch.Tensor]]) -> None:
        self.model, self.inputs = model, inputs
        self.hidden, self.prev = model.initial_state(n), model.initial_prev(n)
        self.rows = torch.arange(n)

    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> Any:
        """The policy's decision on this observation (every agent's; ``active`` is not used)."""
        return self.model(self.hidden, self.prev, **self.inputs(obs))

    def advance(self, out: Any, actions: np.ndarray) -> None:
        """Keep the new state; the chosen candidate becomes the previous-action input (ended
        agents, whose decisions are ignored, take candidate 0)."""
        self.hidden, self.prev = out.hidden, out.extras["options"][self.rows, torch.from_numpy(np.maximum(actions, 0))]


def evaluate_actions(model: CandidatePolicy, batch: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(log_prob, value, entropy), each (T, n), of the batch's actions: the recurrent policy re-run
    over its sequences (:meth:`~langnav.models.policy.CandidatePolicy.forward_sequence`), its state
    reset at episode starts."""
    hidden, prev = batch.hidden  # the state and previous-action input before step 0
    logits, values = model.forward_sequence(hidden, prev, batch.actions, batch.episode_starts, **batch.obs)
    dist = torch.distributions.Categorical(logits=logits)
    return dist.log_prob(batch.actions), values, dist.entropy()
