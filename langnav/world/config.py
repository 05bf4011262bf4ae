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

from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from typing import Annotated, Literal

from langnav.config import Range
from langnav.world.houses.synth import HouseConfig, RouteConfig, SynthConfig

__all__ = ["HOUSE_FIELDS", "REAL_FIELDS", "ROUTE_FIELDS", "HouseConfig", "RouteConfig", "WorldConfig", "synth_config"]


@dataclass
class WorldConfig(HouseConfig):
    """Which buildings a task runs in, what their views show and how they split: the procedural
    houses' keys (:class:`~langnav.world.houses.synth.HouseConfig`: houses, seed, unseen_fraction,
    test_fraction, priors), then these."""

    source: Literal["procedural", "real"] = "procedural"
    """``"procedural"`` (the built-in houses) or ``"real"`` (connectivity graphs, e.g. Matterport3D's)."""
    connectivity: str | None = None
    """Real world: folder of ``<scan>_connectivity.json``."""
    features: str | None = None
    """TSV / HDF5 view features (None: geometry-only on a real world, perception on procedural houses)."""
    features_missing: Literal["error", "zeros"] = "error"
    """A world viewpoint ``features`` lacks: an error naming it (``error``), or zero features there
    (``zeros``: images of some viewpoints only, e.g. the 36 real views of one viewpoint; a warning
    says how many have features)."""
    heldout_scans: list[str] = field(default_factory=list)
    """Real world: buildings of ``R2R_train.json`` held out (empty: the ``heldout_count`` rule),
    split alternately in the MD5 order of their ids into val_unseen (selection) and test (report;
    :func:`langnav.tasks.kit.route_data.heldout_parts`)."""
    heldout_count: Annotated[int, Range(ge=1, le=1000)] = 11
    """Real world: how many training buildings to hold out when ``heldout_scans`` is empty (1 to
    1,000; real R2R has 61): those that sort first by the MD5 of their id, ⌈n/2⌉ of them val_unseen
    and the rest test (one: no test split)."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """Procedural houses: training needs a house."""
        if self.source == "procedural":
            yield from HouseConfig.invalid_fields(self)
        if self.features_missing != "error" and not self.features:
            yield "features_missing", "is read with world.features (a TSV / HDF5 file); without one there is nothing to be missing"


HOUSE_FIELDS = tuple(f.name for f in fields(HouseConfig))
"""The ``world`` keys of the procedural houses (read when ``world.source`` is ``"procedural"``)."""
REAL_FIELDS = ("connectivity", "heldout_scans", "heldout_count")
"""The ``world`` keys of a real world (read when ``world.source`` is ``"real"``)."""
ROUTE_FIELDS = tuple(f.name for f in fields(RouteConfig))
"""The route keys (:class:`RouteConfig`'s fields)."""


def synth_config(world: WorldConfig, routes: RouteConfig | None = None) -> SynthConfig:
    """The generator's settings of ``world``'s procedural houses with ``routes``' route rules
    (None: the generator's defaults, for tasks that build only the houses)."""
    route_values = {name: getattr(routes, name) for name in ROUTE_FIELDS} if routes is not None else {}
    return SynthConfig(**{name: getattr(world, name) for name in HOUSE_FIELDS}, **route_values)
