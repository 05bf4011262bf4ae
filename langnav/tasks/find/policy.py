"""The end-to-end baseline of the ``find`` task (issue 36, item 4): one recurrent policy that reads
the request and acts — ``langnav train find_policy``.

It is object search (:class:`~langnav.tasks.objectnav.search.task.ObjectNavTask`: the same houses,
env, detector, rollouts and PPO trainer) with two changes:

* **Episodes are the find task's** (:func:`~langnav.tasks.find.data.build_find_episodes`, the
  ``find`` settings): a request in words for one object instance, success at a viewpoint that sees
  *that* instance within the success distance. Each target is a goal slot of the goal tables with
  its own success viewpoints and distances (the mechanism THDA's inserted objects use,
  :class:`~langnav.tasks.objectnav.search.goals.InsertedGoals`); its detection channel is its
  category's, as the detector sees categories, not instances.
* **The goal is the request's words**, read by the policy (:class:`~langnav.models.request_policy.RequestPolicy`:
  a GRU over the tokens, conditioning every candidate): no category one-hot, no goal channel, no
  "goal seen" flag — nothing that parses the request for it. Per candidate view it sees the
  geometry, the detector's share of **every** category (``full`` inputs) and the proximity of its
  nearest detection (the depth reading object search's goal channel has, for every category), and
  the share of every colour of the prior table (from the houses' object colours, without the
  listener's perception noise: a deviation in the baseline's favour). Its goal vector is the pose
  relative to the start and what the whole panorama shows — per category its largest share and
  proximity over the 36 views, per colour its largest share — since the object asked for may be
  in a view no move leads to (object search's goal vector has the goal's largest share and
  proximity for the same reason).

**Training** (``train``): imitation of the shortest-path teacher to the nearest viewpoint that sees
the instance (:meth:`FindPolicyTask.losses`, mixed feedback), then PPO with the ``dense`` reward
(progress towards that viewpoint, success, a step cost): privileged signals of training only, in
the baseline's favour. **Evaluation** (:meth:`FindPolicyTask.greedy`): STOP when its probability
is at least one half, else the most likely move. The modular agent's components are trained on the same houses;
``langnav train find`` trains this policy with the step budget of its plan
(``configs/find/default.yaml``: the components' summed training time, measured) and
``langnav eval find --e2e RUN`` adds it to the table (:meth:`FindPolicyTask.run_find_episodes`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from langnav.config_moves import Moved
from langnav.config_rules import Derived
from langnav.env import CANDIDATE_DIM, BatchNavEnv
from langnav.errors import LangnavError
from langnav.models.scene_graph import ObjectNavModelConfig
from langnav.tasks.base import EpisodeView, register_task
from langnav.tasks.find.data import FindDataConfig, FindEpisode, build_find_episodes
from langnav.tasks.kit.config_shape import no_text, synth_moves
from langnav.tasks.objectnav.search.config import OPTION_RULES as SEARCH_RULES
from langnav.tasks.objectnav.search.config import ObjectNavConfig, ObjectNavTaskConfig
from langnav.tasks.objectnav.search.data import ObjectNavData, ObjectNavDataConfig, ObjectNavEpisode, build_episodes
from langnav.tasks.objectnav.search.goals import GoalTables, InsertedGoals
from langnav.tasks.objectnav.search.task import GEOMETRY_DIM, ObjectNavTask
from langnav.tasks.stages import PPOConfig, StageConfig, TrainConfig, on_policy_train
from langnav.text.config import TextConfig

POSE_DIM = 4
"""The pose part of the goal vector: the offset from the start in its frame (/ 10 m, two values),
cos and sin of the turn since; the panorama's summary follows (:meth:`FindPolicyTask.goal_dim`)."""


