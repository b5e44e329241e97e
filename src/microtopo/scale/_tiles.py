"""The topography chain on one tile with its halo, and the tile layout.

A tile of the output needs the depth map around it out to the *total* reach of the chained
filters. A filter's reach ``r`` (:func:`kernel_radius`) is, for the exact Gaussian
truncated at ``EXACT_TRUNCATE`` sigmas, its radius ``int(4 sigma + 0.5)`` pixels (scipy's
rule); for the recursive (Deriche) Gaussian, whose impulse response never ends,
``RECURSIVE_REACH_SIGMAS`` (10) sigmas, beyond which its weights hold 2e-8 of their sum
(measured on its impulse response, 1D; 4e-5 beyond 6 sigma, 4e-7 beyond 8). Then:

- G*M and G*D at a pixel read D within r;
- D^ and T = D - D^ therefore read D within r;
- G*Tv (and G*Tp) read T within r, hence D within **2r**.

So a tile computed on a window that extends ``halo = 2r`` pixels beyond it on each side
(clipped at the grid's border, where the filter's own zero padding then equals the
in-memory zero padding) gives the numbers of the whole map filtered at once: with the exact
filter *the same numbers* (each output pixel is the same weighted sum, in the same order,
of the same inputs); with the recursive one the same to the weights left out beyond the
reach, below the float32 resolution of the maps (measured: an 834 x 834 grid of a
paraboloid 100x its relief, tiles of 64 px, streamed = in memory bit for bit at 10 sigma,
1.8e-7 of the range at 8, 2.1e-6 at 6). Tiles may be smaller than the halo. So streamed,
tiled and Dask extractions use the in-memory default filter (``"auto"``) too.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..topography import DERIVED_MAPS, MAP_DTYPE, coverage_threshold, exact_radius

__all__ = [
    "CHAIN_MAPS",
    "Tile",
    "coverage_sample",
    "coverage_stride",
    "halo_pixels",
    "kernel_radius",
    "tiles",
]

#: The float32 maps a tile computation produces, in this order: those of extract.
CHAIN_MAPS: tuple[str, ...] = DERIVED_MAPS


#: Sigmas beyond which the recursive Gaussian's weights are left out of a tile's window.
RECURSIVE_REACH_SIGMAS = 10.0


def kernel_radius(sigma_px: float, method: str = "exact") -> int:
    """Reach in pixels of the Gaussian ``method`` (``"exact"`` or ``"recursive"``): the
    truncated filter's radius (``int(4 sigma + 0.5)``, as scipy), or
    :data:`RECURSIVE_REACH_SIGMAS` sigmas of the recursive one."""
    if method == "recursive":
        return math.ceil(RECURSIVE_REACH_SIGMAS * sigma_px)
    return exact_radius(sigma_px)


def halo_pixels(sigma_px: float, method: str = "exact") -> int:
    """Halo a tile needs for the whole chain D -> D^ -> T -> Tv -> G*Tv: twice the reach.

    Examples
    --------
    >>> kernel_radius(62 / 6), halo_pixels(62 / 6), halo_pixels(62 / 6, "recursive")
    (41, 82, 208)
    """
    return 2 * kernel_radius(sigma_px, method)


def coverage_stride(size: int) -> int:
    """Stride (in flat pixel index) of the coverage sample, as :func:`microtopo.extract`."""
    from ..topography import COVERAGE_SAMPLE

    return max(1, int(size) // COVERAGE_SAMPLE)


@dataclass(frozen=True)
class Tile:
    """Rows ``r0:r1`` and columns ``c0:c1`` of the grid."""

    r0: int
    r1: int
    c0: int
    c1: int

    @property
    def shape(self) -> tuple[int, int]:
        return (self.r1 - self.r0, self.c1 - self.c0)


def tiles(rows: int, cols: int, size: int) -> Iterator[Tile]:
    """Tiles of ``size`` x ``size`` pixels in row-major order (TIFF tile order)."""
    for r0 in range(0, rows, size):
        for c0 in range(0, cols, size):
            yield Tile(r0, min(rows, r0 + size), c0, min(cols, c0 + size))


#: Default for the most pixels of one window that the chain (or the coverage) filters at
#: once (``ScaleOptions.window_pixels``): about 64 bytes each, so 256 MB.
WINDOW_PIXELS = 4_000_000


def column_span(window_rows: int, cols: int, halo: int, size: int, budget: int) -> int:
    """Columns of output computed on one window of a tile row: all ``cols`` when the
    whole-width window of ``window_rows`` rows holds at most ``budget`` pixels, else the
    widest multiple of ``size`` (at least ``size``) whose window, ``2 halo`` columns
    wider, does. Wide windows filter fewer halo pixels per output pixel than ``size``-wide
    ones: the halo is ``2 x 208`` px at the default scale, so 1024-px windows filter 1.4x
    their columns, 2048-px ones 1.2x."""
    if window_rows * cols <= budget:
        return cols
    k = max(1, (budget // max(1, window_rows) - 2 * halo) // size)
    return min(cols, k * size)


def check_tile_size(tile_size: int) -> int:
    """Validated tile size: a whole multiple of 16 (TIFF tiles), at least 16."""
    if isinstance(tile_size, bool) or not isinstance(tile_size, int | np.integer):
        raise InputError(f"tile_size must be a whole number of pixels, got {tile_size!r}")
    if tile_size < 16 or tile_size % 16:
        raise InputError(
            f"tile_size must be a multiple of 16 pixels (TIFF tiles), at least 16; got {tile_size}"
        )
    return int(tile_size)


def coverage_sample(
    coverage: NDArray[np.float32],
    count: NDArray[np.integer],
    r0: int,
    c0: int,
    cols: int,
    stride: int,
) -> NDArray[np.float32]:
    """The coverage of the pixels of a tile (origin ``r0, c0``) that ``extract`` samples:
    flat index a multiple of ``stride``, with data."""
    rows_t, cols_t = coverage.shape
    if stride == 1:
        return coverage[count > 0].astype(MAP_DTYPE, copy=False)
    flat = (np.arange(r0, r0 + rows_t)[:, None] * cols) + np.arange(c0, c0 + cols_t)[None, :]
    pick = (flat % stride == 0) & (count > 0)
    return coverage[pick].astype(MAP_DTYPE, copy=False)


def threshold_of(
    samples: list[NDArray[np.float32]] | NDArray[np.float32], min_coverage: float
) -> float:
    """The coverage threshold of the whole grid from the samples of its tiles."""
    arr = np.concatenate(samples) if isinstance(samples, list) else np.asarray(samples)
    return coverage_threshold(arr, min_coverage)


def window_of(tile: Tile, halo: int, rows: int, cols: int) -> Tile:
    """The tile grown by ``halo`` on each side, clipped to the grid."""
    return Tile(
        max(0, tile.r0 - halo),
        min(rows, tile.r1 + halo),
        max(0, tile.c0 - halo),
        min(cols, tile.c1 + halo),
    )
