"""``langnav repl --task objectnav``: a tiny object-search agent, driven by scripted input — a typed
object runs a greedy search and prints each step, the detector's report judged against the house
annotations (true, false, missed) and SR / SPL / DTS; an unknown object lists the house's objects;
an object this house lacks names the houses that have one (or lists this house's); ``:house``
lists and switches houses; ``:map`` writes the house with the path, the goal's instances and its
success viewpoints; a checkpoint of another task is a clear one-line error with a hint."""

from __future__ import annotations

import argparse
import dataclasses
import io
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.checkpoints import read_checkpoint, save_checkpoint
from langnav.cli.main import main
from langnav.cli.repl import run_repl
from langnav.errors import LangnavError
from langnav.features.procedural import ProceduralFeatures
from langnav.tasks.objectnav.repl import HELP, ObjectNavSession, named_categories, plural
from langnav.tasks.objectnav.search.detector import true_detections
from langnav.world.houses.render import render_house
from tests.helpers.repl_recorder import Recorder
from tests.helpers.tiny import OBJECTNAV, sets

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TINY = sets(
    *OBJECTNAV,
    "train.stages=[{name: ppo, loop: on_policy, iterations: 2, ppo: {num_envs: 4, rollout_steps: 8}}]",
    "train.eval_every=2", "train.checkpoint_every=2", "train.threads=1",
)  # fmt: skip
TARGET = re.compile(r"^target: an? (.+) — (\d+) in this house \(in .+\), seen within [\d.]+ m from (\d+) viewpoints?; from (\S+) in the (.+), (\d+\.\d) m to the nearest of them$")
STEP = re.compile(r"^  step (\d+): (-> |STOP at )(\S+) \((.+)\), heading \d+° \[policy \d+%(, STOP \d+%)?\]$")
DETECTOR = re.compile(r"^      detector in the (.+?): (.+)$")
FINAL = re.compile(
    r"^(stopped|ended) at (\S+) in the (.+), heading \d+°, after (\d+) moves? — found an? (.+): (yes|no) "
    r"\(SR ([01]), SPL (\d\.\d\d), SoftSPL (\d\.\d\d), DTS (\d+\.\d) m; walked (\d+\.\d) m, shortest (\d+\.\d) m\)$"
)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """best.pt of a 2-iteration PPO run on six small houses (two of them for training)."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("repl-objectnav") / "run"
    assert main(["train", "objectnav", "--out", str(run), *TINY]) == 0
    return run / "checkpoints" / "best.pt"


def repl_args(checkpoint: Path, **kw) -> argparse.Namespace:
    args = dict(task="objectnav", checkpoint=checkpoint, house_seed=0, house=None, connectivity=None, scan=None, start=None, features=None, features_missing="error")
    args.update(kw)
    return argparse.Namespace(**args)


@pytest.fixture(scope="module")
def session(checkpoint: Path) -> ObjectNavSession:
    return ObjectNavSession(repl_args(checkpoint), out=io.StringIO())


def drive(checkpoint: Path, lines: list[str], **kw) -> tuple[str, list[str]]:
    """The banner and the reply to each scripted line of a ``run_repl`` loop (it must exit 0)."""
    out = Recorder()
    assert run_repl(repl_args(checkpoint, **kw), stdin=io.StringIO("".join(f"{line}\n" for line in lines)), out=out) == 0
    return out.chunks[0], out.replies


class Steer(torch.nn.Module):
    """The checkpoint's policy with STOP forced (``stop=True``) or forbidden (``stop=False``)."""

    def __init__(self, inner: torch.nn.Module, stop: bool) -> None:
        super().__init__()
        self.inner, self.stop = inner, stop

    def initial_state(self, n: int) -> torch.Tensor:
        return self.inner.initial_state(n)

    def initial_prev(self, n: int) -> torch.Tensor:
        return self.inner.initial_prev(n)

    def forward(self, hidden, prev, **inputs):
        out = self.inner(hidden, prev, **inputs)
        logits = out.logits.clone()
        if self.stop:
            logits[:, 1:] = -math.inf
        else:
            logits[:, 0] = -math.inf
        return dataclasses.replace(out, logits=logits)


