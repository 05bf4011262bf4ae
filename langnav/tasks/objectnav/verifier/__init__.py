"""The success verifier of object search: the detector's per-class probabilities
(:mod:`~langnav.tasks.objectnav.verifier.semantics`), the examples (:mod:`~langnav.tasks.objectnav.verifier.data`),
the task ``langnav train verifier`` (:mod:`~langnav.tasks.objectnav.verifier.task`; its settings:
:mod:`~langnav.tasks.objectnav.verifier.config`) and the
verifier-gated STOP of ``langnav eval objectnav --verifier`` (:mod:`~langnav.tasks.objectnav.verifier.gate`).

Layer 4 of :mod:`langnav.tasks.objectnav`: it imports the search and the failure analysis (each
negative records its failure mode); only the commands import it."""
