"""RoomNav ("go to the kitchen"): room labels, episodes, difficulty, metrics and layout statistics.

The data side of the task, and the task plug-in itself (:mod:`~langnav.tasks.roomnav.task`:
``langnav train roomnav`` / ``langnav eval roomnav``, the Semantically Grounded Navigator trained by
imitation, with self-supervised imitation in :mod:`~langnav.tasks.roomnav.sil`; its settings in
:mod:`~langnav.tasks.roomnav.config`; not imported here, so the data side needs no model). Modules: :mod:`~langnav.tasks.roomnav.rooms` (the room of every viewpoint),
:mod:`~langnav.tasks.roomnav.data` (sampling), :mod:`~langnav.tasks.roomnav.difficulty`
(easy / medium / hard), :mod:`~langnav.tasks.roomnav.metrics` (SR, SR_stop, SPL, non-stop SPL,
steps), :mod:`~langnav.tasks.roomnav.layout` (next-room entropy of the houses) and
:mod:`~langnav.tasks.roomnav.labels` (the heads' labels).
"""

from langnav.tasks.roomnav.data import (
    RoomNavData,
    RoomNavDataConfig,
    RoomNavEpisode,
    build_episodes,
    sample_episodes,
)
from langnav.tasks.roomnav.difficulty import Difficulty
from langnav.tasks.roomnav.layout import LayoutEntropy, layout_entropy, next_room_types
from langnav.tasks.roomnav.metrics import (
    SUMMARY_KEYS,
    EnterRoom,
    episode_metrics,
    roomnav_metrics,
)
from langnav.tasks.roomnav.rooms import NO_ROOM, RoomMap

__all__ = [
    "NO_ROOM", "SUMMARY_KEYS", "Difficulty", "EnterRoom", "LayoutEntropy", "RoomMap", "RoomNavData", "RoomNavDataConfig",
    "RoomNavEpisode", "build_episodes", "episode_metrics", "layout_entropy", "next_room_types", "roomnav_metrics", "sample_episodes",
]