def parse(reply: str) -> tuple[re.Match, list[re.Match], list[re.Match], list[str], re.Match]:
    """(target line, step lines, detector lines, other lines, final line) of a search's reply."""
    lines = reply.splitlines()
    target, final = TARGET.match(lines[0]), FINAL.match(lines[-1])
    assert target, lines[0]
    assert final, lines[-1]
    steps = [STEP.match(line) for line in lines[1:-1] if line.startswith("  step ")]
    detectors = [DETECTOR.match(line) for line in lines[1:-1] if line.startswith("      detector")]
    other = [line for line in lines[1:-1] if not line.startswith(("  step ", "      detector"))]
    assert all(steps) and all(detectors), lines
    assert [int(m.group(1)) for m in steps] == list(range(1, len(steps) + 1))
    assert len(detectors) == len(steps) >= 1
    return target, steps, detectors, other, final


def far_goal(session: ObjectNavSession) -> str:
    """The object of this house farthest (geodesic) from the agent's viewpoint that it can reach."""
    task = session.task
    g = session.offset + session.viewpoint
    d = {c: float(task.dts(np.array([g]), np.array([task.cat_index[c]]))[0]) for c in session.findable()}
    return max((c for c in d if math.isfinite(d[c])), key=d.get)


def check_report(session: ObjectNavSession, v: int, c: int, report: str) -> None:
    """The numbers of a detector line are the task's detector at local viewpoint ``v`` for category ``c``."""
    task = session.task
    goal = task.categories[c]
    g = v + session.offset
    share = task.goal_shares(np.array([g]), np.array([c]))[0]
    if share.max() == 0:
        assert report.startswith(f"no {goal} detected"), report
        return
    found = re.match(rf"^{re.escape(goal)} in (\d+) views?, largest (\d+\.\d)% of view (\d+) \((ahead|left|right|behind)[^)]*\), nearest detection (\d+\.\d) m \(proximity (\d\.\d\d), view (\d+)\) — ", report)
    assert found, report
    assert int(found.group(1)) == int((share > 0).sum()) and int(found.group(3)) == int(share.argmax())
    assert float(found.group(2)) == pytest.approx(100 * share.max(), abs=0.051)
    proximity = task.proximity[g, :, c]
    assert float(found.group(5)) == pytest.approx(1 / proximity.max() - 1, abs=0.051) and int(found.group(7)) == int(proximity.argmax())
    assert float(found.group(6)) == pytest.approx(proximity.max(), abs=0.0051)


def detector_truth(session: ObjectNavSession) -> tuple[np.ndarray, np.ndarray]:
    """(detected, truly there): (n, 36, C) bools of the current house, from the task's detector and
    the annotations recomputed here."""
    task, house = session.task, session.house
    n = house.scan.num_viewpoints
    g = session.offset + np.arange(n)
    detected = np.stack([task.goal_shares(g, np.full(n, c)) > 0 for c in range(len(task.categories))], -1)
    names = list(session.priors.categories)
    raw = ProceduralFeatures([house], session.priors).raw(house.name)
    truth = true_detections(raw, session.priors)[..., [names.index(c) for c in task.categories]] > 0
    return detected, truth


# ----- naming the object -------------------------------------------------------------------------------
def test_objects_are_named_singular_or_plural_and_the_longest_name_wins():
    cats = ["cup", "wine glass", "sofa", "couch", "knife", "mouse", "toilet", "dining table", "bench"]
    assert named_categories("find a toilet", cats) == ["toilet"]
    assert named_categories("Where is the SOFA?", cats) == ["sofa"]
    assert named_categories("go find a cup", cats) == ["cup"]
    assert named_categories("toilet", cats) == ["toilet"]
    assert named_categories("where are the wine glasses", cats) == ["wine glass"]
    assert named_categories("find the knives, then the mice", cats) == ["knife", "mouse"]
    assert named_categories("the glass on the dining-table", cats) == ["dining table"]  # "glass" alone is no category
    assert named_categories("find a xyzzy", cats) == []
    assert [plural(c) for c in ("cup", "bench", "couch", "wine glass", "knife", "toothbrush")] == ["cups", "benches", "couches", "wine glasses", "knives", "toothbrushes"]


