"""The overview figure: the panels of the paper's Fig. 2."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ._render import STYLES, hillshade, limits_for

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..topography import TopographyMaps

__all__ = ["PANELS", "overview_figure"]

#: Panels :func:`overview_figure` can draw: "appearance" and "labels" besides map names.
PANELS = ("appearance", "labels", *STYLES)


def _draw(fig: Figure, ax: Axes, maps: TopographyMaps, name: str, extent: tuple) -> None:
    unit = maps.units or "units"
    shown: dict[str, Any] = {"interpolation": "antialiased", "extent": extent}
    if name == "appearance":
        if maps.raster.rgb is not None:
            alpha = np.where(maps.count > 0, 255, 0).astype(np.uint8)
            ax.imshow(np.dstack([maps.raster.rgb, alpha]), **shown)
            ax.set_title("appearance (mean colour)")
        else:
            ax.imshow(hillshade(maps.depth, maps.resolution), cmap="gray", vmin=0, vmax=1, **shown)
            ax.set_title("shaded relief")
        return
    if name == "labels":
        if maps.raster.labels is None:
            raise InputError("the cloud has no labels, so there is no labels panel to draw")
        labels = np.where(maps.raster.labels >= 0, maps.raster.labels, np.nan)
        ax.imshow(labels, cmap="viridis", vmin=0, vmax=1, **shown)
        ax.set_title("labels (yellow = engraving)")
        return
    values = maps.map(name)
    cmap, stretch = STYLES[name]
    lo, hi = limits_for(values, stretch)
    im = ax.imshow(values, cmap=cmap, vmin=lo, vmax=hi, **shown)
    titles = {
        "depth": f"depth D ({unit})",
        "topography": f"topography T = D - D^ ({unit}); red = valley",
        "valleys": "enhanced valleys Ev = log(Tv * G)",
        "peaks": "enhanced peaks Ep = log(Tp * G)",
    }
    ax.set_title(titles.get(name, name))
    fig.colorbar(im, ax=ax, shrink=0.8)


def overview_figure(
    maps: TopographyMaps,
    *,
    panels: Sequence[str] = ("appearance", "depth", "topography", "valleys"),
    dpi: int = 110,
) -> Figure:
    """A 2 x 2 figure of four panels, by default those of the paper's Fig. 2.

    Parameters
    ----------
    maps : TopographyMaps
    panels : four names
        Each one of :data:`PANELS`: ``"appearance"`` (mean colour, else shaded relief),
        ``"labels"``, or a map name (``"depth"``, ``"topography"``, ``"valleys"``, ...).
    dpi : int

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; save it with ``fig.savefig(path)``.
    """
    from matplotlib.figure import Figure

    if len(panels) != 4 or any(p not in PANELS for p in panels):
        raise InputError(f"panels must be four of {', '.join(PANELS)}; got {list(panels)}")
    grid = maps.grid
    unit = maps.units or "units"
    extent = (0.0, grid.cols * grid.resolution, 0.0, grid.rows * grid.resolution)
    aspect = grid.rows / max(grid.cols, 1)
    fig = Figure(figsize=(11, 11 * aspect * 0.92 + 0.8), dpi=dpi, layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    for ax, name in zip(axes.ravel(), panels, strict=True):
        _draw(fig, ax, maps, name, extent)
    for ax in axes[1]:
        ax.set_xlabel(f"e1 ({unit})")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"e2 ({unit})")
    fig.suptitle(
        f"{Path(maps.source).name if maps.source else 'point cloud'}: {maps.n_points:,} points, "
        f"{grid.rows} x {grid.cols} px at {grid.resolution:.4g} {unit}, "
        f"sigma {maps.sigma:.4g} {unit} (W = {maps.window_px:.0f} px)"
    )
    return fig
