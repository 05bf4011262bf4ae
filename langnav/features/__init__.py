"""Feature stores: per-viewpoint 36-view features behind one interface."""

from langnav.features.base import FeatureStore
from langnav.features.geometry import GEOMETRY_DIM, GeometryFeatures
from langnav.features.hdf5 import HDF5Features, write_hdf5
from langnav.features.procedural import ProceduralFeatures
from langnav.features.tsv import TSVFeatures, write_tsv

__all__ = [
    "GEOMETRY_DIM",
    "FeatureStore",
    "GeometryFeatures",
    "HDF5Features",
    "ProceduralFeatures",
    "TSVFeatures",
    "write_hdf5",
    "write_tsv",
]
