"""Batched navigation environment over a :class:`~langnav.world.World`.

B agents, each in any scan of the world, step together. Two action spaces act on the same state
(viewpoint, heading, elevation):

* **panoramic** (Fried et al. 2018): action 0 is STOP, action k in 1..degree moves to the k-th
  navigable neighbour (neighbours sorted by absolute heading) and turns to face it;
* **low-level** (Anderson et al. 2018): STOP, LEFT / RIGHT (turn 30°), UP / DOWN (look 30°) and
  FORWARD, which moves to the navigable neighbour nearest the view centre among those inside the
  field of view, keeping the heading.

``step`` is vectorised: gathers from the world's precomputed tables and a few numpy expressions,
no per-agent Python loop, and of constant cost however long the episodes get (``cand_visited``
comes from a per-agent table over scan-local viewpoints, not from the history). Every agent's
trajectory is recorded in the R2R results format. ``reset_agents`` restarts the episodes of some
agents while the others carry on (auto-reset in reinforcement learning): ``done``, ``steps``,
visited flags and trajectories are per agent, and only the live episodes' poses are kept, so memory
stays bounded over any number of partial resets. Invalid actions raise
:class:`~langnav.errors.InvalidActionError`; ``action_mask`` says which actions are valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from langnav.errors import InvalidActionError
from langnav.world import World
from langnav.world.geometry import ANGLE_STEP, NUM_VIEWS, view_index, wrap_angle

CANDIDATE_DIM = 6
"""Per-candidate features: cos, sin of the heading relative to the agent's; cos, sin of the
elevation relative to the agent's; distance (m); degree of the candidate viewpoint / 10.
(Each cos/sin pair is stored as one complex64 so turning it is a single complex multiply.)"""


class LowLevelAction(IntEnum):
    """Actions of the low-level action space."""

    STOP = 0
    LEFT = 1
    RIGHT = 2
    UP = 3
    DOWN = 4
    FORWARD = 5


STOP = 0
"""The STOP action, index 0 in both action spaces."""
IGNORE = -1
"""Action value allowed (and ignored) for agents whose episode has ended."""


@dataclass
class EnvConfig:
    """Settings of :class:`BatchNavEnv`."""

    action_space: str = "panoramic"
    """``"panoramic"`` (choose a neighbour or STOP) or ``"low_level"`` (turn / look / forward / STOP)."""
    max_steps: int | None = None
    """Episode length limit in actions; an agent reaching it is truncated (None: no limit)."""
    hfov_deg: float = 2 * math.degrees(math.atan(math.tan(math.radians(30.0)) * 640 / 480))
    """Horizontal field of view for FORWARD: that of the R2R 640×480 camera with 60° vertical fov."""
    vfov_deg: float = 60.0
    """Vertical field of view for FORWARD."""
    panorama: bool = True
    """Gather the feature store's 36-view panorama of each agent into every observation."""

    def __post_init__(self) -> None:
        if self.action_space not in ("panoramic", "low_level"):
            raise ValueError(f"action_space must be 'panoramic' or 'low_level', not {self.action_space!r}")


