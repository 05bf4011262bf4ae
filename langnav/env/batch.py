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
visited flags and trajectories are per agent, and a restart overwrites the agent's old episode, so
memory stays within B × twice the longest live episode over any number of partial resets. Invalid
actions raise :class:`~langnav.errors.InvalidActionError`; ``action_mask`` says which actions are
valid.

Arguments are checked as Gymnasium's ``Discrete`` checks an action: actions, viewpoints and goals
must be integers (integral floats are accepted, 0.7 is an error rather than STOP) within range, one
per agent; headings must be finite and elevations within ±90°. Each failure is one
:class:`~langnav.errors.InvalidActionError` (actions) or
:class:`~langnav.errors.InvalidArgumentError` (everything else) naming the argument, the agent, the
value and the valid range. The checks are a few reductions over the batch; an int64 action array,
what a policy hands over, skips the conversion entirely.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from langnav.env.known_graph import ConcatPairs, PairTable, neighbour_beyond_table
from langnav.env.seen_beyond import SeenPairTable
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.world import World
from langnav.world.geometry import ANGLE_STEP, NUM_VIEWS, heading_index, view_index, wrap_angle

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
MAX_ABS_ELEVATION = math.pi / 2
"""Largest elevation magnitude accepted (radians): straight up or straight down."""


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
    known_graph: bool = False
    """The building's navigation graph is known (the pre-explored setting): observations carry
    ``cand_beyond``, what lies beyond each candidate (:mod:`langnav.env.known_graph`)."""
    seen_beyond: bool = False
    """Observations carry ``cand_beyond`` with what lies beyond each candidate among the viewpoints
    visible from the current one (:mod:`langnav.env.seen_beyond`; after the known-graph features
    when both are on)."""

    def __post_init__(self) -> None:
        if self.action_space not in ("panoramic", "low_level"):
            raise ValueError(f"action_space must be 'panoramic' or 'low_level', not {self.action_space!r}")


