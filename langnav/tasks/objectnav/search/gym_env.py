"""``langnav/ObjectNav-v0``: one agent searching a procedural house for an object category, Gymnasium API.

The env builds an :class:`~langnav.tasks.objectnav.search.task.ObjectNavTask` once (houses, episodes,
detections, success viewpoints; a few seconds for the default 60 houses — pass ``task=`` to share
one set-up task between envs) and runs one agent on the episodes of one split (``train``,
``val_seen``, ``val_unseen`` or ``test``). Inputs, rewards and success are the task's, so an agent
trained here and one trained by ``langnav train objectnav`` see and are scored the same:

* ``observation["cand"]`` (K, D), ``cand_mask`` (K,), ``goal`` and ``action_mask`` are exactly
  ``task.inputs`` (K = the world's largest degree, empty slots zero and masked), so a
  :class:`~langnav.models.policy.CandidatePolicy` takes them as they are; ``panorama`` (36, D')
  holds the same per-view features (geometry, the goal's proximity, then its share — or every
  category's with ``task.inputs`` ``full``) for all 36 views, and
  ``pose`` the heading (wrapped to [-pi, pi)) and elevation. Every bound is finite, taken from the
  task's tables.
* The reward is ``task.step_rewards``' weighted total (``task.reward`` / ``task.rewards`` of the
  config; ExploreTillSeen by default); ``info["reward_terms"]`` holds the value of each term in
  force, so ``reward == sum(task.config.task.weights[k] * value)`` (empty on an invalid no-op,
  whose reward is ``invalid_penalty``).
* Success is STOP at a success viewpoint of the goal (``info["success"]``). STOP terminates; the
  registered step limit (the task's default ``max_steps``, 40) truncates — give ``gym.make``
  ``max_episode_steps`` when a config changes ``task.max_steps``.
* ``info["metrics"]`` holds SR, SPL, SoftSPL and DTS (:mod:`~langnav.tasks.objectnav.search.metrics`) of
  the episode as if it ended at this step: on its last step (STOP, or the one the time limit
  truncates) they are the episode's metrics. ``info["distance_to_success"]`` is the geodesic
  distance (m) to the nearest success viewpoint; ``viewpoint``, ``scan``, ``episode_id``,
  ``category`` and ``invalid_action`` say where the agent is and what it searches for.

``reset`` draws an episode of the split with the env's ``np_random``; ``options`` may pick one
(``episode``: its index in the split) or make one (``start``: a global viewpoint index in a house
of the split; ``category``: a goal category; ``heading``: radians) — see :meth:`ObjectNavEnv.reset`.

Actions are those of :class:`~langnav.env.BatchNavEnv` (panoramic: 0 STOP, k a neighbour slot;
low-level: :class:`~langnav.env.LowLevelAction`). As in ``langnav/GraphNav-v0``, an action the
mask forbids is by default a no-op costing ``invalid_penalty`` (``info["invalid_action"]``) and
``invalid_action="raise"`` raises; what is not an action of the space at all (0.7, NaN, an array,
an index outside ``0..n-1``), a step before ``reset`` or after STOP is an
:class:`~langnav.errors.InvalidActionError`; reset options and constructor arguments that cannot
be honoured are :class:`~langnav.errors.InvalidArgumentError`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from langnav.env import CANDIDATE_DIM, BatchNavEnv, EnvConfig
from langnav.env.batch import action_index, integer_array
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.tasks.objectnav.search.data import SPLITS, ObjectNavEpisode
from langnav.tasks.objectnav.search.metrics import episode_metrics
from langnav.tasks.objectnav.search.config import ObjectNavConfig
from langnav.tasks.objectnav.search.task import ObjectNavTask
from langnav.world.geometry import NUM_VIEWS, wrap_angle

RESET_OPTIONS = frozenset({"episode", "start", "category", "heading"})
"""Keys ``ObjectNavEnv.reset`` understands in ``options``."""
CUSTOM_EPISODE_ID = "custom"
"""``info["episode_id"]`` of an episode made from ``start`` / ``category`` options."""


class ObjectNavEnv(gym.Env):
    """Object search for one agent (see the module docstring).

    Args:
        split: the split whose episodes ``reset`` draws (``train``, ``val_seen``, ``val_unseen``, ``test``).
        config: the task's config (default ``ObjectNavConfig()``: 60 houses, ExploreTillSeen).
        action_space: ``"panoramic"`` or ``"low_level"`` (default: the config's ``task.action_space``).
        invalid_action: ``"noop"`` (penalised no-op) or ``"raise"``.
        invalid_penalty: reward of an invalid no-op action.
        task: an already set-up task to share between envs instead of building one (then no ``config``).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        split: str = "train",
        config: ObjectNavConfig | None = None,
        action_space: str | None = None,
        invalid_action: str = "noop",
        invalid_penalty: float = -0.1,
        task: ObjectNavTask | None = None,
    ) -> None:
        if invalid_action not in ("noop", "raise"):
            raise InvalidArgumentError(f"ObjectNavEnv: invalid_action must be 'noop' or 'raise', not {invalid_action!r}")
        if isinstance(invalid_penalty, bool) or not (isinstance(invalid_penalty, (int, float)) and math.isfinite(invalid_penalty)):
            raise InvalidArgumentError(f"ObjectNavEnv: invalid_penalty must be a finite number, not {invalid_penalty!r}")
        if action_space not in (None, "panoramic", "low_level"):
            raise InvalidArgumentError(f"ObjectNavEnv: action_space must be 'panoramic' or 'low_level', not {action_space!r}")
        if split not in SPLITS:
            raise InvalidArgumentError(f"ObjectNavEnv: unknown split {split!r}; splits: {', '.join(SPLITS)}")
        if task is not None:
            if config is not None:
                raise InvalidArgumentError("ObjectNavEnv: give a config or a set-up task, not both")
            if not isinstance(task, ObjectNavTask) or task.data is None:
                raise InvalidArgumentError(f"ObjectNavEnv: task must be an ObjectNavTask after task.setup(None), not {task!r:.60}")
        self.task = task if task is not None else _build_task(config, action_space)
        self.world = self.task.world
        self.split = split
        self.episodes: list[ObjectNavEpisode] = list(self.task.splits[split])
        self.invalid_action = invalid_action
        self.invalid_penalty = float(invalid_penalty)
        space = action_space or self.task.config.task.action_space
        self._env = BatchNavEnv(self.world, None, EnvConfig(action_space=space, panorama=False))
        self._live: dict[str, Any] = self.task.episode_state(1)
        self.action_space = spaces.Discrete(self._env.num_actions)
        self.observation_space = _observation_space(self.task, self._env.num_actions)
        self._episode: ObjectNavEpisode | None = None
        self._stopped = False
        self._last_obs: dict[str, np.ndarray] | None = None

    # ----- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Start an episode: a random one of the split, or as ``options`` say.

        Args:
            seed: reseeds ``np_random``, which draws the episodes.
            options: ``episode`` (an index into the split's episodes) takes that episode and no
                other option; ``start`` (a global viewpoint index in a house of the split) with
                ``category`` makes that episode, ``start`` alone draws its goal among the
                categories found from it, ``category`` alone draws an episode of the split with
                that goal; ``heading`` (radians) replaces the heading (else the episode's;
                uniform for a given ``start``).

        Returns:
            The first observation and the info (see the module docstring).

        Raises:
            InvalidArgumentError: an option that cannot be honoured (named with its value).
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - RESET_OPTIONS, key=str)
        if unknown:
            raise InvalidArgumentError(f"reset: unknown option {unknown[0]!r}; options: {', '.join(sorted(RESET_OPTIONS))}")
        if "episode" in options:
            others = sorted(set(options) - {"episode"})
            if others:
                raise InvalidArgumentError(f"reset: option 'episode' sets the whole episode: it cannot be combined with {others[0]!r}")
            episode = self.episodes[_index(options["episode"], "episode", len(self.episodes), f"{self.split} episodes")]
        elif "start" in options:
            episode = self._made_episode(options)
        elif "category" in options:
            category = self._category(options["category"])
            candidates = [e for e in self.episodes if e.category == category]
            if not candidates:
                raise InvalidArgumentError(
                    f"reset: option 'category': no {self.split} episode searches for {category!r}; give a 'start' too "
                    f"(goals of the {self.split} episodes: {', '.join(sorted({e.category for e in self.episodes}))})"
                )
            episode = candidates[int(self.np_random.integers(len(candidates)))]
        else:
            episode = self.episodes[int(self.np_random.integers(len(self.episodes)))]
        if "heading" in options:
            episode = dataclasses.replace(episode, heading=_heading(options["heading"]))
        self._episode = episode
        self._stopped = False
        starts, goals, heads = self.task.episode_arrays([episode])
        obs = self._env.reset(starts, heads)
        self.task.begin_episodes(self._live, np.arange(1), starts, goals, heads)
        return self._pack(obs), self._info(False, False, {name: 0.0 for name in self.task.reward_names()})

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        """Take one action.

        Args:
            action: an index of ``action_space`` (integral floats and 0-d arrays pass).

        Returns:
            (observation, reward, terminated, truncated, info); terminated at STOP.

        Raises:
            InvalidActionError: ``action`` is not in the space, or is masked and ``invalid_action``
                is ``"raise"``, or there is no episode in progress.
        """
        if self._last_obs is None:
            raise InvalidActionError("step before reset: call reset() first")
        if self._stopped:
            raise InvalidActionError("step after the episode ended with STOP: call reset() first")
        a = action_index(action, int(self.action_space.n))
        mask = self._last_obs["action_mask"]
        if not mask[a]:
            if self.invalid_action == "raise":
                raise InvalidActionError(f"action {a} is not valid here (valid: {np.flatnonzero(mask).tolist()})")
            fresh = {key: value.copy() for key, value in self._last_obs.items()}
            return fresh, self.invalid_penalty, False, False, self._info(True, False, {})
        here = self._env.viewpoint.copy()
        obs, stopped, _ = self._env.step(np.array([a], dtype=np.int64))
        reward, terms = self.task.step_rewards(self._live, here, self._env.viewpoint.copy(), stopped, self._env.heading.copy())
        self._stopped = bool(stopped[0])
        success = self._stopped and bool(self.task.is_success(here, self._live["goals"])[0])
        return self._pack(obs), float(reward[0]), self._stopped, False, self._info(False, success, {k: float(v[0]) for k, v in terms.items()})

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the valid actions in the current state."""
        if self._last_obs is None:
            raise InvalidActionError("action_masks before reset: call reset() first")
        return self._last_obs["action_mask"].astype(bool)

    # ----- helpers for users ------------------------------------------------------------------
    @property
    def episode(self) -> ObjectNavEpisode | None:
        """The episode in progress (None before the first reset)."""
        return self._episode

    def trajectory(self) -> list[list]:
        """This episode's trajectory in the R2R results format."""
        return self._env.trajectories()[0]

    def oracle_action(self) -> int:
        """The shortest-path action towards the success viewpoint nearest the agent (STOP there)."""
        if self._last_obs is None:
            raise InvalidActionError("oracle_action before reset: call reset() first")
        if self._stopped:
            raise InvalidActionError("oracle_action after the episode ended with STOP: call reset() first")
        target = self.task.nearest_success(self._env.viewpoint, self._live["goals"])
        return int(self._env.shortest_path_actions(target)[0])

    # ----- internals --------------------------------------------------------------------------
    def _category(self, value: Any) -> str:
        """A goal category of the house set; an InvalidArgumentError listing them otherwise."""
        cats = self.task.categories
        if not isinstance(value, str) or value not in self.task.cat_index:
            raise InvalidArgumentError(f"reset: option 'category': unknown category {value!r:.60}; categories: {', '.join(cats)}")
        return value

    def _made_episode(self, options: dict[str, Any]) -> ObjectNavEpisode:
        """The episode of the ``start`` (and ``category``) options, checked against the split's houses."""
        w = self.world
        start = _index(options["start"], "start", w.num_viewpoints, "viewpoints")
        scan = w.scan_name_of(start)
        houses = self.task.data.split_houses[self.split]
        if scan not in houses:
            raise InvalidArgumentError(f"reset: option 'start': viewpoint index {start} is in house {scan}, not a {self.split} house ({', '.join(houses)})")
        n = len(self.task.categories)
        dts = self.task.dts(np.full(n, start), np.arange(n))
        reachable = np.flatnonzero(np.isfinite(dts))
        if "category" in options:
            category = self._category(options["category"])
            if not np.isfinite(dts[self.task.cat_index[category]]):
                there = ", ".join(self.task.categories[k] for k in reachable) or "none"
                raise InvalidArgumentError(
                    f"reset: option 'category': no {category!r} is found from viewpoint index {start} (house {scan}); categories found from there: {there}"
                )
        elif len(reachable):
            category = self.task.categories[int(self.np_random.choice(reachable))]
        else:
            raise InvalidArgumentError(f"reset: option 'start': no goal category is found from viewpoint index {start} (house {scan}); pick another start")
        heading = float(self.np_random.uniform(0.0, 2 * math.pi))
        d0 = float(dts[self.task.cat_index[category]])
        return ObjectNavEpisode(episode_id=CUSTOM_EPISODE_ID, split=self.split, scan=scan, start=start, heading=heading, category=category, start_dts_m=d0)

    def _pack(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        x = self.task.inputs(obs, self._live)
        packed = {
            "cand": x["cand"][0].numpy().astype(np.float32),
            "cand_mask": x["cand_mask"][0].numpy().astype(np.int8),
            "goal": x["goal"][0].numpy().astype(np.float32),
            "action_mask": x["action_mask"][0].numpy().astype(np.int8),
            "panorama": _panorama(self.task, obs, self._live),
            "pose": np.array([wrap_angle(obs["heading"][0]), obs["elevation"][0]], dtype=np.float32),
        }
        self._last_obs = packed
        return packed

    def _info(self, invalid: bool, success: bool, terms: dict[str, float]) -> dict[str, Any]:
        vp = int(self._env.viewpoint[0])
        ep = self._episode
        per = episode_metrics(self.task.data, [ep], [self._env.trajectory_indices()[0]], np.array([self._stopped]))
        return {
            "viewpoint": self.world.viewpoint_id(vp),
            "scan": self.world.scan_name_of(vp),
            "episode_id": ep.episode_id,
            "category": ep.category,
            "distance_to_success": float(self.task.dts(self._env.viewpoint, self._live["goals"])[0]),
            "success": success,
            "invalid_action": invalid,
            "reward_terms": dict(terms),
            "metrics": {k: float(v[0]) for k, v in per.items()},
        }


# ----- module helpers ---------------------------------------------------------------------------
def _build_task(config: ObjectNavConfig | None, action_space: str | None) -> ObjectNavTask:
    """The task of ``config`` (its action space replaced when given), set up."""
    config = config if config is not None else ObjectNavConfig()
    if action_space is not None and action_space != config.task.action_space:
        config = dataclasses.replace(config, task=dataclasses.replace(config.task, action_space=action_space))
    task = ObjectNavTask(config)
    task.setup(None)
    return task


def _index(value: Any, key: str, n: int, what: str) -> int:
    """Reset option ``key`` as an index in ``0..n-1``; ``what`` names the n things in the error."""
    if isinstance(value, (bool, np.bool_)) or np.ndim(value) != 0:
        raise InvalidArgumentError(f"reset: option {key!r} must be one index in 0..{n - 1}, not {value!r:.60}")
    i = int(integer_array(value, f"reset: option {key!r}"))
    if not 0 <= i < n:
        raise InvalidArgumentError(f"reset: option {key!r}: index {i} is not in 0..{n - 1} ({n} {what})")
    return i


def _heading(value: Any) -> float:
    """Reset option ``heading`` as a finite float (radians)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise InvalidArgumentError(f"reset: option 'heading' must be a finite number of radians, not {value!r:.60}")
    return float(value)


def _panorama(task: ObjectNavTask, obs: dict[str, np.ndarray], live: dict[str, Any]) -> np.ndarray:
    """(36, D') per-view features of the agent's viewpoint, read through ``task.inputs`` with one
    pseudo-candidate per view so the panorama and the candidates share one layout."""
    views = {
        "viewpoint": obs["viewpoint"],
        "heading": obs["heading"],
        "cand_view": np.arange(NUM_VIEWS, dtype=np.int64)[None],
        "cand_mask": np.ones((1, NUM_VIEWS), dtype=bool),
        "cand_visited": np.zeros((1, NUM_VIEWS), dtype=bool),
        "cand_features": np.zeros((1, NUM_VIEWS, CANDIDATE_DIM), dtype=np.float32),
        "action_mask": obs["action_mask"],
    }
    return task.inputs(views, live)["cand"][0, :, CANDIDATE_DIM + 1 :].numpy().astype(np.float32)


def _margin(x: np.ndarray | float) -> np.ndarray:
    """``x`` widened away from zero by 0.1 % (float32 rounding of computed values)."""
    x = np.asarray(x, dtype=np.float64)
    return x + np.sign(x) * 1e-3 * np.maximum(1.0, np.abs(x))


def _observation_space(task: ObjectNavTask, n_actions: int) -> spaces.Dict:
    """The Dict space of the observations, every bound finite and taken from the task's tables."""
    w = task.world
    k = w.max_degree
    goals = task.goals
    share_max = max(float(goals.share.max(initial=0.0)), float(goals.inserted.share.max(initial=0.0)))
    near_max = max(float(goals.proximity.max(initial=0.0)), float(goals.inserted.proximity.max(initial=0.0)))
    # per view: geometry (GEOMETRY_DIM), the goal's proximity, then its share (goalseg) or every category's (full)
    n_shares = task.view_dim() - 1
    view_lo = np.concatenate([np.minimum(0.0, task.geometry.min(axis=(0, 1))), [0.0], np.zeros(n_shares)])
    view_hi = np.concatenate([np.maximum(0.0, task.geometry.max(axis=(0, 1))), [near_max], np.full(n_shares, share_max)])
    # per candidate: the env's relative geometry (cos, sin, cos, sin, distance, degree / 10), visited, the view's features
    cand_lo = np.concatenate([np.full(4, -1.0), [0.0, 0.0, 0.0], view_lo])
    cand_hi = np.concatenate([np.ones(4), [float(w.nbr_distance.max()), float(w.degree.max()) / 10.0, 1.0], view_hi])
    extent = max(float(np.hypot(*np.ptp(s.positions[:, :2], axis=0))) for s in w.scans) / 10.0
    n_onehot = len(task.vocabulary)  # the goal vector: the goal's one-hot over the vocabulary, then
    # offset forward and right of the start (/10 m), cos and sin of the turn since, detected yet, largest share here, proximity
    state_lo = [-extent, -extent, -1.0, -1.0, 0.0, 0.0, 0.0]
    state_hi = [extent, extent, 1.0, 1.0, 1.0, share_max**2, near_max]
    goal_lo = np.concatenate([np.zeros(n_onehot), state_lo])
    goal_hi = np.concatenate([np.ones(n_onehot), state_hi])

    def box(lo: np.ndarray, hi: np.ndarray, rows: int | None = None) -> spaces.Box:
        lo, hi = _margin(lo).astype(np.float32), _margin(hi).astype(np.float32)
        if rows is not None:
            lo, hi = np.tile(lo, (rows, 1)), np.tile(hi, (rows, 1))
        return spaces.Box(lo, hi, dtype=np.float32)

    return spaces.Dict(
        {
            "cand": box(cand_lo, cand_hi, k),
            "cand_mask": spaces.MultiBinary(k),
            "goal": box(goal_lo, goal_hi),
            "action_mask": spaces.MultiBinary(n_actions),
            "panorama": box(view_lo, view_hi, NUM_VIEWS),
            "pose": spaces.Box(np.float32(-2 * math.pi), np.float32(2 * math.pi), (2,), np.float32),
        }
    )
