"""Requests for an object instance of a house, in the forms people use — "find my red mug",
"where is the toothbrush?", "bring me the small blue book from the office", "the mug beside the
coffee maker" — as the annotator writes them for the ``find`` task.

A category goes by its own name or another people use (:data:`CATEGORY_WORDS`: a cup is also a
mug). A request tells its target from the other instances of its category in the whole house (the
distractors, some in other rooms), adding what tells them apart in this order, each word kept
only if it rules out a distractor: the colour, the size, the room ("from the office"), what it
stands by (its anchor: "beside the coffee maker"). A little over-specification is added as people
do. What the words still fit is the request's ``candidates`` (the target first): more than one is
an ambiguous request, which the agent resolves by asking (dialogue).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from langnav.world.houses.house import House

OVERSPECIFY = 0.25
"""How often a word that rules nothing out is said anyway (people say "my red mug" of the only mug)."""
FORMS = (
    "find {my} {np}",
    "where is {the} {np}?",
    "can you find {the} {np}?",
    "bring me {the} {np}",
    "i am looking for {my} {np}",
    "go and get {the} {np}",
    "{the} {np}, please",
)
"""Sentence frames; ``{np}`` is the noun phrase (adjectives, noun, room and anchor phrases)."""
ROOM_PHRASES = ("in the {room}", "from the {room}")
ANCHOR_PHRASES = {
    "on": ("on the {p}",), "beside": ("beside the {p}", "next to the {p}"), "in front of": ("in front of the {p}",),
    "above": ("above the {p}",), "below": ("below the {p}", "under the {p}"), "in": ("in the {p}",),
    "facing": ("across from the {p}", "facing the {p}"), "around": ("at the {p}",),
}  # fmt: skip
"""How a request says an anchored object's relation to its parent (:mod:`langnav.world.houses.anchors`)."""
SIZE_WORDS = {"small": ("small", "little"), "large": ("large", "big"), "medium": ("medium-sized",)}
CATEGORY_WORDS = {
    "cup": ("cup", "mug"), "cell phone": ("cell phone", "phone"), "tv": ("tv", "television"), "refrigerator": ("refrigerator", "fridge"),
    "potted plant": ("potted plant", "plant"), "remote": ("remote", "remote control"), "laptop": ("laptop", "computer"),
    "handbag": ("handbag", "bag", "purse"), "couch": ("couch",), "sofa": ("sofa",),
}  # fmt: skip
"""Other names people give a category (the first is the category itself); a category not listed
has only its own name."""


def category_words(category: str) -> tuple[str, ...]:
    """The names of a category, its own first."""
    return CATEGORY_WORDS.get(category, (category,))


@dataclass(frozen=True)
class Request:
    """One request and what it names."""

    text: str
    target: int
    """Index of the target in ``house.objects``."""
    category: str
    colour: str | None
    size: str | None
    room: str | None
    """The room type named, if any."""
    anchor: tuple[str, str] | None
    """(relation, parent category) named, if any."""
    candidates: tuple[int, ...]
    """The instances of the house the words fit, the target first."""

    @property
    def ambiguous(self) -> bool:
        """Whether the words fit another instance too (the agent has to ask)."""
        return len(self.candidates) > 1


def _room_type(house: House, i: int) -> str:
    return house.rooms[house.objects[i].room].type


def _anchor(house: House, i: int) -> tuple[str, str] | None:
    o = house.objects[i]
    return (o.relation, house.objects[o.parent].category) if o.parent >= 0 and o.relation in ANCHOR_PHRASES else None


def fits(house: House, i: int, *, category: str, colour: str | None = None, size: str | None = None, room: str | None = None,
         anchor: tuple[str, str] | None = None) -> bool:  # fmt: skip
    """Whether object ``i`` is what these words describe."""
    o = house.objects[i]
    return (
        o.category == category and (colour is None or o.colour == colour) and (size is None or o.size == size)
        and (room is None or _room_type(house, i) == room) and (anchor is None or _anchor(house, i) == anchor)
    )  # fmt: skip


def request_for(house: House, target: int, rng: np.random.Generator, *, overspecify: float = OVERSPECIFY) -> Request:
    """A request for object ``target`` of ``house`` (see the module docstring)."""
    objects = house.objects
    if not 0 <= target < len(objects):
        raise ValueError(f"object index {target} out of range (house has {len(objects)} objects)")
    o = objects[target]
    same = [i for i in range(len(objects)) if objects[i].category == o.category]
    remaining = [i for i in same if i != target]
    said: dict[str, object] = {"category": o.category}
    options = (("colour", o.colour), ("size", o.size), ("room", _room_type(house, target)), ("anchor", _anchor(house, target)))
    for key, value in options:
        if value is None:
            continue
        rules_out = [i for i in remaining if not fits(house, i, **{**said, key: value})]  # type: ignore[arg-type]
        if rules_out or (key in ("colour", "room") and rng.random() < overspecify):
            said[key] = value
            remaining = [i for i in remaining if i not in rules_out]
    candidates = (target, *(i for i in same if i != target and fits(house, i, **said)))  # type: ignore[arg-type]
    return Request(_render(said, rng), target, o.category, said.get("colour"), said.get("size"), said.get("room"), said.get("anchor"), candidates)  # type: ignore[arg-type]


def _render(said: dict, rng: np.random.Generator) -> str:
    size = said.get("size")
    adjectives = [SIZE_WORDS[size][int(rng.integers(len(SIZE_WORDS[size])))]] if size else []
    if said.get("colour"):
        adjectives.append(str(said["colour"]))
    names = category_words(str(said["category"]))
    parts = [" ".join([*adjectives, names[int(rng.integers(len(names)))]])]
    phrases = []
    if said.get("anchor"):
        relation, parent = said["anchor"]
        forms = ANCHOR_PHRASES[relation]
        phrases.append(forms[int(rng.integers(len(forms)))].format(p=parent))
    if said.get("room"):
        phrases.append(ROOM_PHRASES[int(rng.integers(len(ROOM_PHRASES)))].format(room=said["room"]))
    np_ = " ".join(parts + phrases)
    form = FORMS[int(rng.integers(len(FORMS)))]
    my = "my" if rng.random() < 0.5 else "the"
    return form.format(my=my, the="the", np=np_)


def requests_for(house: House, targets: Sequence[int], rng: np.random.Generator) -> list[Request]:
    """One request per target."""
    return [request_for(house, int(t), rng) for t in targets]