def _default_train() -> TrainConfig:
    """Imitation first (1,500 batches of 32 requests, mixed feedback), then PPO (300,000 env steps),
    evaluated every 50 iterations: about the summed training time of the modular agent's components
    on one CPU core (the plan ``configs/find/default.yaml``; ``docs/results/find.md`` compares the
    measured times). Imitation has the larger share: in the runs of 1,000 batches and 500,000 steps,
    val SR peaked during imitation and fell during PPO."""
    train = on_policy_train(300_000, PPOConfig(num_envs=32, rollout_steps=64, epochs=4, minibatches=2))
    train.stages = [StageConfig(name="imitation", loop="supervised", iterations=1500, feedback="mix", teacher_prob=0.5), *train.stages]
    train.eval_every = train.checkpoint_every = 50
    return train


@dataclass
class FindPolicyConfig(ObjectNavConfig):
    """Everything ``langnav train find_policy`` reads: object search's groups (module docstring),
    with ``find`` (the requests: :class:`~langnav.tasks.find.data.FindDataConfig`) for the episodes."""

    text: TextConfig = field(default_factory=TextConfig)
    """``min_count`` and ``max_length`` of the request vocabulary, built from the training requests."""
    data: ObjectNavDataConfig = field(default_factory=lambda: ObjectNavDataConfig(train_houses=1000))
    """Which houses and categories the detector covers (every training house: the find episodes
    use them all); object search's own episode keys are not read."""
    task: ObjectNavTaskConfig = field(default_factory=lambda: ObjectNavTaskConfig(inputs="full", reward="dense", max_steps=60))
    model: ObjectNavModelConfig = field(default_factory=lambda: ObjectNavModelConfig(hidden=128, recurrent="lstm"))
    train: TrainConfig = field(default_factory=_default_train)
    find: FindDataConfig = field(default_factory=lambda: FindDataConfig(train_episodes=20_000))
    """The requests of every split (the find task's episodes)."""

    moved_keys: ClassVar[tuple[Moved, ...]] = synth_moves()


OPTION_RULES = (
    *(r for r in SEARCH_RULES if not r.field.startswith(("text.", "thda."))),
    *no_text("the request vocabulary is built from the training requests, with learned embeddings", keep=("min_count", "max_length")),
    Derived("thda.*", why="the end-to-end policy's goals are requests for instances; THDA inserts categories"),
    Derived("task.inputs", why="the end-to-end policy sees every category's share: a goal channel would read the request for it"),
    Derived("model.graph", why="the end-to-end policy has no scene-graph encoder"),
    *(Derived(f"data.{k}", why="the episodes are the find task's requests (find.*)") for k in ("train_episodes", "val_episodes", "success_distance_m", "min_distance_m", "max_distance_m", "goals_per_house", "seed")),
)
"""Object search's rules, but the request vocabulary's text keys are read and THDA, the goal
channel, scene graphs and object search's own episode keys are not."""


