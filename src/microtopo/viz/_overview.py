"""The overview figure: the panels of the paper's Fig. 2."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ._render import STYLES, hillshade, limits_for, preview_step

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..topography import MultiScaleMaps, TopographyMaps

__all__ = ["PANELS", "multiscale_figure", "overview_figure", "save_figure"]

#: Panels :func:`overview_figure` can draw: "appearance" and "labels" besides map names.
PANELS = ("appearance", "labels", *(n for n in STYLES if n not in ("labels", "probability")))


#: Longest side, in pixels, of the maps a panel draws (over three times a panel's pixels
#: at the default size and dpi, so matplotlib's antialiasing still averages away the
#: empty pixels between points): larger maps are decimated first, so drawing a 12 M-pixel
#: map costs about what a 4 M-pixel one does.
FIGURE_MAX_SIDE = 2048


def _draw(
    fig: Figure, ax: Axes, maps: TopographyMaps, name: str, extent: tuple, title: str = ""
) -> None:
    unit = maps.units or "units"
    shown: dict[str, Any] = {"interpolation": "antialiased", "extent": extent}
    step = preview_step(maps.depth.shape, FIGURE_MAX_SIDE)

    def small(values: Any) -> Any:
        return values[::step, ::step]

    if name == "appearance":
        if maps.raster.rgb is not None:
            alpha = np.where(small(maps.count) > 0, 255, 0).astype(np.uint8)
            ax.imshow(np.dstack([small(maps.raster.rgb), alpha]), **shown)
            ax.set_title("appearance (mean colour)")
        else:
            relief = hillshade(
                -small(maps.depth), maps.resolution * step, azimuths=(315.0,), altitude=35.0
            )
            ax.imshow(relief, cmap="gray", vmin=0, vmax=1, **shown)
            ax.set_title("shaded relief")
        return
    if name == "labels":
        if maps.raster.labels is None:
            raise InputError("the cloud has no labels, so there is no labels panel to draw")
        labels = small(maps.raster.labels)
        ax.imshow(np.where(labels >= 0, labels, np.nan), cmap="viridis", vmin=0, vmax=1, **shown)
        ax.set_title("labels (yellow = engraving)")
        return
    values = small(maps.map(name))
    cmap, stretch = STYLES[name]
    lo, hi = limits_for(values, stretch)
    im = ax.imshow(values, cmap=cmap, vmin=lo, vmax=hi, **shown)
    titles = {
        "depth": f"depth D ({unit})",
        "topography": f"topography T = D - D^ ({unit}); red = valley",
        "valleys": "enhanced valleys Ev = log(Tv * G)",
        "peaks": "enhanced peaks Ep = log(Tp * G)",
    }
    ax.set_title(title or titles.get(name, name))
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
    if len(panels) != 4 or any(p not in PANELS for p in panels):
        raise InputError(f"panels must be four of {', '.join(PANELS)}; got {list(panels)}")
    fig, axes = _panel_grid(maps, 2, 2, dpi)
    extent = _extent(maps)
    for ax, name in zip(axes.ravel(), panels, strict=True):
        _draw(fig, ax, maps, name, extent)
    fig.suptitle(
        f"{_title(maps)}, sigma {maps.sigma:.4g} {maps.units or 'units'} "
        f"(W = {maps.window_px:.0f} px)"
    )
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> None:
    """Save a figure as PNG: zlib level 1 (as every PNG microtopo writes), no time stamp."""
    fig.savefig(path, metadata={"Software": None}, pil_kwargs={"compress_level": 1})


def multiscale_figure(maps: MultiScaleMaps, *, dpi: int = 110) -> Figure:
    """The appearance (or shaded relief) and the enhanced valleys Ev at every scale.

    Parameters
    ----------
    maps : MultiScaleMaps
    dpi : int

    Returns
    -------
    matplotlib.figure.Figure
        Panels in rows of three, finest scale first; not attached to pyplot.

    Examples
    --------
    >>> import numpy as np
    >>> from microtopo.topography import multiscale
    >>> g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
    >>> ms = multiscale(np.c_[g, 0.02 * np.sin(4 * g[:, 0])], resolution=0.1, sigmas=[0.3, 0.6])
    >>> len(multiscale_figure(ms).axes)  # three panels and two colour bars
    5
    """
    n = maps.n_scales + 1
    ncols = min(n, 3)
    fig, axes = _panel_grid(maps, -(-n // ncols), ncols, dpi)
    extent = _extent(maps)
    unit = maps.units or "units"
    flat = axes.ravel()
    _draw(fig, flat[0], maps.scale(0), "appearance", extent)
    for k in range(maps.n_scales):
        title = f"valleys Ev, sigma {maps.sigmas[k]:.4g} {unit} (W = {maps.windows_px[k]:.0f} px)"
        _draw(fig, flat[k + 1], maps.scale(k), "valleys", extent, title)
    for ax in flat[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{_title(maps)}, {maps.n_scales} scales")
    return fig


def _extent(maps: TopographyMaps | MultiScaleMaps) -> tuple[float, float, float, float]:
    grid = maps.grid
    return (0.0, grid.cols * grid.resolution, 0.0, grid.rows * grid.resolution)


def _title(maps: TopographyMaps | MultiScaleMaps) -> str:
    grid, unit = maps.grid, maps.units or "units"
    return (
        f"{Path(maps.source).name if maps.source else 'point cloud'}: {maps.n_points:,} points, "
        f"{grid.rows} x {grid.cols} px at {grid.resolution:.4g} {unit}"
    )


def _panel_grid(
    maps: TopographyMaps | MultiScaleMaps, nrows: int, ncols: int, dpi: int
) -> tuple[Figure, Any]:
    """A figure of ``nrows x ncols`` map panels sharing their axes, labelled in cloud units."""
    from matplotlib.figure import Figure

    grid, unit = maps.grid, maps.units or "units"
    aspect = grid.rows / max(grid.cols, 1)
    width = 5.5 * ncols
    fig = Figure(
        figsize=(width, width / ncols * nrows * aspect * 0.92 + 0.8), dpi=dpi, layout="constrained"
    )
    axes = np.asarray(fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False))
    for ax in axes[-1]:
        ax.set_xlabel(f"e1 ({unit})")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"e2 ({unit})")
    return fig, axes
