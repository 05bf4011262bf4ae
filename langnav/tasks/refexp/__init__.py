"""Referring expressions: scenes of candidate objects with an expression for one
(:mod:`~langnav.tasks.refexp.data`; RefCOCO in the refer-API layout: :mod:`~langnav.tasks.refexp.refcoco`),
the listener's losses (:mod:`~langnav.tasks.refexp.losses`), its settings (:mod:`~langnav.tasks.refexp.config`)
and the task plug-in (:mod:`~langnav.tasks.refexp.task`: ``langnav train refexp`` / ``langnav eval refexp``)."""
