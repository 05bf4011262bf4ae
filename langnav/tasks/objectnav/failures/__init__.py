"""Why did an object search fail? Failure modes classified automatically, with bootstrap CIs.

Every failed episode of a split gets exactly one mode (or is unclassified, with the reason).

The rules and the modes: :mod:`~langnav.tasks.objectnav.failures.rules`; the table with its
intervals: :mod:`~langnav.tasks.objectnav.failures.statistics`; the rules bound to a task's houses:
:mod:`~langnav.tasks.objectnav.failures.analysis`; the report folder:
:mod:`~langnav.tasks.objectnav.failures.report`; a results file's trajectories:
:mod:`~langnav.tasks.objectnav.failures.results`; the options of ``langnav eval objectnav``:
:mod:`~langnav.tasks.objectnav.failures.cli`.

Layer 3 of :mod:`langnav.tasks.objectnav`: it imports the search; the verifier and the commands
import it."""
