"""Angles, directions and the 36 discretised views, in the Matterport3D Simulator's conventions.

Positions are in metres with z up. Heading is measured from the +y axis and grows turning right
(clockwise seen from above), so a displacement (dx, dy) has heading ``atan2(dx, dy)``. Elevation is
positive looking up. View ``12 * e + h`` looks at heading ``h * 30°`` and elevation
``(e - 1) * 30°`` for elevation index e in 0/1/2.
"""

from __future__ import annotations

import math

import numpy as np

NUM_HEADINGS = 12
"""Discretised headings per elevation (30° apart)."""
NUM_ELEVATIONS = 3
"""Discretised elevations: -30°, 0°, +30°."""
NUM_VIEWS = NUM_HEADINGS * NUM_ELEVATIONS
"""Views in a panorama (36)."""
ANGLE_STEP = math.radians(30.0)
"""Angular size of one discretisation step."""

VIEW_HEADINGS = (np.arange(NUM_VIEWS) % NUM_HEADINGS) * ANGLE_STEP
"""Heading of the centre of each of the 36 views (radians)."""
VIEW_ELEVATIONS = (np.arange(NUM_VIEWS) // NUM_HEADINGS - 1) * ANGLE_STEP
"""Elevation of the centre of each of the 36 views (radians)."""


def heading_of(delta: np.ndarray) -> np.ndarray:
    """Heading (radians in [0, 2π)) of displacement vectors ``delta[..., 0:2]``."""
    return np.mod(np.arctan2(delta[..., 0], delta[..., 1]), 2 * math.pi)


def elevation_of(delta: np.ndarray) -> np.ndarray:
    """Elevation (radians) of displacement vectors ``delta[..., 0:3]``."""
    return np.arctan2(delta[..., 2], np.hypot(delta[..., 0], delta[..., 1]))


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angle wrapped to [-π, π)."""
    return np.mod(np.asarray(angle) + math.pi, 2 * math.pi) - math.pi


def heading_index(heading: np.ndarray | float) -> np.ndarray:
    """Index (0..11) of the discretised heading nearest ``heading``."""
    return np.mod(np.rint(np.asarray(heading) / ANGLE_STEP).astype(np.int64), NUM_HEADINGS)


def elevation_index(elevation: np.ndarray | float) -> np.ndarray:
    """Index (0..2) of the discretised elevation nearest ``elevation``, clipped to the panorama."""
    idx = np.rint(np.asarray(elevation) / ANGLE_STEP).astype(np.int64) + 1
    return np.minimum(np.maximum(idx, 0), NUM_ELEVATIONS - 1)


def view_index(heading: np.ndarray | float, elevation: np.ndarray | float) -> np.ndarray:
    """View index ``12 * elevation_index + heading_index`` of a viewing direction."""
    return NUM_HEADINGS * elevation_index(elevation) + heading_index(heading)
