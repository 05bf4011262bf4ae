"""Self-supervised imitation (SIL): a trained navigator teaches itself in an unseen house, without labels.

For one house and a batch of its episodes (:func:`adapt`):

1. **explore** — from each episode's start, with its instruction, the trained model walks
   :meth:`SILConfig.explore_steps` actions — a share of the episode's step budget (``share``), or
   ``steps`` — sampling its policy with STOP ruled out (no gradient). The room recognizer
   (RE) labels every viewpoint it observes, from a panorama with Gaussian perception noise of
   standard deviation ``re_noise``: its most likely current room, where at least
   ``min_confidence`` probable, is the **pseudo-label** of current-room detection (SG_CRD), and the set of rooms it named along the walk answers the
   passed-room question (SG_PN, one question per episode, yes / no drawn with probability 1/2: a
   room it named, or one it did not — any room type, since the house's own rooms are a label the
   agent does not have);
2. **update** — a copy of the model replays the same walks (the env is deterministic) and takes
   ``updates`` Adam steps on SG_CRD + SG_PN against the pseudo-labels, updating only
   :meth:`~langnav.models.roomnav.RoomNavigator.navigator_parameters` (words, instruction encoder,
   visual layer, navigator LSTM, SG heads): never RE, whose noisy beliefs are the labels, nor the
   action scoring;
3. the adapted copy then navigates the episodes from their starts (the caller's evaluation).

So the pseudo-labels carry RE's real errors in a house it has never seen plus the perception
noise, and longer exploration fits the navigator to more of them: the reference study sees SIL
help at 20 steps and fade at 40 and 60, of episodes of at most 200 steps (shares 0.1, 0.2 and
0.3; here the budget is ``task.max_steps``). ``share = 0`` and ``steps = 0`` is no SIL. Every draw comes from generators
seeded by ``seed`` and the house, so a SIL evaluation is repeatable.
"""

from __future__ import annotations

import copy
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from langnav.config import NonNegFloat, PosFloat, Probability, Range, Seed
from langnav.env import STOP, BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.tasks.kit.episodes import EpisodeSet
from langnav.tasks.roomnav.labels import passed_questions

if TYPE_CHECKING:
    from langnav.models.roomnav import RoomNavigator
    from langnav.tasks.roomnav.rooms import RoomMap


class NavigationTask(Protocol):
    """What self-supervised imitation reads of the RoomNav task (:class:`~langnav.tasks.roomnav.task.RoomNavTask`)."""

    rooms: RoomMap
    features: np.ndarray
    config: Any


@dataclass
class SILConfig:
    """Self-supervised imitation at evaluation (``langnav eval roomnav --sil-share S`` or ``--sil-steps T``)."""

    share: Probability = 0.0
    """Exploration before navigating, as a share of the episode's step budget ``task.max_steps``
    (rounded, at least one step; 0: no SIL unless ``steps``). The reference explores 20 of its
    200 steps (0.1), also 40 and 60 (0.2, 0.3)."""
    steps: Annotated[int, Range(ge=0, le=500)] = 0
    """Exploration steps per episode, instead of ``share`` (0: use ``share``)."""
    updates: Annotated[int, Range(ge=1, le=1000)] = 5
    """Adam steps on the pseudo-labels per house."""
    lr: PosFloat = 1e-3
    """Learning rate of those steps."""
    re_noise: NonNegFloat = 0.1
    """Standard deviation of the Gaussian noise on the room recognizer's input (feature units)."""
    min_confidence: Probability = 0.0
    """Only RE predictions at least this probable become pseudo-labels (0: every one); the
    self-training answer to a recognizer that is wrong a third of the time in unseen houses."""
    seed: Seed = 0
    """Seed of the exploration, the noise and the questions."""

    def invalid_fields(self):
        """``share`` and ``steps`` are two ways to say one thing."""
        if self.share and self.steps:
            yield "steps", f"and 'sil.share' ({self.share:g}) both set the exploration: give one of them"

    def explore_steps(self, max_steps: int) -> int:
        """Exploration steps per episode with an episode budget of ``max_steps`` (0: no SIL)."""
        if self.steps:
            return self.steps
        return max(1, round(self.share * max_steps)) if self.share else 0


def check_model(model: RoomNavigator, file: str = "the model") -> None:
    """SIL needs RE (its pseudo-labels) and a grounding head to train (SG_CRD or SG_PN)."""
    cfg = model.config
    if not cfg.re:
        raise LangnavError(f"{file}: self-supervised imitation needs the room recognizer (model.re), which this checkpoint was trained without")
    if not (cfg.sg_crd or cfg.sg_pn):
        raise LangnavError(f"{file}: self-supervised imitation trains current-room detection or the passed-room question (model.sg_crd / model.sg_pn); this checkpoint has neither")


def house_seed(seed: int, scan: str) -> int:
    """A stable seed for one house (the same across runs and processes)."""
    return (int(seed) * 1_000_003 + zlib.crc32(scan.encode())) % (2**31)


