"""The modular "find my red mug" agent: read the request, rank the rooms, go to the best one, search
it, pick the described instance among those in view, confirm, STOP — and ask when unsure; if the
confirmation fails, the next room.

Each stage is a component with a few interchangeable implementations, so that a failure can be
charged to one stage and each stage can be replaced by its oracle in turn (issue 36's ablations):

* rooms (:class:`RoomOrder`): ``prior`` (the trained object→room prior's P(room type | category),
  nearer rooms first among equals: :class:`PriorRooms`), ``nearest`` (nearest first), ``oracle``
  (the target's room first); a room the request names goes first whatever the order;
* going to a room and searching it: along shortest paths of the graph (:func:`path_between`),
  visiting the room's viewpoints nearest first — all of them before choosing (``search: room``),
  or until a fitting instance is in view (``greedy``); or, from the room's nearest viewpoint, the
  trained search policy (``learned``) or its oracle (``oracle``: straight to the nearest instance
  of the category not seen yet); what is seen on the way counts too;
* choosing (:func:`choose`): ``attributes`` (a candidate whose colour, size, room and anchor fit every
  word of the request — a listener that reads the true attributes, the upper bound a learned
  listener is measured against; a candidate that does not fit is passed by and the search goes
  on), ``first`` (the first instance seen), ``oracle`` (the target once it is among the candidates;
  before that none of them, so the search goes on), ``listener`` (a trained referring-expression
  listener ranks the candidates seen against the request's words,
  :class:`~langnav.tasks.find.components.LearnedListener`; those within ``margin`` of the best tie);
* asking (``dialogue``): when the best candidates tie, one question; the simulated user answers
  from the ground truth: which one, when the target is among them, else none of them (they are
  passed by and the search goes on);
* confirming (``verify``): ``oracle`` (accepts the target only), ``none`` (accepts any choice),
  ``learned`` (a trained success verifier: its category is in the view the agent faces).

What an object looks like from a viewpoint is the houses' perception (:func:`view_boxes`: in one
of the 36 views, line of sight, small objects only from nearby). The trained prior and listener are
loaded from their runs, as are the trained RoomNav navigator (``navigator: learned``), object-search
policy (``search: learned``) and verifier (``verify: learned``): :mod:`~langnav.tasks.find.components`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from langnav.tasks.find.data import FindEpisode, instance_viewpoints
from langnav.tasks.find.parse import ParsedRequest
from langnav.world.houses.house import House
from langnav.world.houses.perception import ViewBoxes, view_boxes

class Navigator(Protocol):
    """What ``navigator: learned`` asks of a navigator (:class:`~langnav.tasks.find.components.LearnedRoomNav`)."""

    def go(self, house: House, start: int, heading: float, room_type: str) -> tuple[list[int], float]: ...


class Searcher(Protocol):
    """What ``search: learned`` asks of a search policy (:class:`~langnav.tasks.find.components.LearnedSearch`)."""

    def search(self, house: House, start: int, heading: float, category: str) -> tuple[list[int], float, bool]: ...


class Verifier(Protocol):
    """What ``verify: learned`` asks of a verifier (:class:`~langnav.tasks.find.components.LearnedVerifier`)."""

    def accepts(self, view: HouseView, viewpoint: int, obj: int) -> bool: ...


class Listener(Protocol):
    """What the ``listener`` chooser asks of a listener (:class:`~langnav.tasks.find.components.LearnedListener`)."""

    def scores(self, view: HouseView, text: str, candidates: Sequence[int], looked_from: Iterable[int]) -> np.ndarray: ...

SKIP_ROOMS = ("stairs",)
"""Room types never searched."""


def path_between(house: House, a: int, b: int) -> list[int]:
    """The viewpoints of a shortest path from ``a`` to ``b`` (``a`` first), local indices."""
    hop = house.scan.next_hop
    path = [int(a)]
    while path[-1] != b:
        nxt = int(hop[path[-1], b])
        if nxt < 0:
            raise ValueError(f"house {house.name}: viewpoint {b} cannot be reached from {a}")
        path.append(nxt)
    return path


@dataclass
class HouseView:
    """What the agent can know of a house by looking: per viewpoint, the objects in view (and how
    far), per object the viewpoints that see it within the success distance, and every object's
    box in every view (``boxes``; ``owners``: the flat viewpoint·36 + view of each entry)."""

    house: House
    seen: list[dict[int, float]]
    success: list[np.ndarray]
    boxes: ViewBoxes
    owners: np.ndarray

    @classmethod
    def of(cls, house: House, success_distance_m: float) -> HouseView:
        boxes = view_boxes(house, house.priors)
        owners = boxes.owners()
        seen: list[dict[int, float]] = [{} for _ in range(house.scan.num_viewpoints)]
        for vp, obj, d in zip((owners // 36).tolist(), boxes.objects.tolist(), boxes.distance.tolist()):
            seen[vp][obj] = min(d, seen[vp].get(obj, np.inf))
        return cls(house, seen, instance_viewpoints(house, success_distance_m, boxes), boxes, owners)

    def room_viewpoints(self, room: int) -> np.ndarray:
        h = self.house
        return np.flatnonzero((np.asarray(h.vp_room) == room) & (np.asarray(h.vp_kind) == "room"))


@dataclass
class Memory:
    """What the agent has seen in a house so far, kept across the requests of a lifelong session
    (:mod:`~langnav.tasks.find.sessions`)."""

    objects: dict[int, None] = field(default_factory=dict)
    """Every object instance seen, in the order first seen (an ordered set)."""
    looked_from: set[int] = field(default_factory=set)
    """Every viewpoint looked from."""

    def remember(self, view: HouseView, viewpoint: int) -> None:
        """What ``viewpoint`` shows joins the memory."""
        self.looked_from.add(int(viewpoint))
        for obj in view.seen[viewpoint]:
            self.objects.setdefault(int(obj), None)

    def instances(self, house: House, category: str) -> list[int]:
        """The remembered instances of ``category``, in the order first seen."""
        return [i for i in self.objects if house.objects[i].category == category]


class RoomOrder:
    """Orders the rooms of a house for a request (see the module docstring)."""

    def scores(self, view: HouseView, request: ParsedRequest, target: int) -> np.ndarray:
        """(R,) a score per room, higher first (ties: nearer first)."""
        return np.zeros(len(view.house.rooms))

    def order(self, view: HouseView, request: ParsedRequest, start: int, target: int) -> list[int]:
        h = view.house
        dist = h.scan.distances[start]
        near = np.array([dist[vps].min() if len(vps := view.room_viewpoints(r)) else np.inf for r in range(len(h.rooms))])
        scores = self.scores(view, request, target)
        named = np.array([request.room is not None and r.type == request.room for r in h.rooms], float)
        rooms = [r for r in range(len(h.rooms)) if h.rooms[r].type not in SKIP_ROOMS and np.isfinite(near[r])]
        return sorted(rooms, key=lambda r: (-named[r], -scores[r], near[r]))


class NearestRooms(RoomOrder):
    """Nearest first."""


class OracleRoom(RoomOrder):
    """The target's room first."""

    def scores(self, view: HouseView, request: ParsedRequest, target: int) -> np.ndarray:
        out = np.zeros(len(view.house.rooms))
        out[view.house.objects[target].room] = 1.0
        return out


