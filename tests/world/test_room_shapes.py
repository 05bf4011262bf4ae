"""Rooms that are not rectangles (issue 34, layouts): with the homes table's ``layout.nook`` some
rooms reach behind a shallower neighbour and are L-shaped. The walls, the room lookups, both
navigation graphs, the perception and the export all treat the room as one room of two parts."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.world.houses import generate_house, load_priors
from langnav.world.houses.house import inside_room
from langnav.world.houses.perception import cast_rays
from langnav.world.houses.plan import segments_blocked
from langnav.world.houses.priors import DEFAULT_PRIORS

HOMES = DEFAULT_PRIORS.with_name("priors_homes.yaml")


def _overlap(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return max(w, 0.0) * max(h, 0.0)


@pytest.fixture(scope="module")
def shaped():
    """Homes houses on both graphs, with at least a few L-shaped rooms among them."""
    priors = load_priors(HOMES)
    out = []
    for s in range(40):
        sparse = generate_house(f"n{s}", 1000 + s, priors=priors)
        if any(r.extra for r in sparse.rooms):
            out.append((sparse, generate_house(f"n{s}", 1000 + s, priors=priors, graph="lattice")))
        if len(out) == 6:
            break
    assert len(out) == 6, "fewer than 6 of 40 homes houses have an L-shaped room"
    return out


def test_the_shipped_table_keeps_rectangles() -> None:
    for s in range(6):
        assert not any(r.extra for r in generate_house(f"s{s}", s).rooms)


def test_a_nook_adjoins_its_room_and_overlaps_no_other(shaped) -> None:
    for house, _ in shaped:
        rooms = house.rooms
        for r in rooms:
            for nook in r.extra:
                main = r.parts[0]
                assert nook[2] - nook[0] >= 1.2 - 1e-9 and nook[3] - nook[1] >= 1.2 - 1e-9, nook
                # it touches the main part along a side edge and reaches out of the main part's band
                assert abs(nook[2] - main[0]) < 1e-9 or abs(nook[0] - main[2]) < 1e-9, (nook, main)
                assert abs(nook[3] - main[3]) < 1e-9 or abs(nook[1] - main[1]) < 1e-9, (nook, main)
        parts = [(r.index, r.floor, b) for r in rooms for b in r.parts]
        for i, (ri, fi, a) in enumerate(parts):
            for rj, fj, b in parts[i + 1 :]:
                if fi == fj:
                    assert _overlap(a, b) < 1e-9, (house.name, ri, rj, a, b)


def test_no_wall_divides_an_l_shaped_room_and_its_outline_is_closed(shaped) -> None:
    for house, _ in shaped:
        for r in house.rooms:
            if not r.extra:
                continue
            walls = house.plan.walls[house.plan.walls[:, 4] == r.floor, :4]
            main, nook = r.parts
            # across the edge the two parts share, at its middle: open
            if abs(nook[2] - main[0]) < 1e-9:
                x, inward = main[0], 1.0
            else:
                x, inward = main[2], -1.0
            y = (max(nook[1], main[1]) + min(nook[3], main[3])) / 2
            p, q = np.array([[x + 0.3 * inward, y]]), np.array([[x - 0.3 * inward, y]])
            assert not segments_blocked(p, q, walls)[0], (house.name, r.index)
            # out of the nook through its far side: a wall, unless a door opens there
            far = nook[0] if inward > 0 else nook[2]
            out = np.array([[far - 0.3 * inward, y]])
            doors = [d for d in house.plan.doors if d.floor == r.floor and not d.along_x and abs(d.x - far) < 1e-9 and abs(d.y - y) < d.width / 2]
            assert segments_blocked(q, out, walls)[0] or doors, (house.name, r.index)


def test_both_graphs_stand_in_the_nook_and_know_its_room(shaped) -> None:
    for pair in shaped:
        for house in pair:
            inside = inside_room(house)
            pos = house.scan.positions
            for r in house.rooms:
                for nook in r.extra:
                    there = (pos[:, 0] > nook[0]) & (pos[:, 0] < nook[2]) & (pos[:, 1] > nook[1]) & (pos[:, 1] < nook[3])
                    there &= house.vp_floor == r.floor
                    assert there.any(), (house.name, r.index, nook)
                    assert (np.asarray(house.vp_room)[there] == r.index).all()
                    assert (inside[there & (house.vp_kind == "room")] == r.index).all()


def test_the_lattice_continues_into_the_nook(shaped) -> None:
    joined_nooks = nooks = 0
    for _, house in shaped:
        pos, e = house.scan.positions, house.scan.edges
        for r in house.rooms:
            for nook in r.extra:
                nooks += 1
                there = np.flatnonzero(
                    (pos[:, 0] > nook[0]) & (pos[:, 0] < nook[2]) & (pos[:, 1] > nook[1]) & (pos[:, 1] < nook[3]) & (house.vp_floor == r.floor)
                )
                # the nook's points lie on the main part's lattice (same phase, whole steps apart)
                main = np.setdiff1d(np.flatnonzero((np.asarray(house.vp_room) == r.index) & (house.vp_kind == "room")), there)
                offset = pos[there, :2][:, None, :] - pos[main, :2][None, :, :]
                np.testing.assert_allclose(offset, np.round(offset), atol=1e-6)
                joined = np.isin(e[:, 0], there) & np.isin(e[:, 1], main) | np.isin(e[:, 1], there) & np.isin(e[:, 0], main)
                step = np.linalg.norm(pos[e[joined, 0], :2] - pos[e[joined, 1], :2], axis=1)
                joined_nooks += bool((step <= np.sqrt(2) + 1e-6).any())
    # furniture may stand in the way, but most nooks open onto their room by a lattice step
    assert joined_nooks >= 0.8 * nooks, (joined_nooks, nooks)


def test_rays_from_the_nook_start_in_its_room_and_the_export_lists_the_parts(shaped) -> None:
    for house, _ in shaped:
        rays = cast_rays(house)
        pos = house.scan.positions
        rooms = house.annotations()["rooms"]
        for r in house.rooms:
            for nook in r.extra:
                there = np.flatnonzero(
                    (pos[:, 0] > nook[0]) & (pos[:, 0] < nook[2]) & (pos[:, 1] > nook[1]) & (pos[:, 1] < nook[3]) & (house.vp_floor == r.floor)
                )
                assert (rays.near_room[there] == r.index).all()
            entry = rooms[r.index]
            assert entry["box"] == [r.x0, r.y0, r.x1, r.y1]
            assert ("parts" in entry) == bool(r.extra) and (not r.extra or entry["parts"][1] == list(r.extra[0]))
