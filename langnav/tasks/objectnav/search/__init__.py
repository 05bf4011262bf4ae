"""The object search: episodes and success viewpoints (:mod:`~langnav.tasks.objectnav.search.data`),
metrics (:mod:`~langnav.tasks.objectnav.search.metrics`), the simulated detector with depth readings
(:mod:`~langnav.tasks.objectnav.search.detector`), goal tables (:mod:`~langnav.tasks.objectnav.search.goals`),
THDA's inserted objects (:mod:`~langnav.tasks.objectnav.search.thda`), the share of a house seen
(:mod:`~langnav.tasks.objectnav.search.coverage`), the task's settings (:mod:`~langnav.tasks.objectnav.search.config`),
the task (:mod:`~langnav.tasks.objectnav.search.task`),
top-down goal maps (:mod:`~langnav.tasks.objectnav.search.maps`) and ``langnav/ObjectNav-v0``
(:mod:`~langnav.tasks.objectnav.search.gym_env`).

Layer 2 of :mod:`langnav.tasks.objectnav`: it imports only :mod:`~langnav.tasks.objectnav.scene_graph`
(for the scene-graph policy), and the failure analysis, the verifier and the commands import it."""
