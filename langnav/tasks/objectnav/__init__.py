"""Object search ("find a toilet"), split by study into subpackages that import one way only.

Layers, lowest first: a module imports modules of its own layer and of the layers below it, never
one above (``tests/package/test_objectnav_layers.py`` checks it on the source, imports inside functions and
under ``TYPE_CHECKING`` included):

1. ``scene_graph/`` — the detector's object nodes (:mod:`~langnav.tasks.objectnav.scene_graph.detections`)
   and the heterogeneous zone graph (:mod:`~langnav.tasks.objectnav.scene_graph.hzg`): built from
   the houses and the env alone. It sits below the search because the search task's scene-graph
   policy reads both (node tables, HZG loading and checks).
2. ``search/`` — the object search itself: episodes and success viewpoints, metrics, the simulated
   detector, goal tables, THDA's inserted objects, coverage, the task (``objectnav``, PPO / DD-PPO,
   :mod:`~langnav.tasks.objectnav.search.task`), top-down goal maps and ``langnav/ObjectNav-v0``
   (:mod:`~langnav.tasks.objectnav.search.gym_env`).
3. ``failures/`` — the automatic failure-mode analysis of a search's episodes: rules, statistics,
   the rules bound to a task, the report, results files, the ``--failures`` options.
4. ``verifier/`` — the success verifier: the detector's per-class probabilities
   (:mod:`~langnav.tasks.objectnav.verifier.semantics`), its data, the task (``verifier``) and the
   verifier-gated STOP (:mod:`~langnav.tasks.objectnav.verifier.gate`); its negatives carry their
   failure modes.
5. the top: :mod:`~langnav.tasks.objectnav.commands` (``langnav eval objectnav``, over the search,
   the failure report and the gate), :mod:`~langnav.tasks.objectnav.hzg_command` (``langnav data
   hzg``: rolls the search task out to build the graph) and :mod:`~langnav.tasks.objectnav.repl`
   (the REPL session). No subpackage imports them; the registry finds them by name.

This file holds no code: import from the modules, e.g.
``from langnav.tasks.objectnav.search.task import ObjectNavTask``.
"""
