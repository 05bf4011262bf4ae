"""The ``world:`` settings every task shares: which buildings (procedural houses or real
connectivity graphs), their views and their split by building; and the route settings of the
tasks whose episodes are the procedural routes.

Every task's config has the same ``world:`` group (:class:`WorldConfig`); a task that reads only
some of its keys refuses the others with an option rule (:mod:`langnav.config_rules`), so a key
never does nothing in silence. The route rules of the procedural benchmark (how many routes, of how
many edges) are episode settings, not world settings: the tasks that read them declare them in
their ``data:`` group (:class:`RouteConfig`). :func:`synth_config` joins the two into the
:class:`~langnav.world.houses.synth.SynthConfig` the house generator takes, so the houses and
routes are those of the same settings as before the groups were split.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Annotated, Literal

from langnav.config import NonNegFloat, Range, Seed
from langnav.world.houses.synth import MAX_HOPS, MAX_HOUSES, MAX_INSTRUCTIONS, MAX_ROUTES, SynthConfig


@dataclass
class WorldConfig:
    """Which buildings a task runs in, what their views show and how they split."""

    source: Literal["procedural", "real"] = "procedural"
    """``"procedural"`` (the built-in houses) or ``"real"`` (connectivity graphs, e.g. Matterport3D's)."""
    houses: Annotated[int, Range(ge=3, le=MAX_HOUSES)] = 60
    """Procedural houses in all; divided into train / val_unseen / test by ``unseen_fraction`` and ``test_fraction``."""
    seed: Seed = 0
    """Seed of the procedural houses (house k uses seed ``seed * 100003 + k``)."""
    unseen_fraction: Annotated[float, Range(ge=0, lt=1)] = 1 / 6
    """Share of procedural houses held out as val_unseen."""
    test_fraction: Annotated[float, Range(ge=0, lt=1)] = 1 / 6
    """Share of procedural houses held out as test."""
    priors: str | None = None
    """Path of the priors YAML the procedural houses are drawn from (None: the shipped table)."""
    connectivity: str | None = None
    """Real world: folder of ``<scan>_connectivity.json``."""
    features: str | None = None
    """TSV / HDF5 view features (None: geometry-only on a real world, perception on procedural houses)."""
    heldout_scans: list[str] = field(default_factory=list)
    """Real world: buildings held out as val_unseen (empty: the ``heldout_count`` rule)."""
    heldout_count: Annotated[int, Range(ge=1, le=1000)] = 11
    """Real world: how many training buildings to hold out when ``heldout_scans`` is empty (1 to
    1,000; real R2R has 61)."""

    def invalid_fields(self):
        """Training needs a house (the generator's own rule, checked here where the key is set)."""
        if self.source == "procedural":
            for name, rule in synth_config(self).invalid_fields():
                if name in HOUSE_FIELDS:
                    yield name, rule


HOUSE_FIELDS = ("houses", "seed", "unseen_fraction", "test_fraction", "priors")
"""The ``world`` keys of the procedural houses (read when ``world.source`` is ``"procedural"``)."""
REAL_FIELDS = ("connectivity", "heldout_scans", "heldout_count")
"""The ``world`` keys of a real world (read when ``world.source`` is ``"real"``)."""


@dataclass
class RouteConfig:
    """The route rules of the procedural benchmark (``data:`` keys of the tasks whose episodes are
    its routes); the defaults are R2R's."""

    train_routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 2000
    """Routes in train (spread evenly over the training houses)."""
    val_routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 300
    """Routes in each of val_seen, val_unseen and test."""
    instructions_per_route: Annotated[int, Range(ge=1, le=MAX_INSTRUCTIONS)] = 3
    """Instructions per route (R2R has 3)."""
    min_hops: Annotated[int, Range(ge=1, le=MAX_HOPS)] = 3
    """Fewest edges of a route (R2R: 3, i.e. 4 viewpoints)."""
    max_hops: Annotated[int, Range(ge=1, le=MAX_HOPS)] = 6
    """Most edges of a route."""
    min_distance_m: NonNegFloat = 6.0
    """Shortest route length in metres (R2R routes average about 10 m)."""

    def invalid_fields(self):
        """Routes need a length range."""
        if self.max_hops < self.min_hops:
            yield "max_hops", f"must be >= min_hops ({self.min_hops})"


ROUTE_FIELDS = tuple(f.name for f in fields(RouteConfig))
"""The route keys (:class:`RouteConfig`'s fields)."""


def synth_config(world: WorldConfig, routes: RouteConfig | None = None) -> SynthConfig:
    """The generator's settings of ``world``'s procedural houses with ``routes``' route rules
    (None: the generator's defaults, for tasks that build only the houses)."""
    route_values = {name: getattr(routes, name) for name in ROUTE_FIELDS} if routes is not None else {}
    return SynthConfig(**{name: getattr(world, name) for name in HOUSE_FIELDS}, **route_values)
