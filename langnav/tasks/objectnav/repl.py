"""``langnav repl`` with an object-search agent: name an object, watch it look for it.

The houses are the checkpoint's own benchmark (its ``world`` config: the training houses and the
unseen val_unseen / test ones), perceived by the checkpoint's detector (noisy or ground truth,
:mod:`~langnav.tasks.objectnav.search.detector`); the REPL starts in the first unseen house (``--house
NAME`` picks another, ``:house`` lists and switches). A line that is not a ``:command`` names the
object to find — "find a toilet", "where is the sofa", "go find a cup" or just "toilet"
(:func:`named_categories`) — and the agent searches greedily from where it stands, as
``langnav eval objectnav`` runs it. Each step prints the action and where it led, with the policy's
probability of that action and of STOP, and what the detector reported for the goal in the
panorama the step was decided in: how many of the 36 views show it, its largest share of a view,
the distance of the nearest detection (the policy's proximity input is ``1 / (1 + distance)``)
and, from the house annotations, whether the detection is **true** (an instance of the goal is in
that view: which one, how far) or **false** (what the view really shows), or that the detector
**missed** an instance in view. The last line says whether the agent STOPped at a success
viewpoint (one that sees an instance within the success distance) with the episode's SR, SPL,
SoftSPL and DTS (:mod:`~langnav.tasks.objectnav.search.metrics`). ``:map`` draws the house with the
path, the goal's instances (numbered as in the step log) and its success viewpoints.

An object this house has none of is an error naming the houses that have one (or, when none does,
listing this house's objects); the pose commands (``:where``, ``:go``, ``:goto``, ``:turn``,
``:reset``, ``:map``) are :class:`langnav.tasks.repl.Session`'s.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.commands import register_session
from langnav.tasks.objectnav.search.maps import INSTANCE_BGR, SUCCESS_BGR, plural
from langnav.tasks.repl import ACTION_NAMES, HOUSE_SEED, POSE_HELP, REAL_SCAN_FLAGS, START, Flag, Session, article, echo, image_path, named_phrases

HELP = """commands (object search):
  <object>        name an object and the agent searches for it from where it stands, printing each
                  step and what its detector reported (e.g. "find a toilet", "where is the sofa",
                  or just "cup"; :where lists the objects of this house); :map then also draws
                  the object's instances and the viewpoints that count as finding it
  :where          where the agent is: room, heading, navigable neighbours; the house and its objects
  :house [NAME]   list the checkpoint's houses, or go to house NAME (a unique start or end of its name)
""" + POSE_HELP

__all__ = ["HELP", "HOUSE", "ObjectNavSession", "named_categories", "plural"]

HOUSE = Flag("--house", "the house of the checkpoint's benchmark to search in, by name or a unique start or end of it (default: its first unseen house; :house lists them)")
"""The flag only this session reads."""
SPLIT_ORDER = ("train", "val_unseen", "test")
"""The order houses are listed in (val_seen episodes are drawn in the training houses)."""
SPLIT_NOTES = {"train": "seen in training", "val_unseen": "unseen in training", "test": "unseen in training"}
SHOWN_HOUSES = 8
"""Most houses an error naming "houses with one" lists."""
SHOWN_FALSE = 3
"""Most categories a false detection's "the view shows ..." names."""
_INSTANCE, _SUCCESS = INSTANCE_BGR, SUCCESS_BGR
"""BGR colours of the goal's instances and its success viewpoints on ``:map``
(:mod:`langnav.tasks.objectnav.search.maps` draws it)."""


def named_categories(text: str, categories: Sequence[str]) -> list[str]:
    """Categories of ``categories`` that ``text`` names (singular or plural), in order of first
    mention, without repeats; the longest name starting at a word wins ("wine glass", not "glass")."""
    alias = {plural(c): c for c in categories}
    alias.update({c: c for c in categories})
    return list(dict.fromkeys(alias[a] for a in named_phrases(text, list(alias))))


@dataclass(frozen=True)
class Decision:
    """One step of a search: where it was decided and what the policy chose."""

    viewpoint: int
    """Global viewpoint the step was decided at."""
    heading: float
    action: int
    p_action: float
    """The policy's probability of the action taken (greedy: the largest)."""
    p_stop: float
    seen: bool
    """Whether the goal counted as detected (the policy's input) when the step was decided."""


