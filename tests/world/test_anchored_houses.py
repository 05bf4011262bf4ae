"""Anchored placement (issue 34): objects stand by their furniture as the table's anchors say, the
shipped houses are unchanged, and the relation-transfer probe tells the two worlds apart."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from langnav.world.houses import generate_house, load_priors
from langnav.world.houses.anchors import RELATIONS, placement_order
from langnav.world.houses.placement import _frame
from langnav.world.houses.priors import DEFAULT_PRIORS
from langnav.world.houses.probes import _pairs_within, house_votes, lateral_counts, relation_transfer

HOMES = DEFAULT_PRIORS.with_name("priors_homes.yaml")
SHIPPED_DIGEST = "f8d1aa1c"
"""First hex digits of the digest of houses 0..5 of the shipped table (objects and viewpoints,
rounded to the micrometre): the houses every published figure was measured in. A change here is a
change of the world, and every figure goes stale with it."""


def _digest(houses) -> str:
    h = hashlib.sha256()
    for house in houses:
        body = house.annotations()
        for o in body["objects"]:
            o["position"] = [round(v, 6) for v in o["position"]]
            o["extent"] = round(o["extent"], 6)
        h.update(json.dumps({"objects": body["objects"], "rooms": body["rooms"]}, sort_keys=True).encode())
        h.update(np.round(house.scan.positions, 6).tobytes())
        h.update(np.ascontiguousarray(house.scan.edges).tobytes())
    return h.hexdigest()


def test_the_shipped_houses_are_the_ones_the_figures_were_measured_in() -> None:
    houses = [generate_house(f"h{s}", s) for s in range(6)]
    assert _digest(houses)[: len(SHIPPED_DIGEST)] == SHIPPED_DIGEST
    assert not any(h.anchored for h in houses) and "parent" not in houses[0].annotations()["objects"][0]


@pytest.fixture(scope="module")
def homes():
    priors = load_priors(HOMES)
    return priors, [generate_house(f"h{s}", 100 + s, priors=priors) for s in range(8)]


def test_an_anchored_object_stands_in_its_room_after_its_parent(homes) -> None:
    priors, houses = homes
    anchored = 0
    for h in houses:
        for o in h.objects:
            r = h.rooms[o.room]
            assert r.contains(np.float64(o.x), np.float64(o.y)), (h.name, o)  # in one of its parts (an L has two)
            if o.parent < 0:
                assert o.relation == ""
                continue
            anchored += 1
            parent = h.objects[o.parent]
            assert parent.index < o.index and parent.room == o.room and o.relation in RELATIONS
            assert any(a.parent == parent.category and a.relation == o.relation for a in priors.anchors.place[o.category])
    assert anchored > 100
    body = houses[0].annotations()["objects"]
    assert {"facing", "parent", "relation"} <= set(body[0])


def test_the_offset_is_in_the_frame_of_a_person_facing_the_parent() -> None:
    right, front = _frame(0.0)  # a parent against the y0 wall faces +y; one looking at it faces -y
    np.testing.assert_allclose(front, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(right, [-1.0, 0.0], atol=1e-12)  # that person's right is -x
    right, front = _frame(math.pi / 2)  # faces +x: seen from +x, the viewer's right is +y
    np.testing.assert_allclose(right, [0.0, 1.0], atol=1e-12)


def test_a_deterministic_anchor_puts_the_child_at_the_offset(tmp_path: Path) -> None:
    table = tmp_path / "t.yaml"
    table.write_text(
        f"extends: {DEFAULT_PRIORS}\n"
        "objects:\n  kitchen: {refrigerator: [1.0, 1], cup: [1.0, 1]}\n"
        "anchors:\n  jitter: 0\n  mirror: 0\n  place:\n    cup: [{parent: refrigerator, relation: beside, offset: [0.5, 0.2], p: 1}]\n"
    )
    priors = load_priors(table)
    for seed in range(4):
        h = generate_house("k", seed, priors=priors)
        kitchen = [o for o in h.objects if h.rooms[o.room].type == "kitchen"]
        fridge, cup = kitchen
        assert (fridge.category, cup.category, cup.parent, cup.relation) == ("refrigerator", "cup", fridge.index, "beside")
        right, front = _frame(fridge.facing)
        d = np.array([cup.x - fridge.x, cup.y - fridge.y])
        r = h.rooms[cup.room]
        clamped = min(cup.x - r.x0, r.x1 - cup.x, cup.y - r.y0, r.y1 - cup.y) < 0.17
        if not clamped:
            assert d @ right == pytest.approx(0.5) and d @ front == pytest.approx(0.2)
        assert cup.facing == pytest.approx(fridge.facing)


def test_chairs_around_a_table_face_it(homes) -> None:
    _, houses = homes
    seen = 0
    for h in houses:
        for o in h.objects:
            if o.relation == "around":
                t = h.objects[o.parent]
                to_table = math.atan2(t.x - o.x, t.y - o.y)  # heading from +y, clockwise
                assert abs((o.facing - to_table + math.pi) % (2 * math.pi) - math.pi) < 0.35
                seen += 1
    assert seen >= 8


def test_the_same_seed_gives_the_same_anchored_house(homes) -> None:
    priors, houses = homes
    again = generate_house("h0", 100, priors=priors)
    assert again.annotations() == houses[0].annotations()


def test_parents_are_placed_before_children() -> None:
    anchors = load_priors(HOMES).anchors
    order = placement_order(anchors, ["cup", "coffee maker", "banana", "bowl", "counter", "sink"])
    assert order.index("counter") < order.index("coffee maker") < order.index("cup")
    assert order.index("sink") < order.index("bowl") < order.index("banana")


def test_pairs_within_groups() -> None:
    i, j = _pairs_within(np.array([0, 2, 2, 5]))
    assert sorted(zip(i.tolist(), j.tolist())) == [(0, 1), (1, 0), (2, 3), (2, 4), (3, 2), (3, 4), (4, 2), (4, 3)]


def test_lateral_counts_read_the_view_frame(homes) -> None:
    priors, houses = homes
    c = lateral_counts(houses[:2], priors)
    assert c.shape == (2, len(priors.categories), len(priors.categories), 2) and c.sum() > 0
    np.testing.assert_array_equal(c[..., 0], np.swapaxes(c[..., 1], 1, 2))  # b right of a in a view is a left of b


def test_relations_transfer_in_anchored_houses_and_not_in_the_shipped_ones() -> None:
    """Independent placement leaves almost no pair with a direction across houses; anchored
    placement gives many, and the unseen houses agree with them."""
    out = {}
    for name, table in (("shipped", None), ("homes", HOMES)):
        priors = load_priors(table)
        train = [generate_house(f"a{k}", 1000 + k, priors=priors) for k in range(40)]
        unseen = [generate_house(f"b{k}", 5000 + k, priors=priors) for k in range(20)]
        out[name] = relation_transfer(train, unseen, priors)
    assert out["shipped"].pairs <= 5 and out["homes"].pairs >= 15, out
    assert out["homes"].agreement >= 0.8 and out["homes"].correlation > 0.5, out


def test_house_votes_count_houses_not_views() -> None:
    c = np.zeros((3, 2, 2, 2), np.int64)
    c[0, 0, 1, 0] = 50  # house 0: b right of a, fifty times
    c[1, 0, 1, 1] = 1  # house 1: b left of a, once
    c[2, 1, 0, 1] = 2  # house 2: a left of b (= b right of a), twice
    right, left, seen = house_votes(c)
    assert (right.tolist(), left.tolist(), seen.tolist()) == ([2], [1], [53])


def test_layouts_vary_corridors_depths_and_open_plans(homes) -> None:
    priors, houses = homes
    assert priors.layout is not None and load_priors().layout is None
    more = houses + [generate_house(f"l{s}", 400 + s, priors=priors) for s in range(16)]
    halls = {round(r.y1 - r.y0, 3) for h in more for r in h.rooms if r.type == "hallway"}
    assert len(halls) > 5 and all(priors.layout.hall_width[0] - 1e-9 <= w <= priors.layout.hall_width[1] + 1e-9 for w in halls)
    depths = [{round(r.y1 - r.y0, 3) for r in h.rooms if r.type not in ("hallway", "stairs") and r.floor == 0 and r.y0 >= 0} for h in more]
    assert any(len(d) > 1 for d in depths)  # rooms of one band differ in depth: the outline is not a rectangle
    wide = [(h, d) for h in more for d in h.plan.doors if d.width > 2.0 and {h.rooms[i].type for i in d.rooms} != {"stairs", "hallway"}]
    assert wide, "no open-plan opening in 24 houses"
    for h, d in wide:
        pair = frozenset(h.rooms[i].type for i in d.rooms)
        assert priors.layout.open.get(pair, 0) > 0, pair
    # every house is still one connected graph with no edge through a wall
    for h in more:
        e, pos = h.scan.edges, h.scan.positions
        same = (h.vp_floor[e[:, 0]] == h.vp_floor[e[:, 1]]) & (h.vp_kind[e[:, 0]] != "stair") & (h.vp_kind[e[:, 1]] != "stair")
        from langnav.world.houses.plan import segments_blocked

        for f in range(h.plan.floors):
            sel = same & (h.vp_floor[e[:, 0]] == f)
            walls = h.plan.walls[h.plan.walls[:, 4] == f, :4]
            assert not segments_blocked(pos[e[sel, 0], :2], pos[e[sel, 1], :2], walls).any()


def test_a_referring_expression_can_name_what_an_object_stands_by(homes) -> None:
    from langnav.world.houses.annotate import ANCHOR_WORDS, refer_to_object
    from langnav.world.houses.perception import view_boxes

    priors, houses = homes
    rng = np.random.default_rng(0)
    said = []
    for h in houses[:4]:
        vb = view_boxes(h, priors)
        for vp in range(h.scan.num_viewpoints):
            objs, _, _ = vb.view(vp, 12)
            for t in objs.tolist():
                o = h.objects[t]
                if o.parent >= 0 and o.parent in objs.tolist():
                    said.append((refer_to_object(h, t, objs, rng, camera=h.scan.positions[vp], heading=0.0), o, h.objects[o.parent]))
    phrased = [(text, o, p) for text, o, p in said if any(f"{w} the {p.category}" in text for w in ANCHOR_WORDS[o.relation])]
    assert len(phrased) > 20 and len(phrased) < len(said)  # sometimes, not always


def test_the_map_draws_furniture_and_anchors_only_for_anchored_houses(homes) -> None:
    from langnav.world.houses.render import ANCHOR_COLOUR, FURNITURE_COLOUR, render_house

    _, houses = homes
    styled = render_house(houses[0])
    plain = render_house(generate_house("h", 100))
    for img, expect in ((styled, True), (plain, False)):
        furniture = (img == np.array(FURNITURE_COLOUR, np.uint8)).all(-1).sum()
        anchors = (img == np.array(ANCHOR_COLOUR, np.uint8)).all(-1).sum()
        assert (furniture > 500 and anchors > 50) == expect, (furniture, anchors)
    lattice = render_house(generate_house("h", 100, priors=houses[0].priors, graph="lattice", lattice_m=0.75))
    grey = (lattice == np.array((90, 90, 90), np.uint8)).all(-1).sum()
    assert grey > (styled == np.array((90, 90, 90), np.uint8)).all(-1).sum()  # the lattice's many viewpoints


def test_a_shipped_table_by_name_and_a_file_of_that_name_first(tmp_path: Path, monkeypatch) -> None:
    from langnav.world.houses.priors import SHIPPED_TABLES, resolve_priors

    assert resolve_priors("homes") == SHIPPED_TABLES["homes"] == HOMES and resolve_priors(None) == DEFAULT_PRIORS
    monkeypatch.chdir(tmp_path)
    (tmp_path / "homes").write_text(f"extends: {DEFAULT_PRIORS}\n")
    assert resolve_priors("homes") == Path("homes")  # a file of that name is what the user meant
    assert load_priors("homes").categories == load_priors().categories


def test_nothing_stands_against_a_door_or_an_open_plan_gap() -> None:
    """Furniture placed against a wall keeps clear of the wall's doors and open-plan gaps: standing
    in one, it would block the way and be seen from behind, its left and right swapped."""
    from langnav.world.houses.placement import WALL_FACING

    priors = load_priors(HOMES)
    against, houses = 0, [generate_house(f"w{s}", 500 + s, priors=priors) for s in range(12)]
    for h in houses:
        for o in h.objects:
            if o.parent >= 0 or priors.categories[o.category].placement != "wall":
                continue
            r = h.rooms[o.room]
            side = min(range(4), key=lambda k: abs(math.remainder(o.facing - WALL_FACING[k], 2 * math.pi)))
            along_x = side < 2
            wall = (r.y0, r.y1, r.x0, r.x1)[side]
            along = o.x if along_x else o.y
            against += 1
            for d in h.plan.doors:
                if d.floor == r.floor and r.index in d.rooms and d.along_x == along_x and abs((d.y if along_x else d.x) - wall) < 1e-6:
                    centre = d.x if along_x else d.y
                    assert abs(along - centre) >= d.width / 2 + min(o.extent / 2, 0.05), (h.name, o.category, d)
    assert against > 50
