"""Object search ("find a toilet"): episodes and success viewpoints
(:mod:`~langnav.tasks.objectnav.episodes`), metrics (:mod:`~langnav.tasks.objectnav.metrics`) and the
simulated detector (:mod:`~langnav.tasks.objectnav.detector`). The RL task itself is issue 14's next part."""