def explore_chooser(generator: torch.Generator):
    """Sample the policy with STOP ruled out (a STOP-only step would end the walk early)."""

    def choose(out, env: BatchNavEnv) -> np.ndarray:
        logits = out.logits.detach().clone()
        others = torch.isfinite(logits[:, 1:]).any(1)
        logits[others, STOP] = float("-inf")
        return torch.multinomial(logits.softmax(-1), 1, generator=generator).squeeze(1).numpy()

    return choose


def adapt(task: NavigationTask, model: RoomNavigator, data: EpisodeSet, index: np.ndarray, config: SILConfig, scan: str, *, file: str = "the model") -> RoomNavigator:
    """A copy of ``model`` adapted by SIL on the episodes ``index`` of one house (module docstring)."""
    from langnav.tasks import runner
    from langnav.tasks.roomnav.agent import NavigatorAgent

    check_model(model, file)
    cfg = model.config
    seed = house_seed(config.seed, scan)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = BatchNavEnv(task.rooms.world, task.features, EnvConfig(action_space=task.config.task.action_space, max_steps=config.explore_steps(task.config.task.max_steps)))
    n, T = len(index), len(task.rooms.types)
    tokens, lengths = data.tokens[index], data.lengths[index]
    starts, headings = data.starts[index], data.headings[index]

    # 1. explore, labelling with the noisy recognizer
    actions: list[np.ndarray] = []
    pseudo: list[np.ndarray] = []
    passed = np.zeros((n, T), dtype=bool)

    def record(out, act, obs, env_: BatchNavEnv) -> None:
        active = ~env_.done
        prob, room = out.extras["re_logits"][:, 0].softmax(-1).max(-1)
        room, sure = room.numpy(), prob.numpy() >= config.min_confidence
        actions.append(act.copy())
        pseudo.append(np.where(active & sure, room, -1))
        passed[np.flatnonzero(active & sure), room[active & sure]] = True

    was = model.training
    model.eval()
    with torch.no_grad():
        agent = NavigatorAgent(model, tokens, lengths, visited=cfg.visited_flag, re_noise=config.re_noise, generator=gen)
        runner.run_episodes(env, agent, explore_chooser(gen), starts, headings, on_step=record)
    model.train(was)
    rooms, answers = passed_questions(passed, np.ones_like(passed), rng)  # "no": any type it did not name
    rooms_t, answers_t = torch.from_numpy(rooms), torch.from_numpy(answers)

    # evaluation may run under no_grad; the replay's dropout draws from a generator seeded here,
    # not from (and without disturbing) the global one
    with torch.enable_grad(), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        adapted = _fit(model, actions, pseudo, rooms_t, answers_t, tokens, lengths, starts, headings, env, config)
    adapted.eval()
    return adapted


def _fit(model, actions, pseudo, rooms_t, answers_t, tokens, lengths, starts, headings, env, config):
    """Step 2 of :func:`adapt`: replay the walks on a copy and fit the pseudo-labels."""
    from langnav.tasks import runner
    from langnav.tasks.roomnav.agent import NavigatorAgent

    cfg = model.config
    adapted = copy.deepcopy(model)
    adapted.train()
    optimiser = torch.optim.Adam(adapted.navigator_parameters(), lr=config.lr)
    for _ in range(config.updates):
        walk = _Replay(actions, pseudo, model.num_types, cfg.sg_crd, cfg.sg_pn)
        agent = NavigatorAgent(adapted, tokens, lengths, visited=cfg.visited_flag)
        runner.run_episodes(env, agent, walk.choose, starts, headings, on_step=walk.on_step)
        loss = walk.crd_sum / max(1, walk.crd_count)
        if walk.last is not None:
            loss = loss + F.binary_cross_entropy_with_logits(adapted.passed_logits(walk.last, rooms_t), answers_t)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return adapted


class _Replay:
    """One replay of the recorded walks: chooses the recorded actions and sums SG_CRD's loss on
    the pseudo-labels; keeps each agent's last stage-1 state for SG_PN."""

    def __init__(self, actions: list[np.ndarray], pseudo: list[np.ndarray], num_types: int, crd: bool, pn: bool) -> None:
        self.actions, self.pseudo, self.num_types, self.crd, self.pn = actions, pseudo, num_types, crd, pn
        self.k = 0
        self.crd_sum, self.crd_count = torch.zeros(()), 0
        self.last: torch.Tensor | None = None

    def choose(self, out, env: BatchNavEnv) -> np.ndarray:
        return self.actions[self.k]

    def on_step(self, out, act, obs, env: BatchNavEnv) -> None:
        if self.crd:
            labels = torch.from_numpy(self.pseudo[self.k])
            rows = torch.nonzero(labels >= 0).squeeze(1)
            target = F.one_hot(labels[rows], self.num_types).float()
            self.crd_sum = self.crd_sum + F.binary_cross_entropy_with_logits(out.extras["crd_logits"][rows], target, reduction="sum")
            self.crd_count += len(rows)
        if self.pn:
            active = torch.from_numpy(~env.done)[:, None]
            stage1 = out.extras["stage1"]
            self.last = stage1 if self.last is None else torch.where(active, stage1, self.last)
        self.k += 1
