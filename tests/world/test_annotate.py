"""Tests for the synthetic annotator of the procedural houses (route instructions, commands, refexps)."""

from __future__ import annotations

import dataclasses
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from langnav.world.houses import HouseObject, generate_house
from langnav.world.houses.annotate import (
    LANDMARK_RANGE_M,
    STAIR_WORDS,
    STOP_RANGE_M,
    Instruction,
    annotate_route,
    describe_route,
    refer_to_object,
    room_command,
)
from langnav.world.routes import sample_routes
from langnav.world.world import World

SEEDS = (0, 1, 2, 4, 5, 6)
STAIR_RE = re.compile(r"\b(" + "|".join(STAIR_WORDS) + r")\b")


# ----- helpers (independent of the annotator's own geometry) -----------------------------------
@pytest.fixture(scope="module")
def houses():
    return [generate_house(f"ann{s}", s) for s in SEEDS]


@pytest.fixture(scope="module")
def routes(houses):
    """(house, local route) pairs: 50 sampled routes of 4-7 edges per house, 300 in all."""
    out = []
    for k, house in enumerate(houses):
        world = World([house.scan])
        for g in sample_routes(world, 50, np.random.default_rng(100 + k)):
            out.append((house, np.asarray(g - world.offsets[world.scan_of[g[0]]], dtype=np.int64)))
    return out


def rooms_at(house, v: int) -> set[int]:
    """Rooms on the viewpoint's floor whose closed rectangle contains it (doorways: both sides)."""
    x, y = house.scan.positions[v, :2]
    f = int(house.vp_floor[v])
    eps = 1e-6
    return {
        r.index
        for r in house.rooms
        if r.floor == f and r.x0 - eps <= x <= r.x1 + eps and r.y0 - eps <= y <= r.y1 + eps
    }


def headings(pos: np.ndarray) -> np.ndarray:
    d = pos[1:] - pos[:-1]
    return np.arctan2(d[:, 0], d[:, 1])


def heading_changes_deg(house, route) -> np.ndarray:
    h = headings(house.scan.positions[route])
    return np.degrees((h[1:] - h[:-1] + math.pi) % (2 * math.pi) - math.pi)


def changes_floor(house, route) -> bool:
    z = house.scan.positions[route, 2]
    return bool(np.abs(np.diff(z)).max() > 0.5)


def without_objects(house):
    return dataclasses.replace(house, objects=[])


# ----- route instructions ----------------------------------------------------------------------
def test_deterministic_given_rng_seed(routes):
    for house, route in routes[::25]:
        a = annotate_route(house, route, np.random.default_rng(7))
        b = annotate_route(house, route, np.random.default_rng(7))
        assert a == b
        assert describe_route(house, route, np.random.default_rng(7)) == a.text
    texts = {describe_route(*routes[0], np.random.default_rng(s)) for s in range(10)}
    assert len(texts) > 5  # the seed matters


def test_landmarks_are_on_the_route_and_named(routes):
    named = 0
    for k, (house, route) in enumerate(routes):
        inst = annotate_route(house, route, np.random.default_rng(k), quality=None if k % 2 else 1.0)
        assert isinstance(inst, Instruction)
        text = inst.text.lower()
        pos = house.scan.positions[route]
        goal = pos[-1]
        route_rooms = set().union(*(rooms_at(house, int(v)) for v in route))
        assert inst.goal_room in route_rooms
        for i in inst.landmarks:
            o = house.objects[i]
            d = np.hypot(pos[:, 0] - o.x, pos[:, 1] - o.y)
            beside = any(d[j] <= LANDMARK_RANGE_M and o.room in rooms_at(house, int(v)) for j, v in enumerate(route))
            at_goal = o.room == inst.goal_room and math.hypot(goal[0] - o.x, goal[1] - o.y) <= STOP_RANGE_M
            assert beside or at_goal, (inst.text, o)
            assert o.category in text, (inst.text, o.category)
            named += 1
    assert named > 150  # landmarks are actually used


def test_rooms_mentioned_are_on_the_route(routes):
    mentioned = 0
    for k, (house, route) in enumerate(routes):
        inst = annotate_route(house, route, np.random.default_rng(k))
        route_rooms = set().union(*(rooms_at(house, int(v)) for v in route))
        assert set(inst.rooms) <= route_rooms, (inst.text, inst.rooms, route_rooms)
        assert len(inst.rooms) == len(set(inst.rooms))
        mentioned += len(inst.rooms)
    assert mentioned > 300


def _turning_routes(house, sign: int) -> list[np.ndarray]:
    """Two-edge routes on one floor that turn 70-110 degrees to one side (sign +1 = right)."""
    nb = house.scan.neighbours
    out = []
    for b in range(house.scan.num_viewpoints):
        for a in nb[b][nb[b] >= 0]:
            for c in nb[b][nb[b] >= 0]:
                if a == c:
                    continue
                route = np.array([a, b, c], dtype=np.int64)
                if changes_floor(house, route):
                    continue
                turn = sign * heading_changes_deg(house, route)[0]
                if 70.0 <= turn <= 110.0:
                    out.append(route)
    return out


