"""The agent's clarifying question and reading its answer.

When the best candidates tie, the agent asks one question naming what tells them apart — their
colour, size, room and what each stands by, whichever differ among them ("the red mug in the
kitchen, or the blue mug in the bedroom?"), in the annotator's words
(:mod:`langnav.world.houses.requests`). A person answers by number ("2"), by place ("the first",
"the last"), by words that fit one of them ("the blue one", "the one in the bedroom"), or "neither";
an answer that fits none, or several, is asked again (:class:`AnswerError`).
"""

from __future__ import annotations

from collections.abc import Sequence

from langnav.errors import LangnavError
from langnav.tasks.find.agent import HouseView
from langnav.text.tokenizer import tokenize
from langnav.world.houses.requests import ANCHOR_PHRASES, category_words

KEYS = ("colour", "size", "room", "anchor")
NEITHER = {"neither", "none", "no", "nope", "not", "nothing"}
ORDINALS = {"first": 0, "second": 1, "third": 2, "fourth": 3, "fifth": 4, "last": -1}


class AnswerError(LangnavError):
    """An answer that picks out no candidate, or several."""


def attributes(view: HouseView, obj: int) -> dict[str, str | None]:
    """What can be said of an instance: colour, size, room type and "<relation> the <parent>"."""
    h = view.house
    o = h.objects[obj]
    anchor = None
    if o.parent >= 0 and o.relation in ANCHOR_PHRASES:
        anchor = ANCHOR_PHRASES[o.relation][0].format(p=category_words(h.objects[o.parent].category)[0])
    return {"colour": o.colour, "size": o.size, "room": h.rooms[o.room].type, "anchor": anchor}


def telling(view: HouseView, tied: Sequence[int]) -> list[str]:
    """The attributes whose values differ among the tied candidates (all of them if none does)."""
    values = [attributes(view, i) for i in tied]
    keys = [k for k in KEYS if len({v[k] for v in values}) > 1]
    return keys or list(KEYS)


def describe(view: HouseView, obj: int, keys: Sequence[str]) -> str:
    """"the small red mug in the kitchen on the table" with the attributes ``keys``."""
    a = attributes(view, obj)
    name = category_words(view.house.objects[obj].category)[0]
    before = " ".join(str(a[k]) for k in ("size", "colour") if k in keys and a[k])
    after = " ".join(p for p in ((f"in the {a['room']}" if "room" in keys else None), (a["anchor"] if "anchor" in keys else None)) if p)
    return " ".join(p for p in ("the", before, name, after) if p)


def question(view: HouseView, tied: Sequence[int]) -> str:
    """The clarifying question about the tied candidates, numbered."""
    keys = telling(view, tied)
    options = [f"({k + 1}) {describe(view, i, keys)}" for k, i in enumerate(tied)]
    return ("Which one: " + ", or ".join(options) + "?") if len(options) <= 2 else ("Which one: " + ", ".join(options[:-1]) + ", or " + options[-1] + "?")


def read_answer(text: str, view: HouseView, tied: Sequence[int]) -> int | None:
    """The candidate an answer picks (None: neither); :class:`AnswerError` when it picks out none
    of them or several."""
    words = [w for w in tokenize(text) if w not in {"the", "one", "a", "an", "it", "is", "that", "this", "please", "."}]
    if not words:
        raise AnswerError("an empty answer: give a number, say which (\"the blue one\"), or \"neither\"")
    if set(words) & NEITHER and len(words) <= 3:
        return None
    if len(words) == 1 and words[0].isdigit():
        k = int(words[0])
        if not 1 <= k <= len(tied):
            raise AnswerError(f"answer {k}: the candidates are numbered 1 to {len(tied)}")
        return tied[k - 1]
    if len(words) == 1 and words[0] in ORDINALS:
        k = ORDINALS[words[0]]
        if k >= len(tied):
            raise AnswerError(f"there are only {len(tied)} candidates")
        return tied[k]
    said = set(words)
    fits = []
    for i in tied:
        desc = set(tokenize(describe(view, i, KEYS)))
        if said <= desc | {"in", "on", "by", "near"}:
            fits.append(i)
    if len(fits) == 1:
        return fits[0]
    if not fits:
        raise AnswerError(f"{text.strip()!r} fits none of them; give a number, say which, or \"neither\"")
    raise AnswerError(f"{text.strip()!r} fits {len(fits)} of them; say more, or give a number")
