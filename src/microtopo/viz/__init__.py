"""Figures and 8-bit renders (matplotlib is imported only when used)."""

from ._overview import PANELS, multiscale_figure, overview_figure
from ._render import STYLES, hillshade, render, render_map, write_png

__all__ = [
    "PANELS",
    "STYLES",
    "hillshade",
    "multiscale_figure",
    "overview_figure",
    "render",
    "render_map",
    "write_png",
]
