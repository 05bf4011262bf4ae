"""``langnav/FindObject-v0``: one agent told in words to find one object instance of an unseen
procedural house, Gymnasium API.

The env builds the find episodes of a split (:func:`~langnav.tasks.find.data.build_find_episodes`:
"find my red mug" with the annotator's requests, same-category distractors in the house) and runs
one agent on them with the panoramic actions of :class:`~langnav.env.BatchNavEnv` (0 STOP, k the
k-th neighbour). Observations (every bound finite):

* ``request`` (L,) the request's token ids over :attr:`FindObjectEnv.words` (0 padding, 1 a word
  outside them; at most ``max_words`` words, the rest cut);
* ``cand`` (K, 6) the env's geometry of each neighbour (heading and elevation cos / sin relative
  to the agent, distance, degree / 10), ``cand_mask`` (K,), ``action_mask`` (K + 1,);
* ``objects`` (M, C + 5) what the agent sees from its viewpoint, nearest first: each visible
  instance's category one-hot over the house set's categories, its colour as RGB in [0, 1], the
  log of its size (m) and its distance / 10 m; ``objects_mask`` (M,).

Reward: ``slack`` (−0.01 a step), ``progress`` (metres of geodesic distance to the nearest viewpoint
that sees the target gained), ``success`` (10 on STOP there). STOP terminates; the registered step
limit (60) truncates. ``info`` holds ``success``, ``distance_to_success``, ``episode_id``,
``request``, ``scan``, ``viewpoint`` and, at the end, ``metrics`` (SR, SPL). A masked action is a
no-op costing ``invalid_penalty`` (``invalid_action="raise"`` raises); a step before reset or after
STOP, or a value that is no action, is an :class:`~langnav.errors.InvalidActionError`.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from langnav.env import BatchNavEnv, EnvConfig
from langnav.env.batch import action_index
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.tasks.find.agent import HouseView
from langnav.tasks.find.data import SPLITS, FindDataConfig, FindEpisode, build_find_episodes
from langnav.tasks.find.parse import Vocabulary
from langnav.text.tokenizer import tokenize
from langnav.world.houses.house import priors_of
from langnav.world.houses.synth import SynthConfig, build_houses

WEIGHTS = {"slack": -0.01, "progress": 1.0, "success": 10.0}
"""The reward terms' weights."""
MAX_STEPS = 60
"""Registered step limit."""


