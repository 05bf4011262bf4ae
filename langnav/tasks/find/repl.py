"""``langnav repl --task find``: type a request ("find my red mug"), watch the modular agent guess
the room, go there, search, choose and confirm — and answer its questions.

``--checkpoint`` is an object-search policy's (``langnav train objectnav``): the agent searches its
houses (``--house``: by default the first unseen test house) with it. The other components are
flags: ``--prior RUN`` (room order; without it nearest first), ``--roomnav RUN`` (the navigator;
without it the house's graph), ``--listener RUN`` (the choice; without it the words are matched
against what the agent sees) and ``--verifier RUN`` (without it the choice is accepted). What it
has seen stays in its memory across requests in the house (``:forget`` clears it), so a later
request for something already seen goes straight there.

When the best candidates tie, the agent asks which one; the next line is the answer (a number,
"the blue one", "neither"). A request in words the agent does not know, an empty one, one for an
object the house has none of, and a contradictory one each get a one-line answer. ``:map FILE``
draws the last search (the path, and blue rings at the viewpoints of the instance chosen);
``:memory FILE`` draws the memory (blue rings: every viewpoint looked from); ``:rooms`` lists
the rooms in the order the agent would try them for the last request.
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

from langnav.errors import LangnavError
from langnav.tasks.commands import register_session
from langnav.tasks.find.agent import AgentConfig, Components, HouseView, Memory, NearestRooms, run_episode
from langnav.tasks.find.data import FindEpisode
from langnav.tasks.find.dialogue import AnswerError, describe, question, read_answer, telling
from langnav.tasks.find.parse import RequestError, Vocabulary, parse_request
from langnav.tasks.objectnav.repl import HOUSE
from langnav.tasks.repl import DEFAULT_MAP, POSE_HELP, START, Flag, Session, image_path
from langnav.world.houses.requests import Request

PRIOR = Flag("--prior", "find: an object→room prior run (room order; default nearest first)", type=Path)
ROOMNAV = Flag("--roomnav", "find: a RoomNav run (the navigator; default the house's graph)", type=Path)
LISTENER = Flag("--listener", "find: a referring-expression listener run (default: the words matched against what is seen)", type=Path)
VERIFIER = Flag("--verifier", "find: a success-verifier run of the --checkpoint's agent (default: the choice accepted)", type=Path)
SUCCESS_M = 1.5

HELP = (
    "type a request for an object (\"find my red mug\", \"where is the toothbrush?\"); when the agent asks which one, answer\n"
    "with a number, a few words (\"the blue one\") or \"neither\"\n"
    "commands:\n"
    "  :rooms        the rooms in the order the agent tries them for the last request\n"
    f"  :map [FILE]   draw the last search (default {DEFAULT_MAP})\n"
    "  :memory [FILE] draw what the agent remembers (blue rings: viewpoints looked from)\n"
    "  :forget       clear the memory\n" + POSE_HELP
)


class _Question(Exception):
    """Raised by the REPL's asker: the agent asks about ``tied``."""

    def __init__(self, tied: list[int]) -> None:
        super().__init__("question")
        self.tied = tied


