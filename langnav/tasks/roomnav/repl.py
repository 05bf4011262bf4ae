"""``langnav repl`` with a RoomNav navigator: name a room, watch it go there.

The house is procedural (``--house-seed``; the priors of the checkpoint's run), perceived as the
navigator was trained to (``task.perception``). A line that is not a ``:command`` is a command such
as "go to the kitchen", "find the living room" or just "kitchen": the room type it names is its
target (:func:`named_room_type`), the navigator runs greedily on the text as typed from where the
agent stands, and each step prints the viewpoint reached with its room (a doorway or a stair
flight is inside no room, as RoomNav's success counts it) and, for the heads the model
has, what they believed when the step was decided: RE's current room and its left / front / right
guesses, SG_CRD's current room and CP_Nxt's next room (CP_RS's room plan once at the start, SG_PN's
"did you pass a <target>?" at the end). The last line says whether the agent entered a room of the
target type (RoomNav's success, :class:`~langnav.tasks.roomnav.metrics.EnterRoom`).

A command that names no room of this house is an error listing the house's room types; the
pose commands (``:where``, ``:go``, ``:goto``, ``:turn``, ``:reset``, ``:map``) are
:class:`langnav.tasks.repl.Session`'s.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.commands import register_session
from langnav.tasks.repl import ACTION_NAMES, HOUSE_SEED, POSE_HELP, REAL_SCAN_FLAGS, START, Session, article, echo
from langnav.tasks.repl import named_phrases as named_room_types

HELP = """commands (RoomNav):
  <room command>  name a room and the navigator walks there from where it stands, printing each
                  step and its heads' beliefs (e.g. "go to the kitchen", "find the living room",
                  or just "bedroom"; :where lists the room types of this house)
  :where          where the agent is: room, heading, navigable neighbours; the house's room types
