"""Rasterization: grids in the plane frame, point spacing, per-pixel aggregation."""

from ._rasterize import (
    AGGREGATES,
    aggregate_pixels,
    available_memory,
    grid_for,
    height_map_raster,
    majority_labels,
    mean_rgb,
    point_pixels,
    rasterize,
    uv_bounds,
)
from ._spacing import estimate_spacing, mean_spacing, nn_distances

__all__ = [
    "AGGREGATES",
    "aggregate_pixels",
    "available_memory",
    "estimate_spacing",
    "grid_for",
    "height_map_raster",
    "majority_labels",
    "mean_rgb",
    "mean_spacing",
    "nn_distances",
    "point_pixels",
    "rasterize",
    "uv_bounds",
]
