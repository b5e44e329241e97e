"""The overview figure: the panels of the paper's Fig. 2."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ._render import STYLES, hillshade, limits_for

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..topography import TopographyMaps

__all__ = ["overview_figure"]


def overview_figure(maps: TopographyMaps, *, dpi: int = 110) -> Figure:
    """A 2 x 2 figure: appearance (colour, else shaded relief), depth, topography, valleys.

    Returns a :class:`matplotlib.figure.Figure` (not attached to pyplot); save it with
    ``fig.savefig(path)``.
    """
    from matplotlib.figure import Figure

    grid = maps.grid
    unit = maps.units or "units"
    extent = (0.0, grid.cols * grid.resolution, 0.0, grid.rows * grid.resolution)
    aspect = grid.rows / max(grid.cols, 1)
    fig = Figure(figsize=(11, 11 * aspect * 0.92 + 0.8), dpi=dpi, layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    if maps.raster.rgb is not None:
        rgba = np.dstack([maps.raster.rgb, np.where(maps.count > 0, 255, 0).astype(np.uint8)])
        axes[0, 0].imshow(rgba, extent=extent, interpolation="antialiased")
        axes[0, 0].set_title("appearance (mean colour)")
    else:
        axes[0, 0].imshow(
            hillshade(maps.depth, grid.resolution), cmap="gray", vmin=0, vmax=1,
            extent=extent, interpolation="antialiased",
        )
        axes[0, 0].set_title("shaded relief")
    panels: list[tuple[Any, str, str]] = [
        (axes[0, 1], "depth", f"depth D ({unit})"),
        (axes[1, 0], "topography", f"topography T = D - D^ ({unit}); red = valley"),
        (axes[1, 1], "valleys", "enhanced valleys Ev = log(Tv * G)"),
    ]
    for ax, name, title in panels:
        values = maps.map(name)
        cmap, stretch = STYLES[name]
        lo, hi = limits_for(values, stretch)
        im = ax.imshow(values, cmap=cmap, vmin=lo, vmax=hi, extent=extent, interpolation="antialiased")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, shrink=0.8)
    for ax in axes[1]:
        ax.set_xlabel(f"e1 ({unit})")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"e2 ({unit})")
    fig.suptitle(
        f"{maps.source or 'point cloud'}: {maps.n_points:,} points, "
        f"{grid.rows} x {grid.cols} px at {grid.resolution:.4g} {unit}, "
        f"sigma {maps.sigma:.4g} {unit} (W = {maps.window_px:.0f} px)"
    )
    return fig