@pytest.mark.parametrize("seed", [0, 5])
def test_right_turn_says_right_at_full_quality(seed):
    house = without_objects(generate_house(f"turn{seed}", seed))
    rights = _turning_routes(house, +1)
    lefts = _turning_routes(house, -1)
    assert len(rights) > 10 and len(lefts) > 10
    for k, route in enumerate(rights[:40]):
        text = describe_route(house, route, np.random.default_rng(k), quality=1.0).lower()
        assert re.search(r"\bright\b", text) and not re.search(r"\bleft\b", text), text
    for k, route in enumerate(lefts[:40]):
        text = describe_route(house, route, np.random.default_rng(k), quality=1.0).lower()
        assert re.search(r"\bleft\b", text) and not re.search(r"\bright\b", text), text


@pytest.mark.parametrize("side", ["right", "left"])
def test_sampled_routes_turning_one_way(routes, side):
    """Longer sampled routes whose every sizeable heading change is to one side name only that side."""
    sign = 1.0 if side == "right" else -1.0
    other = "left" if side == "right" else "right"
    checked = 0
    for k, (house, route) in enumerate(routes):
        if changes_floor(house, route):
            continue
        turns = sign * heading_changes_deg(house, route)
        if len(turns) == 0 or turns.max() < 70.0 or (turns < -15.0).any():
            continue
        text = describe_route(without_objects(house), route, np.random.default_rng(k), quality=1.0).lower()
        # Turns at the two ends of a short move may add up to turning around.
        assert re.search(rf"\b({side}|around|u-turn)\b", text) and not re.search(rf"\b{other}\b", text), text
        checked += 1
    assert checked >= 5


def test_turn_noise_only_below_full_quality():
    house = without_objects(generate_house("noise", 0))
    rights = _turning_routes(house, +1)[:20]
    flipped = sum(
        bool(re.search(r"\bleft\b", describe_route(house, r, np.random.default_rng(s), quality=0.0).lower()))
        for r in rights
        for s in range(10)
    )
    assert flipped > 0  # low-quality instructions sometimes name the wrong side


def test_stairs_mentioned_exactly_when_the_floor_changes(routes):
    up_down = flat = 0
    for k, (house, route) in enumerate(routes):
        for quality in (None, 0.0, 1.0):
            text = describe_route(house, route, np.random.default_rng(k), quality=quality).lower()
            if changes_floor(house, route):
                assert STAIR_RE.search(text), text
                rising = house.scan.positions[route[-1], 2] > house.scan.positions[route[0], 2]
                if quality == 1.0:
                    assert re.search(r"\bup\b|upstairs|climb", text) if rising else re.search(r"\bdown\b|downstairs|descend", text), text
                up_down += 1
            else:
                assert not STAIR_RE.search(text), text
                flat += 1
    assert up_down >= 10 and flat >= 100


def test_mean_length_like_r2r(routes):
    lengths = [len(describe_route(h, r, np.random.default_rng(k)).split()) for k, (h, r) in enumerate(routes)]
    assert len(lengths) == 300
    assert 20.0 <= float(np.mean(lengths)) <= 40.0
    assert np.std(lengths) > 3.0  # lengths vary as in human data
    assert all(4 <= len(r) - 1 <= 7 for _, r in routes)


def test_quality_changes_the_text(routes):
    house, route = routes[3]
    full = [len(describe_route(house, route, np.random.default_rng(s), quality=1.0).split()) for s in range(30)]
    poor = [len(describe_route(house, route, np.random.default_rng(s), quality=0.0).split()) for s in range(30)]
    assert np.mean(poor) < np.mean(full)


def test_texts_are_sentences(routes):
    for k, (house, route) in enumerate(routes[:60]):
        text = describe_route(house, route, np.random.default_rng(k))
        assert text[0].isupper() and text.endswith(".")
        assert "{" not in text and "  " not in text


def test_bad_routes_and_quality_rejected(houses):
    house = houses[0]
    far = int(np.argmax(house.scan.distances[0]))
    with pytest.raises(ValueError, match="not adjacent"):
        annotate_route(house, [0, far], np.random.default_rng(0))
    with pytest.raises(ValueError, match="out of range"):
        annotate_route(house, [0, house.scan.num_viewpoints], np.random.default_rng(0))
    with pytest.raises(ValueError, match="quality"):
        annotate_route(house, [0], np.random.default_rng(0), quality=1.5)
    assert annotate_route(house, [0], np.random.default_rng(0)).text  # a one-viewpoint route: stay