@register_session
class FindSession(Session):
    """The find agent on one house of an object-search run (module docstring)."""

    task_name = "find"
    checkpoint_task = "objectnav"
    what = "an object-search agent (for the find agent)"
    example = '"find my red mug"'
    flags = (HOUSE, START, PRIOR, ROOMNAV, LISTENER, VERIFIER)
    help_text = HELP

    def load(self, args: argparse.Namespace) -> None:
        """The search policy, its house, the other components and the agent's config."""
        from langnav.tasks.find.components import LearnedListener, LearnedRoomNav, LearnedSearch, LearnedVerifier, load_prior
        from langnav.world import World
        from langnav.world.houses.house import priors_of

        searcher = LearnedSearch(args.checkpoint)
        task = searcher.task
        houses = {h.name: h for h in task.build_houses().houses}
        split = task.data.split_houses
        wanted = getattr(args, "house", None)
        if wanted:
            hits = [n for n in houses if n == wanted or n.startswith(wanted) or n.endswith(wanted)]
            if len(hits) != 1:
                raise LangnavError(f"--house {wanted!r}: {'no house' if not hits else f'{len(hits)} houses'} of this policy's world {'is' if not hits else 'match'} called so; its houses: {', '.join(houses)}")
            name = hits[0]
        else:
            name = next(iter(split.get("test") or split.get("val_unseen") or houses))
        self.house = houses[name]
        self.world = World([self.house.scan])
        self.view = HouseView.of(self.house, SUCCESS_M)
        self.vocab = Vocabulary.of(priors_of(self.house))
        verifier = LearnedVerifier(args.verifier, searcher) if getattr(args, "verifier", None) else None
        listener = LearnedListener(args.listener) if getattr(args, "listener", None) else None
        navigator = LearnedRoomNav(args.roomnav) if getattr(args, "roomnav", None) else None
        self.rooms = load_prior(args.prior) if getattr(args, "prior", None) else NearestRooms()
        self.parts = Components(listener=listener, navigator=navigator, searcher=searcher, verifier=verifier)
        self.config = AgentConfig(rooms="prior" if getattr(args, "prior", None) else "nearest", navigator="learned" if navigator else "graph", search="learned",
                                  chooser="listener" if listener else "attributes", verify="learned" if verifier else "none", dialogue=True)  # fmt: skip
        self.memory = Memory()
        self.pending: dict | None = None
        self.last_request = None
        self.last_choice: int | None = None

    def default_start(self) -> int:
        kinds = list(self.house.vp_kind)
        return next((v for v in range(len(kinds)) if kinds[v] == "room" and self.world.degree[v] > 0), super().default_start())

    def plain_commands(self):
        plain = super().plain_commands()
        plain[":forget"] = self.forget
        plain[":rooms"] = self.room_order
        return plain

    def commands(self):
        table = super().commands()
        table[":map"] = lambda rest: self.save_map(Path(rest or DEFAULT_MAP))
        table[":memory"] = self.save_memory
        return table

    def status(self) -> str:
        cats = sorted({o.category for o in self.house.objects} & set(self.vocab.categories))
        return self.where() + f"\nhouse {self.house.name}; it has, among others: {', '.join(cats[:12])}"

    # ----- a request -----------------------------------------------------------------------------
    def follow(self, text: str) -> str:
        """A request, or the answer to the agent's question."""
        if self.pending is not None:
            try:
                said = read_answer(text, self.view, self.pending["tied"])
            except AnswerError as err:
                return f"{err}\n{question(self.view, self.pending['tied'])}"
            self.pending["answers"].append(said)
            return self.run(self.pending)
        try:
            request = parse_request(text, self.vocab)
        except RequestError as err:
            return f"I cannot read that: {err}"
        lines = []
        if request.unknown:
            lines.append(f"(words I do not know, left out: {', '.join(request.unknown)})")
        here = [o for o in self.house.objects if o.category == request.category]
        if not here:
            return "\n".join([*lines, f"this house has no {request.category}; try another request (:where lists some of what it has)"])
        state = {"text": text, "request": request, "start": self.viewpoint, "heading": self.heading, "memory": copy.deepcopy(self.memory), "answers": [], "tied": None, "notes": lines}
        return self.run(state)

    def run(self, state: dict) -> str:
        """Run the agent on the request from the saved pose, replaying the answers given."""
        answers = list(state["answers"])

        def ask(tied, target):
            if answers:
                return answers.pop(0)
            raise _Question(list(tied))

        req = state["request"]
        episode = FindEpisode("repl", "repl", self.house.name, state["start"], state["heading"],
                              Request(state["text"], -1, req.category, req.colour, req.size, req.room, req.anchor, ()), (), 0.0)  # fmt: skip
        memory = copy.deepcopy(state["memory"])
        try:
            out = run_episode(self.view, episode, req, self.config, self.rooms, memory=memory, parts=self.parts, ask=ask)
        except _Question as q:
            state["tied"] = q.tied
            self.pending = state
            return "\n".join([*state["notes"], question(self.view, q.tied)])
        self.pending = None
        self.memory = memory
        self.last_request = req
        self.trajectory = out.path
        self.viewpoint, self.heading = out.path[-1], out.heading
        self.last_choice = out.chosen
        h = self.house
        lines = list(state["notes"])
        lines.append("rooms tried: " + (", ".join(f"the {h.rooms[r].type}" for r in out.rooms_tried) or "none (it was in view)"))
        moves = len(out.path) - 1
        if out.seen:
            keys = telling(self.view, out.seen) if len(out.seen) > 1 else ["colour", "room"]
            lines.append(f"seen: {'; '.join(describe(self.view, i, keys) for i in out.seen)}")
        if out.chosen is None:
            lines.append(f"gave up after {moves} moves: no {req.category} it saw was accepted")
        else:
            lines.append(f"found it: {describe(self.view, out.chosen, ['colour', 'size', 'room', 'anchor'])} — stopped at {self.world.scans[0].viewpoints[self.viewpoint]} in the {self.room(self.viewpoint)} after {moves} moves"
                         + (f", {out.questions} question{'s' if out.questions != 1 else ''} asked" if out.questions else ""))  # fmt: skip
        return "\n".join(lines)

    # ----- commands ------------------------------------------------------------------------------
    def forget(self) -> str:
        self.memory = Memory()
        return "memory cleared"

    def room_order(self) -> str:
        if self.last_request is None:
            return "no request yet"
        order = self.rooms.order(self.view, self.last_request, self.viewpoint, -1) if self.config.rooms != "oracle" else []
        return "rooms in order: " + ", ".join(f"{k + 1}. the {self.house.rooms[r].type}" for k, r in enumerate(order))

    def save_map(self, path: Path) -> str:
        from langnav.world.houses.render import render_house

        image_path(path, ":map")
        goals = sorted(self.view.success[self.last_choice].tolist()) if self.last_choice is not None else None
        render_house(self.house, path, trajectory=self.trajectory, goals=goals)
        return f"saved map to {path} (red: the last search; blue rings: the viewpoints that see the instance chosen)"

    def save_memory(self, rest: str) -> str:
        from langnav.world.houses.render import render_house

        path = Path(rest or "find_memory.png")
        image_path(path, ":memory")
        render_house(self.house, path, trajectory=self.trajectory, goals=sorted(self.memory.looked_from) or None)
        return f"saved the memory's map to {path} ({len(self.memory.looked_from)} viewpoints looked from, {len(self.memory.objects)} objects remembered)"