# ----- a search ------------------------------------------------------------------------------------------
def test_a_typed_object_runs_a_greedy_search_and_prints_its_steps_and_metrics(session: ObjectNavSession):
    task = session.task
    session.reset()
    goal = far_goal(session)
    c = task.cat_index[goal]
    reply = session.handle(f"find {'an' if goal[0] in 'aeiou' else 'a'} {goal}")
    target, steps, detectors, _, final = parse(reply)
    scan = session.world.scans[0]
    start = session.start
    assert target.group(1) == goal and target.group(4) == scan.viewpoints[start] and target.group(5) == session.room(start)
    assert int(target.group(2)) == sum(o.category == goal for o in session.house.objects)
    assert int(target.group(3)) == len(task.data.success[(session.scan_id, c)])
    d0 = float(task.dts(np.array([session.offset + start]), np.array([c]))[0])
    assert float(target.group(6)) == pytest.approx(d0, abs=0.051)
    # each step names the viewpoint reached and its room; the trajectory is a walk along edges
    reached = [scan.index[m.group(3)] for m in steps]
    assert [m.group(4) for m in steps] == [session.room(v) for v in reached]
    assert session.trajectory[0] == start and reached[-1] == session.viewpoint == session.trajectory[-1]
    for a, b in zip(session.trajectory, session.trajectory[1:]):
        assert a == b or b in set(session.world.neighbours[a, : session.world.degree[a]].tolist())
    # the detector line of step k is about the viewpoint step k was decided at
    assert [m.group(1) for m in detectors] == [session.room(v) for v in [start, *reached[:-1]]]
    # the final line: SR, SPL and DTS as the task's success table and distances give them
    end = session.viewpoint + session.offset
    stopped = final.group(1) == "stopped"
    assert stopped == (steps[-1].group(2) == "STOP at ")
    success = stopped and bool(task.success_table[end, c])
    assert final.group(6) == ("yes" if success else "no") and int(final.group(7)) == success
    assert float(final.group(10)) == pytest.approx(float(task.dts(np.array([end]), np.array([c]))[0]), abs=0.051)
    path = np.array(session.trajectory) + session.offset
    walked = float(task.world.distance(path[:-1], path[1:]).sum()) if len(path) > 1 else 0.0
    assert float(final.group(11)) == pytest.approx(walked, abs=0.051)
    spl = success * d0 / max(walked, d0) if d0 > 0 else float(success)
    assert float(final.group(8)) == pytest.approx(spl, abs=0.006)
    # greedy: the same command from the same pose searches the same way
    first = list(session.trajectory)
    session.reset()
    assert session.handle(f"find the {goal}") == reply and session.trajectory == first


def test_a_search_that_never_stops_is_cut_by_the_step_limit_and_reports_each_detection(session: ObjectNavSession, monkeypatch):
    task = session.task
    monkeypatch.setattr(session, "model", Steer(session.model, stop=False))
    session.reset()
    goal = far_goal(session)
    c = task.cat_index[goal]
    reply = session.handle(goal.upper())
    _, steps, detectors, other, final = parse(reply)
    limit = task.config.task.max_steps
    assert len(steps) == limit and all(m.group(2) == "-> " for m in steps)
    assert other == [f"  (the step limit of {limit} actions ended the search: a search that does not STOP fails)"]
    assert final.group(1) == "ended" and final.group(6) == "no" and final.group(8) == "0.00"
    for v, m in zip(session.trajectory, detectors):  # each line is about the viewpoint its step was decided at
        check_report(session, v, c, m.group(2))


