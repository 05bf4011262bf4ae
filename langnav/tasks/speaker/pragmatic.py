"""Pragmatic inference (Fried et al. 2018): the follower proposes routes, the speaker re-ranks them.

For each instruction the follower proposes ``K`` routes: its greedy route and ``K - 1`` routes
sampled from its policy. Each route ``r`` is scored ``λ · log P_S(instruction | r) + (1 − λ) ·
log P_F(r | instruction)`` and the best is taken. λ = 0 keeps the follower's own favourite among
the candidates (its greedy route unless a sample is more probable). A follower with a progress
monitor adds ``μ · p̂(r)``, the progress it predicted at the route's last decision (1: at the goal),
so a route the follower itself believes complete is preferred (Ma et al. 2019); μ = 0 by default.

Trajectories are reported honestly: an agent must walk a route to know where it leads, so the
trajectory returned walks every distinct candidate, each time backtracking (along the shortest
path) only to where the next candidate branches off, and ends with the chosen route. Its length is
what TL and SPL measure. :func:`rerank` also returns the chosen routes alone (the "pre-explored"
setting) so both can be reported. The candidates are scored once (:func:`score_candidates`), so
several λ can be compared on the same proposals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from langnav.tasks.kit.episodes import EpisodeSet
from langnav.tasks.kit.route_data import RouteFollower
from langnav.tasks.speaker.routes import panorama_views, route_features
from langnav.text.vocab import pad_batch
from langnav.world import World
from langnav.world.geometry import heading_of


@dataclass
class Candidates:
    """K proposed routes per episode: global viewpoint paths and follower log-probabilities."""

    paths: list[list[np.ndarray]]
    follower_logp: np.ndarray
    progress: np.ndarray | None = None
    """(B, K) the progress monitor's estimate at each route's last decision (None without one)."""


def propose(task: RouteFollower, model: nn.Module, data: EpisodeSet, index: np.ndarray, k: int, *, temperature: float = 1.0, seed: int = 0) -> Candidates:
    """The follower's greedy route plus ``k - 1`` sampled routes for each episode of ``index``."""
    from langnav.tasks import runner

    b = len(index)
    rep = np.repeat(index, k)
    gen = torch.Generator().manual_seed(seed)
    was = model.training
    model.eval()
    logp = torch.zeros(len(rep))
    progress = torch.zeros(len(rep))
    rows = torch.arange(len(rep))

    def score(out, act, obs, env) -> None:
        lp = torch.log_softmax(out.logits, 1)
        active = torch.from_numpy(~env.done)
        logp.add_(torch.where(active, lp[rows, torch.from_numpy(np.maximum(act, 0))], torch.zeros(())))
        if "progress" in out.extras:
            progress.copy_(torch.where(active, out.extras["progress"], progress))

    with torch.no_grad():
        agent = task.agent(model, data.tokens[rep], data.lengths[rep])
        choose = runner.greedy_and_samples(k, temperature=temperature, generator=gen)
        env = runner.run_episodes(task.env, agent, choose, data.starts[rep], data.headings[rep], on_step=score)
        paths = env.trajectory_indices()
    model.train(was)
    has_progress = getattr(model, "progress", None) is not None
    return Candidates([paths[i * k : (i + 1) * k] for i in range(b)], logp.numpy().reshape(b, k), progress.numpy().reshape(b, k) if has_progress else None)


def speaker_scores(speaker: nn.Module, world: World, features: np.ndarray, cands: Candidates, data: EpisodeSet, index: np.ndarray, tokens_of: np.ndarray, lengths_of: np.ndarray) -> np.ndarray:
    """log P_S(instruction | route) of every candidate, shape (B, K).

    ``tokens_of`` / ``lengths_of`` are the speaker-vocabulary token ids of the episodes of ``index``.
    """
    b, k = cands.follower_logp.shape
    flat = [p for per in cands.paths for p in per]
    heads = np.repeat(data.headings[index], k)
    route, route_len, step_vp, step_heading = route_features(world, features, flat, heads)
    views = torch.from_numpy(panorama_views(features, step_vp, step_heading))
    tok = torch.from_numpy(np.repeat(tokens_of, k, axis=0))
    lens = torch.from_numpy(np.repeat(lengths_of, k))
    was = speaker.training
    speaker.eval()
    with torch.no_grad():
        out = speaker.sequence_log_prob(torch.from_numpy(route), torch.from_numpy(route_len), tok[:, : int(lens.max())], lens, views)
    speaker.train(was)
    return out.numpy().reshape(b, k)


def choose(follower_logp: np.ndarray, speaker_logp: np.ndarray, lam: float, *, progress: np.ndarray | None = None, mu: float = 0.0) -> np.ndarray:
    """Index of the best candidate per episode under λ·log P_S + (1 − λ)·log P_F (+ μ·progress)."""
    score = lam * speaker_logp + (1.0 - lam) * follower_logp
    if mu:
        if progress is None:
            raise ValueError("progress re-ranking (mu != 0) needs a follower with a progress monitor")
        score = score + mu * progress
    return np.argmax(score, axis=1)


