"""The overview figure: the panels of the paper's Fig. 2."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ._render import STYLES, hillshade, limits_for, preview_step

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..topography import MultiScaleMaps, TopographyMaps

__all__ = ["PANELS", "multiscale_figure", "overview_figure", "save_figure"]

#: Panels :func:`overview_figure` can draw: "appearance" and "labels" besides map names.
PANELS = ("appearance", "labels", *(n for n in STYLES if n not in ("labels", "probability")))


#: Width of a panel's column, inches (the map and its colour bar).
PANEL_WIDTH = 5.55


def _panel_step(shape: tuple[int, ...], dpi: int) -> int:
    """The block size :func:`_block_mean` reduces a map of ``shape`` by for a panel at ``dpi``:
    the map comes out about as many pixels wide as the panel's column, so matplotlib
    resamples a map of about its own size (the cost of a panel no longer grows with the
    map: 1.4 s for the demo's four panels at 1278 px, 0.6 s at panel size, measured)."""
    return preview_step(shape, int(PANEL_WIDTH * dpi))


def _block_mean(
    values: ArrayLike, step: int, valid: NDArray[np.bool_] | None = None
) -> NDArray[np.float32]:
    """Mean of the finite values of each ``step x step`` block of a 2D map (or of each
    channel of an (M, N, C) image), NaN for a block without any: the decimation of a
    figure's panels, which keeps every pixel's contribution (a stride would alias the
    empty pixels between points into speckle). ``valid`` (M, N) leaves out the pixels it
    is False at as well (a colour image's pixels without points).

    Examples
    --------
    >>> import numpy as np
    >>> _block_mean(np.array([[1.0, 3.0, np.nan], [np.nan, 5.0, np.nan]]), 2).tolist()
    [[3.0, nan]]
    """
    arr = np.asarray(values)
    if arr.ndim == 3:  # channel by channel: the temporaries stay 2D float32
        return np.dstack([_block_mean(arr[..., k], step, valid) for k in range(arr.shape[2])])
    v = arr.astype(np.float32, copy=False)
    ok = np.isfinite(v) if valid is None else valid & np.isfinite(v)
    if step == 1:
        return np.where(ok, v, np.float32(np.nan))
    rows, cols = v.shape
    pad = ((0, -rows % step), (0, -cols % step))
    v = np.pad(np.where(ok, v, np.float32(0.0)), pad)
    ok = np.pad(ok, pad)
    shape = (v.shape[0] // step, step, v.shape[1] // step, step)
    total = v.reshape(shape).sum(axis=(1, 3), dtype=np.float32)
    n = ok.reshape(shape).sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, total / n, np.float32(np.nan)).astype(np.float32)


def _draw(
    fig: Figure, ax: Axes, maps: TopographyMaps, name: str, extent: tuple, title: str = ""
) -> None:
    unit = maps.units or "units"
    shown: dict[str, Any] = {"interpolation": "antialiased", "extent": extent}
    step = _panel_step(maps.depth.shape, int(fig.dpi))

    def small(values: Any) -> Any:
        return _block_mean(values, step)

    if name == "appearance":
        if maps.raster.rgb is not None:
            rgb = _block_mean(maps.raster.rgb, step, valid=maps.count > 0)
            alpha = np.isfinite(rgb[..., 0])
            rgba = np.dstack([np.nan_to_num(rgb).round().astype(np.uint8), alpha * np.uint8(255)])
            ax.imshow(rgba, **shown)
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
    fig.colorbar(im, cax=ax.inset_axes((1.04, 0.0, 0.045, 1.0)))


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
    >>> fig = multiscale_figure(ms)
    >>> len(fig.axes), sum(len(ax.child_axes) for ax in fig.axes)  # panels, colour bars
    (3, 2)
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
    """A figure of ``nrows x ncols`` map panels sharing their axes, labelled in cloud units.

    The margins are fixed (in inches, room for the titles, the colour bars beside each
    panel and the tick labels), not found by a layout engine: matplotlib's constrained
    layout drew the figure again to measure it, a third of the figure's time (measured).
    """
    from matplotlib.figure import Figure

    grid, unit = maps.grid, maps.units or "units"
    aspect = grid.rows / max(grid.cols, 1)
    bar, left, right, top, bottom, gap = 1.15, 0.7, 0.1, 0.75, 0.55, 0.5  # inches
    panel = PANEL_WIDTH - bar  # the map's width; the colour bar and its labels beside it
    width = left + ncols * PANEL_WIDTH + right
    height = top + nrows * panel * aspect + (nrows - 1) * gap + bottom
    fig = Figure(figsize=(width, height), dpi=dpi)
    fig.subplots_adjust(
        left=left / width,
        right=1.0 - (bar + right) / width,
        bottom=bottom / height,
        top=1.0 - top / height,
        wspace=bar / panel,
        hspace=gap / (panel * aspect),
    )
    axes = np.asarray(fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False))
    for ax in axes[-1]:
        ax.set_xlabel(f"e1 ({unit})")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"e2 ({unit})")
    return fig, axes