def test_world_side_imports_only():
    code = (
        "import sys, langnav.world.houses.annotate\n"
        "bad = [m for m in sys.modules if m.startswith(('langnav.tasks', 'langnav.models', 'langnav.training'))]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ----- room commands ---------------------------------------------------------------------------
@pytest.mark.parametrize("room", ["kitchen", "living room", "bathroom", "laundry room"])
def test_room_command_variety(room):
    rng = np.random.default_rng(0)
    texts = [room_command(room, rng) for _ in range(300)]
    assert all(room in t for t in texts)
    forms = {re.sub(r"[.?]$", "", t.replace(room, "<room>")).lower() for t in texts}
    assert len(forms) >= 8
    assert [room_command(room, np.random.default_rng(3)) for _ in range(2)] == [
        room_command(room, np.random.default_rng(3)) for _ in range(2)
    ]


# ----- referring expressions -------------------------------------------------------------------
def _house_with(objects: list[tuple[str, str, str, float, float]]):
    base = generate_house("refexp", 0)
    objs = [HouseObject(i, cat, col, size, x, y, 0.8, 0.3, 0) for i, (cat, col, size, x, y) in enumerate(objects)]
    return dataclasses.replace(base, objects=objs)


SIZE_WORDS = re.compile(r"\b(small|smaller|smallest|large|larger|largest|bigger|biggest|medium-sized)\b")
RELATION_WORDS = re.compile(r"\b(left|right|nearest|closest|next to|farthest|furthest|near|middle)\b")


def test_refexp_uses_colour_when_colours_differ():
    house = _house_with([("cup", "red", "small", -1, 3), ("cup", "blue", "small", 1, 3), ("plate", "white", "medium", 0, 3)])
    for s in range(20):
        text = refer_to_object(house, 0, [0, 1, 2], np.random.default_rng(s))
        assert "red" in text and "cup" in text and "blue" not in text
        text = refer_to_object(house, 1, [0, 1, 2], np.random.default_rng(s), camera=(0, 0, 1.5), heading=0.0)
        assert "blue" in text


def test_refexp_same_colour_uses_size_or_relation():
    sized = _house_with([("vase", "green", "small", -1, 3), ("vase", "green", "large", 1, 3)])
    same = _house_with([("cup", "red", "small", -1, 3), ("cup", "red", "small", 1, 3), ("plate", "white", "medium", 0.9, 3.1)])
    for s in range(20):
        text = refer_to_object(sized, 1, [0, 1], np.random.default_rng(s))
        assert SIZE_WORDS.search(text), text
        assert re.search(r"\b(larger|largest|bigger|biggest|large)\b", text), text
        text = refer_to_object(same, 0, [0, 1, 2], np.random.default_rng(s), camera=(0, 0, 1.5), heading=0.0)
        assert RELATION_WORDS.search(text), text
        text = refer_to_object(same, 1, [0, 1, 2], np.random.default_rng(s))  # no camera: near the plate
        assert re.search(r"\b(nearest|closest to|next to) the plate", text), text
    forms = {refer_to_object(sized, 1, [0, 1], np.random.default_rng(s)) for s in range(20)}
    assert "the larger of the two vases" in forms or "the larger of the two green vases" in forms


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 200.0])
def test_refexp_left_right_follow_the_heading_convention(heading_deg):
    """Left is the smaller (counter-clockwise) bearing relative to the camera heading."""
    h = math.radians(heading_deg)
    cam = np.array([2.0, -1.0, 1.5])

    def at(rel_deg: float, dist: float = 3.0) -> tuple[float, float]:
        b = h + math.radians(rel_deg)
        return (cam[0] + dist * math.sin(b), cam[1] + dist * math.cos(b))  # heading = atan2(dx, dy)

    (lx, ly), (rx, ry) = at(-20.0), at(20.0)
    house = _house_with([("chair", "blue", "medium", lx, ly), ("chair", "blue", "medium", rx, ry)])
    for s in range(15):
        left = refer_to_object(house, 0, [0, 1], np.random.default_rng(s), camera=tuple(cam), heading=h)
        right = refer_to_object(house, 1, [0, 1], np.random.default_rng(s), camera=tuple(cam), heading=h)
        assert "left" in left and "right" not in left, left
        assert "right" in right and "left" not in right, right


def test_refexp_relative_to_reference_object():
    cam = (0.0, 0.0, 1.5)
    # Two identical cups either side of a plate, straight ahead of the camera (heading 0 looks along +y).
    house = _house_with([("cup", "red", "small", -0.5, 3), ("cup", "red", "small", 0.5, 3), ("plate", "white", "medium", 0, 3)])
    for s in range(20):
        text = refer_to_object(house, 0, [0, 1, 2], np.random.default_rng(s), camera=cam, heading=0.0)
        assert "left" in text and "right" not in text, text


def test_refexp_unique_and_deterministic():
    house = _house_with([("bed", "brown", "large", 0, 3), ("clock", "white", "small", 1, 3)])
    for s in range(10):
        text = refer_to_object(house, 0, [0, 1], np.random.default_rng(s))
        assert text.startswith("the ") and "bed" in text and not RELATION_WORDS.search(text)
        assert text == refer_to_object(house, 0, [0, 1], np.random.default_rng(s))
    with pytest.raises(ValueError):
        refer_to_object(house, 5, [0, 1], np.random.default_rng(0))