class FindObjectEnv(gym.Env):
    """Find one described instance (see the module docstring).

    Args:
        split: the split whose episodes ``reset`` draws.
        world: the houses (default ``SynthConfig(houses=12, priors="homes")``: anchored objects, so that
            "the mug beside the coffee maker" means something).
        data: the episodes' settings (default ``FindDataConfig(val_episodes=100, train_episodes=500)``).
        max_words: the request's length in tokens.
        max_objects: rows of ``objects``.
        invalid_action: ``"noop"`` or ``"raise"``.
        invalid_penalty: reward of an invalid no-op.
    """

    metadata = {"render_modes": []}

    def __init__(self, split: str = "train", world: SynthConfig | None = None, data: FindDataConfig | None = None, *, max_words: int = 24,
                 max_objects: int = 16, invalid_action: str = "noop", invalid_penalty: float = -0.1) -> None:  # fmt: skip
        if split not in SPLITS:
            raise InvalidArgumentError(f"FindObjectEnv: unknown split {split!r}; splits: {', '.join(SPLITS)}")
        if invalid_action not in ("noop", "raise"):
            raise InvalidArgumentError(f"FindObjectEnv: invalid_action must be 'noop' or 'raise', not {invalid_action!r}")
        for name, value in (("max_words", max_words), ("max_objects", max_objects)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidArgumentError(f"FindObjectEnv: {name} must be a whole number >= 1, not {value!r}")
        if isinstance(invalid_penalty, bool) or not (isinstance(invalid_penalty, (int, float)) and math.isfinite(invalid_penalty)):
            raise InvalidArgumentError(f"FindObjectEnv: invalid_penalty must be a finite number, not {invalid_penalty!r}")
        self.synth = build_houses(world or SynthConfig(houses=12, priors="homes"))
        self.data = data or FindDataConfig(val_episodes=100, train_episodes=500)
        self.episodes: list[FindEpisode] = build_find_episodes(self.synth, self.data)[split]
        if not self.episodes:
            raise InvalidArgumentError(f"FindObjectEnv: split {split!r} has no episode in these houses (give more houses)")
        self.split, self.invalid_action, self.invalid_penalty = split, invalid_action, float(invalid_penalty)
        self.max_words, self.max_objects = max_words, max_objects
        self.world = self.synth.world
        self.houses = {h.name: h for h in self.synth.houses}
        priors = priors_of(self.synth.houses[0])
        self.categories = list(priors.categories)
        self.colours = {c: np.asarray(rgb, np.float64) / 255.0 for c, rgb in priors.colours.items()}
        vocab = Vocabulary.of(priors)
        names = {w for phrase in (*vocab.categories, *vocab.colours, *vocab.rooms, *vocab.sizes, *vocab.relations) for w in tokenize(phrase)}
        self.words = ["<pad>", "<unk>", *sorted(names | set(vocab.frame))]
        """Token ids of ``request``: index in this list."""
        self._word_id = {w: i for i, w in enumerate(self.words)}
        self._views: dict[str, HouseView] = {}
        self._env = BatchNavEnv(self.world, None, EnvConfig(action_space="panoramic", panorama=False))
        k = self.world.max_degree
        self.action_space = spaces.Discrete(self._env.num_actions)
        extent = max(math.log(max(float(o.extent), 1e-3)) for h in self.synth.houses for o in h.objects)
        lo_obj = np.concatenate([np.zeros(len(self.categories) + 3), [math.log(1e-3), 0.0]]).astype(np.float32)
        hi_obj = np.concatenate([np.ones(len(self.categories) + 3), [max(extent, 0.0) + 1e-3, 10.0]]).astype(np.float32)
        cand_hi = np.array([1, 1, 1, 1, float(self.world.nbr_distance.max()) * 1.001 + 1e-3, float(self.world.degree.max()) / 10.0 + 1e-3], np.float32)
        self.observation_space = spaces.Dict({
            "request": spaces.Box(0, len(self.words) - 1, (max_words,), np.int64),
            "cand": spaces.Box(np.tile(np.array([-1, -1, -1, -1, 0, 0], np.float32) - 1e-3, (k, 1)), np.tile(cand_hi + 1e-3, (k, 1)), dtype=np.float32),
            "cand_mask": spaces.MultiBinary(k),
            "action_mask": spaces.MultiBinary(self._env.num_actions),
            "objects": spaces.Box(np.tile(lo_obj, (max_objects, 1)), np.tile(hi_obj, (max_objects, 1)), dtype=np.float32),
            "objects_mask": spaces.MultiBinary(max_objects),
        })  # fmt: skip
        self._episode: FindEpisode | None = None
        self._last: dict[str, np.ndarray] | None = None
        self._stopped = False
        self._walked = 0.0

    # ----- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Start an episode of the split: a random one, or ``options["episode"]`` (its index)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"episode"})
        if unknown:
            raise InvalidArgumentError(f"reset: unknown option {unknown[0]!r}; options: episode")
        if "episode" in options:
            i = options["episode"]
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= int(i) < len(self.episodes):
                raise InvalidArgumentError(f"reset: option 'episode' must be an index in 0..{len(self.episodes) - 1}, not {i!r:.60}")
            episode = self.episodes[int(i)]
        else:
            episode = self.episodes[int(self.np_random.integers(len(self.episodes)))]
        self._episode, self._stopped, self._walked = episode, False, 0.0
        self._offset = int(self.world.offsets[self.world.scan_index(episode.scan)])
        self._tokens = self._encode(episode.text)
        obs = self._env.reset(np.array([self._offset + episode.start]), np.array([episode.heading]))
        return self._pack(obs), self._info(False, False)

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        """Take one action; (observation, reward, terminated, truncated, info)."""
        if self._last is None or self._episode is None:
            raise InvalidActionError("step before reset: call reset() first")
        if self._stopped:
            raise InvalidActionError("step after the episode ended with STOP: call reset() first")
        a = action_index(action, int(self.action_space.n))
        if not self._last["action_mask"][a]:
            if self.invalid_action == "raise":
                raise InvalidActionError(f"action {a} is not valid here (valid: {np.flatnonzero(self._last['action_mask']).tolist()})")
            return {k: v.copy() for k, v in self._last.items()}, self.invalid_penalty, False, False, self._info(True, False)
        before = self._distance()
        here = int(self._env.viewpoint[0])
        obs, stopped, _ = self._env.step(np.array([a], dtype=np.int64))
        there = int(self._env.viewpoint[0])
        self._walked += float(self.world.distance(np.array([here]), np.array([there]))[0]) if here != there else 0.0
        self._stopped = bool(stopped[0])
        success = self._stopped and (here - self._offset) in set(self._episode.success)
        terms = {"slack": 1.0, "progress": before - self._distance(), "success": float(success)}
        reward = sum(WEIGHTS[k] * v for k, v in terms.items())
        return self._pack(obs), float(reward), self._stopped, False, self._info(False, success, terms)

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the valid actions now."""
        if self._last is None:
            raise InvalidActionError("action_masks before reset: call reset() first")
        return self._last["action_mask"].astype(bool)

    def oracle_action(self) -> int:
        """The shortest-path action to the nearest viewpoint that sees the target (STOP there)."""
        if self._last is None or self._stopped:
            raise InvalidActionError("oracle_action needs an episode in progress: call reset() first")
        goals = np.array(self._episode.success) + self._offset
        here = int(self._env.viewpoint[0])
        target = int(goals[np.argmin(self.world.distance(np.full(len(goals), here), goals))])
        return int(self._env.shortest_path_actions(np.array([target]))[0])

    @property
    def episode(self) -> FindEpisode | None:
        """The episode in progress."""
        return self._episode

    # ----- internals --------------------------------------------------------------------------
    def _encode(self, text: str) -> np.ndarray:
        ids = [self._word_id.get(w, 1) for w in tokenize(text)][: self.max_words]
        out = np.zeros(self.max_words, np.int64)
        out[: len(ids)] = ids
        return out

    def _distance(self) -> float:
        """Geodesic distance (m) from the agent to the nearest viewpoint that sees the target."""
        h = self.houses[self._episode.scan]
        here = int(self._env.viewpoint[0]) - self._offset
        return float(h.scan.distances[here, list(self._episode.success)].min())

    def _objects(self) -> tuple[np.ndarray, np.ndarray]:
        h = self.houses[self._episode.scan]
        view = self._views.get(h.name) or self._views.setdefault(h.name, HouseView.of(h, self.data.success_distance_m))
        here = int(self._env.viewpoint[0]) - self._offset
        seen = sorted(view.seen[here].items(), key=lambda kv: (kv[1], kv[0]))[: self.max_objects]
        c = len(self.categories)
        rows = np.zeros((self.max_objects, c + 5), np.float32)
        for r, (obj, dist) in enumerate(seen):
            o = h.objects[obj]
            rows[r, self.categories.index(o.category)] = 1.0
            rows[r, c : c + 3] = self.colours[o.colour]
            rows[r, c + 3] = math.log(max(float(o.extent), 1e-3))
            rows[r, c + 4] = min(float(dist) / 10.0, 10.0)
        mask = np.zeros(self.max_objects, np.int8)
        mask[: len(seen)] = 1
        return rows, mask

    def _pack(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        objects, objects_mask = self._objects()
        self._last = {
            "request": self._tokens.copy(),
            "cand": obs["cand_features"][0].astype(np.float32),
            "cand_mask": obs["cand_mask"][0].astype(np.int8),
            "action_mask": obs["action_mask"][0].astype(np.int8),
            "objects": objects,
            "objects_mask": objects_mask,
        }
        return {k: v.copy() for k, v in self._last.items()}

    def _info(self, invalid: bool, success: bool, terms: dict[str, float] | None = None) -> dict[str, Any]:
        e = self._episode
        info = {"success": bool(success), "distance_to_success": self._distance(), "episode_id": e.episode_id, "request": e.text, "scan": e.scan,
                "viewpoint": int(self._env.viewpoint[0]), "invalid_action": invalid, "reward_terms": dict(terms or {})}  # fmt: skip
        if self._stopped:
            best = e.start_dts_m
            spl = float(success) * (1.0 if max(best, self._walked) == 0 else best / max(best, self._walked))
            info["metrics"] = {"SR": float(success), "SPL": spl}
        return info