def _beyond_pairs(world: World, config: EnvConfig) -> PairTable | ConcatPairs | None:
    """The pair table(s) behind ``cand_beyond`` that ``config`` asks for, or None."""
    tables = ([PairTable(world)] if config.known_graph else []) + ([SeenPairTable(world)] if config.seen_beyond else [])
    return None if not tables else tables[0] if len(tables) == 1 else ConcatPairs(tables)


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
        self._pairs = _beyond_pairs(world, self.config)
        self._beyond = neighbour_beyond_table(world, self._pairs) if self._pairs is not None else None
        # Random gathers from per-viewpoint tables dominate a step, so the tables are kept small
        # (views fit in one byte) and what a panoramic move sets is one record per (viewpoint, slot).
        self._cand_view = np.where(mask, view_index(world.nbr_heading, world.nbr_elevation), -1).astype(np.int8)
        # Visited flags: a (B, W) table over scan-local viewpoint indices, W = the largest scan.
        self._visit_width = int(world.sizes.max())
        self._scan_offset = world.offsets[world.scan_of]  # per global viewpoint
        heading = world.nbr_heading.astype(np.float64).ravel()
        self._move = np.empty(heading.size, dtype=_MOVE_RECORD)
        self._move["viewpoint"] = world.neighbours.ravel()
        self._move["heading"] = heading
        self._move["rotation"] = _rotation(heading)
        self._move["view"] = view_index(heading, 0.0)
        self._half_hfov = math.radians(self.config.hfov_deg) / 2
        self._half_vfov = math.radians(self.config.vfov_deg) / 2
        self.batch_size = 0
        self._stale = False  # state changed since the last observe (step / reset_agents with observe=False)
        self._static = frozenset(vars(self)) - {"batch_size", "_stale"} | {"_static"}  # what state_dict leaves out

    # ----- episode control ----------------------------------------------------------------
    def reset(self, viewpoints: np.ndarray, headings: np.ndarray | None = None, elevations: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Start one episode per agent at global ``viewpoints`` with the given headings (radians)."""
        vp = integer_array(viewpoints, "reset: viewpoints", InvalidArgumentError).ravel()
        if vp.size == 0:
            raise InvalidArgumentError("reset: viewpoints is empty; reset needs at least one agent")
        b = len(vp)
        rows = np.arange(b)
        vp, head, elev = self._start_poses(rows, vp, headings, elevations, "reset")
        if b != self.batch_size:  # per-agent tables are kept for the next reset of the same batch size
            self._visited = np.zeros(b * self._visit_width, dtype=bool)
            self._visit_shift = np.zeros((b, self.max_candidates), dtype=np.int64)
            self._trajectories = _Trajectories(b)
        else:
            self._visited.fill(False)
        self.batch_size = b
        self._rows = rows
        self.viewpoint, self.heading, self.elevation = vp.copy(), head, elev.copy()  # never alias the caller's arrays
        self.done = np.zeros(b, dtype=bool)
        self.steps = np.zeros(b, dtype=np.int64)
        self._rot = _rotation(head)
        self._view = view_index(head, elev)
        self._visit_base = rows * self._visit_width
        self._start_visits(rows, vp)
        self._trajectories.start(rows, vp, head, elev)
        return self.observe()

    def reset_agents(
        self,
        agents: np.ndarray,
        viewpoints: np.ndarray,
        headings: np.ndarray | None = None,
        elevations: np.ndarray | None = None,
        *,
        observe: bool = True,
    ) -> dict[str, np.ndarray] | None:
        """Start new episodes for ``agents`` (indices or a (B,) bool mask) while the others carry on.

        Those agents stand at global ``viewpoints`` (one per agent, in order) with the given
        headings and elevations (default 0), with ``done`` False, ``steps`` 0, nothing visited but
        the start and a trajectory that starts afresh. Returns the observation of the whole batch
        (new arrays: observations returned before keep their values); with ``observe=False``
        nothing, so that a loop that steps with ``observe=False`` too pays for one :meth:`observe`
        per step however many agents restart.
        """
        if self.batch_size == 0:
            raise InvalidArgumentError("reset_agents restarts agents of a running batch: call reset first")
        idx = self._agent_indices(agents)
        vp, head, elev = self._start_poses(idx, viewpoints, headings, elevations, "reset_agents")
        # New arrays rather than in-place writes: observations already returned keep their values.
        self.viewpoint = self.viewpoint.copy()
        self.heading = self.heading.copy()
        self.elevation = self.elevation.copy()
        self._view = self._view.copy()
        self.viewpoint[idx], self.heading[idx], self.elevation[idx] = vp, head, elev
        self._view[idx] = _LEVEL_VIEW + heading_index(head) if elevations is None else view_index(head, elev)
        self._rot[idx] = _rotation(head)
        self.done[idx] = False
        self.steps[idx] = 0
        self._visited.reshape(self.batch_size, self._visit_width)[idx] = False
        self._start_visits(idx, vp)
        self._trajectories.start(idx, vp, head, elev)
        self._stale = True
        return self.observe() if observe else None

    def _start_visits(self, agents: np.ndarray, vp: np.ndarray) -> None:
        """Mark the starts of ``agents`` visited (their rows already clear) and set their shifts.

        An agent stays in one scan for an episode, so the flag of global viewpoint g sits at
        ``g + shift`` with a per-agent ``shift = row start - scan offset``, kept (B, K) wide so that
        observe adds it without broadcasting.
        """
        shift = self._visit_base[agents] - self._scan_offset[vp]
        self._visit_shift[agents] = shift[:, None]
        self._visited[vp + shift] = True

    def _agent_indices(self, agents: np.ndarray) -> np.ndarray:
        """Distinct agent indices from an index array or a (B,) bool mask (a ValueError otherwise)."""
        a = np.asarray(agents)
        b = self.batch_size
        if a.dtype == bool:
            if a.shape != (b,):
                raise InvalidArgumentError(f"reset_agents: an agent mask needs shape ({b},), not {a.shape}")
            return np.flatnonzero(a)
        if a.size and a.dtype.kind not in "iu":
            raise InvalidArgumentError(f"reset_agents: agents must be integer indices or a bool mask, not {a.dtype}")
        a = a.astype(np.int64).ravel()
        try:
            counts = np.bincount(a, minlength=b)  # raises on negative indices
        except ValueError:
            counts = np.zeros(b + 1)
        if len(counts) > b:
            raise InvalidArgumentError(f"reset_agents: agent {a[np.argmax((a < 0) | (a >= b))]} is not in the batch (agents 0..{b - 1})")
        if a.size and counts.max() > 1:
            raise InvalidArgumentError(f"reset_agents: agent {np.argmax(counts > 1)} is given more than once")
        return a

    def _start_poses(
        self, agents: np.ndarray, viewpoints: np.ndarray, headings: np.ndarray | None, elevations: np.ndarray | None, what: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validated (viewpoint, heading in [0, 2π), elevation) arrays of new episodes of ``agents``."""
        n, last = len(agents), self.world.num_viewpoints - 1
        vp = integer_array(viewpoints, f"{what}: viewpoints", InvalidArgumentError).ravel()
        if len(vp) != n:
            raise InvalidArgumentError(f"{what}: {len(vp)} viewpoints for {n} agents")
        if n and (vp.min() < 0 or vp.max() > last):
            i = int(np.argmax((vp < 0) | (vp > last)))
            raise InvalidArgumentError(f"{what}: agent {agents[i]}: viewpoint index {vp[i]} is not in 0..{last}")
        head = np.zeros(n) if headings is None else _float_array(headings, f"{what}: headings").ravel()
        elev = np.zeros(n) if elevations is None else _float_array(elevations, f"{what}: elevations").ravel()
        if head.shape != (n,) or elev.shape != (n,):
            raise InvalidArgumentError(f"{what}: headings and elevations need one value per agent ({n})")
        # (a sum is the cheapest test; only a non-finite sum, or overflow of huge values, looks closer)
        with np.errstate(over="ignore"):  # (finite headings near 1e308 may overflow the sum: no warning)
            total = head.sum() if n and headings is not None else 0.0
        if n and headings is not None and not math.isfinite(total) and not np.isfinite(head).all():
            i = int(np.argmax(~np.isfinite(head)))
            raise InvalidArgumentError(f"{what}: agent {agents[i]}: heading {head[i]} is not a finite number of radians")
        if n and elevations is not None and not np.abs(elev).max() <= MAX_ABS_ELEVATION:  # (NaN fails too)
            i = int(np.argmax(~(np.abs(elev) <= MAX_ABS_ELEVATION)))
            raise InvalidArgumentError(
                f"{what}: agent {agents[i]}: elevation {elev[i]} is not within -pi/2..pi/2 radians"
            )
        return vp, np.mod(head, 2 * math.pi), elev

    def step(self, actions: np.ndarray, *, observe: bool = True) -> tuple[dict[str, np.ndarray] | None, np.ndarray, np.ndarray]:
        """Apply one action per agent; returns (observation, terminated, truncated) for this step.

        ``terminated`` marks agents that chose STOP now, ``truncated`` those that hit
        ``max_steps`` now. Agents that ended earlier must be given STOP or ``IGNORE`` (-1). With
        ``observe=False`` the observation is None (call :meth:`observe` once restarts are done).
        """
        a = actions
        if not (isinstance(a, np.ndarray) and a.dtype == np.int64):  # the int64 array of a policy skips this
            a = integer_array(actions, "step: actions", InvalidActionError)
        if a.shape != (self.batch_size,) or not self.batch_size:
            if not self.batch_size:
                raise InvalidActionError("step before reset: call reset(viewpoints) first")
            raise InvalidActionError(f"step: expected {self.batch_size} actions (one per agent), got shape {a.shape}")
        if self._stale and self.config.action_space == "low_level":
            self.observe()  # FORWARD's targets belong to the current poses
        active = ~self.done
        if np.count_nonzero(self.done):  # (count_nonzero costs a fraction of .any() on small arrays)
            ended_bad = self.done & (a != STOP) & (a != IGNORE)
            if np.count_nonzero(ended_bad):
                i = int(np.argmax(ended_bad))
                raise InvalidActionError(f"agent {i}: episode already ended, action must be STOP (0) or -1, got {a[i]}")
        if self.config.action_space == "panoramic":
            moved = self._step_panoramic(a, active)
        else:
            moved = self._step_low_level(a, active)
        stopped = active & (a == STOP)
        self.steps += active
        if self.config.max_steps is None:
            truncated = np.zeros(self.batch_size, dtype=bool)
            self.done |= stopped
        else:
            truncated = active & ~stopped & (self.steps >= self.config.max_steps)
            self.done |= stopped | truncated
        self._record(moved)
        self._stale = True
        return (self.observe() if observe else None), stopped, truncated

    def _record(self, moved: np.ndarray) -> None:
        """Mark every agent's viewpoint visited and record the pose of those that ``moved`` (or turned)."""
        self._visited[self.viewpoint + self._visit_shift[:, 0]] = True
        self._trajectories.append(moved, self.viewpoint, self.heading, self.elevation)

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
        self._apply_moves(move, self.viewpoint * self.max_candidates + np.maximum(a - 1, 0))
        return move

    def _apply_moves(self, move: np.ndarray, records: np.ndarray) -> None:
        """Agents ``move`` take the panoramic move records ``records`` (viewpoint * K + slot): stand
        at the neighbour, face it, level the view."""
        to = np.take(self._move, records)
        self.viewpoint = np.where(move, to["viewpoint"], self.viewpoint)
        self.heading = np.where(move, to["heading"], self.heading)
        self.elevation = np.where(move, 0.0, self.elevation)
        self._rot = np.where(move, to["rotation"], self._rot)
        self._view = np.where(move, to["view"], self._view)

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
        ``panorama`` (B, 36, D) when the env has features and ``config.panorama`` is set;
        ``cand_beyond`` (B, K, 5 per source) with ``config.known_graph`` and / or ``config.seen_beyond``.
        """
        if not self.batch_size:
            raise InvalidArgumentError("observe before reset: call reset(viewpoints) first")
        self._stale = False
        vp = self.viewpoint
        f = self._neighbour_features(vp)
        cand_vp = np.take(self.world.neighbours, vp, axis=0)
        cand_mask = cand_vp >= 0
        # empty slots (-1) land anywhere in range (clip), hence the mask
        visited = np.take(self._visited, cand_vp + self._visit_shift, mode="clip") & cand_mask
        obs = {
            "viewpoint": vp,
            "heading": self.heading,
            "elevation": self.elevation,
            "view_index": self._view,
            "cand_viewpoint": cand_vp,
            "cand_mask": cand_mask,
            "cand_visited": visited,
            "cand_features": f,
            "cand_view": np.take(self._cand_view, vp, axis=0).astype(np.int64),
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
            self._forward_target = np.where(in_view.any(axis=1), cand_vp[self._rows, best], -1)
            am = self._low_level_mask()
        obs["action_mask"] = am
        if self._beyond is not None:
            obs["cand_beyond"] = np.take(self._beyond, vp, axis=0)
        if self.features is not None and self.config.panorama:
            obs["panorama"] = np.take(self.features, vp, axis=0)
        return obs

    def _neighbour_features(self, vp: np.ndarray) -> np.ndarray:
        """(B, K, CANDIDATE_DIM) features of the neighbours of ``vp`` in each agent's frame: the
        static table turned by the agent's heading (and elevation)."""
        f = np.take(self._cand_static, vp, axis=0)
        z = f.view(np.complex64)  # (B, K, 3): heading pair, elevation pair, (distance, degree)
        z[..., 0] *= self._rot[:, None]
        if np.count_nonzero(self.elevation):
            z[..., 1] *= _rotation(self.elevation)[:, None]
        return f

    # ----- shared navigation helpers -------------------------------------------------------
    def shortest_path_actions(self, goals: np.ndarray) -> np.ndarray:
        """The teacher's action per agent towards global ``goals``: STOP at the goal, else the next hop.

        Low-level: FORWARD when the next hop is the forward target, else look towards its elevation,
        else turn towards its heading. Ended agents get -1.
        """
        goals = self._goals(goals)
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

    def _goals(self, goals: np.ndarray) -> np.ndarray:
        """Validated global goal indices, one per agent, each in the scan its agent stands in."""
        if not self.batch_size:
            raise InvalidArgumentError("shortest_path_actions before reset: call reset(viewpoints) first")
        g = integer_array(goals, "shortest_path_actions: goals", InvalidArgumentError)
        b, last = self.batch_size, self.world.num_viewpoints - 1
        if g.shape != (b,):
            raise InvalidArgumentError(f"shortest_path_actions: expected {b} goals (one per agent), got shape {g.shape}")
        if g.min() < 0 or g.max() > last:
            i = int(np.argmax((g < 0) | (g > last)))
            raise InvalidArgumentError(f"shortest_path_actions: agent {i}: goal index {g[i]} is not in 0..{last}")
        other = self.world.scan_of[g] != self.world.scan_of[self.viewpoint]
        if other.any():
            i = int(np.argmax(other))
            raise InvalidArgumentError(
                f"shortest_path_actions: agent {i} at {self._where(i)}: goal index {g[i]} is in another scan "
                f"({self.world.scan_name_of(int(g[i]))}, indices {self._scan_range(int(g[i]))}); "
                f"goals of this agent are {self._scan_range(int(self.viewpoint[i]))}"
            )
        return g

    def _scan_range(self, g: int) -> str:
        s = int(self.world.scan_of[g])
        lo = int(self.world.offsets[s])
        return f"{lo}..{lo + int(self.world.sizes[s]) - 1}"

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
    def state_dict(self) -> dict[str, Any]:
        """Every agent's episode state (poses, step counts, visited flags, trajectories): plain
        values and numpy arrays, for exact resume. Tables built from the world are left out."""
        state = {k: v for k, v in vars(self).items() if k not in self._static}
        if "_trajectories" in state:
            state["_trajectories"] = dict(vars(state["_trajectories"]))
        return copy.deepcopy(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into an env built on the same world and config."""
        state = copy.deepcopy(state)
        unknown = set(state) & self._static
        if unknown:
            raise InvalidArgumentError(f"env state_dict: {sorted(unknown)} are built from the world, not episode state")
        trajectories = state.pop("_trajectories", None)
        vars(self).update(state)
        if trajectories is not None:
            self._trajectories = _Trajectories.__new__(_Trajectories)
            vars(self._trajectories).update(trajectories)

    def trajectory_indices(self) -> list[np.ndarray]:
        """Per agent, the global viewpoints of its current episode, start first (one entry per action taken)."""
        self._require_started("trajectory_indices")
        vps, _, _, length = self._trajectories.episodes()
        return np.split(vps, np.cumsum(length)[:-1])

    def trajectory_poses(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per agent, (global viewpoints, headings) of its current episode, start first."""
        self._require_started("trajectory_poses")
        vps, heads, _, length = self._trajectories.episodes()
        cut = np.cumsum(length)[:-1]
        return list(zip(np.split(vps, cut), np.split(np.asarray(heads, np.float64), cut)))

    def trajectories(self) -> list[list[list]]:
        """Per agent, its current episode in the R2R results format ``[[viewpoint, heading, elevation], ...]``."""
        self._require_started("trajectories")
        vps, heads, elevs, length = self._trajectories.episodes()
        ids = self.world.viewpoint_ids(vps)
        heads, elevs = heads.tolist(), elevs.tolist()
        ends = np.cumsum(length).tolist()
        return [[list(t) for t in zip(ids[lo:hi], heads[lo:hi], elevs[lo:hi])] for lo, hi in zip([0, *ends[:-1]], ends)]

    def _require_started(self, what: str) -> None:
        if not self.batch_size:
            raise InvalidArgumentError(f"{what} before reset: call reset(viewpoints) first")

    def _where(self, i: int) -> str:
        g = int(self.viewpoint[i])
        return f"{self.world.scan_name_of(g)}/{self.world.viewpoint_id(g)}"


_LEVEL_VIEW = int(view_index(0.0, 0.0))
"""View index of heading 0 at elevation 0: ``_LEVEL_VIEW + heading_index(h)`` is the level view at h."""

_MOVE_RECORD = np.dtype([("viewpoint", np.int64), ("heading", np.float64), ("rotation", np.complex64), ("view", np.int64)])
"""The pose after a panoramic move to a (viewpoint, slot): the neighbour, the heading facing it,
that heading as :func:`_rotation` and the view index at elevation 0."""


def action_index(action, n: int) -> int:
    """``action`` as an index of ``Discrete(n)``; an InvalidActionError unless it is one
    (integral floats and 0-d arrays pass; 0.7, NaN, booleans, strings and arrays do not)."""
    if isinstance(action, (bool, np.bool_)):
        raise InvalidActionError(f"action must be an integer in 0..{n - 1}, not the boolean {action!r}")
    if isinstance(action, (int, np.integer)):
        a = int(action)
    else:
        arr = np.asarray(action) if isinstance(action, (float, np.floating, np.ndarray)) else None
        if arr is None or arr.shape != ():
            shape = f"an array of shape {arr.shape}" if arr is not None else type(action).__name__
            raise InvalidActionError(f"action must be one integer in 0..{n - 1}, not {shape} ({action!r:.60})")
        try:
            a = int(integer_array(arr, "action", InvalidActionError))
        except InvalidActionError as err:
            raise InvalidActionError(f"{err}; valid actions are 0..{n - 1}") from None
    if not 0 <= a < n:
        raise InvalidActionError(f"action {a} is outside the action space Discrete({n}): valid actions are 0..{n - 1}")
    return a


def integer_array(values, what: str, error: type[Exception] = InvalidArgumentError) -> np.ndarray:
    """``values`` as an int64 array; ``error`` naming ``what`` unless every value is an integer.

    Integer arrays pass; floats pass when integral (2.0, not 0.7, NaN or inf), as a float array
    holding indices is common; booleans, strings and other objects are refused.
    """
    if isinstance(values, np.ndarray) and values.dtype == np.int64:
        return values
    a = np.asarray(values)
    kind = a.dtype.kind
    if kind in "iu":
        if kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
            raise error(f"{what}: value {a.max()} is out of range")
        return a.astype(np.int64, copy=False)
    if kind == "f":
        if not a.size:
            return a.astype(np.int64)
        with np.errstate(invalid="ignore"):
            frac = np.mod(a, 1.0)  # NaN for NaN and inf
        bad = ~(frac == 0) | (np.abs(a) > 2.0**62)
        if bad.any():
            i = np.unravel_index(int(np.argmax(bad)), a.shape) if a.ndim else ()
            where = f"[{', '.join(map(str, i))}]" if a.ndim else ""
            raise error(f"{what}{where} = {a[i].item()!r} is not an integer")
        return a.astype(np.int64)
    if a.size == 0 and kind != "b":  # [] has dtype float64 already; this is e.g. an empty object array
        return a.astype(np.int64)
    name = {"b": "booleans", "U": "strings", "S": "bytes", "c": "complex numbers", "O": "Python objects"}.get(kind, str(a.dtype))
    raise error(f"{what} must be integers, not {name} ({_short(values)})")


def _float_array(values, what: str) -> np.ndarray:
    """``values`` as a float64 array; an :class:`InvalidArgumentError` naming ``what`` if they are not numbers."""
    a = np.asarray(values)
    if a.dtype.kind not in "iuf":
        raise InvalidArgumentError(f"{what} must be numbers (radians), not {_short(values)}")
    return a.astype(np.float64, copy=False)


def _short(values) -> str:
    text = repr(values)
    return text if len(text) <= 60 else text[:57] + "..."


def _rotation(angle: np.ndarray) -> np.ndarray:
    """``exp(-i·angle)`` as complex64: multiplying a (cos, sin) pair by it subtracts ``angle``."""
    return np.exp(-1j * angle).astype(np.complex64)


class _Trajectories:
    """Each agent's current episode as a column of (T, B) tables of viewpoint, heading and elevation.

    Agent b's episode is column b up to ``length[b]``. Recording writes every agent's pose at its
    own length and advances the length of those that moved; a restart sets an agent's length back,
    so a step costs the same however many episodes have been run and nothing old piles up. (Time
    major: agents at similar lengths write into the same few rows, which keeps the writes in
    cache.) T doubles when a live episode outgrows it and shrinks when the live episodes are much
    shorter, so memory stays within B × twice the longest live episode.
    """

    MIN_CAPACITY = 32

    def __init__(self, batch: int) -> None:
        self.length = np.zeros(batch, dtype=np.int64)
        self._agents = np.arange(batch)
        self._bound = 0  # an upper bound of length.max(), so the capacity check is rarely a reduction
        self._resize(self.MIN_CAPACITY)

    def start(self, agents: np.ndarray, viewpoint: np.ndarray, heading: np.ndarray, elevation: np.ndarray) -> None:
        """Begin new episodes of ``agents`` at the given poses (values for those agents only)."""
        self.viewpoint[0, agents] = viewpoint
        self.heading[0, agents] = heading
        self.elevation[0, agents] = elevation
        self.length[agents] = 1
        self._bound = max(self._bound, 1)

    def append(self, moved: np.ndarray, viewpoint: np.ndarray, heading: np.ndarray, elevation: np.ndarray) -> None:
        """Record the pose of every agent that ``moved`` (whole-batch arrays)."""
        if self._bound >= len(self.viewpoint):
            self._fit()
        flat = self.length * len(self.length) + self._agents  # agents that did not move write past their end, harmlessly
        np.put(self.viewpoint, flat, viewpoint)
        np.put(self.heading, flat, heading)
        np.put(self.elevation, flat, elevation)
        self.length += moved
        self._bound += 1

    def episodes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Viewpoints, headings and elevations of every live entry, agent by agent in time order; and the lengths."""
        live = np.arange(len(self.viewpoint))[None, :] < self.length[:, None]  # (B, T)
        return self.viewpoint.T[live], self.heading.T[live], self.elevation.T[live], self.length

    def _fit(self) -> None:
        """Make room for one more entry per agent: double T if needed, shrink it if far too long."""
        self._bound = int(self.length.max())
        capacity = len(self.viewpoint)
        if self._bound >= capacity:
            self._resize(2 * capacity)
        elif 4 * self._bound < capacity and capacity > self.MIN_CAPACITY:
            self._resize(max(self.MIN_CAPACITY, 2 * self._bound))

    def _resize(self, capacity: int) -> None:
        for name, dtype in (("viewpoint", np.int64), ("heading", np.float64), ("elevation", np.float64)):
            table = np.zeros((capacity, len(self.length)), dtype=dtype)
            old = getattr(self, name, table[:0])
            table[: len(old)] = old[:capacity]
            setattr(self, name, table)
