"""The trainer's state: a typed object that round-trips through the plain dict checkpoints hold."""

from __future__ import annotations

import math

from langnav.training.state import TrainState


def test_the_state_round_trips_through_the_checkpoint_dict_without_loss():
    fresh = TrainState()
    assert fresh.to_dict() == {"iteration": 0, "stage": 0, "stage_progress": [], "env_steps": 0, "best": -math.inf, "stale": 0, "history": []}
    saved = {"iteration": 7, "stage": 1, "stage_progress": [[5, 0], [2, 64]], "env_steps": 64, "best": 0.5, "stale": 1,
             "history": [{"iteration": 5, "val/SR": 0.5}], "nonfinite_skipped": 2, "from_a_later_version": {"x": 1}}
    state = TrainState.from_dict(saved)
    assert (state.iteration, state.stage, state.nonfinite_skipped, state.other) == (7, 1, 2, {"from_a_later_version": {"x": 1}})
    assert state.to_dict() == saved  # unknown keys are kept, not dropped
    old = TrainState.from_dict({"iteration": 3, "best": 0.1, "stale": 0, "history": []})  # a checkpoint of an older version
    assert old.stage_progress == [] and old.env_steps == 0 and "nonfinite_skipped" not in old.to_dict()
