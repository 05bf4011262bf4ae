"""``langnav/GraphNav-v0``: one agent, point-goal navigation on a navigation graph, Gymnasium API.

Each episode starts at a random viewpoint with a random heading and a goal ``min_hops``..``max_hops``
edges away (R2R-like routes). The agent sees its candidates (features relative to its view), the
36-view panorama of the feature store, its heading and elevation, and the goal as (shortest-path
distance, sin and cos of the straight-line heading to it relative to the agent's). Success and
reward are the point-goal task's (:mod:`langnav.tasks.pointnav.task`): success is its
:class:`~langnav.tasks.measures.StopWithin` measure (STOP within ``success_radius``, by default the
task's), the reward its named terms (:mod:`langnav.tasks.measures`) — by default the decrease of
shortest-path distance to the goal per step plus ``success_reward`` for a successful STOP. STOP
terminates; the registered step limit truncates.

Actions are those of :class:`~langnav.env.BatchNavEnv` (panoramic: 0 STOP, k a neighbour slot;
low-level: :class:`~langnav.env.LowLevelAction`). ``observation["action_mask"]`` and
:meth:`GraphNavEnv.action_masks` tell which are valid. Since Gymnasium samples actions from the
whole ``Discrete`` space, an invalid action is by default a no-op costing ``invalid_penalty``
(``info["invalid_action"]`` is set); ``invalid_action="raise"`` raises instead. What is not an
action of that space at all (0.7, NaN, an array, an index outside ``0..n-1``) is always an
:class:`~langnav.errors.InvalidActionError`, as for any Gymnasium env; reset options that cannot be
honoured (an unknown key, an index out of range, a goal in another scan or unreachable, a
non-finite heading) and a hop range no route has are :class:`~langnav.errors.InvalidArgumentError`.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from langnav.env import CANDIDATE_DIM, BatchNavEnv, EnvConfig
from langnav.env.batch import action_index, integer_array
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.features import FeatureStore, GeometryFeatures
from langnav.tasks.measures import StepMeasures, StopWithin, check_reward_weights, rewards
from langnav.tasks.pointnav.config import PointNavTaskConfig
from langnav.world import World
from langnav.world.geometry import NUM_VIEWS, wrap_angle


RESET_OPTIONS = frozenset({"start", "goal", "heading"})
"""Keys ``GraphNavEnv.reset`` understands in ``options``."""


def _route_starts(world: World, min_hops: int, max_hops: int) -> np.ndarray:
    """Global viewpoints with a goal ``min_hops``..``max_hops`` edges away; an
    :class:`InvalidArgumentError` naming the request when the range is impossible in ``world``."""
    for name, value in (("min_hops", min_hops), ("max_hops", max_hops)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise InvalidArgumentError(f"GraphNavEnv: {name} must be a whole number of edges >= 0, not {value!r}")
    if min_hops > max_hops:
        raise InvalidArgumentError(f"GraphNavEnv: min_hops {min_hops} > max_hops {max_hops}: no route length satisfies both")
    starts = []
    longest = 0
    for k, scan in enumerate(world.scans):
        longest = max(longest, int(scan.hops.max(initial=0)))
        rows = ((scan.hops >= min_hops) & (scan.hops <= max_hops)).any(axis=1)
        starts.append(np.flatnonzero(rows) + int(world.offsets[k]))
    out = np.concatenate(starts)
    if not len(out):
        raise InvalidArgumentError(
            f"GraphNavEnv: no route of {min_hops}..{max_hops} edges in this world (its longest shortest path has {longest} edges)"
        )
    return out


class GraphNavEnv(gym.Env):
    """Point-goal navigation for one agent (see the module docstring).

    Args:
        world: scans to navigate; by default 4 generated fixture graphs (seed 0).
        features: a feature store for the panorama (default: geometry-only features).
        action_space: ``"panoramic"`` or ``"low_level"``.
        success_radius: metres from the goal within which STOP succeeds (default: the task's).
        min_hops, max_hops: route length range of sampled goals, in edges.
        success_reward: reward for a successful STOP (the weight of the ``success`` term).
        rewards: weights of further reward terms (default: ``distance_progress`` 1).
        invalid_action: ``"noop"`` (penalised no-op) or ``"raise"``.
        invalid_penalty: reward of an invalid no-op action.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        world: World | None = None,
        features: FeatureStore | None = None,
        action_space: str = "panoramic",
        success_radius: float | None = None,
        min_hops: int = 4,
        max_hops: int = 7,
        success_reward: float = 2.0,
        invalid_action: str = "noop",
        invalid_penalty: float = -0.1,
        rewards: dict[str, float] | None = None,
    ) -> None:
        if world is None:
            from langnav.world.generated import random_world

            world = random_world(4, seed=0)
        if invalid_action not in ("noop", "raise"):
            raise ValueError("invalid_action must be 'noop' or 'raise'")
        if not (isinstance(invalid_penalty, (int, float)) and math.isfinite(invalid_penalty)):
            raise InvalidArgumentError(f"GraphNavEnv: invalid_penalty must be a finite number, not {invalid_penalty!r}")
        self._starts = _route_starts(world, min_hops, max_hops)
        self.world = world
        store = features or GeometryFeatures()
        self._table = store.table(world)
        self._env = BatchNavEnv(world, self._table, EnvConfig(action_space=action_space))
        self.success = StopWithin(PointNavTaskConfig().success_radius if success_radius is None else success_radius)
        self.success_radius = self.success.radius
        self.rewards = {"distance_progress": 1.0, **(rewards or {}), "success": success_reward}
        check_reward_weights(self.rewards, where="GraphNavEnv rewards")
        self.min_hops, self.max_hops = min_hops, max_hops
        self.success_reward = success_reward
        self.invalid_action = invalid_action
        self.invalid_penalty = invalid_penalty
        k = world.max_degree
        n_act = self._env.num_actions
        # Finite bounds taken from the tables themselves, so every observation lies inside them.
        c_hi = np.float32(max(1.001, float(world.nbr_distance.max()), float(world.degree.max()) / 10.0))  # margin: rotated unit pairs can round past ±1
        p_lo, p_hi = np.float32(min(-1.0, float(self._table.min()))), np.float32(max(1.0, float(self._table.max())))
        d_hi = np.float32(max(1.0, world.max_distance))
        self.action_space = spaces.Discrete(n_act)
        self.observation_space = spaces.Dict(
            {
                "cand_features": spaces.Box(np.float32(-1.001), c_hi, (k, CANDIDATE_DIM), np.float32),
                "cand_mask": spaces.MultiBinary(k),
                "panorama": spaces.Box(p_lo, p_hi, (NUM_VIEWS, self._table.shape[2]), np.float32),
                "pose": spaces.Box(np.float32(-2 * math.pi), np.float32(2 * math.pi), (2,), np.float32),
                "goal": spaces.Box(np.float32(-1.0), d_hi, (3,), np.float32),
                "action_mask": spaces.MultiBinary(n_act),
            }
        )
        self._goal: int = -1
        self._last_obs: dict[str, np.ndarray] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Start an episode; ``options`` may give ``start``, ``goal`` (global indices) and ``heading``.

        A ``start`` alone gets a sampled goal ``min_hops``..``max_hops`` edges away; a ``goal``
        needs a ``start``."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - RESET_OPTIONS, key=str)
        if unknown:
            raise InvalidArgumentError(f"reset: unknown option {unknown[0]!r}; options: {', '.join(sorted(RESET_OPTIONS))}")
        if "goal" in options and "start" not in options:
            raise InvalidArgumentError("reset: option 'goal' needs a 'start' too")
        if "start" in options:
            start = self._option_index(options, "start")
            goal = self._option_index(options, "goal") if "goal" in options else self._sample_goal(start)
            self._check_route(start, goal)
        else:
            start, goal = self._sample_route()
        if "heading" in options:
            heading = options["heading"]
            if isinstance(heading, bool) or not isinstance(heading, (int, float, np.integer, np.floating)) or not math.isfinite(heading):
                raise InvalidArgumentError(f"reset: option 'heading' must be a finite number of radians, not {heading!r}")
            heading = float(heading)
        else:
            heading = float(self.np_random.uniform(0, 2 * math.pi))
        self._goal = goal
        obs = self._env.reset(np.array([start]), np.array([heading]))
        self._dist = float(self.world.distance(np.array([start]), np.array([goal]))[0])
        return self._pack(obs), self._info(False)

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        """Take one action; returns (obs, reward, terminated, truncated, info)."""
        if self._last_obs is None:
            raise InvalidActionError("step before reset: call reset() first")
        a = self._action_index(action)
        mask = self._last_obs["action_mask"]
        if not mask[a]:
            if self.invalid_action == "raise":
                raise InvalidActionError(f"action {a} is not valid here (valid: {np.flatnonzero(mask).tolist()})")
            fresh = {key: value.copy() for key, value in self._last_obs.items()}
            return fresh, float(self.invalid_penalty), False, False, self._info(True)
        obs, stopped, _ = self._env.step(np.array([a]))
        dist = self.world.distance(self._env.viewpoint, np.array([self._goal]))
        ok = self.success.within(dist)
        reward, _ = rewards(self.rewards, StepMeasures(np.array([self._dist]), dist, stopped, ok, np.ones(1, dtype=bool)))
        self._dist = float(dist[0])
        return self._pack(obs), float(reward[0]), bool(stopped[0]), False, self._info(False)

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the valid actions in the current state."""
        return self._last_obs["action_mask"].astype(bool)

    def trajectory(self) -> list[list]:
        """This episode's trajectory in the R2R results format."""
        return self._env.trajectories()[0]

    # ----- helpers ----------------------------------------------------------------------------
    def _action_index(self, action: Any) -> int:
        """``action`` as an index of the action space; an InvalidActionError unless it is one."""
        return action_index(action, int(self.action_space.n))

    def _option_index(self, options: dict[str, Any], key: str) -> int:
        """A viewpoint index of the reset options, checked against the world."""
        value = options[key]
        last = self.world.num_viewpoints - 1
        if isinstance(value, (bool, np.bool_)) or np.ndim(value) != 0:
            raise InvalidArgumentError(f"reset: option {key!r} must be one viewpoint index in 0..{last}, not {value!r:.60}")
        g = int(integer_array(value, f"reset: option {key!r}"))
        if not 0 <= g <= last:
            raise InvalidArgumentError(f"reset: option {key!r}: viewpoint index {g} is not in 0..{last}")
        return g

    def _check_route(self, start: int, goal: int) -> None:
        w = self.world
        if w.scan_of[start] != w.scan_of[goal]:
            s = int(w.scan_of[start])
            lo, hi = int(w.offsets[s]), int(w.offsets[s] + w.sizes[s] - 1)
            raise InvalidArgumentError(
                f"reset: option 'goal': viewpoint index {goal} is in scan {w.scan_name_of(goal)}, the start "
                f"{start} in {w.scan_name_of(start)}: goals for this start are {lo}..{hi}"
            )
        if w.hops(np.array([start]), np.array([goal]))[0] < 0:
            raise InvalidArgumentError(f"reset: option 'goal': viewpoint index {goal} cannot be reached from the start {start}")

    def _sample_goal(self, start: int) -> int:
        """A goal ``min_hops``..``max_hops`` edges from ``start``."""
        w = self.world
        s = int(w.scan_of[start])
        lo, n = int(w.offsets[s]), int(w.sizes[s])
        row = w.hops(np.full(n, start), lo + np.arange(n))
        ok = np.flatnonzero((row >= self.min_hops) & (row <= self.max_hops))
        if not len(ok):
            raise InvalidArgumentError(
                f"reset: option 'start': no viewpoint is {self.min_hops}..{self.max_hops} edges from viewpoint index {start}; give a 'goal' too"
            )
        return lo + int(self.np_random.choice(ok))

    def _sample_route(self) -> tuple[int, int]:
        w = self.world
        for _ in range(1000):
            s = int(self.np_random.integers(len(w.scans)))
            lo, n = int(w.offsets[s]), int(w.sizes[s])
            a = lo + int(self.np_random.integers(n))
            row = w.hops(np.full(n, a), lo + np.arange(n))
            ok = np.flatnonzero((row >= self.min_hops) & (row <= self.max_hops))
            if len(ok):
                return a, lo + int(self.np_random.choice(ok))
        # Few starts have a goal in range: draw among those (construction made sure there is one).
        a = int(self._starts[self.np_random.integers(len(self._starts))])
        return a, self._sample_goal(a)

    def _pack(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        vp = int(obs["viewpoint"][0])
        delta = self.world.positions[self._goal] - self.world.positions[vp]
        rel = float(wrap_angle(math.atan2(delta[0], delta[1]) - obs["heading"][0]))
        if vp == self._goal:
            rel = 0.0
        packed = {
            "cand_features": obs["cand_features"][0].astype(np.float32),
            "cand_mask": obs["cand_mask"][0].astype(np.int8),
            "panorama": obs["panorama"][0].astype(np.float32),
            "pose": np.array([wrap_angle(obs["heading"][0]), obs["elevation"][0]], dtype=np.float32),
            "goal": np.array([self._dist_to_goal(vp), math.sin(rel), math.cos(rel)], dtype=np.float32),
            "action_mask": obs["action_mask"][0].astype(np.int8),
        }
        self._last_obs = packed
        return packed

    def _dist_to_goal(self, vp: int) -> float:
        return float(self.world.distance(np.array([vp]), np.array([self._goal]))[0])

    def _info(self, invalid: bool) -> dict[str, Any]:
        vp = int(self._env.viewpoint[0])
        return {
            "viewpoint": self.world.viewpoint_id(vp),
            "scan": self.world.scan_name_of(vp),
            "distance_to_goal": self._dist_to_goal(vp),
            "invalid_action": invalid,
        }

