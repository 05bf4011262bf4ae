"""scripts/r2r_failure_points.py: where a trajectory leaves its reference path."""

from __future__ import annotations

import importlib.util

import numpy as np

from langnav.world.generated import random_world
from langnav.world.routes import shortest_path
from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("r2r_failure_points", REPO / "scripts" / "r2r_failure_points.py")
fp = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(fp)


def _far_pair(world):
    d = world.distance(np.zeros(world.num_viewpoints, dtype=np.int64), np.arange(world.num_viewpoints))
    return 0, int(np.argmax(np.where(np.isfinite(d), d, -1)))


def test_followed_reference_succeeds_and_never_leaves_it() -> None:
    world = random_world(1, seed=3)
    start, goal = _far_pair(world)
    ref = shortest_path(world, start, goal)
    f = fp.failure_points(world, [ref], [np.repeat(ref, 2)], radius=0.5)  # repeats are merged
    assert f["success"][0] and f["oracle"][0] and f["first_right"][0]
    assert f["left_at"][0] == len(ref)
    assert f["hop_ratio"][0] == 1.0


def test_wrong_first_move_is_found_and_the_failure_measured() -> None:
    world = random_world(1, seed=3)
    start, goal = _far_pair(world)
    ref = shortest_path(world, start, goal)
    wrong = [int(n) for n in world.neighbours[start] if n >= 0 and n != ref[1]]
    assert wrong, "the start needs a second neighbour for this test"
    tr = np.array([start, wrong[0]])
    f = fp.failure_points(world, [ref], [tr], radius=0.5)
    assert not f["success"][0] and not f["first_right"][0]
    assert f["left_at"][0] == 1
    assert np.isclose(f["end_distance"][0], world.distance(np.array([wrong[0]]), np.array([goal]))[0])
    # a trajectory that walks the reference and then wanders past the goal: oracle success, not success
    beyond = [int(n) for n in world.neighbours[goal] if n >= 0 and n != ref[-2]]
    assert beyond and world.distance(np.array([beyond[0]]), np.array([goal]))[0] > 0.5
    g = fp.failure_points(world, [ref], [np.append(ref, beyond[0])], radius=0.5)
    assert g["oracle"][0] and not g["success"][0] and g["left_at"][0] == len(ref)


def test_opening_kind_reads_the_first_clause_only() -> None:
    assert fp.opening_kind("Go up the stairs and turn left.") == "stairs"
    assert fp.opening_kind("Turn around, walk past the sofa.") == "turn"
    assert fp.opening_kind("Walk straight ahead past the table") == "straight"
    assert fp.opening_kind("Exit the bedroom and turn right. Walk down the stairs.") == "other"  # turn and stairs come later
    assert fp.opening_kind("Walk out of the big bright blue bedroom into the hall on the left") == "other"  # 'left' is word 12
    assert fp.opening_kind("") == "other"