class BatchNavEnv:
    """B agents navigating a world's graphs in lock-step (see the module docstring).

    Args:
        world: the scans agents move in.
        features: per-viewpoint view features, (world.num_viewpoints, 36, D) float32, e.g. from
            ``GeometryFeatures().table(world)``; None gives no panorama.
        config: action space, step limit, field of view.
    """

    def __init__(self, world: World, features: np.ndarray | None = None, config: EnvConfig | None = None) -> None:
        self.world = world
        self.config = config or EnvConfig()
        if features is not None and features.shape[:2] != (world.num_viewpoints, NUM_VIEWS):
            raise ValueError(f"features must have shape ({world.num_viewpoints}, {NUM_VIEWS}, D), not {features.shape}")
        self.features = features
        self.max_candidates = world.max_degree
        k = self.max_candidates
        self.num_actions = k + 1 if self.config.action_space == "panoramic" else len(LowLevelAction)
        # Static per-(viewpoint, slot) candidate table in absolute terms; step only rotates it.
        static = np.zeros((world.num_viewpoints, k, CANDIDATE_DIM), dtype=np.float32)
        mask = world.nbr_mask
        static[..., 0] = np.cos(world.nbr_heading) * mask
        static[..., 1] = np.sin(world.nbr_heading) * mask
        static[..., 2] = np.cos(world.nbr_elevation) * mask
        static[..., 3] = np.sin(world.nbr_elevation) * mask
        static[..., 4] = world.nbr_distance
        static[..., 5] = np.where(mask, world.degree[np.maximum(world.neighbours, 0)] / 10.0, 0.0)
        self._cand_static = static
        self._cand_view = np.where(mask, view_index(world.nbr_heading, world.nbr_elevation), -1)
        # Visited flags live in a (B, W) table over scan-local viewpoint indices; empty candidate
        # slots point at the last column, which is never set.
        self._visit_width = int(world.sizes.max()) + 1
        cand_local = np.where(mask, world.local_of[np.maximum(world.neighbours, 0)], self._visit_width - 1)
        # Random gathers dominate a step, so what observe needs per viewpoint is one int32 record
        # (neighbour, scan-local index, view of each slot) and what a panoramic move sets is one
        # record per (viewpoint, slot): each agent then touches one or two cache lines, not five.
        self._cand_int = np.stack([world.neighbours, cand_local, self._cand_view], axis=1).astype(np.int32)  # (N, 3, K)
        heading = world.nbr_heading.astype(np.float64).ravel()
        self._move = np.empty(heading.size, dtype=_MOVE_RECORD)
        self._move["viewpoint"] = world.neighbours.ravel()
        self._move["heading"] = heading
        self._move["rotation"] = _rotation(heading)
        self._move["view"] = view_index(heading, 0.0)
        self._half_hfov = math.radians(self.config.hfov_deg) / 2
        self._half_vfov = math.radians(self.config.vfov_deg) / 2
        self.batch_size = 0

    # ----- episode control ----------------------------------------------------------------
    def reset(self, viewpoints: np.ndarray, headings: np.ndarray | None = None, elevations: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Start one episode per agent at global ``viewpoints`` with the given headings (radians)."""
        vp = np.asarray(viewpoints, dtype=np.int64).ravel()
        if vp.size == 0:
            raise ValueError("reset needs at least one agent")
        b = len(vp)
        rows = np.arange(b)
        vp, head, elev = self._start_poses(rows, vp, headings, elevations, "reset")
        self.batch_size = b
        self._rows = rows
        self.viewpoint, self.heading, self.elevation = vp.copy(), head, elev.copy()  # never alias the caller's arrays
        self.done = np.zeros(b, dtype=bool)
        self.steps = np.zeros(b, dtype=np.int64)
        self._rot = _rotation(head)
        self._view = view_index(head, elev)
        self._visit_base = rows * self._visit_width
        self._visit_slot_base = np.repeat(self._visit_base[:, None], self.max_candidates, axis=1)  # (B, K)
        self._visited = np.zeros(b * self._visit_width, dtype=bool)
        self._visited[self._visit_base + self.world.local_of[vp]] = True
        self._log = _TrajectoryLog(b)
        self._log.start(rows, vp, head, elev)
        return self.observe()

    def reset_agents(
        self,
        agents: np.ndarray,
        viewpoints: np.ndarray,
        headings: np.ndarray | None = None,
        elevations: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """Start new episodes for ``agents`` (indices or a (B,) bool mask) while the others carry on.

        Those agents stand at global ``viewpoints`` (one per agent, in order) with the given
        headings and elevations (default 0), with ``done`` False, ``steps`` 0, nothing visited but
        the start and a trajectory that starts afresh. Returns the observation of the whole batch.
        """
        if self.batch_size == 0:
            raise ValueError("reset_agents restarts agents of a running batch: call reset first")
        idx = self._agent_indices(agents)
        vp, head, elev = self._start_poses(idx, viewpoints, headings, elevations, "reset_agents")
        # New arrays rather than in-place writes: observations already returned keep their values.
        self.viewpoint = self.viewpoint.copy()
        self.heading = self.heading.copy()
        self.elevation = self.elevation.copy()
        self._view = self._view.copy()
        self.viewpoint[idx], self.heading[idx], self.elevation[idx] = vp, head, elev
        self._view[idx] = view_index(head, 0.0 if elevations is None else elev)  # a scalar is cheaper
        self._rot[idx] = _rotation(head)
        self.done[idx] = False
        self.steps[idx] = 0
        self._visited.reshape(self.batch_size, self._visit_width)[idx] = False
        self._visited[self._visit_base[idx] + self.world.local_of[vp]] = True
        self._log.start(idx, vp, head, elev)
        return self.observe()

    def _agent_indices(self, agents: np.ndarray) -> np.ndarray:
        """Sorted, distinct agent indices from an index array or a (B,) bool mask (ValueError if neither)."""
        a = np.asarray(agents)
        b = self.batch_size
        if a.dtype == bool:
            if a.shape != (b,):
                raise ValueError(f"reset_agents: an agent mask needs shape ({b},), not {a.shape}")
            return np.flatnonzero(a)
        a = a.ravel()
        if a.size == 0:
            return np.zeros(0, dtype=np.int64)
        if a.dtype.kind not in "iu":
            raise ValueError(f"reset_agents: agents must be integer indices or a bool mask, not {a.dtype}")
        bad = (a < 0) | (a >= b)
        if np.count_nonzero(bad):
            raise ValueError(f"reset_agents: agent {a[np.argmax(bad)]} is not in the batch (agents 0..{b - 1})")
        if np.count_nonzero(np.bincount(a, minlength=b) > 1):
            raise ValueError(f"reset_agents: agent {np.argmax(np.bincount(a) > 1)} is given more than once")
        return a.astype(np.int64)

    def _start_poses(
        self, agents: np.ndarray, viewpoints: np.ndarray, headings: np.ndarray | None, elevations: np.ndarray | None, what: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validated (viewpoint, heading in [0, 2π), elevation) arrays of new episodes of ``agents``."""
        n = len(agents)
        vp = np.asarray(viewpoints, dtype=np.int64).ravel()
        if len(vp) != n:
            raise ValueError(f"{what}: {len(vp)} viewpoints for {n} agents")
        bad = (vp < 0) | (vp >= self.world.num_viewpoints)
        if np.count_nonzero(bad):
            i = int(np.argmax(bad))
            raise ValueError(f"{what}: agent {agents[i]}: viewpoint index {vp[i]} is not in 0..{self.world.num_viewpoints - 1}")
        head = np.zeros(n) if headings is None else np.asarray(headings, dtype=np.float64).ravel()
        elev = np.zeros(n) if elevations is None else np.asarray(elevations, dtype=np.float64).ravel()
        if head.shape != (n,) or elev.shape != (n,):
            raise ValueError(f"{what}: headings and elevations need one value per agent ({n})")
        return vp, np.mod(head, 2 * math.pi), elev

    def step(self, actions: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Apply one action per agent; returns (observation, terminated, truncated) for this step.

        ``terminated`` marks agents that chose STOP now, ``truncated`` those that hit
        ``max_steps`` now. Agents that ended earlier must be given STOP or ``IGNORE`` (-1).
        """
        a = np.asarray(actions, dtype=np.int64)
        if a.shape != (self.batch_size,):
            raise InvalidActionError(f"expected {self.batch_size} actions, got shape {a.shape}")
        active = ~self.done
        ended_bad = self.done & (a != STOP) & (a != IGNORE)
        if np.count_nonzero(ended_bad):  # count_nonzero: a fraction of the cost of .any() on small arrays
            i = int(np.argmax(ended_bad))
            raise InvalidActionError(f"agent {i}: episode already ended, action must be STOP (0) or -1, got {a[i]}")
        if self.config.action_space == "panoramic":
            moved = self._step_panoramic(a, active)
        else:
            moved = self._step_low_level(a, active)
        stopped = active & (a == STOP)
        self.steps += active
        truncated = np.zeros(self.batch_size, dtype=bool)
        if self.config.max_steps is not None:
            truncated = active & ~stopped & (self.steps >= self.config.max_steps)
        self.done |= stopped | truncated
        self._record(moved)
        return self.observe(), stopped, truncated

    def _record(self, moved: np.ndarray) -> None:
        """Mark the agents' viewpoints visited and log the poses of those that ``moved`` (or turned)."""
        self._visited[self._visit_base + self.world.local_of[self.viewpoint]] = True
        n = np.count_nonzero(moved)
        if n == self.batch_size:
            self._log.append(self._rows, self.viewpoint, self.heading, self.elevation)
        elif n:
            i = np.flatnonzero(moved)
            self._log.append(i, self.viewpoint[i], self.heading[i], self.elevation[i])

    # ----- action spaces ------------------------------------------------------------------
    def _step_panoramic(self, a: np.ndarray, active: np.ndarray) -> np.ndarray:
        deg = self.world.degree[self.viewpoint]
        bad = active & ((a < 0) | (a > deg))
        if np.count_nonzero(bad):
            i = int(np.argmax(bad))
            raise InvalidActionError(
                f"agent {i} at {self._where(i)}: panoramic action {a[i]} is neither STOP (0) "
                f"nor one of its {deg[i]} navigable neighbours (1..{deg[i]})"
            )
        move = active & (a > 0)
        to = np.take(self._move, self.viewpoint * self.max_candidates + np.maximum(a - 1, 0))
        self.viewpoint = np.where(move, to["viewpoint"], self.viewpoint)
        self.heading = np.where(move, to["heading"], self.heading)
        self.elevation = np.where(move, 0.0, self.elevation)
        self._rot = np.where(move, to["rotation"], self._rot)
        self._view = np.where(move, to["view"], self._view)
        return move

    def _step_low_level(self, a: np.ndarray, active: np.ndarray) -> np.ndarray:
        valid = self._low_level_mask()
        in_range = (a >= 0) & (a < len(LowLevelAction))
        ok = in_range & valid[self._rows, np.clip(a, 0, len(LowLevelAction) - 1)]
        bad = active & ~ok
        if bad.any():
            i = int(np.argmax(bad))
            name = LowLevelAction(a[i]).name if in_range[i] else str(a[i])
            raise InvalidActionError(f"agent {i} at {self._where(i)}: low-level action {name} is not possible here")
        turn = (a == LowLevelAction.RIGHT).astype(np.float64) - (a == LowLevelAction.LEFT)
        look = (a == LowLevelAction.UP).astype(np.float64) - (a == LowLevelAction.DOWN)
        self.heading = np.mod(self.heading + active * turn * ANGLE_STEP, 2 * math.pi)
        self.elevation = self.elevation + active * look * ANGLE_STEP
        fwd = active & (a == LowLevelAction.FORWARD)
        self.viewpoint = np.where(fwd, self._forward_target, self.viewpoint)
        self._rot = _rotation(self.heading)
        self._view = view_index(self.heading, self.elevation)
        return active & (a != STOP)

    def _low_level_mask(self) -> np.ndarray:
        mask = np.ones((self.batch_size, len(LowLevelAction)), dtype=bool)
        eps = 1e-6
        mask[:, LowLevelAction.UP] = self.elevation < ANGLE_STEP - eps
        mask[:, LowLevelAction.DOWN] = self.elevation > -ANGLE_STEP + eps
        mask[:, LowLevelAction.FORWARD] = self._forward_target >= 0
        return mask

    # ----- observations -------------------------------------------------------------------
    def observe(self) -> dict[str, np.ndarray]:
        """Observation of every agent (arrays with leading batch dimension B).

        Keys: ``viewpoint`` (global index), ``heading``, ``elevation``, ``view_index``;
        ``cand_viewpoint`` (B, K) global index or -1; ``cand_mask`` (B, K); ``cand_features``
        (B, K, 6) relative to the agent's view (see :data:`CANDIDATE_DIM`); ``cand_view`` (B, K)
        view index containing each candidate; ``cand_visited`` (B, K) whether the agent has already
        stood at that candidate in this episode; ``action_mask`` (B, num_actions); and
        ``panorama`` (B, 36, D) when the env has features and ``config.panorama`` is set.
        """
        vp = self.viewpoint
        f = np.take(self._cand_static, vp, axis=0)
        z = f.view(np.complex64)  # (B, K, 3): heading pair, elevation pair, (distance, degree)
        z[..., 0] *= self._rot[:, None]
        if np.count_nonzero(self.elevation):
            z[..., 1] *= _rotation(self.elevation)[:, None]
        rec = np.take(self._cand_int, vp, axis=0)  # (B, 3, K): neighbour, scan-local index, view
        cand_vp = rec[:, 0].astype(np.int64)
        cand_mask = cand_vp >= 0
        obs = {
            "viewpoint": vp,
            "heading": self.heading,
            "elevation": self.elevation,
            "view_index": self._view,
            "cand_viewpoint": cand_vp,
            "cand_mask": cand_mask,
            "cand_visited": np.take(self._visited, rec[:, 1] + self._visit_slot_base),
            "cand_features": f,
            "cand_view": rec[:, 2].astype(np.int64),
        }
        if self.config.action_space == "panoramic":
            am = np.empty((self.batch_size, self.num_actions), dtype=bool)
            am[:, 0] = True
            am[:, 1:] = cand_mask
        else:
            rel_h = np.arctan2(f[..., 1], f[..., 0])
            rel_e = np.arctan2(f[..., 3], f[..., 2])
            in_view = cand_mask & (np.abs(rel_h) <= self._half_hfov + 1e-6) & (np.abs(rel_e) <= self._half_vfov + 1e-6)
            score = np.where(in_view, rel_h**2 + rel_e**2, np.inf)
            best = score.argmin(axis=1)
            target = obs["cand_viewpoint"][self._rows, best]
            self._forward_target = np.where(in_view.any(axis=1), target, -1)
            am = self._low_level_mask()
        obs["action_mask"] = am
        if self.features is not None and self.config.panorama:
            obs["panorama"] = np.take(self.features, vp, axis=0)
        return obs

    # ----- shared navigation helpers -------------------------------------------------------
    def shortest_path_actions(self, goals: np.ndarray) -> np.ndarray:
        """The teacher's action per agent towards global ``goals``: STOP at the goal, else the next hop.

        Low-level: FORWARD when the next hop is the forward target, else look towards its elevation,
        else turn towards its heading. Ended agents get -1.
        """
        goals = np.asarray(goals, dtype=np.int64)
        vp = self.viewpoint
        nxt = self.world.next_hop(vp, goals)
        at_goal = vp == goals
        if np.any(~at_goal & (nxt < 0)):
            i = int(np.argmax(~at_goal & (nxt < 0)))
            raise InvalidActionError(f"agent {i} at {self._where(i)}: goal {self.world.viewpoint_id(int(goals[i]))} is unreachable")
        if self.config.action_space == "panoramic":
            act = self.world.candidate_slot(vp, nxt) + 1
        else:
            act = self._low_level_teacher(vp, nxt, goals)
        act = np.where(at_goal, STOP, act)
        return np.where(self.done, IGNORE, act).astype(np.int64)

    def _low_level_teacher(self, vp: np.ndarray, nxt: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Turn / look towards the nearest camera pose whose FORWARD reaches the next hop.

        All 36 poses reachable by turning (current heading + k·30°, each elevation) are scored at
        once. When no pose reaches the next hop (another neighbour is always nearer the view
        centre), aim for the pose whose FORWARD target is closest to the goal instead.
        """
        b = len(vp)
        k_turn = np.arange(12) - 6  # turns of -6..+5 steps of 30°
        e_abs = np.array([-1, 0, 1]) * ANGLE_STEP
        head = self.heading[:, None, None] + k_turn[None, :, None] * ANGLE_STEP  # (B, 12, 1)
        elev = np.broadcast_to(e_abs[None, None, :], (b, 12, 3))
        nb_h = np.take(self.world.nbr_heading, vp, axis=0)[:, None, None, :]
        nb_e = np.take(self.world.nbr_elevation, vp, axis=0)[:, None, None, :]
        mask = np.take(self.world.nbr_mask, vp, axis=0)[:, None, None, :]
        rel_h = wrap_angle(nb_h - head[..., None])
        rel_e = nb_e - elev[..., None]
        in_view = mask & (np.abs(rel_h) <= self._half_hfov + 1e-6) & (np.abs(rel_e) <= self._half_vfov + 1e-6)
        score = np.where(in_view, rel_h**2 + rel_e**2, np.inf)
        slot = score.argmin(axis=-1)  # (B, 12, 3)
        cands = np.take(self.world.neighbours, vp, axis=0)
        target = np.where(in_view.any(axis=-1), cands[np.arange(b)[:, None, None], slot], -1)
        e_now = np.rint(self.elevation / ANGLE_STEP).astype(np.int64) + 1
        cost = np.abs(k_turn)[None, :, None] + np.abs(np.arange(3)[None, None, :] - e_now[:, None, None])
        hits = target == nxt[:, None, None]
        # Fallback: poses whose FORWARD lands nearest the goal.
        safe = np.where(target >= 0, target, vp[:, None, None]).reshape(b, -1)
        d_goal = self.world.distance(safe, np.repeat(goals[:, None], safe.shape[1], axis=1)).reshape(b, 12, 3)
        d_goal = np.where(target >= 0, d_goal, np.inf)
        best_d = d_goal.reshape(b, -1).min(axis=1)
        fallback = d_goal <= best_d[:, None, None] + 1e-6
        goal_pose = np.where(hits.any(axis=(1, 2))[:, None, None], hits, fallback)
        flat = np.where(goal_pose, cost, np.iinfo(np.int64).max).reshape(b, -1).argmin(axis=1)
        k_idx, e_idx = np.divmod(flat, 3)
        turn = k_turn[k_idx]
        act = np.full(b, LowLevelAction.FORWARD, dtype=np.int64)
        act = np.where(e_idx > e_now, LowLevelAction.UP, np.where(e_idx < e_now, LowLevelAction.DOWN, act))
        act = np.where(turn > 0, LowLevelAction.RIGHT, np.where(turn < 0, LowLevelAction.LEFT, act))
        return act

    # ----- trajectories -------------------------------------------------------------------
    def trajectory_indices(self) -> list[np.ndarray]:
        """Per agent, the global viewpoints of its current episode, start first (one entry per action taken)."""
        order, counts = self._log.episodes()
        return np.split(self._log.viewpoint[order], np.cumsum(counts)[:-1])

    def trajectories(self) -> list[list[list]]:
        """Per agent, its current episode in the R2R results format ``[[viewpoint, heading, elevation], ...]``."""
        order, counts = self._log.episodes()
        ids = self.world.viewpoint_ids(self._log.viewpoint[order])
        heads = self._log.heading[order].tolist()
        elevs = self._log.elevation[order].tolist()
        ends = np.cumsum(counts).tolist()
        starts = [0, *ends[:-1]]
        return [[list(t) for t in zip(ids[lo:hi], heads[lo:hi], elevs[lo:hi])] for lo, hi in zip(starts, ends)]

    def _where(self, i: int) -> str:
        g = int(self.viewpoint[i])
        return f"{self.world.scan_name_of(g)}/{self.world.viewpoint_id(g)}"


_MOVE_RECORD = np.dtype([("viewpoint", np.int64), ("heading", np.float64), ("rotation", np.complex64), ("view", np.int64)])
"""The pose after a panoramic move to a (viewpoint, slot): the neighbour, the heading facing it,
that heading as :func:`_rotation` and the view index at elevation 0."""


def _rotation(angle: np.ndarray) -> np.ndarray:
    """``exp(-i·angle)`` as complex64: multiplying a (cos, sin) pair by it subtracts ``angle``."""
    return np.exp(-1j * angle).astype(np.complex64)


class _TrajectoryLog:
    """The poses of every agent's current episode, as one append-only log of (agent, viewpoint, heading, elevation).

    Agent b's episode is its entries from position ``first[b]`` on, in time order. When the buffer
    is full, the entries of finished episodes (before their agent's ``first``) are dropped in one
    vectorised pass, and the buffer grows to four times the live entries when they would still
    fill half of it: memory stays within four times the total length of the live episodes however
    many episodes have been run, and a compaction comes at most every (capacity / 2) entries.
    """

    FIELDS = ("agent", "viewpoint", "heading", "elevation")

    def __init__(self, batch: int) -> None:
        capacity = 16 * batch
        self.agent = np.empty(capacity, dtype=np.int64)
        self.viewpoint = np.empty(capacity, dtype=np.int64)
        self.heading = np.empty(capacity, dtype=np.float64)
        self.elevation = np.empty(capacity, dtype=np.float64)
        self.first = np.zeros(batch, dtype=np.int64)
        self.size = 0

    def start(self, agents: np.ndarray, viewpoint: np.ndarray, heading: np.ndarray, elevation: np.ndarray) -> None:
        """Begin new episodes of ``agents`` at the given poses; their older entries become dead."""
        self.first[agents] = self.size  # past every entry: a compaction in append drops the old episodes
        self.append(agents, viewpoint, heading, elevation)
        self.first[agents] = np.arange(self.size - len(agents), self.size)

    def append(self, agents: np.ndarray, viewpoint: np.ndarray, heading: np.ndarray, elevation: np.ndarray) -> None:
        """Log one pose for each of ``agents`` (the other arrays hold the values of those agents)."""
        n, m = self.size, len(agents)
        if n + m > len(self.agent):
            n = self._compact(m)
        self.agent[n : n + m] = agents
        self.viewpoint[n : n + m] = viewpoint
        self.heading[n : n + m] = heading
        self.elevation[n : n + m] = elevation
        self.size = n + m

    def episodes(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions of the live entries ordered by agent, then time; and each agent's entry count."""
        agent = self.agent[: self.size]
        live = np.flatnonzero(np.arange(self.size) >= self.first[agent])
        order = live[np.argsort(agent[live], kind="stable")]
        return order, np.bincount(agent[live], minlength=len(self.first))

    def _compact(self, extra: int) -> int:
        """Drop dead entries (growing the buffer if still over half full with ``extra`` more); the new size."""
        keep = np.flatnonzero(np.arange(self.size) >= self.first[self.agent[: self.size]])
        self.first = np.searchsorted(keep, self.first)  # each first entry is live, so found exactly
        live = len(keep)
        capacity = len(self.agent)
        if 2 * (live + extra) > capacity:
            capacity = 4 * (live + extra)
        for name in self.FIELDS:
            old = getattr(self, name)
            new = old if capacity == len(old) else np.empty(capacity, dtype=old.dtype)
            new[:live] = old[keep]
            setattr(self, name, new)
        self.size = live
        return live