@register_task
class FindPolicyTask(ObjectNavTask):
    """The end-to-end baseline of ``find`` (module docstring)."""

    name = "find_policy"
    description = 'the end-to-end baseline of "find my red mug": one recurrent policy that reads the request and acts, trained by imitation, then PPO'
    eval_help = "evaluate an end-to-end find policy (SR, SPL, SoftSPL, DTS on the requests of a split)"
    eval_commands = ""
    config_class = FindPolicyConfig
    option_rules = OPTION_RULES
    feedback_modes = ("teacher", "student", "mix")

    def __init__(self, config: FindPolicyConfig | None = None) -> None:
        super().__init__(config)
        self.tokenizer = None
        self._synth = None

    # ----- data ---------------------------------------------------------------------------------
    def build_houses(self):
        """The houses, built once per task (set-up and the find episodes read them)."""
        if self._synth is None:
            self._synth = super().build_houses()
        return self._synth

    def build_search_data(self, synth) -> ObjectNavData:
        """Object search's categories, success viewpoints and split houses; its own episodes are
        not used (the requests are), so one per split is asked for: the houses' (start, category)
        pairs never run short of ``data.train_episodes``, which this task does not read."""
        return build_episodes(synth, replace(self.config.data, train_episodes=1, val_episodes=1))

    def setup(self, run_dir: Path | None) -> None:
        """Object search's set-up (houses, detector, tables), then the find episodes of every split
        as goal slots, the request vocabulary and every view's colour shares."""
        from langnav.text.vocab import Tokenizer

        cfg = self.config
        if cfg.model.graph != "none":
            raise LangnavError("find_policy: model.graph must be 'none' (the end-to-end policy has no scene-graph encoder)")
        for i, st in enumerate(cfg.train.stages):
            if st.data != "train":
                raise LangnavError(f"train.stages[{i}] ({st.name}): find_policy trains on data 'train' only, not {st.data!r}")
        super().setup(run_dir)
        synth = self.build_houses()
        self.houses = {h.name: h for h in synth.houses}
        self.find_episodes = build_find_episodes(synth, cfg.find)
        if not self.find_episodes.get("train"):
            raise LangnavError("find_policy: no training requests in these houses (find.categories the houses have, distances find.min_distance_m .. find.max_distance_m)")
        self.tokenizer = Tokenizer.build([e.text for e in self.find_episodes["train"]], min_count=cfg.text.min_count)
        if run_dir is not None:
            self.tokenizer.save(Path(run_dir) / "vocab.txt")
        self.colours = self._colour_shares()
        self._slots = {}
        self._set_episodes(self.find_episodes)

    def _colour_shares(self) -> np.ndarray:
        """(V, 36, K) square-root image share of each colour of the prior table per view (0 outside
        the houses used)."""
        from langnav.world.houses.perception import IMAGE_H, IMAGE_W
        from langnav.world.houses.priors import load_priors

        colours = list(load_priors(self.config.world.priors).colours)
        index = {c: k for k, c in enumerate(colours)}
        out = np.zeros((self.world.num_viewpoints, 36, len(colours)), np.float32)
        for lo, house, boxes in self._node_houses:
            owners = boxes.owners()
            b = boxes.boxes.astype(np.float64)
            area = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None) / (IMAGE_W * IMAGE_H)
            col = np.array([index.get(house.objects[o].colour, -1) for o in boxes.objects.tolist()], np.int64)
            keep = col >= 0
            flat = np.zeros((house.scan.num_viewpoints * 36, len(colours)))
            np.add.at(flat, (owners[keep], col[keep]), area[keep])
            out[lo : lo + house.scan.num_viewpoints] = np.sqrt(np.clip(flat, 0, 1)).reshape(house.scan.num_viewpoints, 36, -1)
        return out

    def _set_episodes(self, by_split: dict[str, Sequence[FindEpisode]]) -> None:
        """Every split's requests as goal slots (one per target and wording; targets share their
        rows): :attr:`splits`, the goal tables and each slot's tokens."""
        w = self.world
        blocks: dict[tuple[str, int], int] = {}
        parts: list[dict[str, np.ndarray]] = []
        slots: dict[tuple[str, int, str], int] = {}
        slot_block: list[int] = []
        texts: list[str] = []
        self.splits = {}
        for split, episodes in by_split.items():
            out = []
            for e in episodes:
                s = w.scan_index(e.scan)
                lo, n = int(w.offsets[s]), int(w.sizes[s])
                target = e.request.target
                if (e.scan, target) not in blocks:
                    category = self.houses[e.scan].objects[target].category
                    if category not in self.cat_index:
                        raise LangnavError(f"find_policy: request {e.episode_id} asks for a {category}, which the detector does not cover (data.categories)")
                    if not self.geometry[lo].any():
                        raise LangnavError(f"find_policy: house {e.scan} of request {e.episode_id} is not one this task perceives (data.train_houses)")
                    c = self.cat_index[category]
                    success = np.zeros(n, bool)
                    success[list(e.success)] = True
                    d = w.scans[s].distances[:, success]
                    k = np.argmin(d, axis=1)
                    blocks[(e.scan, target)] = len(parts)
                    parts.append({"first": lo, "category": c, "share": self.detections[lo : lo + n, :, c], "proximity": self.proximity[lo : lo + n, :, c],
                                  "success": success, "dts": d[np.arange(n), k], "near": lo + np.flatnonzero(success)[k]})  # fmt: skip
                key = (e.scan, target, e.text)
                if key not in slots:
                    slots[key] = len(slot_block)
                    slot_block.append(blocks[(e.scan, target)])
                    texts.append(e.text)
                out.append(ObjectNavEpisode(e.episode_id, split, e.scan, lo + e.start, e.heading, self.houses[e.scan].objects[target].category, e.start_dts_m, inserted=slots[key]))
            self.splits[split] = out
        stacked = InsertedGoals.stack(parts)
        block = np.asarray(slot_block, np.int64)
        inserted = InsertedGoals(stacked.base[block], stacked.first[block], stacked.category[block], stacked.share, stacked.proximity, stacked.success, stacked.dts, stacked.near)
        self.goals = GoalTables(self.detections, self.proximity, self.success_table, self.dts_table, self.near_table, inserted)
        self.seen_goals = self.goals
        max_length = self.config.text.max_length
        ids = [self.tokenizer.encode(t, max_length) for t in texts]
        width = max(len(i) for i in ids)
        self.slot_tokens = np.zeros((len(ids), width), np.int64)
        for k, i in enumerate(ids):
            self.slot_tokens[k, : len(i)] = i
        self.slot_lengths = np.array([len(i) for i in ids], np.int64)
        self.slot_texts = texts

    def episode_views(self, split: str) -> dict[str, EpisodeView]:
        """Each episode's request, with the target's success viewpoints as goals."""
        episodes = list(self.splits.get(split) or [])
        out = {}
        for e in episodes:
            s = self.world.scan_index(e.scan)
            lo, n = int(self.world.offsets[s]), int(self.world.sizes[s])
            slot = np.full(n, len(self.categories) + e.inserted)
            success = self.goals.is_success(np.arange(lo, lo + n), slot)
            out[e.episode_id] = EpisodeView(self.slot_texts[e.inserted], (), tuple(self.world.viewpoint_ids(lo + np.flatnonzero(success))))
        return out

    # ----- model and inputs ---------------------------------------------------------------------
    def view_dim(self) -> int:
        """Per-view features beyond geometry: every category's share and proximity, every colour's share."""
        return 2 * len(self.categories) + self.colours.shape[-1]

    def goal_dim(self) -> int:
        """The goal vector: the pose, then per category the panorama's largest share and proximity, per colour its largest share."""
        return POSE_DIM + 2 * len(self.categories) + self.colours.shape[-1]

    def build_model(self) -> nn.Module:
        """A fresh :class:`~langnav.models.request_policy.RequestPolicy`."""
        import dataclasses

        from langnav.models.request_policy import RequestPolicy

        cfg = dataclasses.replace(self.config.model, action_space=self.config.task.action_space)
        return RequestPolicy(cfg, CANDIDATE_DIM + 1 + GEOMETRY_DIM + self.view_dim(), self.goal_dim(), len(self.tokenizer))

    def inputs(self, obs: dict[str, np.ndarray], live: dict[str, Any]) -> dict[str, torch.Tensor]:
        """Candidates with their views' geometry, category shares and proximities and colour shares;
        the pose and the panorama's summary; the request's tokens."""
        vp, goals = obs["viewpoint"], live["goals"]
        views = np.maximum(obs["cand_view"], 0)
        mask = obs["cand_mask"]
        at = (vp[:, None], views)
        cand = np.concatenate([obs["cand_features"], obs["cand_visited"][..., None].astype(np.float32), self.geometry[at], self.detections[at], self.proximity[at], self.colours[at]], -1)
        cand *= mask[..., None]
        w = self.world
        delta = w.positions[vp] - w.positions[live["starts"]]
        c0, s0 = np.cos(live["start_heading"]), np.sin(live["start_heading"])
        turn = obs["heading"] - live["start_heading"]
        pose = np.stack([(delta[:, 0] * s0 + delta[:, 1] * c0) / 10.0, (delta[:, 0] * c0 - delta[:, 1] * s0) / 10.0, np.cos(turn), np.sin(turn)], 1)
        state = np.concatenate([pose, self.detections[vp].max(1), self.proximity[vp].max(1), self.colours[vp].max(1)], 1)
        slot = np.asarray(goals) - len(self.categories)
        return {
            "cand": torch.from_numpy(cand.astype(np.float32)), "cand_mask": torch.from_numpy(mask), "goal": torch.from_numpy(state.astype(np.float32)),
            "action_mask": torch.from_numpy(obs["action_mask"]), "tokens": torch.from_numpy(self.slot_tokens[slot]), "lengths": torch.from_numpy(self.slot_lengths[slot]),
        }  # fmt: skip

    # ----- imitation (a supervised stage) ---------------------------------------------------------
    def loss_names(self, stage) -> list[str]:
        """``imitation``: cross-entropy with the shortest-path teacher's actions."""
        return ["imitation"]

    def losses(self, model: nn.Module, stage, rng: np.random.Generator) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Imitation on ``train.batch_size`` random training requests: every step the teacher's
        action (the next hop of a shortest path to the nearest viewpoint that sees the requested
        instance; STOP there) is the label, and the agent follows the teacher, its own sample, or
        either (``mix``: the teacher with probability ``teacher_prob``), as the stage's feedback says."""
        from langnav.env import IGNORE, STOP

        train = self.splits["train"]
        B = min(self.config.train.batch_size, len(train))
        starts, goals, heads = self.episode_arrays([train[i] for i in rng.integers(len(train), size=B)])
        env = BatchNavEnv(self.world, None, self.env_config)
        obs = env.reset(starts, heads)
        live = self.episode_state(B)
        live["starts"], live["goals"], live["start_heading"] = starts, goals, heads
        hidden, prev = model.initial_state(B), model.initial_prev(B)
        rows = torch.arange(B)
        active = np.ones(B, bool)
        total, count = torch.zeros(()), 0
        success = np.zeros(B, bool)
        request: dict[str, torch.Tensor] = {}  # after the first step, the request vector it read (read once per episode)
        while active.any():
            inputs = self.inputs(obs, live)
            if request:
                del inputs["tokens"], inputs["lengths"]
            out = model(hidden, prev, **inputs, **request)
            request = {"request": out.extras["request"]}
            teacher = np.where(active, env.shortest_path_actions(self.nearest_success(env.viewpoint, goals)), STOP)
            live_now = torch.tensor(active)  # a copy: ``active`` changes below, before the backward pass reads this mask
            ce = torch.nn.functional.cross_entropy(out.logits.masked_fill(~live_now[:, None], 0.0), torch.from_numpy(teacher), reduction="none")
            total = total + (ce * live_now).sum()
            count += int(active.sum())
            if stage.feedback == "teacher":
                act = teacher
            else:
                with torch.no_grad():
                    sample = torch.distributions.Categorical(logits=out.logits.masked_fill(~live_now[:, None], 0.0)).sample().numpy()
                act = sample if stage.feedback == "student" else np.where(rng.random(B) < stage.teacher_prob, teacher, sample)
            act = np.where(active, act, IGNORE).astype(np.int64)
            hidden, prev = out.hidden, out.extras["options"][rows, torch.from_numpy(np.maximum(act, 0))]
            here = env.viewpoint.copy()
            obs, stopped, cut = env.step(act)
            success |= active & stopped & self.is_success(here, goals)
            active &= ~(stopped | cut)
        return {"imitation": total / max(count, 1)}, {"train_SR": float(success.mean())}

    def checkpoint_extra(self) -> dict[str, Any]:
        """Categories and the request vocabulary."""
        return {"categories": list(self.categories), "inputs": "full", "vocab": list(self.tokenizer.tokens), "vocab_hash": self.tokenizer.hash}

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Same categories and request vocabulary."""
        super().check_checkpoint(extra, file)
        self.tokenizer.check(extra.get("vocab_hash", "?"), file=file)

    # ----- evaluation ---------------------------------------------------------------------------
    def score(self, split: str, env: BatchNavEnv, stopped: np.ndarray, results_path: Path | None = None) -> dict[str, float]:
        """SR, SPL, SoftSPL and DTS of the requested instance (per episode kept)."""
        per = self._episode_metrics(self.splits[split], env, stopped)
        if results_path is not None:
            from langnav.tasks.kit.results import write_results

            write_results(results_path, dict(zip([e.episode_id for e in self.splits[split]], env.trajectories())))
        self.keep_episodes(split, [e.episode_id for e in self.splits[split]], per)
        return {"n": len(self.splits[split]), **{k: float(v.mean()) if len(v) else 0.0 for k, v in per.items()}}

    def _episode_metrics(self, episodes: Sequence[ObjectNavEpisode], env: BatchNavEnv, stopped: np.ndarray) -> dict[str, np.ndarray]:
        from langnav.tasks.measures import soft_spl, spl

        _, goals, _ = self.episode_arrays(list(episodes))
        trajectories = env.trajectory_indices()
        final = np.array([int(t[-1]) for t in trajectories], np.int64)
        walked = np.array([float(self.world.distance(t[:-1], t[1:]).sum()) if len(t) > 1 else 0.0 for t in trajectories])
        start = np.array([e.start_dts_m for e in episodes])
        dts = self.dts(final, goals)
        sr = (np.asarray(stopped, bool) & self.is_success(final, goals)).astype(np.float64)
        return {"SR": sr, "SPL": spl(sr, start, walked), "SoftSPL": soft_spl(sr, start, walked, dts), "DTS": dts}

    def greedy(self, model: nn.Module, n: int, on_step=None, gate=None):
        """The policy's decisions at evaluation: STOP when its probability is at least one half, else
        the most likely move (object search's greedy chooser with this rule as its gate). Plain
        argmax would stop whenever the moves share the probability (a policy unsure which of eight
        doors to take gives each less than STOP), and this policy, which does not know where the
        instance is, is unsure at most steps."""
        from langnav.env import STOP

        if gate is not None:
            raise LangnavError("find_policy: the verifier-gated STOP is object search's, not the end-to-end policy's")

        def half_stop(obs, live, logits, actions):
            moves = logits.clone()
            moves[:, STOP] = float("-inf")
            best = moves.argmax(1)
            stop = (torch.softmax(logits, -1)[:, STOP] >= 0.5) | ~torch.isfinite(moves.max(1).values)
            return torch.where(stop, torch.full_like(best, STOP), best)

        return super().greedy(model, n, on_step=on_step, gate=half_stop)

    def run_find_episodes(self, model: nn.Module, episodes: Sequence[FindEpisode]) -> tuple[dict[str, np.ndarray], list[list[int]]]:
        """The policy, greedily, on ``episodes`` of the find task (in this task's houses): per-episode
        SR, SPL, SoftSPL and DTS, and each path (local viewpoints, start first)."""
        name = "_find_eval"
        self._set_episodes({**self.find_episodes, name: list(episodes)})
        try:
            was = model.training
            model.eval()
            env, stopped = self.rollout_split(name, self.greedy(model, len(episodes)))
            model.train(was)
            per = self._episode_metrics(self.splits[name], env, stopped)
            paths = []
            for e, t in zip(episodes, env.trajectory_indices()):
                lo = int(self.world.offsets[self.world.scan_index(e.scan)])
                local = [int(v) - lo for v in t.tolist()]
                paths.append([local[0]] + [b for a, b in zip(local, local[1:]) if a != b])
        finally:
            self._set_episodes(self.find_episodes)
        return per, paths
