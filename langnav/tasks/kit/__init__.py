"""What several tasks share, so that no task imports another (``tests/package/test_architecture.py``):

=======================  =========================================================================
:mod:`.episodes`         R2R JSON episodes (load, write, validate) and :class:`~.episodes.EpisodeSet`,
                         the episodes of a split as arrays for batched rollouts
:mod:`.results`          the R2R results format (read, write, check against episodes and graphs)
:mod:`.evaluate`         R2R metrics of a results file or of rollouts
:mod:`.route_config`     the settings of tasks on R2R routes: task rules, data and routes, rules
:mod:`.route_data`       their world, features, vocabulary and episode splits (procedural or real)
:mod:`.model_inputs`     a navigator's inputs from a batched env observation
:mod:`.world_flags`      ``--connectivity``, ``--r2r-dir``, ``--features`` of ``langnav train``
:mod:`.config_shape`     the ``world:`` / ``text:`` rules every task's config shares, and old keys' moves
:mod:`.episode_results`  per-episode results of every evaluation: the file format, pairing by id
=======================  =========================================================================

A task that needs another task's run (the speaker's round trip needs a follower, pragmatic
re-ranking a speaker) opens it through the registry, :func:`langnav.tasks.base.load_run`, and
uses the task's public methods.
"""
