"""The tiny configuration of each task: the smallest settings its tests use to train in seconds.

Each is written once, as ``key=value`` overrides (what ``--set`` takes and
:func:`langnav.config.parse_set` reads), so a test passes the same values to the CLI
(``main(["train", "objectnav", *sets(*OBJECTNAV, stage)])``) or builds the typed config from them
(:func:`objectnav_config`). A test adds what it is about (its stages, a flag) after them.

Test modules import this at import time (parametrize lists, CLI argument lists, module-scoped runs,
subprocess scripts), which a fixture of ``conftest.py`` cannot serve; hence a module.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from langnav.config import apply_overrides, parse_set

if TYPE_CHECKING:
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.roomnav.config import RoomNavConfig
    from langnav.tasks.speaker.config import SpeakerTaskConfig


def sets(*pairs: str) -> list[str]:
    """``--set`` arguments for ``key=value`` pairs: ``sets("a=1", "b=2") == ["--set", "a=1", "--set", "b=2"]``."""
    return [x for kv in pairs for x in ("--set", kv)]


# ----- R2R follower (and the speaker, on the same houses) ---------------------------------------------
R2R_SYNTH = {"houses": 6, "train_routes": 150, "val_routes": 40}
"""Six procedural houses, 150 training and 40 validation routes (the fields of ``SynthConfig``:
``world.houses`` and the route keys of ``data``)."""
R2R_WORLD = (f"world.houses={R2R_SYNTH['houses']}", *(f"data.{k}={R2R_SYNTH[k]}" for k in ("train_routes", "val_routes")))
R2R = (
    *R2R_WORLD,
    "model.hidden=64",
    "model.view_dim=32",
    "model.word_dim=32",
    "train.batch_size=16",
    "train.stages=[{name: teacher, iterations: 60}]",
    "train.eval_every=60",
    "train.checkpoint_every=60",
    "train.threads=1",
)
"""A 64-unit follower, 60 teacher-forced iterations: a run of a few seconds that beats the random walk."""


def r2r_config(stages=(("teacher", 60, "teacher"),), **overrides) -> R2RFollowerConfig:
    """:data:`R2R` as a config; ``stages`` as (name, iterations, feedback), then ``overrides`` (dotted keys)."""
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.training import StageConfig

    cfg = apply_overrides(R2RFollowerConfig(), parse_set(list(R2R)), source="tests/helpers/tiny.py")
    cfg.train.stages = [StageConfig(name=n, iterations=i, feedback=f) for n, i, f in stages]
    apply_overrides(cfg, overrides, source="test")
    return cfg


def speaker_config(iterations: int = 80) -> SpeakerTaskConfig:
    """A 64-unit speaker on the follower's houses (:data:`R2R_SYNTH`), trained ``iterations`` steps."""
    from langnav.tasks.speaker.config import SpeakerTaskConfig
    from langnav.training import StageConfig

    cfg = SpeakerTaskConfig()
    cfg.world.houses = R2R_SYNTH["houses"]
    cfg.data.train_routes, cfg.data.val_routes = R2R_SYNTH["train_routes"], R2R_SYNTH["val_routes"]
    cfg.model.hidden = 64
    cfg.model.word_dim = 32
    cfg.model.step_dim = 32
    cfg.train.batch_size = 16
    cfg.train.stages = [StageConfig(name="speaker", iterations=iterations)]
    cfg.train.eval_every = iterations
    cfg.train.checkpoint_every = iterations
    cfg.train.log_every = 10
    cfg.train.threads = 1
    return cfg


# ----- PointNav ------------------------------------------------------------------------------------
POINTNAV = (
    "world.houses=8",
    "data.val_routes=40",
    "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 3000, ppo: {num_envs: 8, rollout_steps: 16, preempt: true, sync_fraction: 0.5}}]",
    "train.eval_every=10",
    "train.log_every=1",
)
"""Eight houses, 3000 env steps of PPO with straggler preemption (also run as DD-PPO on two ranks)."""


# ----- RoomNav -------------------------------------------------------------------------------------
ROOMNAV = ("world.houses=4", "world.seed=5", "data.train_episodes=20", "data.val_episodes=8")
"""Four houses, 20 training and 8 validation episodes."""
ROOMNAV_MODEL = dict(word_dim=8, instruction_dim=8, visual_dim=8, prev_action_dim=4, cand_dim=8, hidden=16, re_hidden=16, room_dim=4, rs_hidden=8, question_hidden=8, max_rooms=4)
"""A navigator a few thousand weights large (the fields of ``RoomNavigatorConfig``; the heads stay off)."""


def roomnav_config(*extra: str) -> RoomNavConfig:
    """:data:`ROOMNAV` (then ``extra`` ``key=value`` pairs) as a config."""
    from langnav.tasks.roomnav.config import RoomNavConfig

    return apply_overrides(RoomNavConfig(), parse_set([*ROOMNAV, *extra]))


# ----- the object→room prior -----------------------------------------------------------------------
PRIOR = ("world.houses=3", "world.seed=1")
"""Three houses."""


# ----- referring expressions -----------------------------------------------------------------------
REFEXP_WORLD = ("world.houses=4", "scenes.scenes_per_house=20")
REFEXP_MODEL = ("model.word_dim=16", "model.lstm_dim=32", "model.joint_dim=32")
REFEXP = (*REFEXP_WORLD, *REFEXP_MODEL, "train.batch_size=32")
"""Four houses of 20 scenes each and a 32-unit listener."""


# ----- ObjectNav -----------------------------------------------------------------------------------
OBJECTNAV_WORLD = ("world.houses=6", "world.seed=3", "data.train_houses=2", "data.train_episodes=60", "data.val_episodes=20")
"""Six houses (two of them for training), 60 training and 20 validation episodes."""
OBJECTNAV = (*OBJECTNAV_WORLD, "model.hidden=16")
""":data:`OBJECTNAV_WORLD` and a 16-unit policy."""


def objectnav_config(*extra: str, base: tuple[str, ...] = OBJECTNAV) -> ObjectNavConfig:
    """``base`` (then ``extra`` ``key=value`` pairs) as a config."""
    from langnav.tasks.objectnav.search.config import ObjectNavConfig

    return apply_overrides(ObjectNavConfig(), parse_set([*base, *extra]))


def objectnav_task(*extra: str, base: tuple[str, ...] = OBJECTNAV) -> ObjectNavTask:
    """:func:`objectnav_config` as a task, set up (its houses, episodes and detections built)."""
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    task = ObjectNavTask(objectnav_config(*extra, base=base))
    task.setup(None)
    return task

FIND_POLICY = ("world.houses=6", "world.seed=4", "world.priors=homes", "find.train_episodes=40", "find.val_episodes=8", "model.hidden=16", "text.min_count=1")
"""The find houses of tests/tasks/find (six, anchored objects), 40 training and 8 validation
requests, and a 16-unit end-to-end policy (``langnav train find_policy``)."""
