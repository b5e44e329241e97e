"""Rasterization: grids in the plane frame, point spacing, per-pixel aggregation."""

from ._rasterize import AGGREGATES, available_memory, grid_for, height_map_raster, rasterize
from ._spacing import estimate_spacing

__all__ = [
    "AGGREGATES",
    "available_memory",
    "estimate_spacing",
    "grid_for",
    "height_map_raster",
    "rasterize",
]
