"""The ``find`` task (issue 36): "find my red mug" — a request that names one object instance of an
unseen house in words, answered by an agent that guesses the room, goes there, searches, picks
the described instance, confirms, and asks when unsure.

Built so far: the episodes (:mod:`~langnav.tasks.find.data`: a request for one instance of a house
of the split, success where that instance is seen from nearby) with the requests the annotator
writes (:mod:`langnav.world.houses.requests`), and reading a request
(:mod:`~langnav.tasks.find.parse`: category, colour, size, room, what it stands by; unknown words
reported, contradictions refused). The modular agent composed of the other tasks' trained parts,
the dialogue, the end-to-end baseline, lifelong sessions and the evaluation are to come.
"""
