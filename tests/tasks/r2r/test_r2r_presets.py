"""The R2R presets: every one builds a valid config, and the one that says it writes the defaults
out (``follower_procedural``) is exactly the defaults."""

from __future__ import annotations

import dataclasses

from langnav.config import apply_overrides, load_yaml_overrides, validate
from langnav.resources import preset_names, preset_path
from langnav.tasks.r2r.config import R2RFollowerConfig


def test_every_r2r_preset_builds_and_follower_procedural_is_the_default():
    names = preset_names("r2r")
    assert {"fast", "v2", "follower_procedural"} <= set(names)
    built = {name: validate(apply_overrides(R2RFollowerConfig(), load_yaml_overrides(preset_path("r2r", name)))) for name in names}
    assert dataclasses.asdict(built["follower_procedural"]) == dataclasses.asdict(R2RFollowerConfig())
    assert "written out" in preset_path("r2r", "follower_procedural").read_text().splitlines()[0]  # what its header promises
