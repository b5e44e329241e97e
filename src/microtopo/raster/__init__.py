"""Rasterization: grids in the plane frame, point spacing, per-pixel aggregation."""

from ._rasterize import (
    AGGREGATES,
    PixelLayers,
    aggregate_layers,
    available_memory,
    grid_for,
    height_map_raster,
    point_pixels,
    rasterize,
    uv_bounds,
)
from ._spacing import estimate_spacing, mean_spacing, nn_distances

__all__ = [
    "AGGREGATES",
    "PixelLayers",
    "aggregate_layers",
    "available_memory",
    "estimate_spacing",
    "grid_for",
    "height_map_raster",
    "mean_spacing",
    "nn_distances",
    "point_pixels",
    "rasterize",
    "uv_bounds",
]
