"""A prior table's ``anchors``, ``styles`` and ``layout`` sections and its ``extends`` line: each fault is one
error naming the file and the entry (issue 34's bad-input cases: a parent that does not exist, a
cycle of parents, an impossible offset; and the styles' materials, colours and ranges)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from langnav.errors import DataError
from langnav.world.houses.priors import DEFAULT_PRIORS, load_priors

FAULT = "house priors: anchors, styles and layout"
HOMES = DEFAULT_PRIORS.with_name("priors_homes.yaml")


def _table(tmp_path: Path, place: str, extra: str = "") -> Path:
    path = tmp_path / "homes.yaml"
    path.write_text(f"extends: {DEFAULT_PRIORS}\n{extra}anchors:\n  place:\n{place}")
    return path


CASES = {
    "a parent that does not exist": ("    cup: [{parent: teapot, relation: beside, offset: [0.3, 0], p: 0.5}]\n", "anchors.place.cup[0]: parent 'teapot' is not an object category"),
    "a child that does not exist": ("    teapot: [{parent: cup, relation: beside, offset: [0.3, 0], p: 0.5}]\n", "anchors.place.teapot: unknown object category 'teapot'"),
    "a cycle of parents": (
        "    cup: [{parent: bowl, relation: beside, offset: [0.3, 0], p: 0.5}]\n    bowl: [{parent: plate, relation: beside, offset: [0.3, 0], p: 0.5}]\n"
        "    plate: [{parent: cup, relation: beside, offset: [0.3, 0], p: 0.5}]\n",
        "a cycle of parents: ",
    ),
    "its own parent": ("    cup: [{parent: cup, relation: beside, offset: [0.3, 0], p: 0.5}]\n", "'cup' cannot be its own parent"),
    "an impossible offset": ("    tv: [{parent: couch, relation: facing, offset: [0, 120], p: 0.9}]\n", "anchors.place.tv[0]: offset [0.0, 120.0] with spread [0.0, 0.0] reaches 120 m from the parent, farther than the longest room side (6 m)"),
    "a spread beyond every room": ("    book: [{parent: shelf, relation: \"on\", offset: [0, 0], spread: [9, 0], p: 0.5}]\n", "reaches 9 m from the parent"),
    "an offset of one number": ("    cup: [{parent: bowl, relation: beside, offset: [0.3], p: 0.5}]\n", "offset must be a list of 2 or 3 numbers"),
    "a relation that is no word of the list": ("    cup: [{parent: bowl, relation: atop, offset: [0, 0], p: 0.5}]\n", "relation 'atop' is not one of on, beside"),
    "an unquoted on": ("    cup: [{parent: bowl, relation: on, offset: [0, 0], p: 0.5}]\n", "YAML reads an unquoted on as true"),
    "a probability above 1": ("    cup: [{parent: bowl, relation: beside, offset: [0, 0], p: 1.5}]\n", "anchors.place.cup[0]: probability 1.5 is not in [0, 1]"),
    "a missing key": ("    cup: [{parent: bowl, relation: beside, p: 0.5}]\n", "missing keys ['offset']"),
    "a non-finite turn": ("    cup: [{parent: bowl, relation: beside, offset: [0, 0], p: 0.5, turn: .nan}]\n", "turn nan must be a finite number of degrees"),
}


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_anchor_names_the_file_and_the_entry(case: str, tmp_path: Path) -> None:
    place, culprit = CASES[case]
    path = _table(tmp_path, place)
    with pytest.raises(DataError) as err:
        load_priors(path)
    assert str(err.value).startswith(f"{path}: ") and culprit in str(err.value), str(err.value)


@pytest.mark.fault(FAULT, expect="error")
def test_a_cycle_names_every_category_on_it(tmp_path: Path) -> None:
    place, _ = CASES["a cycle of parents"]
    with pytest.raises(DataError, match=r"anchors\.place\.bowl: a cycle of parents: bowl → plate → cup → bowl"):  # from the first in name order
        load_priors(_table(tmp_path, place))


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("extra", "culprit"), [("  jitter: 2\n", "anchors.jitter: jitter 2 must be in 0..1 m"), ("  mirror: -0.1\n", "anchors.mirror: probability -0.1 is not in [0, 1]")], ids=["jitter", "mirror"])
def test_jitter_and_mirror_are_checked(extra: str, culprit: str, tmp_path: Path) -> None:
    path = tmp_path / "homes.yaml"
    path.write_text(f"extends: {DEFAULT_PRIORS}\nanchors:\n{extra}  place:\n    cup: [{{parent: bowl, relation: beside, offset: [0.3, 0], p: 0.5}}]\n")
    with pytest.raises(DataError, match=re.escape(culprit)):
        load_priors(path)


@pytest.mark.fault(FAULT, expect="error")
def test_a_table_that_extends_itself_is_an_error(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("extends: b.yaml\n")
    b.write_text("extends: a.yaml\n")
    with pytest.raises(DataError, match=r"b\.yaml: extends: extends 'a.yaml', which extends this table again"):
        load_priors(a)


@pytest.mark.fault(FAULT, expect="error")
def test_a_missing_base_table_names_it(tmp_path: Path) -> None:
    a = tmp_path / "a.yaml"
    a.write_text("extends: nowhere.yaml\n")
    with pytest.raises(DataError, match=r"nowhere\.yaml: cannot read priors"):
        load_priors(a)


@pytest.mark.fault(FAULT, expect="result")
def test_the_shipped_homes_table_loads_and_extends_the_shipped_one() -> None:
    homes, flat = load_priors(HOMES), load_priors()
    assert set(flat.categories) < set(homes.categories) and {"counter", "coffee maker", "coffee table"} <= set(homes.categories)
    assert homes.room_sizes == flat.room_sizes and homes.objects["bathroom"] == flat.objects["bathroom"]
    assert "counter" in homes.objects["kitchen"] and homes.anchors and not flat.anchors
    assert homes.anchors.place["cup"][0].parent == "coffee maker"


STYLE_EDITS = {  # (old text of priors_homes.yaml, new text, culprit)
    "a room type that does not exist": ("    bathroom:     {tile: 0.85, stone: 0.15}", "    bathrm:       {tile: 0.85, stone: 0.15}", "styles.floors: unknown room type 'bathrm'"),
    "probabilities that do not add up to 1": ("    garage:       {concrete: 1.0}", "    garage:       {concrete: 0.5}", "styles.floors.garage: the probabilities add up to 0.5, not 1"),
    "a floor material without colours": ("    concrete: [[150, 150, 150], [120, 120, 118]]\n", "", "styles.finishes: floor materials ['concrete'] have no colours"),
    "a colour channel above 255": ("    warm:    [[232, 212, 182]", "    warm:    [[232, 312, 182]", "styles.palettes.warm: colour 0 [232, 312, 182] is not three whole numbers in 0..255"),
    "lighting upside down": ("  lighting: [0.55, 1.45]", "  lighting: [1.45, 0.55]", "styles.lighting: [1.45, 0.55] must be [low, high]"),
    "a look of no numbers": ("  objects: {dim: 24, variation: 1.0}", "  objects: {dim: 0, variation: 1.0}", "styles.objects.dim: 0 must be a whole number in 1..256"),
    "a missing key": ("  deviation: 0.05\n", "", "styles: missing keys ['deviation'] / unknown keys []"),
}


LAYOUT_EDITS = {
    "a corridor narrower than a door's wall": ("  hall_width: [1.5, 2.6]", "  hall_width: [1.0, 2.6]", "layout.hall_width: [1.0, 2.6] must be [low, high] (m) with 1.5 <= low <= high <= 6"),
    "an open pair of an unknown room": ("    kitchen|dining room: 0.6", "    kitchen|dinning room: 0.6", "layout.open.kitchen|dinning room: unknown room type 'dinning room'"),
    "an open probability above 1": ("    kitchen|dining room: 0.6", "    kitchen|dining room: 6", "layout.open.kitchen|dining room: probability 6 is not in [0, 1]"),
    "a nook probability above 1": ("    p: 0.8\n", "    p: 1.8\n", "layout.nook.p: probability 1.8 is not in [0, 1]"),
    "a nook as wide as its neighbour": ("    width: [0.4, 0.75]", "    width: [0.4, 1.0]", "layout.nook.width: [0.4, 1.0] must be [low, high], shares of the neighbour's width"),
    "a nook without its width": ("    width: [0.4, 0.75]\n", "", "layout.nook: needs exactly the keys ['p', 'width'], got ['p']"),
}


EDITS = {**STYLE_EDITS, **LAYOUT_EDITS}


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("case", list(EDITS))
def test_a_bad_style_or_layout_names_the_file_and_the_entry(case: str, tmp_path: Path) -> None:
    old, new, culprit = EDITS[case]
    text = HOMES.read_text()
    assert old in text, f"priors_homes.yaml no longer holds {old!r}"
    path = tmp_path / "homes.yaml"
    path.write_text(text.replace(old, new, 1).replace("extends: priors.yaml", f"extends: {DEFAULT_PRIORS}"))
    with pytest.raises(DataError) as err:
        load_priors(path)
    assert str(err.value).startswith(f"{path}: ") and culprit in str(err.value), str(err.value)
