"""Topography: mask-aware Gaussian smoothing, topography and enhanced topography maps."""

from ._fill import fill_depth, fill_gaps
from ._gaussian import auto_method, gaussian, masked_gaussian
from ._maps import DEFAULT_WINDOW_PX, MAP_NAMES, TopographyMaps, extract
from ._multiscale import DEFAULT_WINDOWS_PX, SCALE_MAPS, MultiScaleMaps, multiscale
from ._patches import PatchMaps, extract_patches

__all__ = [
    "DEFAULT_WINDOWS_PX",
    "DEFAULT_WINDOW_PX",
    "MAP_NAMES",
    "SCALE_MAPS",
    "MultiScaleMaps",
    "PatchMaps",
    "TopographyMaps",
    "auto_method",
    "extract",
    "extract_patches",
    "fill_depth",
    "fill_gaps",
    "gaussian",
    "masked_gaussian",
    "multiscale",
]