def test_the_detector_is_judged_true_false_or_missed_against_the_annotations(session: ObjectNavSession, monkeypatch):
    """One decision (STOP forced) at viewpoints chosen where the detector is right, wrong or blind
    (a goal missed in every view is rare: the houses are searched for one)."""
    task = session.task
    monkeypatch.setattr(session, "model", Steer(session.model, stop=True))
    home = session.house.name
    cases: dict[str, tuple[str, int, int]] = {}
    try:
        for house in session.houses:
            session.switch_house(house)
            detected, truth = detector_truth(session)
            for c in [task.cat_index[name] for name in session.findable()]:
                d, t = detected[:, :, c], truth[:, :, c]
                kinds = {
                    "true": d.any(1) & (d <= t).all(1),
                    "false": d.any(1) & ~(d & t).any(1),
                    "missed": ~d.any(1) & t.any(1),
                    "none": ~d.any(1) & ~t.any(1),
                }
                for case, hit in kinds.items():
                    if hit.any():
                        cases.setdefault(case, (house, int(np.argmax(hit)), c))
        assert set(cases) == {"true", "false", "missed", "none"}, sorted(cases)
        expected = {
            "true": r" — true: {goal} \d+ at \d+\.\d m in view \d+$",
            "false": r" — false: view \d+ shows (no object|an? .+)$",
            "missed": r"^no {goal} detected — missed: {goal} \d+ at \d+\.\d m is in view \d+ \(.+\)$",
            "none": r"^no {goal} detected \(right: none is in view\)$",
        }
        for case, (house, v, c) in cases.items():
            goal = task.categories[c]
            session.switch_house(house)
            session.goto(str(session.world.scans[0].viewpoints[v]))
            _, steps, detectors, _, final = parse(session.handle(f"where is the {goal}"))
            assert len(steps) == 1 and steps[0].group(2) == "STOP at " and final.group(4) == "0"
            report = detectors[0].group(2)
            check_report(session, v, c, report)
            assert re.search(expected[case].format(goal=re.escape(goal)), report), (case, report)
            if case in ("false", "missed"):  # the view named is one the annotations disagree with the detector on
                k = int(re.search(r"view (\d+)", report.split(" — ")[-1]).group(1))
                detected, truth = detector_truth(session)
                assert detected[v, k, c] != truth[v, k, c]
    finally:
        session.switch_house(home)


def test_stopping_at_a_success_viewpoint_succeeds_and_elsewhere_fails(session: ObjectNavSession, monkeypatch):
    task = session.task
    monkeypatch.setattr(session, "model", Steer(session.model, stop=True))
    goal = session.findable()[0]
    c = task.cat_index[goal]
    scan = session.world.scans[0]
    win = int(task.data.success[(session.scan_id, c)][0]) - session.offset
    session.goto(str(scan.viewpoints[win]))
    final = FINAL.match(session.handle(goal).splitlines()[-1])
    assert final.groups()[5:] == ("yes", "1", "1.00", "1.00", "0.0", "0.0", "0.0")
    lose = next(v for v in range(scan.num_viewpoints) if not task.success_table[v + session.offset, c] and math.isfinite(task.dts(np.array([v + session.offset]), np.array([c]))[0]))
    session.goto(str(scan.viewpoints[lose]))
    final = FINAL.match(session.handle(goal).splitlines()[-1])
    dts = float(task.dts(np.array([lose + session.offset]), np.array([c]))[0])
    assert final.group(6) == "no" and final.group(8) == "0.00" and float(final.group(10)) == pytest.approx(dts, abs=0.051)


# ----- the loop --------------------------------------------------------------------------------------
def test_unknown_and_absent_objects_are_one_error_line_and_the_repl_goes_on(checkpoint: Path, session: ObjectNavSession):
    task = session.task
    has = session.findable()
    listed = ", ".join(has)
    here = session.house.name
    elsewhere = next(c for c in task.categories if c not in has and any(c in session.findable_in[n] for n in session.houses if n != here))
    nowhere = next(c for c in task.categories if not any(c in f for f in session.findable_in.values()) and not any(o.category == c for o in session.house.objects))
    banner, replies = drive(checkpoint, ["find a xyzzy", f"go find the {elsewhere}", f"where is the {nowhere}", "find a cup and a bowl", has[0], ":quit"])
    assert "langnav repl" in banner and f"this house has: {listed}" in banner and f"house {here} (val_unseen: unseen in training)" in banner
    assert replies[0] == f"error: no object of this house is named in 'find a xyzzy'; this house has: {listed}"
    houses = [n for n in session.houses if n != here and elsewhere in session.findable_in[n]]
    m = re.match(rf"^error: this house has no {re.escape(elsewhere)}; houses with an? {re.escape(elsewhere)} to find: (.+) \(:house NAME goes there\)$", replies[1])
    assert m, replies[1]
    assert m.group(1) == ", ".join(f"{n} ({session.split_of[n]})" for n in houses)
    assert replies[2] == f"error: this house has no {nowhere}, nor does any other house of this checkpoint have one to find; this house has: {listed}"
    assert replies[3] == "error: 'find a cup and a bowl' names 2 objects (cup, bowl); name the one object to find"
    assert FINAL.match(replies[4].splitlines()[-1]), replies[4]  # the next good command still runs
    assert len(replies) == 6 and replies[5] == ""  # :quit left