def exploration_path(world: World, candidates: list[np.ndarray], chosen: int) -> np.ndarray:
    """One walk that tries every distinct candidate and ends on the chosen one (see module docstring)."""
    order: list[np.ndarray] = []
    seen: set[tuple[int, ...]] = set()
    for i, p in enumerate(candidates):
        key = tuple(int(v) for v in p)
        if i != chosen and key not in seen and key != tuple(int(v) for v in candidates[chosen]):
            order.append(p)
            seen.add(key)
    order.append(candidates[chosen])
    walk = list(order[0])
    for prev, nxt in zip(order[:-1], order[1:]):
        common = 0
        while common < min(len(prev), len(nxt)) and prev[common] == nxt[common]:
            common += 1
        branch = int(nxt[max(common - 1, 0)])
        cur = int(walk[-1])
        while cur != branch:  # back to where the next candidate branches off
            cur = int(world.next_hop(np.array([cur]), np.array([branch]))[0])
            walk.append(cur)
        walk.extend(int(v) for v in nxt[max(common, 1) :])
    return np.array(walk, dtype=np.int64)


def as_results(world: World, path: np.ndarray, start_heading: float) -> list[list]:
    """A viewpoint path in the R2R results format, each heading facing the move that reached it."""
    ids = world.viewpoint_ids(path)
    pos = world.positions[path]
    heads = [start_heading] + [float(h) for h in heading_of(pos[1:] - pos[:-1])]
    return [[v, h, 0.0] for v, h in zip(ids, heads)]


@dataclass
class ScoredCandidates:
    """Every episode's K candidate routes with both models' log-probabilities (N, K)."""

    paths: list[list[np.ndarray]]
    follower_logp: np.ndarray
    speaker_logp: np.ndarray
    progress: np.ndarray | None = None
    """(N, K) progress estimates at each route's last decision (a follower with a progress monitor)."""


def score_candidates(
    task: RouteFollower,
    follower: nn.Module,
    speaker: nn.Module,
    speaker_tokenizer,
    data: EpisodeSet,
    *,
    k: int,
    temperature: float = 1.0,
    batch: int = 64,
    seed: int = 0,
) -> ScoredCandidates:
    """Propose K routes for every episode of ``data`` and score them with both models."""
    padded, lens = pad_batch([speaker_tokenizer.encode(e.instruction, speaker.max_words) for e in data.episodes])
    tokens, lengths = np.array(padded, dtype=np.int64), np.array(lens, dtype=np.int64)
    paths: list[list[np.ndarray]] = []
    f_logp, s_logp, prog = [], [], []
    for lo in range(0, len(data), batch):
        index = np.arange(lo, min(lo + batch, len(data)))
        cands = propose(task, follower, data, index, k, temperature=temperature, seed=seed + lo)
        paths += cands.paths
        f_logp.append(cands.follower_logp)
        prog.append(cands.progress)
        s_logp.append(speaker_scores(speaker, task.world, task.features, cands, data, index, tokens[index], lengths[index]))
    progress = np.concatenate(prog) if prog and prog[0] is not None else None
    return ScoredCandidates(paths, np.concatenate(f_logp), np.concatenate(s_logp), progress)


def rerank(world: World, data: EpisodeSet, scored: ScoredCandidates, lam: float, *, mu: float = 0.0) -> tuple[dict[str, list], dict[str, list]]:
    """Trajectories per instr_id for one λ (and progress weight μ): (honest walks that include the
    exploration, chosen routes alone)."""
    best = choose(scored.follower_logp, scored.speaker_logp, lam, progress=scored.progress, mu=mu)
    honest: dict[str, list] = {}
    chosen_only: dict[str, list] = {}
    for i, ep in enumerate(data.episodes):
        heading = float(data.headings[i])
        chosen_only[ep.instr_id] = as_results(world, scored.paths[i][best[i]], heading)
        honest[ep.instr_id] = as_results(world, exploration_path(world, scored.paths[i], int(best[i])), heading)
    return honest, chosen_only


def pragmatic_predict(
    task: RouteFollower,
    follower: nn.Module,
    speaker: nn.Module,
    speaker_tokenizer,
    data: EpisodeSet,
    *,
    k: int,
    lam: float = 0.95,
    mu: float = 0.0,
    **options,
) -> tuple[dict[str, list], dict[str, list]]:
    """Re-ranked trajectories per instr_id: (honest walks that include the exploration, chosen
    routes alone); ``mu`` weighs the progress monitor's estimate; ``options`` (temperature, batch,
    seed) go to :func:`score_candidates`."""
    scored = score_candidates(task, follower, speaker, speaker_tokenizer, data, k=k, **options)
    return rerank(task.world, data, scored, lam, mu=mu)
