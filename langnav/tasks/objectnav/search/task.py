"""Object search ("find a toilet") trained with PPO / DD-PPO: ``langnav train objectnav`` / ``langnav eval objectnav``.

Episodes, success viewpoints and metrics: :mod:`langnav.tasks.objectnav.search.data` and
:mod:`~langnav.tasks.objectnav.search.metrics` (success = STOP at a viewpoint that sees an instance of
the goal category within the success distance; a walk cut by the step limit fails).

**Inputs** (``task.inputs``; the detector ``task.detector``: ``gt`` or ``noisy``,
:mod:`~langnav.tasks.objectnav.search.detector`). Each candidate carries the env's relative geometry, the
visited flag and the features of the view it lies in: the geometry of that view (surface shares,
door gaps, depth histogram, mean and minimum depth — 15 values), the proximity ``1 / (1 + d)`` of
the nearest detection of the goal in that view (``d`` its depth reading; 0 when none: the graph's
stand-in for the depth image under a goal mask) and

* ``goalseg`` — the detector's share of the goal category in that view (one value), or
* ``full`` — the detector's share of every category.

The goal vector is the goal's one-hot over the goal vocabulary (the house set's categories, then
THDA's inserted ones, so a pre-trained model fine-tunes unchanged; its embedding is the policy's
first layer), the pose relative to the start (offset in the start's frame / 10 m, cos and sin of
the turn since), whether the goal has been detected yet, its largest share in the current panorama
and the largest proximity of a detection of it there.

Goals are slots of :class:`~langnav.tasks.objectnav.search.goals.GoalTables`: the house set's categories,
then the objects THDA inserts (:mod:`~langnav.tasks.objectnav.search.thda`; the ``thda`` data of a stage,
goalseg inputs only). ``--thda`` pre-trains on those for half the env steps and fine-tunes on the
houses' own objects for the rest.

**Rewards** (named terms, weights ``task.rewards``; ``task.reward`` picks a recipe of
:data:`~langnav.tasks.objectnav.search.config.RECIPES`): ``slack`` 1 per step; ``success`` 1 on a successful STOP; ``progress`` the metres of
geodesic distance to the nearest success viewpoint gained; ``progress_after_seen`` the same once the
goal has been detected; ``exploration`` the growth of the share of the house seen
(:mod:`~langnav.tasks.objectnav.search.coverage`); ``exploration_until_seen`` the same until the goal is
first detected; ``goal_seen`` 1 at that moment; ``largest_goal_box`` the goal's largest detected
image share in the panorama when it exceeds every earlier one of the episode (RTNet's box-area
reward); ``idle`` 1 on a step that neither succeeds nor pays ``largest_goal_box``. The goal counts as seen when its share of a view
of the current panorama exceeds ``task.seen_share`` (3 %). For the reward terms the ground-truth
goal segmentation decides, as in the reference (``task.goal_seen_from: truth``, a signal of
training only); ``detector`` lets the agent's own detections decide, so that a false detection
can end the exploration phase (every run before 2026-12-25). ExploreTillSeen is
``slack −0.01, exploration_until_seen 25, goal_seen 3, progress_after_seen 1, success 10``.

Training episodes restart per agent as they end and carry over between collects; the ones in flight
are part of ``last.pt`` (:meth:`ObjectNavTask.state_dict`), so ``--resume`` continues them exactly.
Evaluation runs the split's episodes greedily.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from langnav.world.houses.priors import resolve_priors
from langnav.env import CANDIDATE_DIM, STOP, BatchNavEnv, EnvConfig
from langnav.errors import LangnavError
from langnav.models.policy import CandidatePolicy
from langnav.models.scene_graph import NODE_FEATURES
from langnav.tasks.base import EpisodeView, Rollout, Task, register_task
from langnav.tasks.runner import Decider, decided, run_episodes
from langnav.tasks.hooks import INPUT_FILES
from langnav.tasks.measures import StepMeasures, rewards
from langnav.tasks.objectnav.search.config import OPTION_RULES, RECIPES, SEARCH_TERMS, ObjectNavConfig
from langnav.tasks.objectnav.search.coverage import Coverage, visibility
from langnav.tasks.objectnav.search.data import ObjectNavData, ObjectNavEpisode, build_episodes
from langnav.tasks.objectnav.search.detector import detected_distances, noisy_detections, true_detections, true_distances
from langnav.tasks.objectnav.search.goals import GoalTables, InsertedGoals
from langnav.tasks.objectnav.search.metrics import objectnav_metrics
from langnav.tasks.objectnav.search.thda import INSERTED_CATEGORIES
from langnav.tasks.stages import StageConfig
from langnav.world.config import synth_config
from langnav.world.houses.perception import MAX_DEPTH_M
from langnav.world.houses.synth import SynthData

GEOMETRY_DIM = 15
"""Per-view geometry values (surfaces, door gaps, depth histogram, mean and minimum depth)."""
BASELINES = {
    "random": "a random walk that STOPs once the detector reports the goal in its panorama (above task.seen_share)",
    "random_near": "a random walk that STOPs once the detector reports the goal within the success distance",
    "oracle": "the shortest path to the nearest success viewpoint, then STOP",
}
"""The agents of ``langnav eval objectnav --agent``."""


@register_task
class ObjectNavTask(Task[ObjectNavConfig]):
    """Object search trained on-policy (see the module docstring)."""

    name = "objectnav"
    description = 'object search ("find a toilet") on the procedural houses, trained with PPO / DD-PPO'
    eval_help = "evaluate an object-search checkpoint (SR, SPL, SoftSPL, DTS)"
    eval_commands = "langnav.tasks.objectnav.commands"
    config_class = ObjectNavConfig
    option_rules = OPTION_RULES

    def __init__(self, config: ObjectNavConfig | None = None) -> None:
        super().__init__(config)
        self.data: ObjectNavData | None = None
        self._live: dict[str, Any] | None = None

    # ----- data ---------------------------------------------------------------------------------
    def build_search_data(self, synth) -> ObjectNavData:
        """The episodes of every split, the categories, the success viewpoints and the houses of
        each split (``data.*``)."""
        return build_episodes(synth, self.config.data)

    def setup(self, run_dir: Path | None) -> None:
        """Houses, episodes, success table, per-view geometry and detections, visibility tables."""
        from langnav.features.procedural import ProceduralFeatures
        from langnav.world.houses.priors import load_priors

        cfg = self.config
        priors = load_priors(cfg.world.priors)
        synth = self.build_houses()
        self.data = self.build_search_data(synth)
        self.world = world = synth.world
        self.categories = self.data.categories
        self.cat_index = {c: k for k, c in enumerate(self.categories)}
        store = ProceduralFeatures(synth.houses, priors)
        T = len(priors.room_types)
        used = {n for names in self.data.split_houses.values() for n in names}
        by_name = {h.name: h for h in synth.houses}
        geom = np.zeros((world.num_viewpoints, 36, GEOMETRY_DIM), np.float32)
        det = np.zeros((world.num_viewpoints, 36, len(priors.categories)), np.float32)
        far = np.full((world.num_viewpoints, 36, len(priors.categories)), np.inf, np.float32)
        true_det = np.zeros_like(det) if cfg.task.goal_seen_from == "truth" else det
        tables: list[np.ndarray | None] = [None] * len(world.scans)
        view_depth: dict[str, np.ndarray] = {}  # (n, 36) mean depth (m) per view, per house
        for s, scan in enumerate(world.scans):
            if scan.name not in used:
                continue
            rows = slice(int(world.offsets[s]), int(world.offsets[s]) + scan.num_viewpoints)
            raw = store.raw(scan.name)
            geom[rows] = raw[..., T : T + GEOMETRY_DIM]
            house = by_name[scan.name]
            view_depth[scan.name] = geom[rows, :, 13] * MAX_DEPTH_M
            truth = true_detections(raw, priors)
            dist = true_distances(house, store.boxes(scan.name), priors)
            if cfg.task.detector == "gt":
                det[rows], far[rows] = truth, dist
            else:
                det[rows] = noisy_detections(house, truth, cfg.task.detector_settings, priors)
                far[rows] = detected_distances(house, truth, det[rows], dist, view_depth[scan.name], cfg.task.detector_settings)
            if cfg.task.goal_seen_from == "truth":
                true_det[rows] = truth
            tables[s] = visibility(house, frustum=cfg.task.coverage == "frustum")
        keep = [list(priors.categories).index(c) for c in self.categories] if list(self.categories) != list(priors.categories) else slice(None)
        self.geometry, self.detections = geom, np.ascontiguousarray(det[..., keep])
        self.proximity = np.ascontiguousarray(1.0 / (1.0 + far[..., keep]))  # 0 where nothing is detected
        self.success_table = self.data.success_table()
        self.dts_table, self.near_table = self._goal_tables()
        self.vocabulary = list(self.categories) + list(INSERTED_CATEGORIES)
        for i, st in enumerate(cfg.train.stages):
            if st.loop != "supervised" and st.data not in ("train", "thda"):
                raise LangnavError(f"train.stages[{i}] ({st.name}): objectnav has no training data {st.data!r}; available: train, thda")
        self.splits = dict(self.data.episodes)
        inserted = seen_inserted = InsertedGoals.empty()
        if any(st.data == "thda" for st in cfg.train.stages):
            if cfg.task.inputs != "goalseg":
                raise LangnavError(f"THDA (a stage with data 'thda') needs task.inputs goalseg, not {cfg.task.inputs!r}: inserted categories have no channel of their own in the full inputs")
            from langnav.tasks.objectnav.search.thda import build_inserted

            train = self.data.split_houses["train"]
            parts, self.splits["thda"], _ = build_inserted(
                [by_name[n] for n in train], world, priors, {n: view_depth[n] for n in train}, vocabulary=self.vocabulary, data=cfg.data, thda=cfg.thda,
                detector=None if cfg.task.detector == "gt" else cfg.task.detector_settings,
            )
            inserted = InsertedGoals.stack(parts)
            seen_inserted = InsertedGoals.stack([{**part, "share": part["true_share"]} for part in parts])
        self.goals = GoalTables(self.detections, self.proximity, self.success_table, self.dts_table, self.near_table, inserted)
        if cfg.task.goal_seen_from == "truth":  # the inserted goals' too: their shares before the detector's noise
            self.seen_goals = GoalTables(np.ascontiguousarray(true_det[..., keep]), self.proximity, self.success_table, self.dts_table, self.near_table, seen_inserted)
        else:
            self.seen_goals = self.goals
        self.coverage_tables = tables
        self.room_types = list(priors.room_types)
        self._scene_nodes(synth.houses, store, used)
        if cfg.model.graph != "none" and "thda" in self.splits:
            raise LangnavError(f"model.graph {cfg.model.graph!r} with THDA: inserted objects have no detection nodes; train the scene-graph policy without --thda")
        self.env_config = EnvConfig(action_space=cfg.task.action_space, max_steps=cfg.task.max_steps, panorama=False)

    def build_houses(self) -> SynthData:
        """The procedural houses of ``world`` and their split, generated as :meth:`setup` built them
        (the generator is deterministic: the failure analysis, the verifier and the REPL rebuild
        them rather than keep them in the task)."""
        from langnav.world.houses.synth import build_houses

        return build_houses(synth_config(self.config.world))

    def _scene_nodes(self, houses, store, used: set[str]) -> None:
        """The room type of every viewpoint (−1 outside the houses used); the detection nodes
        (:attr:`nodes`) are built on first use, as only scene-graph policies and the HZG read them."""
        w = self.world
        rooms = {r: k for k, r in enumerate(self.room_types)}
        self.viewpoint_room = np.full(w.num_viewpoints, -1, np.int64)
        self._node_houses = []
        by_name = {h.name: h for h in houses}
        for s, scan in enumerate(w.scans):
            if scan.name not in used:
                continue
            house, lo = by_name[scan.name], int(w.offsets[s])
            self.viewpoint_room[lo : lo + scan.num_viewpoints] = [rooms[house.room_type(i)] for i in range(scan.num_viewpoints)]
            self._node_houses.append((lo, house, store.boxes(scan.name)))
        self._nodes = None

    @property
    def nodes(self):
        """The detection nodes of every viewpoint (:class:`~langnav.tasks.objectnav.scene_graph.detections.NodeTable`,
        empty outside the houses used; built once)."""
        if self._nodes is None:
            from langnav.tasks.objectnav.scene_graph.detections import house_nodes, stack_tables

            index, seed = {c: k for k, c in enumerate(self.categories)}, self.config.task.detector_settings.seed
            parts = []
            for lo, house, boxes in self._node_houses:
                rows = slice(lo, lo + house.scan.num_viewpoints)
                parts.append((lo, house_nodes(house, boxes, self.detections[rows], self.proximity[rows], index, seed=seed)))
            self._nodes = stack_tables(parts, self.world.num_viewpoints)
        return self._nodes

    def episode_views(self, split: str) -> dict[str, EpisodeView]:
        """Each episode's goal category ("find a toilet"), with its success viewpoints as goals."""
        episodes = list(self.splits.get(split) or [])
        if not episodes:
            return {}
        _, slots, _ = self.episode_arrays(episodes)
        out = {}
        for e, slot in zip(episodes, slots.tolist()):
            s = self.world.scan_index(e.scan)
            lo, n = int(self.world.offsets[s]), int(self.world.sizes[s])
            success = self.goals.is_success(np.arange(lo, lo + n), np.full(n, slot))
            article = "an" if e.category[:1] in "aeiou" else "a"
            out[e.episode_id] = EpisodeView(f"find {article} {e.category}", (), tuple(self.world.viewpoint_ids(lo + np.flatnonzero(success))))
        return out

    def report_splits(self) -> list[str]:
        """test (the unseen test houses), evaluated once at the end with best.pt."""
        return [s for s in ("test",) if s in self.splits]

    def eval_splits(self) -> list[str]:
        """val_seen (training houses) and val_unseen (unseen houses)."""
        return ["val_seen", "val_unseen"]

    # ----- model and inputs ---------------------------------------------------------------------
    def view_dim(self) -> int:
        """Per-view features beyond geometry: the goal's proximity and its share (goalseg) or
        every category's share (full)."""
        return 2 if self.config.task.inputs == "goalseg" else 1 + len(self.categories)

    def build_model(self) -> nn.Module:
        """A fresh recurrent actor-critic (with the scene-graph encoder of ``model.graph``)."""
        cfg = dataclasses.replace(self.config.model, action_space=self.config.task.action_space)
        dims = (CANDIDATE_DIM + 1 + GEOMETRY_DIM + self.view_dim(), len(self.vocabulary) + 7)
        if cfg.graph == "none":
            return CandidatePolicy(cfg, *dims)
        from dataclasses import asdict

        from langnav.models.scene_graph import SceneGraphPolicy
        from langnav.tasks.objectnav.scene_graph.hzg import graph_arrays

        arrays = graph_arrays(self.scene_graph(), self.vocabulary, self.room_types, source=cfg.graph_source, fraction=cfg.hzg_fraction)
        return SceneGraphPolicy(cfg, *dims, **asdict(arrays), glove=self.category_vectors())

    def scene_graph(self) -> dict[str, Any]:
        """The HZG of ``model.hzg`` (or the one a checkpoint carries), checked against this task's
        categories and training houses, and a file also against its world and detector settings and
        today's code (a checkpoint's copy is what it was trained with)."""
        from langnav.tasks.objectnav.scene_graph.hzg import check_hzg, load_hzg

        graph, source, fresh = getattr(self, "_hzg", None), getattr(self, "_hzg_source", None), None
        if graph is None:
            path = self.config.model.hzg
            if not path:
                raise LangnavError(f"model.graph {self.config.model.graph!r} needs an HZG: build one with `langnav data hzg --out hzg.json` and give --set model.hzg=hzg.json")
            graph, source, fresh = load_hzg(path), str(path), self.config  # a file: built for this config by this code?
        check_hzg(graph, list(self.categories), list(self.data.split_houses["train"]), source, self.room_types, config=fresh)
        self._hzg, self._hzg_source = graph, source
        return graph

    def category_vectors(self) -> np.ndarray:
        """(vocabulary, 50) GloVe vector of every goal-vocabulary name (mean over its words)."""
        from langnav.text.embeddings import glove_package_vectors, name_vector

        vectors = glove_package_vectors()
        return np.stack([name_vector(c, vectors) for c in self.vocabulary]).astype(np.float32)

    def input_files(self) -> dict[str, Path]:
        """The prior table and a scene-graph policy's HZG file."""
        cfg = self.config
        files = {"world.priors": resolve_priors(cfg.world.priors)} if cfg.world.priors else {}
        if cfg.model.graph != "none" and cfg.model.hzg:
            files["model.hzg"] = Path(cfg.model.hzg)
        return files

    def check_inputs(self, extra: Any, file: str) -> None:
        """As every task's, except that a checkpoint carrying its HZG uses that copy, not the file."""
        if isinstance(extra, dict) and "hzg" in extra and isinstance(extra.get(INPUT_FILES), dict):
            extra = {**extra, INPUT_FILES: {k: v for k, v in extra[INPUT_FILES].items() if k != "model.hzg"}}
        super().check_inputs(extra, file)

    def checkpoint_extra(self) -> dict[str, Any]:
        """Categories and inputs (the input layout), and the HZG of a scene-graph policy."""
        extra = {"categories": list(self.categories), "inputs": self.config.task.inputs}
        if self.config.model.graph != "none":
            extra["hzg"] = self.scene_graph()
        return extra

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Same categories and inputs; a scene-graph checkpoint brings its HZG."""
        if list(extra.get("categories", [])) != list(self.categories):
            raise LangnavError(f"{file}: trained for other goal categories than this config's ({len(self.categories)})")
        if "hzg" in extra:
            from langnav.tasks.objectnav.scene_graph.hzg import validate_hzg

            validate_hzg(extra["hzg"], f"{file} (its HZG)")  # a checkpoint's HZG is checked as a file's is
            self._hzg, self._hzg_source = extra["hzg"], f"{file} (its HZG)"

    def goal_shares(self, viewpoints: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(B, 36) detected share of each agent's goal (slot) in each view of its viewpoint."""
        return self.goals.goal_share(viewpoints, goals) ** 2  # the detector reports sqrt(share)

    def inputs(self, obs: dict[str, np.ndarray], live: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Policy inputs: candidates with their view features, the goal vector, the masks."""
        vp, goals = obs["viewpoint"], live["goals"]
        views = np.maximum(obs["cand_view"], 0)
        mask = obs["cand_mask"]
        g = self.geometry[vp[:, None], views]
        near = self.goals.goal_proximity(vp, goals, views)[..., None]
        if self.config.task.inputs == "goalseg":
            v = self.goals.goal_share(vp, goals, views)[..., None]
        else:
            v = self.detections[vp[:, None], views]
        cand = np.concatenate([obs["cand_features"], obs["cand_visited"][..., None].astype(np.float32), g, near, v], -1) * mask[..., None]
        w = self.world
        delta = w.positions[vp] - w.positions[live["starts"]]
        c0, s0 = np.cos(live["start_heading"]), np.sin(live["start_heading"])
        fwd, right = delta[:, 0] * s0 + delta[:, 1] * c0, delta[:, 0] * c0 - delta[:, 1] * s0
        turn = obs["heading"] - live["start_heading"]
        onehot = np.zeros((len(vp), len(self.vocabulary)), np.float32)
        onehot[np.arange(len(vp)), self.goals.category(goals)] = 1.0
        here = self.goal_shares(vp, goals).max(1)
        closest = self.goals.goal_proximity(vp, goals).max(1)
        state = [fwd / 10.0, right / 10.0, np.cos(turn), np.sin(turn), live["seen"].astype(np.float64), here, closest]
        goal = np.concatenate([onehot, np.stack(state, 1).astype(np.float32)], 1)
        out = {
            "cand": torch.from_numpy(cand.astype(np.float32)),
            "cand_mask": torch.from_numpy(mask),
            "goal": torch.from_numpy(goal),
            "action_mask": torch.from_numpy(obs["action_mask"]),
        }
        if self.config.model.graph != "none":
            out.update(self.graph_inputs(vp, obs["heading"], goals, obs["cand_view"], mask))
        return out

    def graph_inputs(self, vp: np.ndarray, heading: np.ndarray, goals: np.ndarray, cand_view: np.ndarray, cand_mask: np.ndarray) -> dict[str, torch.Tensor]:
        """A scene-graph policy's inputs: each viewpoint's detection nodes (category, and share,
        proximity, box, heading relative to the agent as cos and sin, elevation), which of them lie
        in each candidate's heading sector (rows normalised), and the goal's vocabulary index."""
        from langnav.world.geometry import NUM_HEADINGS, VIEW_ELEVATIONS, VIEW_HEADINGS

        n = self.nodes
        cat, view = n.category[vp], n.view[vp]
        rel = VIEW_HEADINGS[view] - np.asarray(heading)[:, None]
        feat = np.concatenate([n.share[vp][..., None], n.proximity[vp][..., None], n.box[vp], np.cos(rel)[..., None], np.sin(rel)[..., None], VIEW_ELEVATIONS[view][..., None]], -1)
        present = cat >= 0
        feat = np.where(present[..., None], feat, 0.0)
        sector = (np.maximum(cand_view, 0) % NUM_HEADINGS)[:, :, None] == (view % NUM_HEADINGS)[:, None, :]
        w = (sector & present[:, None, :] & cand_mask[:, :, None]).astype(np.float32)
        w /= np.maximum(w.sum(-1, keepdims=True), 1.0)
        assert feat.shape[-1] == NODE_FEATURES
        return {
            "node_cat": torch.from_numpy(cat), "node_feat": torch.from_numpy(feat.astype(np.float32)), "node_cand": torch.from_numpy(w),
            "goal_cat": torch.from_numpy(self.goals.category(goals).astype(np.int64)),
        }

    # ----- episodes in progress -----------------------------------------------------------------
    def _goal_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, C) geodesic distance from every viewpoint to the nearest success viewpoint of each
        goal category in its house (inf where none), and that viewpoint (-1 where none)."""
        w = self.world
        dist = np.full((w.num_viewpoints, len(self.categories)), np.inf)
        near = np.full((w.num_viewpoints, len(self.categories)), -1, dtype=np.int64)
        for (s, g), vps in self.data.success.items():
            lo, n = int(w.offsets[s]), int(w.sizes[s])
            d = w.scans[s].distances[:, vps - lo]
            k = np.argmin(d, axis=1)
            dist[lo : lo + n, g] = d[np.arange(n), k]
            near[lo : lo + n, g] = vps[k]
        return dist, near

    def dts(self, viewpoints: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Geodesic distance from each viewpoint to the nearest success viewpoint of its goal."""
        return self.goals.distance(viewpoints, goals)

    def nearest_success(self, viewpoints: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The success viewpoint of each goal nearest each viewpoint (geodesic)."""
        return self.goals.nearest(viewpoints, goals)

    def is_success(self, viewpoints: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """(B,) bool: STOP at each viewpoint would find its goal (slot)."""
        return self.goals.is_success(viewpoints, goals)

    def episode_arrays(self, episodes: list[ObjectNavEpisode]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Start viewpoints, goal slots and start headings of ``episodes``."""
        return (
            np.array([e.start for e in episodes], np.int64),
            np.array([self.cat_index[e.category] if e.inserted < 0 else len(self.categories) + e.inserted for e in episodes], np.int64),
            np.array([e.heading for e in episodes], np.float64),
        )

    def begin_episodes(self, live: dict[str, Any], idx: np.ndarray, starts: np.ndarray, goals: np.ndarray, headings: np.ndarray) -> None:
        """(Re)start agents ``idx`` of ``live`` on new episodes."""
        live["starts"][idx], live["goals"][idx], live["start_heading"][idx] = starts, goals, headings
        live["dist"][idx] = live["start_dist"][idx] = self.dts(starts, goals)
        live["walked"][idx] = 0.0
        live["seen"][idx] = False
        live["reward_seen"][idx] = False
        live["best_box"][idx] = self.goal_shares(starts, goals).max(1)
        live["coverage"].reset(idx, starts, batch=len(live["goals"]), headings=headings)

    def episode_state(self, n: int) -> dict[str, Any]:
        """The per-agent state of ``n`` episodes that :meth:`inputs`, :meth:`step_rewards` and
        :meth:`begin_episodes` read and write (starts, goals, start headings, distances, metres
        walked, whether the goal was detected, its largest detected share so far, the coverage of
        the house)."""
        w = self.world
        return {
            "starts": np.zeros(n, np.int64), "goals": np.zeros(n, np.int64), "start_heading": np.zeros(n), "dist": np.zeros(n),
            "start_dist": np.zeros(n), "walked": np.zeros(n), "seen": np.zeros(n, bool), "reward_seen": np.zeros(n, bool), "best_box": np.zeros(n), "coverage": Coverage(self.coverage_tables, w.offsets, w.scan_of),
        }

    def _new_live(self, model: CandidatePolicy, n: int) -> dict[str, Any]:
        """:meth:`episode_state` plus the env and the policy's state, for training rollouts."""
        return {
            **self.episode_state(n), "env": BatchNavEnv(self.world, None, self.env_config),
            "hidden": model.initial_state(n), "prev": model.initial_prev(n).detach().clone(), "first": np.ones(n, bool),
        }

    def state_dict(self) -> dict[str, Any]:
        """The training episodes in flight, which continue across collects: the env, its last
        observation, the policy's recurrent state and previous action, which data they are drawn
        from and :meth:`episode_state` (the coverage as each agent's seen set). Everything else
        the task holds is rebuilt by :meth:`setup` from the config (the detector's noise and THDA's
        insertions are seeded per house)."""
        live = self._live
        if live is None:
            return {}
        out = {k: v for k, v in live.items() if k not in ("env", "coverage")}
        out["obs"] = dict(live["obs"])
        out["env"] = live["env"].state_dict()
        out["coverage"] = [s.copy() for s in live["coverage"].seen]
        return out

    def load_state_dict(self, state: dict[str, Any], model: nn.Module) -> None:
        """Continue the episodes of :meth:`state_dict` (after :meth:`setup`)."""
        if not state:
            self._live = None
            return
        if "reward_seen" not in state and "seen" in state:  # written before the reward's own flag: they were one
            state = {**state, "reward_seen": np.array(state["seen"], dtype=bool)}
        missing = sorted({"env", "obs", "coverage", "data", "hidden", "prev", "first", *self.episode_state(0)} - set(state))
        if missing:
            raise LangnavError(f"objectnav: the saved episodes in flight lack {', '.join(missing)}; resume with the langnav version that wrote the checkpoint")
        env = BatchNavEnv(self.world, None, self.env_config)
        env.load_state_dict(state["env"])
        coverage = Coverage(self.coverage_tables, self.world.offsets, self.world.scan_of)
        coverage.seen = [np.array(s, dtype=bool) for s in state["coverage"]]
        self._live = {**{k: v for k, v in state.items() if k not in ("env", "coverage")}, "env": env, "coverage": coverage}

    def step_rewards(self, live: dict[str, Any], here: np.ndarray, after: np.ndarray, stopped: np.ndarray, headings: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Weighted reward and every term's value for one step (module docstring); ``headings``:
        the agents' headings after it (read by frustum coverage)."""
        weights = self.config.task.weights
        d_after = self.dts(after, live["goals"])
        explored = live["coverage"].step(after, headings)
        live["seen"] |= self.goal_shares(after, live["goals"]).max(1) > self.config.task.seen_share  # the policy's input
        was_seen = live["reward_seen"].copy()
        now_seen = (self.seen_goals.goal_share(after, live["goals"]) ** 2).max(1) > self.config.task.seen_share
        live["reward_seen"] |= now_seen
        box = self.goal_shares(after, live["goals"]).max(1)
        larger = box > live["best_box"]
        live["best_box"] = np.maximum(live["best_box"], box)
        measures = StepMeasures(live["dist"], d_after, stopped, self.is_success(here, live["goals"]), np.ones(len(here), dtype=bool),
                                extra={"explored": explored, "was_seen": was_seen, "now_seen": now_seen, "box": box, "larger": larger})
        live["dist"] = d_after
        total, terms = rewards(weights, measures, terms=SEARCH_TERMS)
        return np.asarray(total, dtype=np.float64), terms

    def reward_names(self) -> list[str]:
        """The weighted reward terms."""
        return list(self.config.task.weights)

    # ----- supervised terms of a mixed stage ----------------------------------------------------
    def loss_names(self, stage: StageConfig) -> list[str]:
        """``relation``: RTNet's relation head against the HZG (0 for a model without one, so one
        preset serves every row of the scene-graph ablation)."""
        return ["relation"]

    def losses(self, model: nn.Module, stage: StageConfig, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """The relation term on the panoramas of ``train.batch_size`` random training viewpoints,
        each with the goal of a random training episode and a random heading."""
        if self.config.model.graph != "rtnet":
            return {"relation": torch.zeros(())}, {}
        w = self.world
        train = self.splits["train"]
        B = self.config.train.batch_size
        episodes = [train[i] for i in rng.integers(len(train), size=B)]
        scan = w.scan_of[np.array([e.start for e in episodes])]
        vp = (w.offsets[scan] + rng.random(B) * w.sizes[scan]).astype(np.int64)
        _, goals, _ = self.episode_arrays(episodes)
        x = self.graph_inputs(vp, rng.uniform(0, 2 * math.pi, B), goals, np.zeros((B, 1), np.int64), np.zeros((B, 1), bool))
        target, known = self.relation_targets(model, vp, x["goal_cat"].numpy())
        return {"relation": model.relation_loss(**x, relation_target=torch.from_numpy(target), relation_known=torch.from_numpy(known))}, {}

    def relation_targets(self, model: nn.Module, vp: np.ndarray, goal_cat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RTNet's relation labels of the panoramas of ``vp`` with goals ``goal_cat``: (target,
        known), each (B, E, 7) over the edges of :func:`~langnav.models.scene_graph.pair_edges`.
        Between two observed instances, their relation (:func:`~langnav.tasks.objectnav.scene_graph.hzg.pair_relations`
        of their 3-D positions; the directions only within one view); from a node to the goal, the
        relation to the goal's largest detection where the panorama shows it, else the zone graph's
        strengths between the two categories (all seven channels); nothing where the node is the goal's category."""
        from langnav.models.scene_graph import pair_edges
        from langnav.tasks.objectnav.scene_graph.hzg import HZGConfig, node_points, pair_relations
        from langnav.world.geometry import VIEW_HEADINGS

        n = self.nodes
        cat, view = n.category[vp], n.view[vp]
        present = cat >= 0
        pts = node_points(n, self.world, vp)
        B, N = cat.shape
        near_m = float((getattr(self, "_hzg", None) or {}).get("settings", {}).get("near_m", HZGConfig().near_m))
        ia, ib = pair_edges(N, self.config.model.pair_nodes)
        rows = np.arange(B)
        is_goal = present & (cat == goal_cat[:, None])
        g = np.where(is_goal.any(1), is_goal.argmax(1), -1)  # the goal's largest detection (nodes are sorted by share)
        gi = np.maximum(g, 0)
        seen_rel, seen_known = pair_relations(pts[rows, gi][:, None] - pts, view == view[rows, gi][:, None], VIEW_HEADINGS[view], near_m)
        prior = model.relations.cpu().numpy()[np.maximum(cat, 0), goal_cat[:, None]]  # the HZG's strengths, (B, N, 7)
        seen = (g >= 0)[:, None, None]
        to_goal = np.where(seen, seen_rel, prior)
        to_goal_known = np.where(seen, seen_known, True) & (present & ~is_goal)[..., None]
        pair_rel, pair_known = pair_relations(pts[:, ib] - pts[:, ia], view[:, ia] == view[:, ib], VIEW_HEADINGS[view[:, ia]], near_m)
        pair_known = pair_known & (present[:, ia] & present[:, ib])[..., None]
        return (np.concatenate([to_goal, pair_rel], 1).astype(np.float32), np.concatenate([to_goal_known, pair_known], 1))

    # ----- on-policy ----------------------------------------------------------------------------
    def collect(self, model: nn.Module, steps: int, rng: np.random.Generator, *, envs: int = 32, should_stop: Callable[[int], bool] | None = None, data: str = "train") -> Rollout:
        """``steps`` steps of ``envs`` agents on the episodes of ``data`` (``train``, or ``thda`` for
        inserted objects); episodes carry over between calls of the same data."""
        from langnav.tasks import candidate_rollout

        if data not in ("train", "thda") or data not in self.splits:
            raise LangnavError(f"objectnav: no training data {data!r}; available: {', '.join(k for k in ('train', 'thda') if k in self.splits)}")
        train = self.splits[data]
        live = self._live
        if live is None or live["env"].batch_size != envs or live.get("data") != data:
            live = self._live = self._new_live(model, envs)
            live["data"] = data
            starts, goals, heads = self.episode_arrays([train[i] for i in rng.integers(len(train), size=envs)])
            live["obs"] = live["env"].reset(starts, heads)
            self.begin_episodes(live, np.arange(envs), starts, goals, heads)
        env = live["env"]

        def step(here: np.ndarray, stopped: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
            r, terms = self.step_rewards(live, here, env.viewpoint.copy(), stopped, env.heading.copy())
            return r, terms, stopped & self.is_success(here, live["goals"])

        def restart(idx: np.ndarray) -> None:
            starts, goals, heads = self.episode_arrays([train[i] for i in rng.integers(len(train), size=len(idx))])
            env.reset_agents(idx, starts, heads, observe=False)
            self.begin_episodes(live, idx, starts, goals, heads)

        return candidate_rollout.collect(
            model, live, steps, self.world, inputs=lambda obs: self.inputs(obs, live), step=step, restart=restart,
            reward_names=self.reward_names(), should_stop=should_stop,
        )

    def evaluate_actions(self, model: nn.Module, batch: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Re-run the recurrent policy over the batch's sequences (state reset at episode starts)."""
        from langnav.tasks.candidate_rollout import evaluate_actions

        return evaluate_actions(model, batch)

    # ----- evaluation ---------------------------------------------------------------------------
    def rollout(self, starts: np.ndarray, goals: np.ndarray, headings: np.ndarray, choose: Callable[[dict[str, np.ndarray], dict[str, Any], BatchNavEnv], np.ndarray]) -> tuple[BatchNavEnv, np.ndarray]:
        """Run episodes (start viewpoints, goal slots, headings) to the end with
        ``choose(obs, live, env) -> actions`` (``live``: :meth:`episode_state`); the env and who
        STOPped."""
        env = BatchNavEnv(self.world, None, self.env_config)
        live = self.episode_state(len(starts))
        live["starts"], live["goals"], live["start_heading"] = starts, goals, headings
        agent = _Searcher(choose, live, env, lambda vp: self.goal_shares(vp, goals).max(1) > self.config.task.seen_share)
        run_episodes(env, agent, decided, starts, headings)
        agent.look()  # what the last step showed
        return env, agent.stopped

    def rollout_split(self, split: str, choose: Callable[[dict[str, np.ndarray], dict[str, Any], BatchNavEnv], np.ndarray]) -> tuple[BatchNavEnv, np.ndarray]:
        """:meth:`rollout` of a split's episodes."""
        return self.rollout(*self.episode_arrays(self.splits[split]), choose)

    def greedy(
        self, model: nn.Module, n: int, on_step: Callable[[dict[str, np.ndarray], dict[str, Any], torch.Tensor, torch.Tensor], None] | None = None,
        gate: Callable[[dict[str, np.ndarray], dict[str, Any], torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
    ):
        """A ``choose`` for :meth:`rollout`: the policy's most likely action, its recurrent state
        carried between steps; ``gate(obs, live, logits, actions) -> actions`` may replace actions
        before they are taken (the verifier-gated STOP, :mod:`~langnav.tasks.objectnav.verifier.gate`);
        ``on_step(obs, live, logits, actions)`` sees every decision as taken."""
        state = {"hidden": model.initial_state(n), "prev": model.initial_prev(n)}
        rows = torch.arange(n)

        def choose(obs, live, env):
            with torch.no_grad():
                out = model(state["hidden"], state["prev"], **self.inputs(obs, live))
            a = out.logits.argmax(1)
            if gate is not None:
                a = gate(obs, live, out.logits, a)
            state["hidden"], state["prev"] = out.hidden, out.extras["options"][rows, a]
            if on_step is not None:
                on_step(obs, live, out.logits, a)
            return a.numpy()

        return choose

    def evaluate(self, model: nn.Module, split: str, results_path: Path | None = None) -> dict[str, float]:
        """Greedy episodes of a split: ``n, SR, SPL, SoftSPL, DTS`` (per-episode results kept by :meth:`score`)."""
        was = model.training
        model.eval()
        env, stopped = self.rollout_split(split, self.greedy(model, len(self.splits[split])))
        model.train(was)
        return self.score(split, env, stopped, results_path)

    def score(self, split: str, env: BatchNavEnv, stopped: np.ndarray, results_path: Path | None = None) -> dict[str, float]:
        """Metrics of a finished split rollout (and its R2R-format results file when asked). Keeps
        per episode (id: its ``episode_id``) ``SR``, ``SPL``, ``SoftSPL`` and ``DTS`` (means: the
        summary's) and ``optimal_steps``, the edges of its optimal path (``SPL_long`` is the mean
        SPL over the episodes with more than ``LONG_STEPS``)."""
        from langnav.tasks.objectnav.search.metrics import episode_metrics

        episodes = self.splits[split]
        if results_path is not None:
            from langnav.tasks.kit.results import write_results

            write_results(results_path, dict(zip([e.episode_id for e in episodes], env.trajectories())))
        trajectories = env.trajectory_indices()
        self.keep_episodes(split, [e.episode_id for e in episodes], episode_metrics(self.data, episodes, trajectories, stopped))
        return objectnav_metrics(self.data, episodes, trajectories, stopped)

    def baseline(self, split: str, agent: str, rng: np.random.Generator) -> tuple[BatchNavEnv, np.ndarray]:
        """A baseline's rollout of a split (:data:`BASELINES`), in the task's action space: a random
        walk draws among the valid actions but STOP (with low-level actions: turns, looks and
        FORWARD), the oracle follows the env's shortest-path teacher."""
        if agent in ("random", "random_near"):
            near = 1.0 / (1.0 + self.config.data.success_distance_m)

            def choose(obs, live, env):
                vp, goals = obs["viewpoint"], live["goals"]
                if agent == "random":
                    here = self.goal_shares(vp, goals).max(1) > self.config.task.seen_share
                else:
                    here = self.goals.goal_proximity(vp, goals).max(1) >= near
                mask = obs["action_mask"].copy()
                mask[:, STOP] = False
                pick = np.array([rng.choice(np.flatnonzero(m)) if m.any() else STOP for m in mask])
                return np.where(here, STOP, pick)

            return self.rollout_split(split, choose)
        if agent == "oracle":
            starts, goals, _ = self.episode_arrays(self.splits[split])
            targets = self.nearest_success(starts, goals)
            return self.rollout_split(split, lambda obs, live, env: env.shortest_path_actions(targets))
        raise LangnavError(f"unknown agent {agent!r} ({', '.join(BASELINES)})")

    # ----- CLI ----------------------------------------------------------------------------------
    @classmethod
    def add_train_options(cls, parser: Any) -> None:
        """``--reward``, ``--inputs``, ``--detector``, ``--thda``."""
        parser.add_argument("--reward", choices=tuple(RECIPES), help="reward recipe (default explore_till_seen)")
        parser.add_argument("--inputs", choices=("goalseg", "full"), help="what the agent sees of the objects (default goalseg)")
        parser.add_argument("--detector", choices=("noisy", "gt"), help="noisy detector or ground truth (default noisy)")
        parser.add_argument("--thda", action="store_true", help="pre-train on inserted objects (THDA) for the first half of the first stage's env steps, then fine-tune on the houses' own objects for the rest (checkpoints/stage_0_thda.pt is the pre-trained-only model)")

    @classmethod
    def apply_train_options(cls, config: ObjectNavConfig, args: Any) -> None:
        """Apply the flags (``--thda`` splits the first on-policy stage in two, same budget): each
        key with its flag as the source (:func:`~langnav.config_rules.apply_flag`: a ``--set`` of
        the same key with another value is an error naming both)."""
        from langnav.config import apply_overrides
        from langnav.config_rules import apply_flag

        for flag in ("reward", "inputs", "detector"):
            if getattr(args, flag, None):
                apply_flag(config, f"--{flag}", {f"task.{flag}": getattr(args, flag)})
        if getattr(args, "thda", False):  # splits the stages given, so never contradicts them
            apply_overrides(config, {"train.stages": thda_stages(config.train.stages)}, source="--thda")


def thda_stages(stages: list[StageConfig]) -> list[StageConfig]:
    """The first stage split in two of half its env steps each: ``thda`` on inserted objects, then
    ``finetune`` on the houses' own objects (the later stages follow); an error when there is no
    on-policy stage sized in env steps or a stage already draws THDA data."""
    if not stages or stages[0].loop != "on_policy" or stages[0].env_steps < 2:
        raise LangnavError("--thda splits the first stage, which must be an on-policy stage sized in env_steps")
    if any(st.data == "thda" for st in stages):
        raise LangnavError("--thda: a stage already trains on data 'thda'; give either --thda or such stages")
    first = stages[0]
    half = first.env_steps // 2
    return [
        dataclasses.replace(first, name="thda", data="thda", env_steps=half),
        dataclasses.replace(first, name="finetune", data="train", env_steps=first.env_steps - half),
        *stages[1:],
    ]


class _Searcher(Decider):
    """A ``choose(obs, live, env)`` of :meth:`ObjectNavTask.rollout` as a runner agent
    (:class:`~langnav.tasks.runner.Decider`): before each decision after the first, ``live["seen"]``
    adds the goals the last step showed (``seen(viewpoints)``); it counts who STOPped."""

    def __init__(self, choose: Callable[..., np.ndarray], live: dict[str, Any], env: BatchNavEnv, seen: Callable[[np.ndarray], np.ndarray]) -> None:
        self.choose, self.live, self.env, self.seen = choose, live, env, seen
        self.stopped = np.zeros(len(live["goals"]), dtype=bool)
        self.steps = 0

    def look(self) -> None:
        """Mark the goals in view after a step."""
        self.live["seen"] |= self.seen(self.env.viewpoint)

    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None):  # noqa: D102 (runner.Agent)
        if self.steps:
            self.look()
        return super().act(obs, active)

    def decide(self, obs: dict[str, np.ndarray], active: np.ndarray | None) -> np.ndarray:  # noqa: D102 (runner.Decider)
        return self.choose(obs, self.live, self.env)

    def advance(self, out: Any, actions: np.ndarray) -> None:  # noqa: D102 (runner.Agent)
        self.stopped |= actions == STOP
        self.steps += 1
