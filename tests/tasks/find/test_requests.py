"""Requests for an object of a house (issue 36): the annotator's requests single out their target
among the house's instances of its category, and the parser reads back exactly what they name;
unknown words are reported, empty and self-contradicting requests refused."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.tasks.find.parse import RequestError, Vocabulary, parse_request
from langnav.world.houses import generate_house, load_priors
from langnav.world.houses.priors import resolve_priors
from langnav.world.houses.requests import fits, request_for


@pytest.fixture(scope="module")
def homes():
    priors = load_priors(resolve_priors("homes"))
    return priors, [generate_house(f"r{s}", 700 + s, priors=priors) for s in range(6)]


def test_a_request_tells_its_target_from_the_other_instances_it_can(homes) -> None:
    priors, houses = homes
    rng = np.random.default_rng(0)
    told = ambiguous = with_distractors = 0
    for h in houses:
        for t in range(len(h.objects)):
            r = request_for(h, t, rng)
            assert r.candidates[0] == t and r.category == h.objects[t].category
            fit = [i for i in range(len(h.objects)) if fits(h, i, category=r.category, colour=r.colour, size=r.size, room=r.room, anchor=r.anchor)]
            assert sorted(fit) == sorted(r.candidates)
            others = sum(o.category == r.category for o in h.objects) - 1
            with_distractors += others > 0
            told += others > 0 and not r.ambiguous
            ambiguous += r.ambiguous
    assert with_distractors > 50 and told > 0.5 * with_distractors and ambiguous > 0  # some need a question


def test_the_parser_reads_back_what_each_request_names(homes) -> None:
    priors, houses = homes
    vocab = Vocabulary.of(priors)
    rng = np.random.default_rng(1)
    texts = set()
    for h in houses:
        for t in range(0, len(h.objects), 3):
            r = request_for(h, t, rng)
            p = parse_request(r.text, vocab)
            texts.add(r.text.split()[0])
            assert (p.category, p.colour, p.size, p.room, p.anchor, p.unknown) == (r.category, r.colour, r.size, r.room, r.anchor, ()), r.text
    assert len(texts) >= 5  # the forms vary


def test_the_forms_people_use(homes) -> None:
    vocab = Vocabulary.of(homes[0])
    cases = {
        "find my red mug": ("cup", "red", None, None, None),
        "find the orange": ("orange", None, None, None, None),
        "the orange plate": ("plate", "orange", None, None, None),
        "Where is the toothbrush?": ("toothbrush", None, None, None, None),
        "bring me the small blue book from the office": ("book", "blue", "small", "office", None),
        "the mug beside the coffee maker": ("cup", None, None, None, ("beside", "coffee maker")),
        "the big green pillow on the bed in the bedroom, please": ("pillow", "green", "large", "bedroom", ("on", "bed")),
    }
    for text, want in cases.items():
        p = parse_request(text, vocab)
        assert (p.category, p.colour, p.size, p.room, p.anchor) == want, text


def test_unknown_words_are_reported_not_guessed(homes) -> None:
    p = parse_request("find my shiny red mug quickly", Vocabulary.of(homes[0]))
    assert p.category == "cup" and p.colour == "red" and p.unknown == ("shiny", "quickly")


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("", "the request is empty"),
        (" ?! ", "the request is empty"),
        ("find my grobble", "names no object I know (grobble)"),
        ("the red mug that is blue", "contradicts itself: 'red' and 'blue' name two different colours"),
        ("the small mug that is big", "'small' and 'big' name two different sizes"),
        ("the mug in the kitchen from the office", "'kitchen' and 'office' name two different rooms"),
    ],
)
def test_a_request_that_cannot_be_read_says_why(text: str, says: str, homes) -> None:
    with pytest.raises(RequestError, match=says.replace("(", r"\(").replace(")", r"\)")):
        parse_request(text, Vocabulary.of(homes[0]))