class PriorRooms(RoomOrder):
    """The trained object→room prior's P(room type | category): ``rank(category) -> {room type: p}``."""

    def __init__(self, rank) -> None:
        self.rank = rank

    def scores(self, view: HouseView, request: ParsedRequest, target: int) -> np.ndarray:
        p = self.rank(request.category)
        return np.array([p.get(r.type, 0.0) for r in view.house.rooms])


ChooserName = Literal["attributes", "first", "oracle", "listener"]


def _attributes(view: HouseView, i: int) -> dict[str, object]:
    h = view.house
    o = h.objects[i]
    anchor = (o.relation, h.objects[o.parent].category) if o.parent >= 0 else None
    return {"colour": o.colour, "size": o.size, "room": h.rooms[o.room].type, "anchor": anchor}


def choose(view: HouseView, request: ParsedRequest, candidates: Sequence[int], how: ChooserName, target: int) -> tuple[int | None, list[int]]:
    """The chosen candidate and the candidates tied with it (the choice first); ``attributes``
    chooses only among candidates that fit every word of the request (None: none does yet, so the
    search goes on)."""
    if how == "first":
        return candidates[0], [candidates[0]]
    if how == "oracle":  # the target once it is among them; until then none (the search goes on), as the user's "neither"
        return (target, [target]) if target in candidates else (None, [])
    said = {k: v for k, v in (("colour", request.colour), ("size", request.size), ("room", request.room), ("anchor", request.anchor)) if v is not None}

    def score(i: int) -> int:
        a = _attributes(view, i)
        return sum(a[k] == v for k, v in said.items())

    tied = [i for i in candidates if score(i) == len(said)]
    return (tied[0] if tied else None), tied


