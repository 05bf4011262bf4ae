"""House styles (issue 34): each house draws a look of its own from its own stream; perception
shows it; a table without styles keeps the shipped feature layout."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.world.houses import generate_house, load_priors
from langnav.world.houses.perception import perception_features, raw_dim, raw_features
from langnav.world.houses.priors import DEFAULT_PRIORS
from langnav.world.houses.styles import appearance_dim, object_looks

HOMES = DEFAULT_PRIORS.with_name("priors_homes.yaml")


@pytest.fixture(scope="module")
def homes():
    return load_priors(HOMES)


def test_a_table_without_styles_keeps_the_shipped_layout() -> None:
    flat = load_priors()
    assert flat.styles is None and appearance_dim(None) == 0
    assert raw_dim(flat) == len(flat.room_types) + 15 + len(flat.categories)
    h = generate_house("h", 3)
    assert h.style is None and "style" not in h.annotations()


def test_the_style_comes_from_its_own_stream(homes) -> None:
    """The plan and objects of a house are those of the same table without the styles section."""
    no_styles = load_priors(HOMES)  # same table; drop the styles by hand
    from dataclasses import replace

    bare = replace(no_styles, styles=None)
    a, b = generate_house("h", 11, priors=homes), generate_house("h", 11, priors=bare)
    np.testing.assert_array_equal(a.scan.positions, b.scan.positions)
    assert [(o.category, o.x, o.y) for o in a.objects] == [(o.category, o.x, o.y) for o in b.objects]
    assert a.style is not None and b.style is None
    again = generate_house("h", 11, priors=homes)
    assert again.annotations()["style"] == a.annotations()["style"]


def test_the_appearance_layout(homes) -> None:
    s = homes.styles
    T, C = len(homes.room_types), len(homes.categories)
    Mf, Mw, E = len(s.floor_materials), len(s.wall_materials), s.look_dim
    assert appearance_dim(s) == Mf + Mw + 7 + 2 * E
    h = generate_house("h", 5, priors=homes)
    raw = raw_features(h, priors=homes)
    assert raw.shape[-1] == raw_dim(homes) == T + 15 + C + appearance_dim(s)
    app = raw[..., T + 15 + C :]
    floor, wall = app[..., :Mf], app[..., Mf : Mf + Mw]
    # the material shares are the floor and wall fractions of the geometry block, split by material
    np.testing.assert_allclose(wall.sum(-1), raw[..., T + 1], atol=1e-5)
    np.testing.assert_allclose(floor.sum(-1), raw[..., T + 2], atol=1e-5)
    np.testing.assert_allclose(app[..., Mf + Mw + 6], h.style.lighting, rtol=1e-6)
    assert np.abs(app[..., Mf + Mw + 7 + E :]).sum() > 0  # object looks are seen


def test_the_camera_sees_looks_not_categories(homes) -> None:
    h = generate_house("h", 5, priors=homes)
    raw = raw_features(h, priors=homes)
    T, C = len(homes.room_types), len(homes.categories)
    moved = raw.copy()
    moved[..., T + 15 : T + 15 + C] += 1.0  # the category channels do not reach the camera vector
    np.testing.assert_array_equal(perception_features(h, priors=homes, raw=raw), perception_features(h, priors=homes, raw=moved))


def test_objects_of_a_house_share_its_version_of_their_category(homes) -> None:
    s = homes.styles
    cats = list(homes.categories)
    h1, h2 = generate_house("a", 21, priors=homes), generate_house("b", 22, priors=homes)
    chairs1 = [o for o in h1.objects if o.category == "chair"][:2]
    chairs2 = [o for o in h2.objects if o.category == "chair"][:1]
    l1 = object_looks(s, cats, chairs1, h1.seed)
    l2 = object_looks(s, cats, chairs2, h2.seed)
    within = np.linalg.norm(l1[0] - l1[1])
    across = np.linalg.norm(l1[0] - l2[0])
    assert within < across
    # a look is a function of (category, house seed, object index): an inserted object looks as it would have
    np.testing.assert_array_equal(object_looks(s, cats, chairs1[:1], h1.seed), l1[:1])


def test_a_view_names_its_house_only_when_houses_have_styles(homes) -> None:
    from langnav.world.houses.probes import house_identity

    styled = house_identity([generate_house(f"s{k}", 300 + k, priors=homes) for k in range(8)], homes)
    plain = house_identity([generate_house(f"p{k}", 300 + k) for k in range(8)])
    assert styled["full"] >= 0.85 and plain["full"] <= 0.5, (styled, plain)
    assert styled["goalseg"] <= 0.5 and styled["chance"] == 1 / 8


def test_a_small_object_is_seen_from_nearby_only(homes) -> None:
    from dataclasses import replace

    from langnav.world.houses.perception import view_boxes

    assert homes.styles.min_angle_deg > 0
    h = generate_house("h", 5, priors=homes)
    sharp = replace(homes, styles=replace(homes.styles, min_angle_deg=0.0))
    near, every = view_boxes(h, homes), view_boxes(h, sharp)
    assert len(near.objects) < len(every.objects)
    limit = np.radians(homes.styles.min_angle_deg)
    extent = np.array([o.extent for o in h.objects])
    assert (2 * np.arctan2(extent[near.objects] / 2, near.distance) >= limit - 1e-6).all()
    cup = [k for k, o in enumerate(h.objects) if o.extent < 0.15]  # under 15 cm: spans the limit from 3.44 m at most
    reach = 0.15 / (2 * np.tan(limit / 2))
    assert cup and near.distance[np.isin(near.objects, cup)].max() <= reach < every.distance[np.isin(every.objects, cup)].max()


def test_an_object_behind_a_nearer_one_is_hidden(homes) -> None:
    from dataclasses import replace

    from langnav.world.houses.perception import _occluded, view_boxes

    # one view: a near box covering 90 % of a farther one hides it; a box beside it does not
    flat = np.array([0, 0, 0, 1])
    boxes = np.array([[100, 100, 300, 300], [110, 110, 290, 310], [400, 100, 500, 200], [110, 110, 290, 310]], np.float32)
    assert _occluded(flat, boxes, 0.8).tolist() == [False, True, False, False]  # the last is alone in its view
    h = generate_house("h", 5, priors=homes)
    hiding = replace(homes, styles=replace(homes.styles, occlusion=0.8))
    hidden, every = view_boxes(h, hiding), view_boxes(h, homes)
    assert homes.styles.occlusion == 0 and 0 < len(every.objects) - len(hidden.objects) < 0.5 * len(every.objects)
