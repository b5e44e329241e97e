"""Figures and 8-bit renders (matplotlib is imported only when used)."""

from ._overview import PANELS, multiscale_figure, overview_figure, save_figure
from ._render import (
    MULTIDIRECTIONAL,
    PREVIEW_MAX_SIDE,
    STYLES,
    hillshade,
    preview,
    preview_step,
    render,
    render_indexed,
    render_map,
    write_hillshade_png,
    write_map_png,
    write_png,
)

__all__ = [
    "MULTIDIRECTIONAL",
    "PANELS",
    "PREVIEW_MAX_SIDE",
    "STYLES",
    "hillshade",
    "multiscale_figure",
    "overview_figure",
    "preview",
    "preview_step",
    "render",
    "render_indexed",
    "render_map",
    "save_figure",
    "write_hillshade_png",
    "write_map_png",
    "write_png",
]