@dataclass(frozen=True)
class AgentConfig:
    """Which implementation each stage uses (module docstring)."""

    rooms: Literal["prior", "nearest", "oracle"] = "nearest"
    chooser: ChooserName = "attributes"
    dialogue: bool = True
    verify: Literal["oracle", "none", "learned"] = "oracle"
    """Confirming the choice where the agent stops: ``oracle`` (the target only), ``none`` (any),
    ``learned`` (a trained success verifier: the category is in the view the agent faces,
    :class:`~langnav.tasks.find.components.LearnedVerifier`)."""
    search: Literal["room", "greedy", "learned", "oracle"] = "room"
    """``room``: search the whole room, then choose among what fits (ties among them are seen, and
    asked about); ``greedy``: choose as soon as a fitting instance is in view; ``learned``: a
    trained object-search policy searches for the category from the room's entry until it STOPs
    (:class:`~langnav.tasks.find.components.LearnedSearch`), then the agent chooses among what it
    has seen; ``oracle``: what the learned search is asked, done perfectly — from the room's
    entry, the shortest path to the nearest viewpoint that sees an instance of the category not
    seen yet within the success distance, anywhere in the house, then the choice."""
    max_steps: int = 300
    """Graph hops before the agent gives up."""
    navigator: Literal["graph", "learned"] = "graph"
    """How the agent gets to a room: ``graph`` (shortest paths of the house's graph, a map the
    agent is given), ``learned`` (a trained RoomNav navigator told "go to the <room>", which
    stops in a room of that type or fails to: :class:`~langnav.tasks.find.components.LearnedRoomNav`;
    the search inside the room still walks the graph)."""
    margin: float = 0.05
    """``listener``: candidates whose cosine is within this of the best one's tie with it (the
    agent asks which, with ``dialogue``); set on val."""


@dataclass
class Outcome:
    """One episode's result."""

    episode_id: str
    success: bool
    path: list[int]
    rooms_tried: list[int]
    questions: int
    stages: dict[str, bool] = field(default_factory=dict)
    """room (the target's room entered), category (an instance of its category seen), instance (the
    target chosen), verified (the choice accepted)."""
    chosen: int | None = None
    """The instance accepted at the end (None: none was)."""
    seen: list[int] = field(default_factory=list)
    """The instances of the category seen, in the order first seen."""
    heading: float = 0.0
    """Where the agent faces at the end (radians; a lifelong session's next request starts so)."""


Asker = Callable[[list[int], int], "int | None"]
"""Answers a question about tied candidates: ``ask(tied, target)`` is the one meant, or None for
none of them."""


def simulated_user(tied: list[int], target: int) -> int | None:
    """The simulated user answers from the ground truth: the target when it is among the tied
    candidates, else none of them."""
    return target if target in tied else None


