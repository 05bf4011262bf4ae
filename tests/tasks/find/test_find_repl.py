"""``langnav repl --task find``: a request runs the agent in a house of the search policy's run and
says what it tried, saw and chose; a question waits for the person's answer (a bad answer is asked
again); unknown words, empty and contradictory requests and objects the house lacks each get one
line; the memory makes a request for something already seen go straight there; :map and :memory
draw PNGs; another task's checkpoint is refused."""

from __future__ import annotations

import argparse
import io

import pytest

from langnav.cli.repl import make_session, run_repl
from langnav.errors import LangnavError
from langnav.tasks.find.repl import FindSession

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def args_for(runs, **kw) -> argparse.Namespace:
    base = dict(task="find", checkpoint=runs["search"] / "checkpoints" / "best.pt", house=None, start=None, prior=runs["prior"], roomnav=None,
                listener=None, verifier=None)  # fmt: skip
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.fixture(scope="module")
def session(runs) -> FindSession:
    return make_session(args_for(runs), out=io.StringIO())


def a_category(session: FindSession, several: bool) -> str:
    cats = [o.category for o in session.house.objects if o.category in session.vocab.categories]
    wanted = [c for c in dict.fromkeys(cats) if (cats.count(c) > 1) == several and c in ("cup", "book", "bottle", "vase", "pillow", "bowl", "plate", "clock", "remote", "laptop", "shoe", "hat")]
    if not wanted:
        pytest.skip(f"house {session.house.name} has no {'repeated' if several else 'single'} small category")
    return wanted[0]


def test_a_request_runs_the_agent_and_says_what_it_did(session: FindSession) -> None:
    session.reset()
    session.forget()
    out = session.handle(f"where is the {a_category(session, several=False)}?")
    assert out.splitlines()[0].startswith("rooms tried: ")
    assert out.splitlines()[-1].startswith(("found it: ", "gave up after ")), out
    assert session.trajectory[0] == session.start


def test_a_question_waits_for_the_answer_and_a_bad_answer_is_asked_again(session: FindSession) -> None:
    cat = a_category(session, several=True)
    session.reset()
    session.forget()
    out = session.handle(f"find the {cat}")
    if not out.startswith("Which one: "):
        pytest.skip("the agent chose without asking here")
    assert session.pending is not None and "(1)" in out and "(2)" in out
    again = session.handle("the purple elephant")
    assert "fits none of them" in again and "Which one: " in again and session.pending is not None
    done = session.handle("1")
    assert session.pending is None and done.splitlines()[-1].startswith(("found it: ", "gave up after ", "Which one: "))


def test_memory_sends_a_repeated_request_straight_there(session: FindSession) -> None:
    cat = a_category(session, several=False)
    session.reset()
    session.forget()
    first = session.handle(f"find the {cat}")
    if not first.splitlines()[-1].startswith("found it"):
        pytest.skip("the tiny search policy did not find it")
    walked = len(session.trajectory)
    session.reset()
    second = session.handle(f"find the {cat}")
    assert "rooms tried: none" in second and len(session.trajectory) <= walked


@pytest.mark.parametrize("line, answer", [
    ("", ""),
    ("find the", "I cannot read that"),
    ("find the red mug that is blue", "I cannot read that"),
    ("find the qwzx", "I cannot read that"),
    ("find the refrigerator on the moon", None),
])  # fmt: skip
def test_odd_requests_get_one_clear_answer(session: FindSession, line: str, answer: str | None) -> None:
    session.pending = None
    out = session.handle(line)
    assert isinstance(out, str)
    if answer is not None:
        assert out.startswith(answer) or (answer == "" and out == ""), out


def test_an_object_the_house_lacks_is_said_so(session: FindSession) -> None:
    have = {o.category for o in session.house.objects}
    missing = next(c for c in session.vocab.categories if c not in have)
    out = session.handle(f"find the {missing}")
    assert f"this house has no {missing}" in out


def test_map_and_memory_draw_pngs(session: FindSession, tmp_path) -> None:
    session.reset()
    session.handle(f"find the {a_category(session, several=False)}")
    assert "saved map" in session.handle(f":map {tmp_path / 'm.png'}") and (tmp_path / "m.png").read_bytes()[:8] == PNG_MAGIC
    assert "viewpoints looked from" in session.handle(f":memory {tmp_path / 'mem.png'}") and (tmp_path / "mem.png").read_bytes()[:8] == PNG_MAGIC
    assert session.handle(":forget") == "memory cleared" and not session.memory.objects
    assert session.handle(":rooms").startswith("rooms in order: 1. the ")


def test_the_loop_runs_and_other_checkpoints_are_refused(runs) -> None:
    out = io.StringIO()
    assert run_repl(args_for(runs), stdin=io.StringIO("find the\n:help\n:quit\n"), out=out) == 0
    assert "I cannot read that" in out.getvalue() and ":forget" in out.getvalue()
    with pytest.raises(LangnavError, match=r"not an object-search agent \(for the find agent\) checkpoint"):
        make_session(args_for(runs, checkpoint=runs["prior"] / "checkpoints" / "best.pt"), out=io.StringIO())
