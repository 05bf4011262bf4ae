"""The clarifying question names what tells the tied candidates apart, and an answer picks one of
them by number, place or words, or none; an answer that fits none or several is an error."""

from __future__ import annotations

import pytest

from langnav.tasks.find.agent import HouseView
from langnav.tasks.find.dialogue import AnswerError, attributes, describe, question, read_answer, telling
from tests.tasks.find.conftest import SUCCESS_M


@pytest.fixture(scope="module")
def pair(world):
    """A house and two instances of one category that differ in colour."""
    synth, _ = world
    for h in synth.houses:
        view = HouseView.of(h, SUCCESS_M)
        by_cat: dict[str, list[int]] = {}
        for i, o in enumerate(h.objects):
            by_cat.setdefault(o.category, []).append(i)
        for objs in by_cat.values():
            for a in objs:
                for b in objs:
                    if a < b and h.objects[a].colour != h.objects[b].colour:
                        return view, [a, b]
    pytest.skip("no category with two colours in these houses")


def test_the_question_names_what_differs(pair) -> None:
    view, tied = pair
    keys = telling(view, tied)
    assert "colour" in keys
    q = question(view, tied)
    assert q.startswith("Which one: (1) ") and "(2) " in q and q.endswith("?")
    for i in tied:
        assert describe(view, i, keys) in q and attributes(view, i)["colour"] in q


def test_answers_pick_by_number_place_words_or_none(pair) -> None:
    view, tied = pair
    assert read_answer("2", view, tied) == tied[1]
    assert read_answer("the first one", view, tied) == tied[0]
    assert read_answer("the last", view, tied) == tied[1]
    assert read_answer("neither", view, tied) is None
    colour = attributes(view, tied[1])["colour"]
    if colour not in describe(view, tied[0], ("colour", "size", "room", "anchor")).split():
        assert read_answer(f"the {colour} one", view, tied) == tied[1]
    for bad, fault in (("", "empty answer"), ("7", "numbered 1 to 2"), ("the purple elephant", "fits none"), ("third", "only 2 candidates")):
        with pytest.raises(AnswerError, match=fault):
            read_answer(bad, view, tied)
