"""What the scene-graph policy reads: the detector's object nodes of a panorama
(:mod:`~langnav.tasks.objectnav.scene_graph.detections`) and the heterogeneous zone graph
(:mod:`~langnav.tasks.objectnav.scene_graph.hzg`).

Layer 1 of :mod:`langnav.tasks.objectnav`: built from the houses and the env alone, it imports no
other objectnav module; the search task reads it, and ``langnav data hzg``
(:mod:`~langnav.tasks.objectnav.hzg_command`, above the search) builds the graph."""
