"""The trained components of the ``find`` agent, each loaded from its own run folder through the
tasks' run loader (:func:`~langnav.tasks.base.load_run`) and their public interfaces:

* :func:`load_prior` — an object→room prior run (``langnav train prior``) as a
  :class:`~langnav.tasks.find.agent.PriorRooms` room order: P(room type | category);
* :class:`LearnedListener` — a referring-expression listener run (``langnav train refexp``) that
  ranks the candidates seen against the request's words. The candidates become a scene as the
  listener was trained on (:func:`langnav.tasks.refexp.data.to_arrays`): each instance as the agent
  saw it nearest — its category, colour (with the run's perception noise), size and distance, and
  its box in that view.

A run is named by its folder (``RUN``: ``RUN/checkpoints/best.pt`` is read) or by a checkpoint file.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.find.agent import HouseView, PriorRooms
from langnav.world.geometry import NUM_VIEWS


def run_checkpoint(run: str | Path, what: str) -> Path:
    """The checkpoint of a run named by its folder (its ``checkpoints/best.pt``) or a ``.pt`` file;
    an error naming ``what`` was expected when there is none."""
    path = Path(run)
    if path.is_dir():
        best = path / "checkpoints" / "best.pt"
        if not best.is_file():
            raise LangnavError(f"{path}: no checkpoints/best.pt in this folder (expected the run folder of {what})")
        return best
    if not path.is_file():
        raise LangnavError(f"{path}: no such run folder or checkpoint (expected {what})")
    return path


def load_prior(run: str | Path) -> PriorRooms:
    """A prior run's P(room type | category) as a room order; a category the prior does not know
    gets no preference (rooms nearest first)."""
    from langnav.tasks.prior.task import PriorTask

    task, model = PriorTask.for_ranking(run_checkpoint(run, "an object→room prior (langnav train prior)"))
    cache: dict[str, dict[str, float]] = {}

    def rank(category: str) -> dict[str, float]:
        if category not in cache:
            if category in task.categories:
                p = task.rank(model, [category])
                cache[category] = {room: float(v) for room, v in zip(task.rooms, p)}
            else:
                cache[category] = {}
        return cache[category]

    return PriorRooms(rank)


class LearnedListener:
    """A trained listener scoring candidates against a request (module docstring); ``seed`` seeds
    the colour noise of its perception (the run's ``scenes.colour_noise``)."""

    def __init__(self, run: str | Path, seed: int = 0) -> None:
        import torch

        from langnav.tasks.base import load_run
        from langnav.tasks.refexp.data import visual_dim
        from langnav.tasks.refexp.task import RefexpTask
        from langnav.world.houses.priors import load_priors

        loaded = load_run(run_checkpoint(run, "a referring-expression listener (langnav train refexp)"), RefexpTask, "a referring-expression listener")
        self.task = task = loaded.task
        self.priors = load_priors(task.config.world.priors)
        task.tokenizer = loaded.tokenizer()
        task.visual_dim = visual_dim(self.priors)
        task.check_checkpoint(loaded.extra, str(loaded.path))
        self.model = loaded.load_model(task.build_model())
        self.path = loaded.path
        self.seed = seed
        self.torch = torch

    def unknown_words(self, text: str) -> list[str]:
        """The words of ``text`` outside the listener's vocabulary."""
        from langnav.text.tokenizer import tokenize
        from langnav.text.vocab import UNK

        index = self.task.tokenizer.index
        return [t for t in tokenize(text) if t not in index or t == UNK]

    def scene(self, view: HouseView, candidates: Sequence[int], looked_from: Iterable[int]) -> dict:
        """The candidates as a scene of the listener's kind: each seen from the viewpoint, among
        ``looked_from``, that saw it nearest, with its box in that view."""
        from langnav.world.houses.perception import IMAGE_W

        boxes = view.boxes
        owners = view.owners
        looked = np.zeros(view.house.scan.num_viewpoints, bool)
        looked[list(looked_from)] = True
        picked_boxes, distances = [], []
        for obj in candidates:
            rows = np.flatnonzero((boxes.objects == obj) & looked[owners // NUM_VIEWS])
            if not len(rows):
                raise LangnavError(f"house {view.house.name}: object {obj} was not seen from the viewpoints given")
            r = rows[np.argmin(boxes.distance[rows])]
            picked_boxes.append(boxes.boxes[r].astype(np.float64))
            distances.append(float(boxes.distance[r]))
        return {"id": "find", "house": view.house.name, "kind": "sparse", "objects": np.asarray(candidates, np.int64), "boxes": np.stack(picked_boxes),
                "distance": np.asarray(distances), "target": 0, "expression": "", "width": IMAGE_W}  # fmt: skip

    def scores(self, view: HouseView, text: str, candidates: Sequence[int], looked_from: Iterable[int]) -> np.ndarray:
        """(K,) the listener's cosine of each candidate with ``text``."""
        from langnav.tasks.refexp.data import to_arrays

        known = set(self.priors.categories)
        strange = sorted({view.house.objects[i].category for i in candidates} - known)
        if strange:
            raise LangnavError(f"{self.path}: this listener was trained on houses without {', '.join(map(repr, strange))} (its prior table: "
                               f"{self.task.config.world.priors or 'the default'}); train it with the find houses' world.priors")  # fmt: skip
        # The perception noise of these candidates seen for these words is drawn the same whatever was asked before.
        rng = np.random.default_rng([self.seed, zlib.crc32(f"{view.house.name}|{text}|{list(candidates)}".encode())])
        arrays = to_arrays([self.scene(view, candidates, looked_from)], {view.house.name: view.house}, self.task.config.scenes, rng, self.priors)
        ids, lengths = self.task.encode([text])
        t = self.torch
        with t.no_grad():
            cos = self.model.scores(t.from_numpy(ids), t.from_numpy(lengths), t.from_numpy(arrays.visual), t.from_numpy(arrays.location), t.from_numpy(arrays.mask))
        return cos[0].numpy().astype(np.float64)


class LearnedRoomNav:
    """A trained RoomNav navigator (``langnav train roomnav``) taking the agent to a room type:
    "go to the <room>" from where it stands, run greedily until it stops or its step limit."""

    def __init__(self, run: str | Path) -> None:
        import torch

        from langnav.tasks.base import load_run
        from langnav.tasks.roomnav.task import RoomNavTask
        from langnav.world.houses.priors import load_priors

        self.run = load_run(run_checkpoint(run, "a RoomNav navigator (langnav train roomnav)"), RoomNavTask, "a RoomNav navigator")
        self.task = self.run.task
        self.priors = load_priors(self.task.config.world.priors)
        self.task.tokenizer = self.run.tokenizer()
        self.model = None
        self.envs: dict[str, tuple] = {}
        self.torch = torch

    def _house(self, house):
        """The env and room labels of ``house`` (built once), and the model (at the first house)."""
        if house.name not in self.envs:
            from langnav.env import BatchNavEnv, EnvConfig
            from langnav.features.procedural import ProceduralFeatures
            from langnav.tasks.roomnav.rooms import RoomMap
            from langnav.world import World

            cfg = self.task.config
            world = World([house.scan])
            strange = sorted({r.type for r in house.rooms} - set(self.priors.room_types))
            if strange:
                raise LangnavError(f"{self.run.path}: this navigator was trained on houses without {', '.join(map(repr, strange))} rooms; train it with the find houses' world.priors")
            rooms = RoomMap.from_houses(world, [house], types=self.priors.room_types)
            features = ProceduralFeatures([house], room_types=cfg.task.perception == "full").table(world)
            env = BatchNavEnv(world, features, EnvConfig(action_space=cfg.task.action_space, max_steps=cfg.task.max_steps))
            self.envs[house.name] = (env, rooms, features)
        env, rooms, features = self.envs[house.name]
        if self.model is None:
            self.task.rooms, self.task.features = rooms, features
            self.task.check_checkpoint(self.run.extra, str(self.run.path))
            self.model = self.run.load_model(self.task.build_model())
        return env

    def go(self, house, start: int, heading: float, room_type: str) -> tuple[list[int], float]:
        """The viewpoints the navigator walks to ``room_type`` from ``start`` (start first,
        neighbours in order) and its final heading."""
        from langnav.tasks import runner
        from langnav.tasks.roomnav.agent import NavigatorAgent

        env = self._house(house)
        ids = self.task.tokenizer.encode(f"go to the {room_type}", self.task.config.text.max_length)
        tokens, lengths = np.array([ids], dtype=np.int64), np.array([len(ids)], dtype=np.int64)
        with self.torch.no_grad():
            agent = NavigatorAgent(self.model, tokens, lengths, visited=self.model.config.visited_flag)
            runner.run_episodes(env, agent, runner.argmax, np.array([start]), np.array([heading]))
        visited = env.trajectory_indices()[0].tolist()
        path = [int(visited[0])] + [int(b) for a, b in zip(visited, visited[1:]) if a != b]
        return path, float(env.heading[0])


class LearnedSearch:
    """A trained object-search policy (``langnav train objectnav``) searching for a category from
    where the agent stands, greedily, until it STOPs or its step limit. It runs in the houses of
    its own run (``world`` settings): the find houses must be those (the same ``world`` config)."""

    def __init__(self, run: str | Path) -> None:
        from langnav.tasks.objectnav.search.task import ObjectNavTask

        checkpoint = run_checkpoint(run, "an object-search policy (langnav train objectnav)")
        self.path = checkpoint
        self.task, self.model = ObjectNavTask.from_checkpoint(checkpoint, "an object-search policy")

    def goal(self, category: str) -> int:
        """The policy's goal slot of ``category``; an error naming the categories it searches for."""
        if category not in self.task.cat_index:
            raise LangnavError(f"{self.path}: this policy never searched for {category!r} (its goals: {', '.join(self.task.categories)})")
        return self.task.cat_index[category]

    def offset(self, house) -> int:
        """The global index of ``house``'s first viewpoint in the policy's world."""
        world = self.task.world
        if house.name not in world.scan_names:
            raise LangnavError(f"{self.path}: house {house.name} is not one of this policy's houses; train it with the find task's world settings")
        s = world.scan_index(house.name)
        if not np.array_equal(world.scans[s].viewpoints, house.scan.viewpoints):
            raise LangnavError(f"{self.path}: house {house.name} has another graph in this policy's world (other house settings); train it with the find task's world settings")
        return int(world.offsets[s])

    def search(self, house, start: int, heading: float, category: str) -> tuple[list[int], float, bool]:
        """The viewpoints the policy walks from ``start`` (local, start first, neighbours in order),
        its final heading and whether it STOPped."""
        goal, base = self.goal(category), self.offset(house)
        task = self.task
        env, stopped = task.rollout(np.array([base + start]), np.array([goal]), np.array([heading]), task.greedy(self.model, 1))
        visited = [int(g) - base for g in env.trajectory_indices()[0].tolist()]
        path = [visited[0]] + [b for a, b in zip(visited, visited[1:]) if a != b]
        return path, float(env.heading[0]), bool(stopped[0])


class LearnedVerifier:
    """A trained success verifier (``langnav train verifier``, of the search policy's agent)
    confirming, where the agent stops, that the category is in the view it faces: the view in
    which the chosen instance's box is largest. It judges the category, not the instance (the
    listener told the instances apart)."""

    def __init__(self, run: str | Path, searcher: LearnedSearch, threshold: float = 0.5) -> None:
        from langnav.tasks.objectnav.verifier.gate import VerifierGate, load_verifier

        self.searcher = searcher
        self.verifier = load_verifier(run_checkpoint(run, "a success verifier (langnav train verifier)"))
        self.gate = VerifierGate(searcher.task, self.verifier, threshold=threshold, n=1)  # checks its categories against the policy's

    def accepts(self, view: HouseView, viewpoint: int, obj: int) -> bool:
        """Whether the verifier says the category of object ``obj`` is found from ``viewpoint``."""
        from langnav.tasks.objectnav.verifier.data import attended_views

        house = view.house
        rows = np.flatnonzero((view.boxes.objects == obj) & (view.owners // NUM_VIEWS == viewpoint))
        if len(rows):
            b = view.boxes.boxes[rows].astype(np.float64)
            faced = int(view.owners[rows[np.argmax((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))]] % NUM_VIEWS)
        else:
            faced = 12  # level, heading 0: it is not in view from here
        g = np.array([self.searcher.offset(house) + viewpoint])
        goal = np.array([self.searcher.goal(house.objects[obj].category)])
        views = attended_views(self.searcher.task, g, goal, np.array([faced]), self.verifier.view)
        return bool(self.gate.accepts(g, views, goal)[0])
