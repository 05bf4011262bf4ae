"""Room-to-Room instruction following: episodes, results files, baselines and evaluation.

Its data module is :mod:`langnav.tasks.kit.route_data`, shared with the speaker (:mod:`langnav.tasks.speaker`)."""
