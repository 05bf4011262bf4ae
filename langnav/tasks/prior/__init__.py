"""The object→room prior ("where is a toothbrush?"): data (:mod:`~langnav.tasks.prior.data`), the
zero-shot GloVe prior (:mod:`~langnav.tasks.prior.glove`) and the task plug-in
(:mod:`~langnav.tasks.prior.task`: ``langnav train prior`` / ``langnav eval prior``; ``langnav prior
OBJECT`` ranks the rooms)."""
