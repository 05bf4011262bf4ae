"""The ``find`` task (issue 36): "find my red mug" — a request that names one object instance of an
unseen house in words, answered by an agent that guesses the room, goes there, searches, picks
the described instance, confirms, and asks when unsure.

Built so far: the episodes (:mod:`~langnav.tasks.find.data`: a request for one instance of a house
of the split, success where that instance is seen from nearby) with the requests the annotator
writes (:mod:`langnav.world.houses.requests`), and reading a request
(:mod:`~langnav.tasks.find.parse`: category, colour, size, room, what it stands by; unknown words
reported, contradictions refused); the modular agent's pipeline with each stage's oracle and
heuristic implementations (:mod:`~langnav.tasks.find.agent`), one question when the best
candidates tie, and its per-episode evaluation by stage (:mod:`~langnav.tasks.find.evaluate`); the
trained prior's room order, the trained listener's choice and the trained RoomNav navigator, each loaded from its run folder
(:mod:`~langnav.tasks.find.components`); lifelong sessions of several requests in one house, with
and without memory (:mod:`~langnav.tasks.find.sessions`); the trained object-search policy searching a room and the trained verifier confirming; the
evaluation table of the modular agent, its ablations and oracles (:mod:`~langnav.tasks.find.table`)
and ``langnav eval find`` (:mod:`~langnav.tasks.find.commands`), with the dialogue claim and
lifelong sessions; ``langnav train find`` (:mod:`~langnav.tasks.find.train`: the components not
given trained on the find houses, then the evaluation); the clarifying question and reading a
person's answer (:mod:`~langnav.tasks.find.dialogue`) and ``langnav repl --task find``
(:mod:`~langnav.tasks.find.repl`); ``langnav/FindObject-v0`` (:mod:`~langnav.tasks.find.gym_env`); the end-to-end baseline, one
recurrent policy that reads the request and acts (:mod:`~langnav.tasks.find.policy`: ``langnav
train find_policy``), and its row in the table.
"""
