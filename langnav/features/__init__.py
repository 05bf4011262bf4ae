"""Feature stores: per-viewpoint 36-view features behind one interface."""

from langnav.features.base import FeatureStore
from langnav.features.geometry import GEOMETRY_DIM, GeometryFeatures

__all__ = ["GEOMETRY_DIM", "FeatureStore", "GeometryFeatures"]
