"""``langnav repl --task refexp``: a tiny listener, driven by scripted input — the scene listing
numbers its candidates; an expression ranks exactly those candidates with cosines and marks the
listener's choice; unknown words are named (and an expression of nothing else still gets an
answer); scene moves, ``:answer`` and ``:show`` work and bad arguments are one error line; a
checkpoint of another task is a clear one-line error."""

from __future__ import annotations

import argparse
import io
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from langnav.checkpoints import save_checkpoint
from langnav.cli.main import main
from langnav.cli.repl import run_repl
from langnav.tasks.refexp.repl import HELP, RefexpSession, image_side, unknown_note
from langnav.errors import LangnavError
from langnav.world.houses.perception import IMAGE_H, IMAGE_W
from tests.helpers.repl_recorder import Recorder

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TINY = [
    "--set", "world.houses=4", "--set", "scenes.scenes_per_house=12",
    "--set", "train.stages=[{name: listener, iterations: 20}]", "--set", "train.eval_every=10",
    "--set", "train.checkpoint_every=10", "--set", "train.batch_size=16",
    "--set", "model.word_dim=8", "--set", "model.lstm_dim=16", "--set", "model.joint_dim=16",
]  # fmt: skip
HEADER = re.compile(r"^scene (\d+)/(\d+) \((sparse|dense), (\d+) candidates\) at viewpoint (\S+) in the (.+), heading (\d+)°( \(the centre of \d+ views side by side\))?$")
CANDIDATE = re.compile(r"^  +(\d+)\. (.+) \((.+), (small|medium|large)\), (left|centre|right), (\d+\.\d) m$")
RANKED = re.compile(r"^  +(\d+)\. candidate +(\d+)  ([+-]\d\.\d{3})  (.+?)(  <- the listener's choice)?$")
CHOICE = re.compile(r"^the listener's choice: candidate (\d+), the (.+)$")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """best.pt of a 20-iteration listener run on four small houses."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("repl-refexp") / "run"
    assert main(["train", "refexp", "--out", str(run), *TINY]) == 0
    return run / "checkpoints" / "best.pt"


def repl_args(checkpoint: Path, **kw) -> argparse.Namespace:
    args = dict(task="refexp", checkpoint=checkpoint, house_seed=1, connectivity=None, scan=None, start=None, features=None, features_missing="error")
    args.update(kw)
    return argparse.Namespace(**args)


@pytest.fixture(scope="module")
def session(checkpoint: Path) -> RefexpSession:
    return RefexpSession(repl_args(checkpoint), out=io.StringIO())


def drive(checkpoint: Path, lines: list[str], **kw) -> tuple[str, list[str]]:
    """The banner and the reply to each scripted line of a ``run_repl`` loop (it must exit 0)."""
    out = Recorder()
    assert run_repl(repl_args(checkpoint, **kw), stdin=io.StringIO("".join(f"{line}\n" for line in lines)), out=out) == 0
    return out.chunks[0], out.replies


def ranking(reply: str) -> tuple[list[tuple[int, float, bool]], int, list[str]]:
    """(candidate, cosine, marked) in ranked order, the chosen candidate, and the lines after the choice."""
    lines = reply.splitlines()
    assert re.match(r"^ranking of the \d+ candidates of scene \d+ \(cosine with the expression\):$", lines[0]), lines[0]
    rows = []
    k = 1
    while k < len(lines) and (m := RANKED.match(lines[k])):
        assert int(m.group(1)) == len(rows) + 1
        rows.append((int(m.group(2)), float(m.group(3)), bool(m.group(5))))
        k += 1
    m = CHOICE.match(lines[k])
    assert m, lines[k]
    return rows, int(m.group(1)), lines[k + 1 :]


def first_of(session: RefexpSession, kind: str) -> int:
    return next(i for i, s in enumerate(session.scenes) if s["kind"] == kind)


# ----- helpers ------------------------------------------------------------------------------------
def test_image_side_and_the_unknown_word_note():
    assert [image_side(x, 640) for x in (10, 212, 320, 427, 630)] == ["left", "left", "centre", "right", "right"]
    assert image_side(1600, 3200) == "centre" and image_side(100, 3200) == "left"
    assert unknown_note(["the", "xyzzy", "mug", "plugh", "xyzzy"], ["xyzzy", "plugh", "xyzzy"]) == (
        "3 of 5 words are not in the listener's vocabulary (xyzzy, plugh); they read as <UNK>"
    )
    assert unknown_note(["the", "xyzzy", "mug"], ["xyzzy"]) == "1 of 3 words is not in the listener's vocabulary (xyzzy); it reads as <UNK>"
    many = [f"w{k}" for k in range(12)]
    assert unknown_note(many, many).endswith("(w0, w1, w2, w3, w4, w5, w6, w7, … 4 more); they read as <UNK>")


# ----- the scene listing --------------------------------------------------------------------------
def test_the_banner_lists_the_first_scene_with_numbered_candidates(checkpoint: Path, session: RefexpSession):
    banner, replies = drive(checkpoint, [])
    lines = banner.splitlines()
    assert lines[0].startswith("langnav repl")
    m = HEADER.match(lines[1])
    assert m, lines[1]
    s = session.scenes[0]
    assert (int(m.group(1)), int(m.group(2)), m.group(3), int(m.group(4))) == (1, len(session.scenes), s["kind"], len(s["objects"]))
    v, h = session.pose(0)
    assert m.group(5) == session.house.scan.viewpoints[v] and m.group(6) == session.house.room_type(v) and int(m.group(7)) == 30 * h
    rows = [CANDIDATE.match(line) for line in lines[2 : 2 + len(s["objects"])]]
    assert all(rows), lines[2:]
    assert [int(r.group(1)) for r in rows] == list(range(1, len(s["objects"]) + 1))
    for r, oi, box, d in zip(rows, s["objects"], s["boxes"], s["distance"]):
        o = session.house.objects[int(oi)]
        assert (r.group(2), r.group(3), r.group(4)) == (o.category, o.colour, o.size)
        assert r.group(5) == image_side((box[0] + box[2]) / 2, s["width"]) and float(r.group(6)) == pytest.approx(float(d), abs=0.05)
    assert not CANDIDATE.match(lines[2 + len(s["objects"])])  # exactly the scene's candidates
    assert replies == [""]  # end of input leaves


def test_the_house_has_scenes_of_both_kinds_with_their_widths(session: RefexpSession):
    kinds = {s["kind"] for s in session.scenes}
    assert kinds == {"sparse", "dense"}
    c = session.config.scenes
    for s in session.scenes:
        if s["kind"] == "sparse":
            assert s["width"] == IMAGE_W and 2 <= len(s["objects"]) <= c.sparse_max
        else:
            assert s["width"] == IMAGE_W * session.dense_views and c.dense_min <= len(s["objects"]) <= c.dense_max


# ----- expressions ----------------------------------------------------------------------------------
def test_an_expression_ranks_exactly_the_scene_candidates_and_marks_the_choice(session: RefexpSession):
    for i in (first_of(session, "sparse"), first_of(session, "dense")):
        session.go_scene(str(i + 1))
        reply = session.handle("the red chair on the left")
        rows, choice, rest = ranking(reply)
        count = len(session.scenes[i]["objects"])
        assert sorted(c for c, _, _ in rows) == list(range(1, count + 1))
        cos = [c for _, c, _ in rows]
        assert cos == sorted(cos, reverse=True) and all(-1.0 <= c <= 1.0 for c in cos)
        assert [marked for _, _, marked in rows] == [True] + [False] * (count - 1)
        assert choice == rows[0][0] and session.last_choice[i] == choice - 1
        # the cosines are the listener's, and it is deterministic (eval mode: no dropout)
        scores, _, _ = session.scores("the red chair on the left")
        assert int(np.argmax(scores)) + 1 == choice
        assert session.handle("the red chair on the left") == reply
        index = session.task.tokenizer.index
        unknown = [w for w in "the red chair on the left".split() if w not in index]
        assert [line for line in rest if "vocabulary" in line] == ([unknown_note("the red chair on the left".split(), unknown)] if unknown else [])


def test_unknown_words_are_named_and_only_unknown_words_still_get_an_answer(session: RefexpSession):
    session.go_scene("1")
    rows, choice, rest = ranking(session.handle("xyzzy plugh"))
    assert len(rows) == len(session.scenes[0]["objects"]) and choice == rows[0][0]
    assert rest == ["2 of 2 words are not in the listener's vocabulary (xyzzy, plugh); they read as <UNK>"]
    # both read as <UNK> <UNK>: the same scores as any other two unknown words
    assert np.allclose(session.scores("xyzzy plugh")[0], session.scores("frobnitz quux")[0])
    known = next(t for t in session.task.tokenizer.tokens[4:] if t.isalpha())
    _, _, rest = ranking(session.handle(f"{known} xyzzy {known}"))
    assert rest == ["1 of 3 words is not in the listener's vocabulary (xyzzy); it reads as <UNK>"]


def test_empty_and_too_long_expressions(checkpoint: Path, session: RefexpSession):
    _, replies = drive(checkpoint, ["", "   ", ":quit"])
    assert replies[:2] == ["", ""]  # nothing printed: the prompt returns
    limit = session.config.text.max_length
    with pytest.raises(LangnavError, match=rf"^expression of {limit} tokens: the listener reads at most {limit - 1}; shorten it$"):
        session.handle(" ".join(["mug"] * limit))


# ----- commands ------------------------------------------------------------------------------------
def test_scene_moves_and_bad_scene_numbers(checkpoint: Path, session: RefexpSession):
    n = len(session.scenes)
    dense = first_of(session, "dense")
    _, replies = drive(checkpoint, [":next", ":scene 2", ":scene 999", ":scene two", ":scene", ":where", ":scene 1", ":prev", ":scene dense", ":next extra", ":quit"])
    heads = [HEADER.match(r.splitlines()[0]) if r else None for r in replies]
    assert heads[0] and heads[0].group(1) == "2"
    assert heads[1] and heads[1].group(1) == "2"
    assert replies[2] == f"error: :scene K: scene 999 is not in 1..{n}"
    assert replies[3] == f"error: :scene K: 'two' is not a whole number (valid: 1..{n}, sparse or dense)"
    assert heads[4] and heads[4].group(1) == "2" and replies[5] == replies[4]  # still at scene 2
    assert heads[7] and heads[7].group(1) == str(n)  # :prev from 1 wraps around
    assert heads[8] and heads[8].group(1) == str(dense + 1) and heads[8].group(3) == "dense"
    assert replies[9] == "error: :next takes no argument (got 'extra')"
    assert replies[10] == ""  # :quit


def test_answer_prints_the_annotator_expression_and_target(session: RefexpSession):
    for i in range(min(4, len(session.scenes))):
        session.go_scene(str(i + 1))
        s = session.scenes[i]
        lines = session.handle(":answer").splitlines()
        assert lines[0] == f"the annotator's expression for scene {i + 1}: \"{s['expression']}\""
        assert lines[1] == f"its target: candidate {int(s['target']) + 1}, the {session.candidate(i, int(s['target']))}"
        pick = int(np.argmax(session.scores(s["expression"])[0]))
        m = re.match(r"^on that expression the listener picks candidate (\d+) \([+-]\d\.\d{3}\): (right|wrong; the target scores [+-]\d\.\d{3})$", lines[2])
        assert m and int(m.group(1)) == pick + 1 and (m.group(2) == "right") == (pick == int(s["target"]))


def test_show_writes_the_scene_image_and_refuses_bad_names(checkpoint: Path, session: RefexpSession, tmp_path: Path):
    sparse, dense = first_of(session, "sparse"), first_of(session, "dense")
    a, b = tmp_path / "out.png", tmp_path / "dense.jpg"
    lines = [f":scene {sparse + 1}", f":show {a}", f":scene {dense + 1}", "the chair", f":show {b}", ":show x.gif", ":show nosuffix", f":show {tmp_path / 'no' / 'such' / 'x.png'}", ":show x\x00y.png", ":help"]
    _, replies = drive(checkpoint, lines)
    count = len(session.scenes[sparse]["objects"])
    assert replies[1] == f"saved scene {sparse + 1} ({IMAGE_W}×{IMAGE_H}, {count} numbered boxes) to {a}"
    assert a.read_bytes()[:8] == PNG_MAGIC
    img = cv2.imread(str(a))
    assert img.shape == (IMAGE_H, IMAGE_W, 3) and len(np.unique(img.reshape(-1, 3), axis=0)) > 3  # a mask and boxes, not a blank
    assert replies[4].endswith(f"numbered boxes; the listener's last choice in red) to {b}")
    wide = cv2.imread(str(b))
    assert wide.shape == (IMAGE_H, IMAGE_W * session.dense_views, 3)
    assert replies[5] == "error: :show FILE: 'x.gif' must end in .png, .jpg, .jpeg, .bmp"
    assert replies[6] == "error: :show FILE: 'nosuffix' must end in .png, .jpg, .jpeg, .bmp"
    assert replies[7].startswith("error: ") and "cannot write" in replies[7] and "\n" not in replies[7]
    assert replies[8] == "error: :show FILE: a file name cannot contain a NUL character"
    assert replies[9] == HELP and ":show [FILE]" in HELP and ":answer" in HELP


def test_show_defaults_to_refexp_scene_png(session: RefexpSession, tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    session.go_scene("1")
    assert session.handle(":show").endswith("to refexp_scene.png")
    assert (tmp_path / "refexp_scene.png").read_bytes()[:8] == PNG_MAGIC


def test_pose_and_unknown_commands_are_one_line(session: RefexpSession):
    assert session.handle(":go 1") == ":go is not available here: this REPL shows scenes, not a pose (see :help)"
    assert session.handle(":map") == ":map is not available here: this REPL shows scenes, not a pose (see :help)"
    assert session.handle(":frob") == "unknown command :frob; type :help"
    assert session.handle(":quit") is None


# ----- wrong checkpoints and options -----------------------------------------------------------------
@pytest.mark.parametrize(("held", "hint"), [("roomnav", "; run it with --task roomnav"), ("r2r", "; run it with --task r2r")])
def test_another_task_checkpoint_with_task_refexp_is_one_clear_error(tmp_path: Path, capsys, held: str, hint: str):
    fake = tmp_path / f"{held}.pt"
    save_checkpoint(fake, {"task": held, "model": {}, "config": {}, "extra": {}})
    assert main(["repl", "--task", "refexp", "--checkpoint", str(fake)]) == 2
    err = capsys.readouterr().err
    assert err == f"langnav: error: {fake}: not a referring-expression listener checkpoint: it holds a {held!r} model{hint}\n"


def test_without_task_a_listener_checkpoint_opens_the_listener_session(checkpoint: Path, capsys):
    assert main(["repl", "--checkpoint", str(checkpoint), "--house-seed", "1"]) == 0  # (stdin is closed under pytest: the loop ends)
    out = capsys.readouterr().out
    assert out.startswith("langnav repl") and "\nscene 1/" in out


def test_real_scan_options_start_and_negative_seeds_are_refused(checkpoint: Path):
    with pytest.raises(LangnavError, match=r"--connectivity is for real scans"):
        RefexpSession(repl_args(checkpoint, connectivity=Path("conn"), scan="x"))
    with pytest.raises(LangnavError, match=r"--start has no use here"):
        RefexpSession(repl_args(checkpoint, start="abc"))
    with pytest.raises(LangnavError, match=r"^--house-seed -1: "):
        RefexpSession(repl_args(checkpoint, house_seed=-1))


def test_the_house_seed_picks_the_house(checkpoint: Path, session: RefexpSession):
    other = RefexpSession(repl_args(checkpoint, house_seed=2))
    assert other.house.name == "repl2" and session.house.name == "repl1"
    assert [s["id"] for s in other.scenes] != [s["id"] for s in session.scenes]
