"""Run folders record the library versions; the reproduce scripts warn when they differ from the pins."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from langnav.errors import LangnavError
from langnav.versions import PINNED, differences, installed, read_constraints, warn_if_unpinned

REPO = Path(__file__).resolve().parents[2]


def test_the_repositorys_constraints_pin_every_library_the_numbers_depend_on():
    pins = read_constraints(REPO / "constraints.txt")
    assert set(PINNED) <= set(pins), f"constraints.txt lacks {sorted(set(PINNED) - set(pins))}"


def test_a_library_in_another_version_is_named_and_a_local_label_is_not_a_difference(tmp_path):
    path = tmp_path / "constraints.txt"
    path.write_text("# pins\ntorch==2.13.0\nnumpy==2.4.6  # measured\n\nscikit-learn==1.9.1\n")
    now = {"torch": "2.13.0+cpu", "numpy": "2.5.0", "scikit-learn": "1.9.1"}
    assert differences(read_constraints(path), now) == ["numpy 2.5.0 is installed; the documented figures were measured with 2.4.6"]


def test_the_warning_goes_to_the_stream_and_says_which_library(tmp_path):
    path = tmp_path / "constraints.txt"
    path.write_text("numpy==0.0.1\n")
    out = io.StringIO()
    lines = warn_if_unpinned(path, out)
    assert lines and "numpy" in out.getvalue() and "figures may differ" in out.getvalue()
    path.write_text(f"numpy=={installed()['numpy']}\n")
    assert warn_if_unpinned(path, io.StringIO()) == []


def test_a_bad_constraints_line_names_the_file_and_the_line(tmp_path):
    path = tmp_path / "c.txt"
    path.write_text("numpy==2.4.6\nscipy>=1.10\n")
    with pytest.raises(LangnavError, match=r"c.txt: line 2: expected name==version, got 'scipy>=1.10'"):
        read_constraints(path)
    with pytest.raises(LangnavError, match=r"missing.txt: cannot read the constraints"):
        read_constraints(tmp_path / "missing.txt")