def _degrees(heading: float) -> int:
    """A heading (radians) in whole degrees 0..359 (359.7° is 0°, not 360°)."""
    return round(math.degrees(heading)) % 360


def _side(rel_degrees: float) -> str:
    """ahead / right / left / behind for a direction relative to the agent's heading."""
    rel = (rel_degrees + 180) % 360 - 180
    if abs(rel) < 30:
        return "ahead"
    if abs(rel) < 150:
        return "right" if rel > 0 else "left"
    return "behind"


@register_session
class ObjectNavSession(Session):
    """The REPL's state for an object-search agent: the checkpoint's task (houses, detector, goal
    tables), the policy, the current house, the agent's pose and last trajectory, and the goal of
    the last search (see the module docstring)."""

    task_name = "objectnav"
    what = "an object-search agent"
    example = '"find a toilet"'
    flags = (HOUSE, START)
    help_text = HELP
    refusals = {
        **dict.fromkeys(REAL_SCAN_FLAGS, "--task objectnav searches the procedural houses of the checkpoint's benchmark: {option} is for real scans, which carry no object annotations"),
        HOUSE_SEED: "--task objectnav searches the houses of the checkpoint's benchmark, not a house of a seed: pick one with --house NAME (:house lists them)",
    }

    def commands(self) -> dict[str, Callable[[str], str]]:
        """The pose commands and ``:house [NAME]``."""
        return {**super().commands(), ":house": self.switch_house}

    # ----- loading ----------------------------------------------------------------------------
    def load(self, args: argparse.Namespace) -> None:
        """Read the object-search checkpoint; set its task up and open the first house."""
        from langnav.tasks.objectnav.search.task import ObjectNavTask
        from langnav.world.houses.priors import load_priors

        task, model = ObjectNavTask.from_checkpoint(args.checkpoint, self.what)  # weights of another input layout: a LangnavError saying so
        self.task, self.model = task, model
        self.priors = load_priors(task.config.world.priors)
        split_houses = task.data.split_houses
        self.split_of = {n: split for split in SPLIT_ORDER for n in split_houses.get(split, [])}
        generated = {h.name: h for h in task.build_houses().houses}  # the houses task.setup built
        self.houses = {n: generated[n] for n in self.split_of}
        self.findable_in = {n: [] for n in self.houses}
        for s, c in sorted(task.data.success, key=lambda k: (k[0], task.categories[k[1]])):
            name = task.world.scan_names[s]
            if name in self.findable_in:
                self.findable_in[name].append(task.categories[c])
        wanted = getattr(args, "house", None)
        first = next(iter(split_houses.get("val_unseen", []) or self.houses))
        self.open_house(self.house_named(wanted, "--house") if wanted else first)

    def open_house(self, name: str) -> None:
        """Make house ``name`` the current one: its one-scan world for the pose commands, and the
        ground truth of what each view shows (to judge the detector)."""
        from langnav.features.procedural import ProceduralFeatures
        from langnav.tasks.objectnav.search.detector import true_detections
        from langnav.tasks.objectnav.search.maps import instance_numbers
        from langnav.world import World

        task = self.task
        s = task.world.scan_index(name)
        scan = task.world.scans[s]
        house = self.houses[name]
        if not np.array_equal(house.scan.viewpoints, scan.viewpoints):
            raise LangnavError(f"house {name}: the house generator now builds another graph than the checkpoint's task has; use the langnav it was trained with")
        store = ProceduralFeatures([house], self.priors)
        names = list(self.priors.categories)
        self.truth = true_detections(store.raw(name), self.priors)[..., [names.index(c) for c in task.categories]]
        """(n, 36, C) square-root share of each goal category per view of this house, ground truth."""
        self.boxes = store.boxes(name)
        self.house, self.scan_id, self.offset = house, s, int(task.world.offsets[s])
        self.world = World([scan])
        self.goal: int | None = None
        """Category index of the last search (drawn by :map)."""
        self.instance = instance_numbers(house)
        """Object index → its number among the instances of its category (1, 2, ...)."""

    def house_named(self, arg: str, what: str) -> str:
        """The house of this checkpoint that ``arg`` names: its name, or a unique start or end of it."""
        if arg in self.houses:
            return arg
        hits = [n for n in self.houses if n.startswith(arg) or n.endswith(arg)]
        if len(hits) == 1:
            return hits[0]
        listed = ", ".join(self.houses)
        if hits:
            raise LangnavError(f"{what}: {echo(arg)} matches {len(hits)} houses ({', '.join(hits[:SHOWN_HOUSES])}); give more of the name")
        raise LangnavError(f"{what}: no house of this checkpoint is called {echo(arg)}; its houses: {listed}")

    # ----- the house ----------------------------------------------------------------------------
    def findable(self) -> list[str]:
        """The objects a search in this house may look for (goal categories with success viewpoints)."""
        return self.findable_in[self.house.name]

    def house_line(self) -> str:
        """Which house this is, and whether the agent saw it in training."""
        name = self.house.name
        split = self.split_of[name]
        return f"house {name} ({split}: {SPLIT_NOTES[split]}), one of {len(self.houses)} houses (:house lists them)"

    def status(self) -> str:
        """:meth:`where`, the house and the objects it has to find."""
        has = self.findable()
        example = f' (e.g. "find {article(has[0])}")' if has else ""
        return f"{self.where()}\n{self.house_line()}\nthis house has: {', '.join(has) or 'no object to find'}{example}"

    def list_houses(self) -> str:
        """``:house``: every house of the checkpoint, its split and how many objects it has to find."""
        width = max(len(n) for n in self.houses)
        lines = [f"the checkpoint's {len(self.houses)} houses (the agent is in {self.house.name}):"]
        for name in self.houses:
            split = self.split_of[name]
            here = "  <- here" if name == self.house.name else ""
            lines.append(f"  {name:<{width}}  {split:<10}  {SPLIT_NOTES[split]}, {len(self.findable_in[name])} objects to find{here}")
        return "\n".join(lines)

    def switch_house(self, arg: str) -> str:
        """``:house [NAME]``: list the houses, or stand at the default start of house NAME."""
        if not arg:
            return self.list_houses()
        self.open_house(self.house_named(arg, ":house NAME"))
        self.start = self.default_start()
        self.reset()
        return self.status()

    # ----- naming the goal ----------------------------------------------------------------------
    def target(self, text: str) -> int:
        """The goal category index ``text`` names; a one-line :class:`LangnavError` otherwise."""
        task = self.task
        has = self.findable()
        listed = ", ".join(has) or "no object to find"
        vocabulary = list(dict.fromkeys([*self.priors.categories, *task.categories]))
        found = named_categories(text, vocabulary)
        if not found:
            raise LangnavError(f"no object of this house is named in {echo(text)}; this house has: {listed}")
        if len(found) > 1:
            raise LangnavError(f"{echo(text)} names {len(found)} objects ({', '.join(found)}); name the one object to find")
        name = found[0]
        if name not in task.cat_index:
            raise LangnavError(f"the agent was not trained to find {article(name)}; this house has: {listed}")
        if name in has:
            return task.cat_index[name]
        present = any(o.category == name for o in self.house.objects)
        lead = f"this house's {name} is no goal here (no start reaches a viewpoint that sees it)" if present else f"this house has no {name}"
        others = [n for n in self.houses if n != self.house.name and name in self.findable_in[n]]
        if not others:
            raise LangnavError(f"{lead}, nor does any other house of this checkpoint have one to find; this house has: {listed}")
        shown = ", ".join(f"{n} ({self.split_of[n]})" for n in others[:SHOWN_HOUSES]) + (f", … {len(others) - SHOWN_HOUSES} more" if len(others) > SHOWN_HOUSES else "")
        raise LangnavError(f"{lead}; houses with {article(name)} to find: {shown} (:house NAME goes there)")

    # ----- the search ---------------------------------------------------------------------------
    def search(self, goal: int) -> tuple[list[Decision], np.ndarray, bool, float]:
        """One greedy episode for category ``goal`` from the current pose, as ``task.evaluate``
        runs it: the decisions, the global trajectory, whether it STOPped, the final heading."""
        task = self.task
        starts, goals, heads = np.array([self.offset + self.viewpoint]), np.array([goal]), np.array([self.heading])
        decisions: list[Decision] = []

        def record(obs, live, logits, a) -> None:
            probs = logits.softmax(1)[0]
            k = int(a[0])
            decisions.append(Decision(int(obs["viewpoint"][0]), float(obs["heading"][0]), k, float(probs[k]), float(probs[0]), bool(live["seen"][0])))

        env, stop = task.rollout(starts, goals, heads, task.greedy(self.model, 1, record))
        stopped = bool(stop[0])
        return decisions, np.asarray(env.trajectory_indices()[0], np.int64), stopped, float(env.heading[0])

    def follow(self, text: str) -> str:
        """Search for the object ``text`` names from the current pose; returns the step log."""
        from langnav.tasks.objectnav.search.data import ObjectNavEpisode
        from langnav.tasks.objectnav.search.metrics import episode_metrics

        task = self.task
        c = self.target(text)
        name = task.categories[c]
        g0 = self.offset + self.viewpoint
        d0 = float(task.dts(np.array([g0]), np.array([c]))[0])
        if not math.isfinite(d0):
            raise LangnavError(f"no viewpoint that sees {article(name)} can be reached from here; :goto or :reset to another place first")
        decisions, path, stopped, heading = self.search(c)
        local = [int(g) - self.offset for g in path]
        episode = ObjectNavEpisode(episode_id="repl_0", split="repl", scan=self.house.name, start=g0, heading=self.heading, category=name, start_dts_m=d0)
        m = {k: float(v[0]) for k, v in episode_metrics(task.data, [episode], [path], np.array([stopped])).items()}
        walked = float(task.world.distance(path[:-1], path[1:]).sum()) if len(path) > 1 else 0.0

        instances = [o for o in self.house.objects if o.category == name]
        rooms = ", ".join(f"the {r}" for r in dict.fromkeys(self.house.plan.rooms[o.room].type for o in instances))
        count = len(task.data.success[(self.scan_id, c)])
        lines = [
            f"target: {article(name)} — {len(instances)} in this house (in {rooms}), seen within {task.config.data.success_distance_m:g} m from {count} viewpoint{'' if count == 1 else 's'}; "
            f"from {self.world.scans[0].viewpoints[self.viewpoint]} in the {self.room(self.viewpoint)}, {d0:.1f} m to the nearest of them"
        ]
        scan = self.world.scans[0]
        after = [(d.viewpoint, d.heading) for d in decisions[1:]] + [(int(path[-1]), heading)]
        for k, (d, (g, h)) in enumerate(zip(decisions, after), 1):
            v = g - self.offset
            at = f"{scan.viewpoints[v]} ({self.room(v)}), heading {_degrees(h)}°"
            if d.action == 0:
                lines.append(f"  step {k}: STOP at {at} [policy {d.p_action:.0%}]")
            else:
                moved = g != d.viewpoint or task.config.task.action_space == "panoramic"
                act = f"-> {at}" if moved else f"{ACTION_NAMES[d.action]} at {at}"
                lines.append(f"  step {k}: {act} [policy {d.p_action:.0%}, STOP {d.p_stop:.0%}]")
            newly = d.seen and (k == 1 or not decisions[k - 2].seen)
            lines.append(f"      detector in the {self.room(d.viewpoint - self.offset)}: {self.detector_report(d.viewpoint, c, d.heading)}" + ("; the goal counts as seen from here on" if newly else ""))
        if not stopped:
            lines.append(f"  (the step limit of {task.config.task.max_steps} actions ended the search: a search that does not STOP fails)")
        self.viewpoint, self.heading, self.trajectory, self.goal = local[-1], heading, local, c
        moves = sum(1 for a, b in zip(local, local[1:]) if a != b)
        found = "yes" if m["SR"] else "no"
        end = self.viewpoint
        lines.append(
            f"{'stopped' if stopped else 'ended'} at {scan.viewpoints[end]} in the {self.room(end)}, heading {_degrees(heading)}°, after {moves} move{'' if moves == 1 else 's'} — "
            f"found {article(name)}: {found} (SR {m['SR']:.0f}, SPL {m['SPL']:.2f}, SoftSPL {m['SoftSPL']:.2f}, DTS {m['DTS']:.1f} m; walked {walked:.1f} m, shortest {d0:.1f} m)"
        )
        return "\n".join(lines)

    # ----- the detector, judged -----------------------------------------------------------------
    def view_name(self, k: int, heading: float) -> str:
        """``view K (right)``: a view and its direction from an agent facing ``heading`` (radians)."""
        from langnav.world.geometry import NUM_HEADINGS

        rel = (k % NUM_HEADINGS) * 360 / NUM_HEADINGS - math.degrees(heading)
        tilt = {0: ", looking down", 2: ", looking up"}.get(k // NUM_HEADINGS, "")
        return f"view {k} ({_side(rel)}{tilt})"

    def shows(self, v: int, k: int, category: str | None = None) -> list[tuple[str, int, float]]:
        """(category, instance number, distance m) of the objects in view ``k`` of local viewpoint
        ``v``, nearest first (of ``category`` only when given)."""
        objects, _, distance = self.boxes.view(v, k)
        out = [(self.house.objects[int(o)].category, self.instance[int(o)], float(d)) for o, d in zip(objects, distance)]
        return [x for x in out if category is None or x[0] == category]

    def instance_at(self, v: int, k: int, category: str) -> str:
        """``toilet 2 at 1.8 m``: the nearest instance of ``category`` in view ``k`` of local viewpoint ``v``."""
        hits = self.shows(v, k, category)
        if not hits:  # a share without a box cannot happen (the shares are the boxes'); say so rather than fail
            return f"{article(category)} (no box recorded)"
        _, num, dist = hits[0]
        return f"{category} {num} at {dist:.1f} m"

    def detector_report(self, g: int, c: int, heading: float) -> str:
        """What the detector reports for category ``c`` in the panorama of global viewpoint ``g``
        and whether the house annotations agree (module docstring)."""
        task = self.task
        name = task.categories[c]
        v = g - self.offset
        share = task.goal_shares(np.array([g]), np.array([c]))[0]
        proximity = task.proximity[g, :, c]
        truth = self.truth[v, :, c] > 0
        detected = share > 0
        if not detected.any():
            if not truth.any():
                return f"no {name} detected (right: none is in view)"
            k = int(min(np.flatnonzero(truth), key=lambda k: min((d for _, _, d in self.shows(v, int(k), name)), default=math.inf)))
            return f"no {name} detected — missed: {self.instance_at(v, k, name)} is in {self.view_name(k, heading)}"
        best, near = int(np.argmax(share)), int(np.argmax(proximity))
        n = int(detected.sum())
        text = (
            f"{name} in {n} view{'' if n == 1 else 's'}, largest {share[best]:.1%} of {self.view_name(best, heading)}, "
            f"nearest detection {1.0 / proximity[near] - 1.0:.1f} m (proximity {proximity[near]:.2f}, view {near})"
        )
        true_views, false_views = np.flatnonzero(detected & truth), np.flatnonzero(detected & ~truth)
        if len(true_views):
            k = near if truth[near] and detected[near] else int(true_views[np.argmax(share[true_views])])
            true_part = f"{self.instance_at(v, k, name)} in view {k}"
        if len(false_views):
            k = near if not truth[near] and detected[near] else int(false_views[np.argmax(share[false_views])])
            seen = list(dict.fromkeys(cat for cat, _, _ in self.shows(v, k)))
            what = ", ".join(article(x) for x in seen[:SHOWN_FALSE]) if seen else "no object"
            false_part = f"view {k} shows {what}"
        if not len(false_views):
            return f"{text} — true: {true_part}"
        if not len(true_views):
            return f"{text} — false: {false_part}"
        return f"{text} — {len(true_views)} true ({true_part}), {len(false_views)} false ({false_part})"

    # ----- the map ------------------------------------------------------------------------------
    def map_pixel(self, x: float, y: float, floor: int) -> tuple[int, int]:
        """The pixel of a point (m) of a floor of the current house on :meth:`map_image`."""
        from langnav.tasks.objectnav.search.maps import map_pixel

        return map_pixel(self.house, x, y, floor)

    def map_image(self) -> np.ndarray:
        """BGR map: the house, the last trajectory and, after a search, the goal's instances
        (numbered) and success viewpoints, with a legend band below
        (:func:`~langnav.tasks.objectnav.search.maps.goal_map`)."""
        from langnav.tasks.objectnav.search.maps import goal_map

        if self.goal is None:
            return goal_map(self.house, self.trajectory, path_name="the last trajectory")
        success = self.task.data.success[(self.scan_id, self.goal)] - self.offset
        return goal_map(self.house, self.trajectory, category=self.task.categories[self.goal], success=success.tolist())

    def save_map(self, path: Path) -> str:
        """``:map [FILE]``: write :meth:`map_image`."""
        from langnav.world.houses.render import write_image

        image_path(path, ":map")
        img = self.map_image()
        write_image(path, img)
        if self.goal is None:
            return f"saved map to {path}"
        name = self.task.categories[self.goal]
        return f"saved map to {path} (the search for {article(name)}, its instances and success viewpoints marked)"
