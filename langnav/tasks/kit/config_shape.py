"""The shared shape of every task's config: its ``world:`` and ``text:`` groups, the option rules
of the keys a task does not read, and the moves from the shapes before issue 32.

Every task's config class declares ``world: WorldConfig`` and ``text: TextConfig`` (with its own
defaults where they differ), lists in ``option_rules`` the keys of those groups it never reads
(:func:`procedural_only`, :func:`no_text`, or :data:`REAL_WORLD_RULES` for a task that runs on
either world), and in its ``moved_keys`` where the keys of the older shape went
(:func:`synth_moves`, :data:`ROUTE_WORLD_MOVES`), so runs trained before load unchanged.
"""

from __future__ import annotations

from langnav.config_moves import Moved, moved
from langnav.config_rules import Needs, Rule, unused
from langnav.text.config import TEXT_FIELDS
from langnav.world.config import HOUSE_FIELDS, REAL_FIELDS, ROUTE_FIELDS


def procedural_only(why: str) -> tuple[Rule, ...]:
    """Rules of a task that runs on the procedural houses only and reads no feature file: the
    ``world`` keys of a real world, ``world.source`` and ``world.features`` are refused (``why``)."""
    return unused("world", ("source", "features", "features_missing", *REAL_FIELDS), why)


def no_world(why: str) -> tuple[Rule, ...]:
    """Rules of a task whose buildings come from another run (``why``): every ``world`` key refused."""
    return unused("world", ("source", "features", "features_missing", *HOUSE_FIELDS, *REAL_FIELDS), why)


def no_text(why: str, *, keep: tuple[str, ...] = ()) -> tuple[Rule, ...]:
    """Rules of a task that reads none of the ``text`` keys but ``keep`` (``why``)."""
    return unused("text", tuple(k for k in TEXT_FIELDS if k not in keep), why)


REAL_WORLD_RULES: tuple[Rule, ...] = (
    *(Needs(f"world.{k}", "world.source", ("procedural",)) for k in HOUSE_FIELDS),
    *(Needs(f"world.{k}", "world.source", ("real",)) for k in REAL_FIELDS),
    Needs("world.heldout_count", "world.heldout_scans", test=lambda scans: not scans, wants="is empty (the listed buildings are held out)"),
)
"""Rules of the ``world`` keys of a task that runs on procedural houses or a real world."""


def synth_moves(old: str = "synth", routes: str | None = None) -> tuple[Moved, ...]:
    """Moves of an older ``<old>:`` group of house settings (a :class:`SynthConfig`): its house keys
    to ``world``, its route keys to ``<routes>`` (None: dropped, the task never read them)."""
    return (
        *moved(old, "world", HOUSE_FIELDS),
        *moved(old, routes, ROUTE_FIELDS, why="the task builds only the houses and samples its own episodes"),
    )


ROUTE_WORLD_MOVES: tuple[Moved, ...] = (
    Moved("data.world", "world.source"),
    *moved("data", "world", ("connectivity", "features", *REAL_FIELDS[1:])),
    *synth_moves("data.synth", routes="data"),
)
"""Moves of the route tasks' older ``data:`` group (the world, its features, its houses and routes)."""
