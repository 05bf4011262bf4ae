"""A four-armed bandit registered from outside the package: the on-policy and mixed loops' example."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

from langnav.tasks.base import Rollout, Task, register_task
from langnav.tasks.stages import OptimConfig, PPOConfig, StageConfig, TrainConfig

ARMS = 4
BEST = 2


@dataclass
class BanditConfig:
    """Everything ``langnav train bandit`` reads."""

    train: TrainConfig = field(default_factory=lambda: TrainConfig(
        stages=[StageConfig(name="ppo", loop="on_policy", iterations=40, ppo=PPOConfig(num_envs=16, rollout_steps=8, minibatches=4))],
        eval_every=20, checkpoint_every=20, select_metric="val/best_arm", optim=OptimConfig(lr=0.05)))


class Logits(nn.Module):
    """A state-free policy: one logit per arm and a value."""

    def __init__(self) -> None:
        super().__init__()
        self.logits = nn.Parameter(torch.zeros(ARMS))
        self.value = nn.Parameter(torch.zeros(()))


@register_task
class BanditTask(Task):
    """Reward 1 for arm 2, else 0; episodes of one step."""

    name = "bandit"
    description = "toy four-armed bandit registered from tests/plugins (on-policy loop)"
    config_class = BanditConfig

    def setup(self, run_dir: Path | None) -> None:
        pass

    def build_model(self) -> nn.Module:
        return Logits()

    def loss_names(self, stage: StageConfig) -> list[str]:
        return ["imitation"]

    def losses(self, model, stage, rng):
        return {"imitation": nn.functional.cross_entropy(model.logits[None], torch.tensor([BEST]))}, {}

    def collect(self, model, steps, rng, *, envs=32, should_stop=None, data="train") -> Rollout:
        dist = torch.distributions.Categorical(logits=model.logits.expand(steps, envs, ARMS))
        a = dist.sample()
        ones = torch.ones(steps, envs, dtype=torch.bool)
        return Rollout(
            obs={"x": torch.zeros(steps, envs, 1)}, actions=a, log_probs=dist.log_prob(a), values=model.value.expand(steps, envs).clone(),
            rewards=(a == BEST).float(), dones=ones, episode_starts=ones, last_values=torch.zeros(envs), env_steps=steps * envs,
            logs={"train/reward": float((a == BEST).float().mean())},
        )

    def evaluate_actions(self, model, batch):
        dist = torch.distributions.Categorical(logits=model.logits.expand(*batch.shape, ARMS))
        return dist.log_prob(batch.actions), model.value.expand(*batch.shape), dist.entropy()

    def eval_splits(self) -> list[str]:
        return ["val"]

    def evaluate(self, model, split, results_path=None):
        return {"best_arm": float(torch.softmax(model.logits, 0)[BEST])}
