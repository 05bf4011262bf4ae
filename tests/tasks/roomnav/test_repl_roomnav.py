"""``langnav repl --task roomnav``: a tiny RoomNav navigator with every head, driven by scripted
input — a room command walks and prints each step, the heads' beliefs and whether the target room
was entered; commands naming no room of the house are one error line listing its room types and
the REPL goes on; ``:map`` writes a PNG; a checkpoint of the other task is a clear one-line error."""

from __future__ import annotations

import argparse
import io
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.checkpoints import save_checkpoint
from langnav.cli.main import main
from langnav.cli.repl import run_repl
from langnav.tasks.roomnav.repl import HELP, RoomNavSession, named_room_type, named_room_types
from langnav.errors import LangnavError
from langnav.world.houses.priors import load_priors
from tests.helpers.repl_recorder import Recorder

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
HEADS = ["--set", "model.cp_next=true", "--set", "model.cp_rs=true", "--set", "model.re=true", "--set", "model.sg_crd=true", "--set", "model.sg_pn=true"]
TINY = [
    "--set", "world.houses=4", "--set", "world.seed=2",
    "--set", "data.train_episodes=24", "--set", "data.val_episodes=4",
    "--set", "train.batch_size=8", "--set", "train.threads=1",
    "--set", "train.stages=[{name: teacher, iterations: 4, feedback: teacher}]",
    "--set", "train.eval_every=4", "--set", "train.checkpoint_every=4", "--set", "train.log_every=2",
    "--set", "model.hidden=16", "--set", "model.visual_dim=8", "--set", "model.instruction_dim=8", "--set", "model.word_dim=8",
    "--set", "model.re_hidden=16", "--set", "model.rs_hidden=8", "--set", "model.room_dim=8", "--set", "model.question_hidden=8",
]  # fmt: skip
FINAL = re.compile(r"^stopped at (\S+) in the (.+), heading \d+°, after (\d+) moves? — reached an? (.+): (yes|no)( \(it started in one\))?$")
STEP = re.compile(r"^  step (\d+): (->|STOP at) (\S+) \((.+)\), heading \d+°$")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """best.pt of a 4-iteration RoomNav run on four small houses, every head switched on."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("repl-roomnav") / "run"
    assert main(["train", "roomnav", "--out", str(run), *TINY, *HEADS]) == 0
    return run / "checkpoints" / "best.pt"


def repl_args(checkpoint: Path, **kw) -> argparse.Namespace:
    args = dict(task="roomnav", checkpoint=checkpoint, house_seed=1, connectivity=None, scan=None, start=None, features=None, features_missing="error")
    args.update(kw)
    return argparse.Namespace(**args)


@pytest.fixture(scope="module")
def session(checkpoint: Path) -> RoomNavSession:
    return RoomNavSession(repl_args(checkpoint), out=io.StringIO())


def drive(checkpoint: Path, lines: list[str], **kw) -> tuple[str, list[str]]:
    """The banner and the reply to each scripted line of a ``run_repl`` loop (it must exit 0)."""
    out = Recorder()
    assert run_repl(repl_args(checkpoint, **kw), stdin=io.StringIO("".join(f"{line}\n" for line in lines)), out=out) == 0
    return out.chunks[0], out.replies


def house_types(session: RoomNavSession) -> list[str]:
    return session.rooms.type_names_in(0)


# ----- naming a room --------------------------------------------------------------------------------
def test_the_longest_room_type_name_wins_and_case_and_punctuation_do_not_matter():
    types = load_priors().room_types
    assert named_room_types("Go to the Living-room, please!", types) == ["living room"]
    assert named_room_types("find the LAUNDRY ROOM", types) == ["laundry room"]
    assert named_room_types("kitchen", types) == ["kitchen"]
    assert named_room_types("the room with the bed", types) == []  # "room" alone is no type
    assert named_room_types("leave the bedroom, then find the kitchen and not the bedroom", types) == ["bedroom", "kitchen"]
    assert named_room_type("Head to the dining room.", types, ["dining room", "kitchen"]) == "dining room"
    with pytest.raises(LangnavError, match=r"^'go from the kitchen to the bedroom' names 2 rooms \(kitchen, bedroom\)"):
        named_room_type("go from the kitchen to the bedroom", types, ["bedroom", "kitchen"])
    with pytest.raises(LangnavError, match=r"^this house has no garage; it has: bedroom, kitchen$"):
        named_room_type("go to the garage", types, ["bedroom", "kitchen"])
    with pytest.raises(LangnavError, match=r"^no room of this house is named in 'go to the xyzzy'; this house has: bedroom, kitchen$"):
        named_room_type("go to the xyzzy", types, ["bedroom", "kitchen"])


# ----- a room command -------------------------------------------------------------------------------
def test_a_room_command_prints_each_step_the_beliefs_and_whether_the_target_was_reached(session: RoomNavSession):
    target = next(t for t in house_types(session) if t != session.room(session.start))
    session.reset()
    out = session.handle(f"go to the {target}")
    lines = out.splitlines()
    assert lines[0].startswith(f"target: {'an' if target[0] in 'aeiou' else 'a'} {target} (from ")
    assert re.match(r"^  CP_RS plan: \S", lines[1]), lines[1]
    steps = [STEP.match(line) for line in lines if line.startswith("  step ")]
    assert steps and all(steps), lines
    assert [int(m.group(1)) for m in steps] == list(range(1, len(steps) + 1))
    scan = session.world.scans[0]
    # each step names the viewpoint reached and its room; the trajectory is a walk along edges
    reached = [scan.index[m.group(3)] for m in steps]
    assert [m.group(4) for m in steps] == [session.room(v) for v in reached]
    assert session.trajectory[0] == session.start and session.viewpoint == reached[-1] == session.trajectory[-1]
    for a, b in zip(session.trajectory, session.trajectory[1:]):
        assert b in set(session.world.neighbours[a, : session.world.degree[a]].tolist())
    # one line of beliefs per decision, from every per-step head, room names from the vocabulary
    beliefs = [line for line in lines if line.startswith("      beliefs in the ")]
    assert len(beliefs) == len(steps)
    names = "|".join(re.escape(t) for t in session.rooms.types)
    pattern = rf"RE here ({names}) \d+%; left ({names}) \d+%, front ({names}) \d+%, right ({names}) \d+% \| SG_CRD here ({names}) \d+% \| CP_Nxt next ({names}) \d+%$"
    assert all(re.search(pattern, line) for line in beliefs), beliefs[0]
    assert any(re.match(rf"^  SG_PN: passed an? {target}\? (yes|no) \(\d+% yes\)$", line) for line in lines)
    # the last line: where it stopped, the moves, and success as RoomNav counts it
    m = FINAL.match(lines[-1])
    assert m, lines[-1]
    assert scan.index[m.group(1)] == session.viewpoint and m.group(2) == session.room(session.viewpoint) and m.group(4) == target
    moves = sum(1 for a, b in zip(session.trajectory, session.trajectory[1:]) if a != b)
    assert int(m.group(3)) == moves
    entered = bool((session.rooms.vp_type[session.trajectory] == session.rooms.types.index(target)).any())
    assert m.group(5) == ("yes" if entered else "no")
    # greedy: the same command from the same pose walks the same way
    first = list(session.trajectory)
    session.reset()
    assert session.handle(f"go to the {target}") == out and session.trajectory == first


def test_starting_inside_a_room_of_the_target_type_counts_as_reached(session: RoomNavSession):
    rooms = session.rooms
    v = int(np.flatnonzero(rooms.vp_type >= 0)[0])
    target = rooms.types[int(rooms.vp_type[v])]
    session.goto(str(session.world.scans[0].viewpoints[v]))
    out = session.handle(target.upper())  # just the room's name, in capitals
    assert out.splitlines()[-1].endswith(f"reached {'an' if target[0] in 'aeiou' else 'a'} {target}: yes (it started in one)")
    assert session.trajectory[0] == v


# ----- the loop ------------------------------------------------------------------------------------
def test_unknown_and_absent_rooms_are_one_error_line_and_the_repl_goes_on(checkpoint: Path, session: RoomNavSession):
    has = house_types(session)
    absent = next(t for t in load_priors().room_types if t not in has)
    banner, replies = drive(checkpoint, ["go to the xyzzy", f"find the {absent}", "take me to the attic please", f"go to the {has[0]}", ":quit"])
    assert "langnav repl" in banner and f"this house has: {', '.join(has)}" in banner
    assert replies[0] == f"error: no room of this house is named in 'go to the xyzzy'; this house has: {', '.join(has)}"
    assert replies[1] == f"error: this house has no {absent}; it has: {', '.join(has)}"
    assert replies[2].startswith("error: no room of this house is named in 'take me to the attic please'")
    assert FINAL.match(replies[3].splitlines()[-1]), replies[3]  # the next good command still runs
    assert len(replies) == 5 and replies[4] == ""  # :quit left


def test_where_help_map_and_pose_commands(checkpoint: Path, session: RoomNavSession, tmp_path: Path):
    png = tmp_path / "out.png"
    _, replies = drive(checkpoint, [":where", ":help", f"go to the {house_types(session)[-1]}", f":map {png}", ":go 1", ":reset", ":frob"])
    where = replies[0].splitlines()
    assert where[0].startswith("at viewpoint ") and re.match(r"  1\. \d+\.\d m ", where[1])
    assert where[-1].startswith(f"this house has: {', '.join(house_types(session))}")
    assert replies[1] == HELP and "go to the kitchen" in HELP and "RoomNav" in HELP
    assert replies[3] == f"saved map to {png}" and png.read_bytes()[:8] == PNG_MAGIC
    assert replies[4].startswith("at viewpoint ")
    assert replies[5].startswith("back at the start\nat viewpoint ")
    assert replies[6] == "unknown command :frob; type :help"


def test_a_too_long_command_is_refused(session: RoomNavSession):
    session.reset()
    limit = session.task.config.text.max_length
    with pytest.raises(LangnavError, match=rf"the navigator reads at most {limit - 1}; shorten it"):
        session.handle(f"go to the {house_types(session)[0]} " + "now " * limit)
    assert session.viewpoint == session.start


# ----- wrong checkpoints and options -----------------------------------------------------------------
def test_a_follower_checkpoint_with_task_roomnav_is_one_clear_error(tmp_path: Path, capsys):
    fake = tmp_path / "follower.pt"
    save_checkpoint(fake, {"task": "r2r", "model": {}, "config": {}, "extra": {}})
    assert main(["repl", "--task", "roomnav", "--checkpoint", str(fake)]) == 2
    err = capsys.readouterr().err
    assert err == f"langnav: error: {fake}: not a RoomNav navigator checkpoint: it holds a 'r2r' model; run it with --task r2r\n"


def test_without_task_a_roomnav_checkpoint_opens_the_roomnav_session(checkpoint: Path, capsys):
    assert main(["repl", "--checkpoint", str(checkpoint), "--house-seed", "1"]) == 0  # (stdin is closed under pytest: the loop ends)
    out = capsys.readouterr().out
    assert out.startswith("langnav repl") and "\nthis house has: " in out
    assert main(["repl", "--task", "roomnav", "--checkpoint", str(checkpoint), "--house", "x"]) == 2
    err = capsys.readouterr().err
    assert err == "langnav: error: --house is read with an object-search agent (for the find agent) checkpoint (--task find) or an object-search agent checkpoint (--task objectnav); this is a RoomNav navigator checkpoint (--task roomnav), which does not read it\n"


def test_real_scan_options_are_refused(checkpoint: Path):
    with pytest.raises(LangnavError, match=r"--connectivity is for real scans"):
        RoomNavSession(repl_args(checkpoint, connectivity=Path("conn"), scan="x"))


def test_start_viewpoint_and_house_seed(checkpoint: Path, session: RoomNavSession):
    scan = session.world.scans[0]
    assert session.rooms.vp_type[session.start] >= 0  # the default start is inside a room
    other = str(scan.viewpoints[-1])
    moved = RoomNavSession(repl_args(checkpoint, start=other))
    assert moved.viewpoint == moved.start == scan.index[other]
    another = RoomNavSession(repl_args(checkpoint, house_seed=2))
    assert another.house.name == "repl2" and another.world.scans[0].name == "repl2"
