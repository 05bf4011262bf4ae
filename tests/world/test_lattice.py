"""The lattice graph (issue 34): viewpoints on a lattice of the free space, for object search and
RoomNav; the same house as on the sparse graph."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.world.houses import generate_house, load_priors
from langnav.world.houses.lattice import FOOTPRINT_SCALE, FURNITURE_EXTENT_M, FURNITURE_HEIGHT_M, MAX_FOOTPRINT_M, NEIGHBOUR
from langnav.world.houses.plan import FLOOR_HEIGHT_M, segments_blocked
from langnav.world.houses.priors import DEFAULT_PRIORS
from langnav.world.houses.synth import SynthConfig, build_houses

HOMES = DEFAULT_PRIORS.with_name("priors_homes.yaml")


@pytest.fixture(scope="module", params=[None, HOMES], ids=["shipped", "homes"])
def pair(request):
    priors = load_priors(request.param)
    return [(generate_house("h", s, priors=priors), generate_house("h", s, priors=priors, graph="lattice", lattice_m=0.75)) for s in range(6)]


def test_the_same_house_on_both_graphs(pair) -> None:
    for sparse, lattice in pair:
        assert [(o.category, o.x, o.y) for o in sparse.objects] == [(o.category, o.x, o.y) for o in lattice.objects]
        assert sparse.plan.rooms == lattice.plan.rooms
        assert lattice.scan.num_viewpoints > 1.5 * sparse.scan.num_viewpoints


def test_lattice_edges_are_short_and_never_cross_a_wall(pair) -> None:
    for _, h in pair:
        e, pos = h.scan.edges, h.scan.positions
        flat = (h.vp_kind[e[:, 0]] != "stair") & (h.vp_kind[e[:, 1]] != "stair") & (h.vp_kind[e[:, 0]] != "door") & (h.vp_kind[e[:, 1]] != "door")
        length = np.linalg.norm(pos[e[:, 0], :2] - pos[e[:, 1], :2], axis=1)
        lattice_edges = flat & (h.vp_room[e[:, 0]] == h.vp_room[e[:, 1]])
        assert np.median(length[lattice_edges]) == pytest.approx(0.75, abs=1e-6)
        assert (length[lattice_edges] <= 0.75 * NEIGHBOUR + 1e-6).mean() > 0.98  # all but the few joins
        for f in range(h.plan.floors):
            sel = flat & (h.vp_floor[e[:, 0]] == f)
            walls = h.plan.walls[h.plan.walls[:, 4] == f, :4]
            assert not segments_blocked(pos[e[sel, 0], :2], pos[e[sel, 1], :2], walls).any()


def test_no_lattice_point_stands_in_floor_furniture(pair) -> None:
    for _, h in pair:
        pts = np.flatnonzero(h.vp_kind == "room")
        pos = h.scan.positions
        for o in h.objects:
            base = h.plan.rooms[o.room].floor * FLOOR_HEIGHT_M
            if o.extent < FURNITURE_EXTENT_M or o.z - base > FURNITURE_HEIGHT_M:
                continue
            same = pts[(h.vp_floor[pts] == h.plan.rooms[o.room].floor) & (h.vp_room[pts] == o.room)]
            d = np.hypot(pos[same, 0] - o.x, pos[same, 1] - o.y)
            room_points = len(same)
            if room_points > 1:  # (a room full of furniture keeps one point)
                assert (d > min(FOOTPRINT_SCALE * o.extent, MAX_FOOTPRINT_M) - 1e-9).all(), (h.name, o.category)


def test_world_graph_selects_the_lattice() -> None:
    sparse = build_houses(SynthConfig(houses=3, seed=2))
    lattice = build_houses(SynthConfig(houses=3, seed=2, graph="lattice", lattice_m=1.0))
    assert [h.name for h in sparse.houses] == [h.name for h in lattice.houses]
    assert sum(h.scan.num_viewpoints for h in lattice.houses) > sum(h.scan.num_viewpoints for h in sparse.houses)
    with pytest.raises(ValueError, match="graph must be one of sparse, lattice"):
        generate_house("h", 1, graph="grid")
