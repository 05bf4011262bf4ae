"""Why did an object search fail? Failure modes classified automatically, with bootstrap CIs.

Every **failed** episode of a split (not a STOP at a success viewpoint:
:mod:`~langnav.tasks.objectnav.search.metrics`) gets exactly one mode, from its trajectory, whether it
STOPped, the detector's outputs along it and the house annotations. Successes get none; a failed
episode without usable detector outputs (missing, of the wrong shape, not finite or outside
[0, 1]) is **unclassified**: the report lists it with the reason, leaves it out of the mode shares
and classifies the rest.

The rules and the modes: :mod:`~langnav.tasks.objectnav.failures.rules`; the table with its
intervals: :mod:`~langnav.tasks.objectnav.failures.statistics`; the rules bound to a task's houses:
:mod:`~langnav.tasks.objectnav.failures.analysis`; the report folder:
:mod:`~langnav.tasks.objectnav.failures.report`; a results file's trajectories:
:mod:`~langnav.tasks.objectnav.failures.results`; the options of ``langnav eval objectnav``:
:mod:`~langnav.tasks.objectnav.failures.cli`.

Layer 3 of :mod:`langnav.tasks.objectnav`: it imports the search; the verifier and the commands
import it."""