def test_house_lists_and_switches_houses(checkpoint: Path, session: ObjectNavSession):
    names = list(session.houses)
    train = next(n for n in names if session.split_of[n] == "train")
    _, replies = drive(checkpoint, [":house", f":house {train[-3:]}", ":where", ":house zzz", ":house p", ":reset"])
    listing = replies[0].splitlines()
    assert listing[0] == f"the checkpoint's {len(names)} houses (the agent is in {session.house.name}):"
    assert [line.split()[0] for line in listing[1:]] == names and sum(line.endswith("<- here") for line in listing) == 1
    assert [line.split()[1] for line in listing[1:]] == [session.split_of[n] for n in names]
    assert replies[1].splitlines()[0].startswith("at viewpoint ") and f"house {train} (train: seen in training)" in replies[1]
    assert f"house {train} (train: seen in training)" in replies[2]
    assert replies[3] == f"error: :house NAME: no house of this checkpoint is called 'zzz'; its houses: {', '.join(names)}"
    assert replies[4].startswith(f"error: :house NAME: 'p' matches {len(names)} houses")
    assert replies[5].startswith("back at the start\nat viewpoint ")


def test_map_draws_the_path_the_instances_and_the_success_viewpoints(checkpoint: Path, session: ObjectNavSession, tmp_path: Path):
    import cv2

    from langnav.tasks.objectnav import repl as repl_objectnav

    plain, searched = tmp_path / "plain.png", tmp_path / "searched.png"
    goal = session.findable()[0]
    _, replies = drive(checkpoint, [f":map {plain}", f"find the {goal}", f":map {searched}", ":map out.txt"])
    assert replies[0] == f"saved map to {plain}" and plain.read_bytes()[:8] == PNG_MAGIC
    assert replies[2] == f"saved map to {searched} (the search for {'an' if goal[0] in 'aeiou' else 'a'} {goal}, its instances and success viewpoints marked)"
    assert searched.read_bytes()[:8] == PNG_MAGIC
    assert replies[3].startswith("error: :map FILE: 'out.txt' must end in .png")
    # the markers sit where render_house draws things: its start dot is at map_pixel of the start
    house = session.house
    pos = house.scan.positions
    v = session.start
    x, y = session.map_pixel(pos[v, 0], pos[v, 1], int(house.vp_floor[v]))
    n = int(session.world.neighbours[v, 0])
    assert tuple(render_house(house, trajectory=[v, n])[y, x]) == (0, 170, 0)
    session.reset()
    session.handle(f"find the {goal}")
    img = session.map_image()
    c = session.task.cat_index[goal]
    for o in (o for o in house.objects if o.category == goal):
        x, y = session.map_pixel(o.x, o.y, house.plan.rooms[o.room].floor)
        assert tuple(img[y, x]) == repl_objectnav._INSTANCE
    w = int(session.task.data.success[(session.scan_id, c)][0]) - session.offset
    x, y = session.map_pixel(pos[w, 0], pos[w, 1], int(house.vp_floor[w]))
    ring = img[y - 10 : y + 11, x - 10 : x + 11].reshape(-1, 3)
    assert (ring == repl_objectnav._SUCCESS).all(1).any()
    assert cv2.imdecode(np.frombuffer(searched.read_bytes(), np.uint8), cv2.IMREAD_COLOR).shape[1] == img.shape[1]


def test_help_where_and_pose_commands(checkpoint: Path, session: ObjectNavSession):
    _, replies = drive(checkpoint, [":help", ":where", ":go 1", ":turn 90", ":frob"])
    assert replies[0] == HELP and "find a toilet" in HELP and ":house [NAME]" in HELP and ":map [FILE]" in HELP
    where = replies[1].splitlines()
    assert where[0].startswith("at viewpoint ") and re.match(r"  1\. \d+\.\d m ", where[1])
    assert where[-1].startswith(f"this house has: {', '.join(session.findable())}")
    assert replies[2].startswith("at viewpoint ") and replies[3].startswith("at viewpoint ")
    assert replies[4] == "unknown command :frob; type :help"


