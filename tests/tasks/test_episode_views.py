"""``Task.episode_views``: what each episode asks, by the stable id its per-episode results use,
with its reference path and goals as viewpoint ids of its house (what ``langnav report`` draws)."""

from __future__ import annotations

import numpy as np

from tests.helpers.tiny import objectnav_task, r2r_config, roomnav_config


def _check(task, split: str, views) -> None:
    ids = set(views)
    assert ids and all(v.text for v in views.values())
    world = task.world if hasattr(task, "world") and task.world is not None else task.rooms.world
    known = {world.viewpoint_id(g) for g in range(world.num_viewpoints)}
    for v in views.values():
        assert set(v.path) <= known and set(v.goals) <= known


def test_r2r_views_are_the_instructions_and_their_paths() -> None:
    from langnav.tasks.r2r.task import R2RFollowerTask

    task = R2RFollowerTask(r2r_config())
    task.setup(None)
    views = task.episode_views("val_unseen")
    episodes = task.splits["val_unseen"].episodes
    assert list(views) == [e.instr_id for e in episodes]
    e = episodes[0]
    assert views[e.instr_id].text == e.instruction and views[e.instr_id].path == tuple(e.path) and views[e.instr_id].goals == (e.path[-1],)
    _check(task, "val_unseen", views)
    assert task.episode_views("no such split") == {}


def test_roomnav_views_name_every_viewpoint_of_the_target_rooms() -> None:
    from langnav.tasks.roomnav.task import RoomNavTask

    task = RoomNavTask(roomnav_config())
    task.setup(None)
    views = task.episode_views("val_unseen")
    for e in task.splits["val_unseen"].episodes:
        v = views[e.episode_id]
        assert v.text == e.instruction and len(v.goals) == len(e.targets) and not v.path
        world = task.rooms.world
        assert np.all(task.rooms.in_type(np.array([world.global_index(e.scan, g) for g in v.goals]), np.full(len(v.goals), task.rooms.types.index(e.target))))


def test_objectnav_views_are_the_goal_and_its_success_viewpoints() -> None:
    task = objectnav_task()
    views = task.episode_views("val_unseen")
    episodes = task.splits["val_unseen"]
    assert list(views) == [e.episode_id for e in episodes]
    starts, slots, _ = task.episode_arrays(list(episodes))
    for e, slot in zip(episodes, slots.tolist()):
        v = views[e.episode_id]
        assert v.text.endswith(e.category) and v.goals
        g = np.array([task.world.global_index(e.scan, vp) for vp in v.goals])
        assert task.goals.is_success(g, np.full(len(g), slot)).all()
