"""The ``find`` task (issue 36): "find my red mug" — a request that names one object instance of an
unseen house in words, answered by an agent that guesses the room, goes there, searches, picks
the described instance, confirms, and asks when unsure.

Built so far: reading a request (:mod:`~langnav.tasks.find.parse`: category, colour, size, room,
what it stands by; unknown words reported, contradictions refused), whose requests the annotator
writes (:mod:`langnav.world.houses.requests`). The episodes, the modular agent composed of the other
tasks' trained parts, the dialogue, the end-to-end baseline, lifelong sessions and the evaluation
are to come.
"""
