"""microtopo: extract, enhance and classify the micro-topography of 3D scans.

The public API is curated here and imported lazily (not even numpy is imported by
``import microtopo``), so the command line starts quickly and ``microtopo --help`` answers
at once.

>>> import microtopo
>>> cloud = microtopo.datasets.synthetic_scan(seed=0, n_points=20_000)   # doctest: +SKIP
>>> maps = microtopo.extract(cloud)                                      # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import (
    FileFormatError,
    InputError,
    MicrotopoError,
    MicrotopoIOError,
    MissingDependencyError,
    ResourceError,
)

_LAZY = {
    "GridSpec": "microtopo.types",
    "HeightMap": "microtopo.types",
    "Plane": "microtopo.types",
    "PointCloud": "microtopo.types",
    "Raster": "microtopo.types",
    "as_cloud": "microtopo.types",
    "read_points": "microtopo.io",
    "read_height_map": "microtopo.io",
    "read_surface": "microtopo.io",
    "write_points": "microtopo.io",
    "fit_plane": "microtopo.geometry",
    "estimate_spacing": "microtopo.raster",
    "rasterize": "microtopo.raster",
    "masked_gaussian": "microtopo.topography",
    "extract": "microtopo.topography",
    "TopographyMaps": "microtopo.topography",
    "block_features": "microtopo.features",
    "BlockFeatures": "microtopo.features",
    "evaluate": "microtopo.learn",
    "Evaluation": "microtopo.learn",
    "train": "microtopo.learn",
    "classify": "microtopo.learn",
    "load_model": "microtopo.learn",
    "Model": "microtopo.learn",
}
_SUBMODULES = {
    "datasets",
    "descriptors3d",
    "geometry",
    "io",
    "learn",
    "raster",
    "topography",
    "viz",
}

__all__ = [
    "BlockFeatures",
    "Evaluation",
    "FileFormatError",
    "GridSpec",
    "HeightMap",
    "InputError",
    "MicrotopoError",
    "MicrotopoIOError",
    "MissingDependencyError",
    "Model",
    "Plane",
    "PointCloud",
    "Raster",
    "ResourceError",
    "TopographyMaps",
    "__version__",
    "as_cloud",
    "block_features",
    "classify",
    "datasets",
    "descriptors3d",
    "estimate_spacing",
    "evaluate",
    "extract",
    "fit_plane",
    "geometry",
    "io",
    "learn",
    "load_model",
    "masked_gaussian",
    "raster",
    "rasterize",
    "read_height_map",
    "read_points",
    "read_surface",
    "topography",
    "train",
    "viz",
    "write_points",
]

if TYPE_CHECKING:
    from . import datasets, descriptors3d, geometry, io, learn, raster, topography, viz
    from .features import BlockFeatures, block_features
    from .geometry import fit_plane
    from .io import read_height_map, read_points, read_surface, write_points
    from .learn import Evaluation, Model, classify, evaluate, load_model, train
    from .raster import estimate_spacing, rasterize
    from .topography import TopographyMaps, extract, masked_gaussian
    from .types import GridSpec, HeightMap, Plane, PointCloud, Raster, as_cloud


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'microtopo' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
