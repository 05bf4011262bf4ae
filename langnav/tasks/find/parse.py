"""Reading a request for an object ("bring me the small blue book from the office") into what it
names: the category, its colour and size, the room, and what it stands by.

Words are the package's tokens (:func:`langnav.text.tokenizer.tokenize`). The vocabulary is the
prior table's (its categories, colours and room types, several-word names included) plus the
sentence frames and phrases the annotator uses (:mod:`langnav.world.houses.requests`). A word
outside it is reported in :attr:`ParsedRequest.unknown`, never guessed. A request that names no
category, or two colours, sizes, rooms or target categories ("the red mug that is blue"), is a
:class:`RequestError` that says which words clash. Two names are read by their place: a word that
is a colour and a category ("orange") is the colour before another name ("the orange plate"), and
a category that is also a room type ("toilet") is the room once the target is named.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from langnav.errors import LangnavError
from langnav.text.tokenizer import tokenize
from langnav.world.houses.priors import Priors
from langnav.world.houses.requests import ANCHOR_PHRASES, FORMS, ROOM_PHRASES, SIZE_WORDS, category_words

PUNCTUATION = set(",.?!;:'\"-")
EXTRA_FRAME_WORDS = ("please", "a", "an", "is", "that", "one", "it", "for", "to", "me", "you", "i", "am", "my", "the", "where", "find", "get",
                     "go", "and", "can", "could", "bring", "looking", "look", "show", "fetch")  # fmt: skip
"""Words of a request that name nothing (with the annotator's frames)."""


class RequestError(LangnavError):
    """A request that cannot be read: empty, naming no object, or contradicting itself."""


@dataclass(frozen=True)
class ParsedRequest:
    """What a request names (None: not said)."""

    category: str
    colour: str | None
    size: str | None
    room: str | None
    anchor: tuple[str, str] | None
    """(relation, parent category)."""
    unknown: tuple[str, ...]
    """Words outside the vocabulary, in order (reported, not guessed)."""


@dataclass(frozen=True)
class Vocabulary:
    """The names a request may use (from a prior table) and the frame words."""

    categories: tuple[str, ...]
    colours: tuple[str, ...]
    rooms: tuple[str, ...]
    sizes: dict[str, str]
    """Word → size class."""
    relations: dict[str, str]
    """Phrase ("next to") → anchor relation ("beside")."""
    frame: frozenset[str]

    @classmethod
    def of(cls, priors: Priors) -> Vocabulary:
        """The vocabulary of requests in houses of ``priors``."""
        sizes = {w: s for s, words in SIZE_WORDS.items() for w in words}
        relations = {}
        for relation, forms in ANCHOR_PHRASES.items():
            for form in forms:
                relations[" ".join(tokenize(form.replace("the {p}", "")))] = relation
        frame = set(EXTRA_FRAME_WORDS)
        for text in (*FORMS, *ROOM_PHRASES):
            frame |= {t for t in tokenize(re.sub(r"\{[a-z_]+\}", " ", text)) if t not in PUNCTUATION}
        return cls(tuple(priors.categories), tuple(priors.colours), tuple(priors.room_types), sizes, relations, frozenset(frame))

    def phrases(self) -> list[tuple[tuple[str, ...], str, str]]:
        """(tokens, kind, value) of every name, longest first (so "coffee table" wins over "table")."""
        out = [(_words(w), "category", c) for c in self.categories for w in category_words(c)]
        out += [(_words(r), "room", r) for r in self.rooms]
        out += [(_words(c), "colour", c) for c in self.colours]
        out += [(_words(w), "size", s) for w, s in self.sizes.items()]
        out += [(tuple(p.split()), "relation", r) for p, r in self.relations.items()]
        return sorted(out, key=lambda x: -len(x[0]))


def _words(text: str) -> tuple[str, ...]:
    return tuple(t for t in tokenize(text) if t not in PUNCTUATION)


def parse_request(text: str, vocab: Vocabulary) -> ParsedRequest:
    """What ``text`` names (see the module docstring)."""
    tokens = list(_words(text))
    if not tokens:
        raise RequestError("the request is empty: say what to find, e.g. 'find my red mug'")
    phrases = vocab.phrases()
    items: list[tuple[str, str, str]] = []  # (kind, value, words)
    unknown: list[str] = []
    i = 0
    while i < len(tokens):
        for words, kind, value in phrases:
            if tuple(tokens[i : i + len(words)]) == words:
                items.append((kind, value, " ".join(words)))
                i += len(words)
                break
        else:
            if tokens[i] not in vocab.frame:
                unknown.append(tokens[i])
            i += 1
    items = _colour_or_category(items, vocab)
    said: dict[str, list[tuple[str, str]]] = {"category": [], "colour": [], "size": [], "room": [], "anchor": []}
    pending_relation: tuple[str, str] | None = None
    for kind, value, words in items:
        if kind == "relation":
            pending_relation = (value, words)
            continue
        if kind == "category" and said["category"] and value in vocab.rooms:
            kind = "room"  # a room named after a category ("the toilet in the toilet"): the second is the room
        if kind == "category" and pending_relation is not None and said["category"]:
            said["anchor"].append(((pending_relation[0], value), f"{pending_relation[1]} the {words}"))
        elif kind == "room":
            said["room"].append((value, words))
        else:
            said[kind].append((value, words))
        pending_relation = None
    if not said["category"]:
        known = ", ".join(vocab.categories[:6])
        raise RequestError(f"the request names no object I know ({', '.join(unknown) or 'no object word'}): say its category, e.g. {known}, ...")
    for kind in ("category", "colour", "size", "room", "anchor"):
        values = list(dict.fromkeys(v for v, _ in said[kind]))
        if len(values) > 1:
            words = " and ".join(f"'{w}'" for _, w in said[kind])
            raise RequestError(f"the request contradicts itself: {words} name two different {'objects' if kind == 'category' else kind + 's'}")
    first = {k: (v[0][0] if v else None) for k, v in said.items()}
    return ParsedRequest(first["category"], first["colour"], first["size"], first["room"], first["anchor"], tuple(unknown))  # type: ignore[arg-type]


def _colour_or_category(items: list[tuple[str, str, str]], vocab: Vocabulary) -> list[tuple[str, str, str]]:
    """A word that is both a colour and a category ("orange") is the colour when a category
    follows it ("the orange plate"), else the category ("find the orange")."""
    out = []
    for k, (kind, value, words) in enumerate(items):
        if kind == "category" and value in vocab.colours:
            after = items[k + 1] if k + 1 < len(items) else None
            if after is not None and after[0] in ("category", "colour", "size"):
                kind = "colour"
        out.append((kind, value, words))
    return out