# ----- wrong checkpoints and options --------------------------------------------------------------------
@pytest.mark.parametrize(
    "held, hint",
    [("r2r", "; run it with --task r2r"), ("roomnav", "; run it with --task roomnav"), ("refexp", "; run it with --task refexp"), ("pointnav", "; langnav repl has no session for it (sessions: find, objectnav, r2r, refexp, roomnav)")],
)
def test_another_task_checkpoint_with_task_objectnav_is_one_clear_error(tmp_path: Path, capsys, held: str, hint: str):
    fake = tmp_path / f"{held}.pt"
    save_checkpoint(fake, {"task": held, "model": {}, "config": {}, "extra": {}})
    assert main(["repl", "--task", "objectnav", "--checkpoint", str(fake)]) == 2
    assert capsys.readouterr().err == f"langnav: error: {fake}: not an object-search agent checkpoint: it holds a {held!r} model{hint}\n"


def test_an_objectnav_checkpoint_with_another_task_is_one_clear_error_with_the_hint(checkpoint: Path, capsys):
    assert main(["repl", "--checkpoint", str(checkpoint)]) == 0  # without --task its own session (stdin is closed under pytest: the loop ends)
    assert "\nthis house has: " in capsys.readouterr().out
    assert main(["repl", "--task", "r2r", "--checkpoint", str(checkpoint)]) == 2
    assert capsys.readouterr().err == f"langnav: error: {checkpoint}: not an R2R follower checkpoint: it holds a 'objectnav' model; run it with --task objectnav\n"
    assert main(["repl", "--task", "roomnav", "--checkpoint", str(checkpoint)]) == 2
    assert capsys.readouterr().err == f"langnav: error: {checkpoint}: not a RoomNav navigator checkpoint: it holds a 'objectnav' model; run it with --task objectnav\n"
    assert main(["repl", "--task", "refexp", "--checkpoint", str(checkpoint)]) == 2
    err = capsys.readouterr().err
    assert err.endswith("it holds a 'objectnav' model; run it with --task objectnav\n") and err.count("\n") == 1


def test_weights_of_another_input_layout_are_one_clear_error(checkpoint: Path, tmp_path: Path):
    ckpt = read_checkpoint(checkpoint)
    name = next(k for k, v in ckpt["model"].items() if v.dim() == 2)
    ckpt["model"][name] = torch.zeros(ckpt["model"][name].shape[0], ckpt["model"][name].shape[1] + 3)
    other = tmp_path / "other_layout.pt"
    save_checkpoint(other, ckpt)
    with pytest.raises(LangnavError, match=r"its weights do not fit the objectnav model its config builds \(.*size mismatch.*\); it was saved by a version of langnav with other inputs or layers: retrain it$"):
        ObjectNavSession(repl_args(other))


def test_options_of_other_tasks_are_refused_and_house_and_start_pick_the_pose(checkpoint: Path, session: ObjectNavSession, tmp_path: Path, capsys):
    with pytest.raises(LangnavError, match=r"--connectivity is for real scans"):
        ObjectNavSession(repl_args(checkpoint, connectivity=Path("conn"), scan="x"))
    with pytest.raises(LangnavError, match=r"pick one with --house NAME"):
        ObjectNavSession(repl_args(checkpoint, house_seed=3))
    with pytest.raises(LangnavError, match=r"^--house: no house of this checkpoint is called 'nowhere'; its houses: "):
        ObjectNavSession(repl_args(checkpoint, house="nowhere"))
    assert main(["repl", "--checkpoint", str(checkpoint), "--house", "x"]) == 2
    assert capsys.readouterr().err.startswith("langnav: error: --house: no house of this checkpoint is called 'x'; its houses: ")
    follower = tmp_path / "follower.pt"
    save_checkpoint(follower, {"task": "r2r", "model": {}, "config": {}, "extra": {}})
    assert main(["repl", "--checkpoint", str(follower), "--house", "x"]) == 2
    assert capsys.readouterr().err == "langnav: error: --house is read with an object-search agent (for the find agent) checkpoint (--task find) or an object-search agent checkpoint (--task objectnav); this is an R2R follower checkpoint (--task r2r), which does not read it\n"
    test_house = next(n for n in session.houses if session.split_of[n] == "test")
    scan = session.task.world.scan(test_house)
    other = ObjectNavSession(repl_args(checkpoint, house=test_house, start=str(scan.viewpoints[-1])))
    assert other.house.name == test_house and other.viewpoint == other.start == scan.num_viewpoints - 1
