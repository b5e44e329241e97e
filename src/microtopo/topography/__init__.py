"""Topography: mask-aware Gaussian smoothing, topography and enhanced topography maps."""

from ._gaussian import gaussian, masked_gaussian
from ._maps import DEFAULT_WINDOW_PX, MAP_NAMES, TopographyMaps, extract

__all__ = [
    "DEFAULT_WINDOW_PX",
    "MAP_NAMES",
    "TopographyMaps",
    "extract",
    "gaussian",
    "masked_gaussian",
]