""" + POSE_HELP

__all__ = ["ACTION_NAMES", "HELP", "RoomNavSession", "named_room_type", "named_room_types"]


def named_room_type(text: str, types: Sequence[str], house_types: Sequence[str]) -> str:
    """The one room type of the vocabulary ``types`` that ``text`` names, which must be one of
    ``house_types`` (this house's); otherwise a one-line :class:`LangnavError` listing them."""
    has = ", ".join(house_types)
    found = named_room_types(text, types)
    if not found:
        raise LangnavError(f"no room of this house is named in {echo(text)}; this house has: {has}")
    if len(found) > 1:
        raise LangnavError(f"{echo(text)} names {len(found)} rooms ({', '.join(found)}); name the one room to go to")
    if found[0] not in house_types:
        raise LangnavError(f"this house has no {found[0]}; it has: {has}")
    return found[0]


@register_session
class RoomNavSession(Session):
    """The REPL's state for a RoomNav navigator: a one-house world with its room labels, the
    navigator, the agent's pose and last trajectory (see the module docstring)."""

    task_name = "roomnav"
    what = "a RoomNav navigator"
    example = '"go to the kitchen"'
    flags = (HOUSE_SEED, START)
    help_text = HELP
    refusals = dict.fromkeys(REAL_SCAN_FLAGS, "--task roomnav runs in a procedural house (--house-seed): {option} is for real scans, which carry no room labels")

    def load(self, args: argparse.Namespace) -> None:
        """Read the RoomNav checkpoint; build the house, its room labels, features and the model."""
        import torch

        from langnav.env import BatchNavEnv, EnvConfig
        from langnav.features.procedural import ProceduralFeatures
        from langnav.tasks.base import load_run
        from langnav.tasks.roomnav.rooms import RoomMap
        from langnav.tasks.roomnav.task import RoomNavTask
        from langnav.world import World
        from langnav.world.houses import generate_house
        from langnav.world.houses.priors import load_priors

        run = load_run(args.checkpoint, RoomNavTask, self.what)
        self.task = task = run.task
        cfg = task.config
        priors = load_priors(cfg.world.priors)
        self.house = generate_house(f"repl{args.house_seed}", args.house_seed, priors=priors)
        world = World([self.house.scan])
        self.world = world
        self.rooms = RoomMap.from_houses(world, [self.house], types=priors.room_types)
        features = ProceduralFeatures([self.house], room_types=cfg.task.perception == "full").table(world)
        task.rooms, task.tokenizer, task.features = self.rooms, run.tokenizer(), features
        task.check_checkpoint(run.extra, str(run.path))
        self.env = task.env = BatchNavEnv(world, features, EnvConfig(action_space=cfg.task.action_space, max_steps=cfg.task.max_steps))
        self.model = run.load_model(task.build_model())
        self.torch = torch

    def default_start(self) -> int:
        """The first viewpoint inside a room with a neighbour (else the follower's default)."""
        ok = (self.world.scans[0].degree > 0) & (self.rooms.vp_type >= 0)
        return int(np.argmax(ok)) if ok.any() else super().default_start()

    def room(self, v: int) -> str:
        """Room of viewpoint ``v`` as RoomNav counts it: its type when it is inside a room, else
        "doorway of the <room>" or "stair flight" (inside no room: not an entry into one)."""
        name = self.house.room_type(v)
        if self.rooms.vp_type[v] >= 0:
            return name
        kind = str(self.house.vp_kind[v])
        if kind == "door":
            return f"doorway of the {name}"
        if kind == "stair":
            return "stair flight"
        return f"edge of the {name}"

    def house_types(self) -> list[str]:
        """The room types a user may ask for in this house."""
        return self.rooms.type_names_in(0)

    def status(self) -> str:
        """:meth:`where` and this house's room types."""
        return self.where() + f"\nthis house has: {', '.join(self.house_types())} (e.g. \"go to the {self.house_types()[0]}\")"

    def follow(self, text: str) -> str:
        """Run the navigator on a room command from the current pose; returns the step log."""
        from langnav.tasks import runner
        from langnav.tasks.roomnav.metrics import EnterRoom
        from langnav.tasks.roomnav.agent import NavigatorAgent
        from langnav.text.tokenizer import tokenize

        target = named_room_type(text, self.rooms.types, self.house_types())
        target_id = self.rooms.types.index(target)
        cfg = self.task.config
        limit = cfg.text.max_length
        words = len(tokenize(text))
        if words + 1 > limit:  # (+1: the end token)
            raise LangnavError(f"command of {words} tokens: the navigator reads at most {limit - 1}; shorten it")
        ids = self.task.tokenizer.encode(text, limit)
        tokens, lengths = np.array([ids], dtype=np.int64), np.array([len(ids)], dtype=np.int64)
        decisions: list[dict[str, Any]] = []

        def on_step(out, act, obs, env) -> None:
            if env.done[0]:
                return
            decisions.append({"viewpoint": int(env.viewpoint[0]), "heading": float(env.heading[0]), "action": int(act[0]), "extras": {k: v[0].detach() for k, v in out.extras.items() if k in ("re_logits", "crd_logits", "next_logits", "stage1")}})

        with self.torch.no_grad():
            agent = NavigatorAgent(self.model, tokens, lengths, visited=self.model.config.visited_flag)
            env = runner.run_episodes(self.env, agent, runner.argmax, np.array([self.viewpoint]), np.array([self.heading]), on_step=on_step)
            passed = None
            if self.model.config.sg_pn and decisions:
                stage1 = decisions[-1]["extras"]["stage1"][None]
                passed = float(self.model.passed_logits(stage1, self.torch.tensor([target_id])).sigmoid()[0])
        scan = self.world.scans[0]
        path = [int(v) for v in env.trajectory_indices()[0]]
        lines = [f"target: {article(target)} (from {scan.viewpoints[self.viewpoint]} in the {self.room(self.viewpoint)})"]
        if agent.plan_logits is not None:
            lines.append(f"  CP_RS plan: {self._plan(agent.plan_logits[0])}")
        if not self.model.config.heads:
            lines.append("  (this navigator has no room heads: no beliefs to show)")
        after = [(d["viewpoint"], d["heading"]) for d in decisions[1:]] + [(int(env.viewpoint[0]), float(env.heading[0]))]
        for k, (d, (v, h)) in enumerate(zip(decisions, after), 1):
            at = f"{scan.viewpoints[v]} ({self.room(v)}), heading {math.degrees(h) % 360:.0f}°"
            if d["action"] == 0:
                lines.append(f"  step {k}: STOP at {at}")
            elif v != d["viewpoint"] or cfg.task.action_space == "panoramic":
                lines.append(f"  step {k}: -> {at}")
            else:
                lines.append(f"  step {k}: {ACTION_NAMES[d['action']]} at {at}")
            beliefs = self._beliefs(d["extras"])
            if beliefs:
                lines.append(f"      beliefs in the {self.room(d['viewpoint'])}: {beliefs}")
        if passed is not None:
            lines.append(f"  SG_PN: passed {article(target)}? {'yes' if passed >= 0.5 else 'no'} ({passed:.0%} yes)")
        if not decisions or decisions[-1]["action"] != 0:
            lines.append(f"  (the step limit of {cfg.task.max_steps} actions ended the episode)")
        heading = float(env.heading[0])
        moves = sum(1 for a, b in zip(path, path[1:]) if a != b)
        inside = EnterRoom(self.rooms).inside(np.array(path), np.full(len(path), target_id))
        reached = "yes" if inside.any() else "no"
        if inside[0]:
            reached += " (it started in one)"
        self.viewpoint, self.heading, self.trajectory = path[-1], heading, path
        end = self.viewpoint
        lines.append(f"stopped at {scan.viewpoints[end]} in the {self.room(end)}, heading {math.degrees(heading) % 360:.0f}°, after {moves} move{'' if moves == 1 else 's'} — reached {article(target)}: {reached}")
        return "\n".join(lines)

    def _top(self, probs) -> str:
        k = int(probs.argmax())
        return f"{self.rooms.types[k]} {float(probs[k]):.0%}"

    def _beliefs(self, extras: dict[str, Any]) -> str:
        """One line of what the heads believed at a decision (empty without heads)."""
        parts = []
        if "re_logits" in extras:
            re_logits = extras["re_logits"]
            sectors = ", ".join(f"{side} {self._top(re_logits[i].sigmoid())}" for i, side in ((1, "left"), (2, "front"), (3, "right")))
            parts.append(f"RE here {self._top(re_logits[0].softmax(-1))}; {sectors}")
        if "crd_logits" in extras:
            parts.append(f"SG_CRD here {self._top(extras['crd_logits'].sigmoid())}")
        if "next_logits" in extras:
            parts.append(f"CP_Nxt next {self._top(extras['next_logits'].softmax(-1))}")
        return " | ".join(parts)

    def _plan(self, logits) -> str:
        """CP_RS's greedy room sequence (written target first) in walking order."""
        end = len(self.rooms.types)
        seq = []
        for t in logits.argmax(-1).tolist():
            if t >= end:
                break
            seq.append(self.rooms.types[t])
        return " → ".join(reversed(seq)) if seq else "(no room)"
