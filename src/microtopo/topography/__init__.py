"""Topography: mask-aware Gaussian smoothing, topography and enhanced topography maps."""

from ._fill import fill_depth, fill_gaps
from ._gaussian import auto_method, exact_radius, gaussian, masked_gaussian
from ._maps import (
    COVERAGE_SAMPLE,
    DERIVED_MAPS,
    MAP_DTYPE,
    MAP_NAMES,
    TopographyMaps,
    coverage_map,
    coverage_threshold,
    extract,
    extract_with,
    finish_maps,
    kernels_cached,
    maps_from_raster,
    maps_metadata,
)
from ._multiscale import SCALE_MAPS, MultiScaleMaps, multiscale, multiscale_with
from ._options import (
    DEFAULT_WINDOW_PX,
    DEFAULT_WINDOWS_PX,
    WINDOW_SIGMAS,
    ExtractOptions,
    Parameters,
    method_for,
    resolve,
    spacing_source,
)
from ._patches import PatchMaps, extract_patches, patches_with

__all__ = [
    "COVERAGE_SAMPLE",
    "DEFAULT_WINDOWS_PX",
    "DEFAULT_WINDOW_PX",
    "DERIVED_MAPS",
    "MAP_DTYPE",
    "MAP_NAMES",
    "SCALE_MAPS",
    "WINDOW_SIGMAS",
    "ExtractOptions",
    "MultiScaleMaps",
    "Parameters",
    "PatchMaps",
    "TopographyMaps",
    "auto_method",
    "coverage_map",
    "coverage_threshold",
    "exact_radius",
    "extract",
    "extract_patches",
    "extract_with",
    "fill_depth",
    "fill_gaps",
    "finish_maps",
    "gaussian",
    "kernels_cached",
    "maps_from_raster",
    "maps_metadata",
    "masked_gaussian",
    "method_for",
    "multiscale",
    "multiscale_with",
    "patches_with",
    "resolve",
    "spacing_source",
]