@dataclass(frozen=True)
class Components:
    """The trained parts a config's stages may need (:mod:`~langnav.tasks.find.components`)."""

    listener: Listener | None = None
    """For ``chooser: listener``."""
    navigator: Navigator | None = None
    """For ``navigator: learned``."""
    searcher: Searcher | None = None
    """For ``search: learned``."""
    verifier: Verifier | None = None
    """For ``verify: learned``."""

    def check(self, config: AgentConfig) -> None:
        """Refuse a config whose stage needs a part that is not given."""
        for needed, part, what in ((config.chooser == "listener", self.listener, "chooser 'listener' needs a listener (a refexp run: --listener RUN)"),
                                   (config.navigator == "learned", self.navigator, "navigator 'learned' needs a navigator (a RoomNav run: --roomnav RUN)"),
                                   (config.search == "learned", self.searcher, "search 'learned' needs a search policy (an objectnav run: --search RUN)"),
                                   (config.verify == "learned", self.verifier, "verify 'learned' needs a verifier (a verifier run: --verifier RUN)")):  # fmt: skip
            if needed and part is None:
                raise ValueError(what)


NO_COMPONENTS = Components()


def run_episode(view: HouseView, episode: FindEpisode, request: ParsedRequest, config: AgentConfig, rooms: RoomOrder,
                memory: Memory | None = None, parts: Components = NO_COMPONENTS, ask: Asker | None = None) -> Outcome:  # fmt: skip
    """The agent on one episode (module docstring); a request of no known target (``target`` -1:
    a person's, in the REPL) runs the same, its success and stages then say nothing. With ``memory`` (a lifelong session,
    :mod:`~langnav.tasks.find.sessions`), the remembered instances of the category are tried first,
    viewpoints already looked from are not searched again, and what is seen joins the memory. The
    trained ``parts`` a stage of ``config`` needs must be given. ``ask`` answers the agent's
    questions (default: :func:`simulated_user`; the REPL's asks the person)."""
    parts.check(config)
    ask = ask or simulated_user
    h = view.house
    target = episode.request.target
    path = [episode.start]
    seen_order: list[int] = []
    rejected: set[int] = set()
    stages = {"room": False, "category": False, "instance": False, "verified": False}
    questions = 0
    tried: list[int] = []
    looked = memory.looked_from if memory is not None else set()
    """Viewpoints already looked from: not searched again."""

    def look() -> None:
        """What the viewpoint just reached shows: instances of the category join the candidates."""
        here = path[-1]
        looked.add(here)
        if memory is not None:
            memory.remember(view, here)
        for obj in view.seen[here]:
            if h.objects[obj].category == request.category and obj not in seen_order:
                seen_order.append(obj)
        stages["room"] |= target >= 0 and int(h.vp_room[here]) == h.objects[target].room and h.vp_kind[here] == "room"
        stages["category"] |= bool(seen_order)

    pos = h.scan.positions

    def walk(to: int) -> None:
        nonlocal heading
        for v in path_between(h, path[-1], to)[1:]:
            dx, dy = pos[v, 0] - pos[path[-1], 0], pos[v, 1] - pos[path[-1], 1]
            heading = float(np.arctan2(dx, dy))  # the way it went (langnav.world.geometry: heading atan2(dx, dy))
            path.append(v)
            look()

    def try_candidates() -> bool:
        """Choose among the candidates not yet rejected, ask if they tie, go to the choice and
        confirm; whether it was accepted."""
        nonlocal questions
        while True:
            open_ = [i for i in seen_order if i not in rejected]
            if not open_:
                return False
            if config.chooser == "listener":
                cos = parts.listener.scores(view, episode.text, open_, looked)
                order = np.argsort(-cos, kind="stable")
                pick, tied = open_[order[0]], [open_[i] for i in order if cos[order[0]] - cos[i] <= config.margin]
            else:
                pick, tied = choose(view, request, open_, config.chooser, target)
            if pick is None:
                return False
            if len(tied) > 1 and config.dialogue:
                questions += 1
                said = ask(tied, target)
                if said is None:  # neither: search on
                    rejected.update(tied)
                    continue
                pick = said
            stages["instance"] |= pick == target
            goals = view.success[pick]
            if len(goals):  # else it stays where it saw the object from
                walk(int(goals[np.argmin(h.scan.distances[path[-1], goals])]))
            if config.verify == "none" or (config.verify == "oracle" and pick == target) or (config.verify == "learned" and parts.verifier.accepts(view, path[-1], pick)):
                stages["verified"] = True
                chosen.append(pick)
                return True
            rejected.add(pick)

    chosen: list[int] = []
    heading = episode.heading
    """Where the agent faces: it starts the learned navigator and search."""

    def done() -> Outcome:
        return Outcome(episode.episode_id, path[-1] in set(episode.success), path, tried, questions, stages, chosen[-1] if chosen else None, list(seen_order), heading)

    known: list[int] = []
    if memory is not None:
        here = path[-1]
        known = sorted(memory.instances(h, request.category), key=lambda i: min(h.scan.distances[here, view.success[i]], default=np.inf))
        seen_order.extend(known)
        stages["category"] |= bool(known)
    look()
    if known and try_candidates():
        return done()
    for room in rooms.order(view, request, episode.start, target):
        if len(path) > config.max_steps:
            break
        todo = set(view.room_viewpoints(room).tolist()) - looked
        if not todo:
            continue
        tried.append(room)
        if config.navigator == "learned" and int(h.vp_room[path[-1]]) != room:
            route, heading = parts.navigator.go(h, path[-1], heading, h.rooms[room].type)
            for v in route[1:]:
                path.append(v)
                look()
            here = path[-1]
            arrived = int(h.vp_room[here])
            if h.vp_kind[here] != "room" or h.rooms[arrived].type != h.rooms[room].type:
                continue  # it stopped elsewhere: this room is not searched
            if arrived != room:  # another room of the type: search that one
                tried[-1] = arrived
                todo = set(view.room_viewpoints(arrived).tolist()) - looked
        if config.navigator == "graph" and config.search in ("learned", "oracle") and (int(h.vp_room[path[-1]]) != room or h.vp_kind[path[-1]] != "room"):
            walk(min(todo, key=lambda v: (h.scan.distances[path[-1], v], v)))  # the room's nearest viewpoint: the search starts in the room
        if config.search == "oracle":
            left = [i for i, o in enumerate(h.objects) if o.category == request.category and i not in seen_order and len(view.success[i])]  # not seen yet
            if left:
                goals = np.concatenate([view.success[i] for i in left])
                walk(int(goals[np.argmin(h.scan.distances[path[-1], goals])]))
            if any(i not in rejected for i in seen_order) and try_candidates():  # also a target seen from afar, with nothing left to walk to
                return done()
            continue
        if config.search == "learned":
            route, heading, _ = parts.searcher.search(h, path[-1], heading, request.category)
            for v in route[1:]:
                path.append(v)
                look()
            if any(i not in rejected for i in seen_order) and try_candidates():
                return done()
            continue
        while todo and len(path) <= config.max_steps:
            nxt = min(todo, key=lambda v: (h.scan.distances[path[-1], v], v))
            walk(nxt)
            todo -= looked
            if config.search == "greedy" and any(i not in rejected for i in seen_order) and try_candidates():
                return done()
        if config.search == "room" and any(i not in rejected for i in seen_order) and try_candidates():
            return done()
    return Outcome(episode.episode_id, False, path, tried, questions, stages, None, list(seen_order), heading)


def path_length(house: House, path: Sequence[int]) -> float:
    """Metres walked along a path of neighbouring viewpoints."""
    pos = house.scan.positions
    return float(sum(np.linalg.norm(pos[b] - pos[a]) for a, b in zip(path[:-1], path[1:])))


def episode_metrics(view: HouseView, episode: FindEpisode, out: Outcome) -> dict[str, float]:
    """SR, SPL, rooms visited, questions and success by stage of one episode."""
    walked = path_length(view.house, out.path)
    best = episode.start_dts_m
    spl = float(out.success) * (1.0 if max(walked, best) == 0 else best / max(walked, best))
    return {
        "SR": float(out.success), "SPL": spl, "rooms": float(len(out.rooms_tried)), "questions": float(out.questions),
        **{f"stage_{k}": float(v) for k, v in out.stages.items()},
    }  # fmt: skip
