"""8-bit renders of maps: colour maps, robust stretch, shaded relief.

Colour maps and stretches (documented in ``DESIGN.md``; NaN = transparent):

============== ============ =====================================================
map            colour map   stretch
============== ============ =====================================================
depth          ``cividis``  1st-99th percentile (deeper = brighter)
smoothed       ``cividis``  1st-99th percentile
topography     ``RdBu_r``   symmetric about 0 at the 99th percentile of abs(T);
                            red = valley (below the smoothed surface), blue = peak
valleys, peaks ``magma``    1st-99.5th percentile of the log map
count          ``gray``     0 to the 99th percentile
coverage       ``gray``     0 to 1
============== ============ =====================================================
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["STYLES", "hillshade", "render", "render_map", "write_png"]

#: name -> (colour map, stretch); stretch is "percentile", "symmetric", "count" or "unit".
STYLES: dict[str, tuple[str, str]] = {
    "depth": ("cividis", "percentile"),
    "smoothed": ("cividis", "percentile"),
    "topography": ("RdBu_r", "symmetric"),
    "valleys": ("magma", "percentile_high"),
    "peaks": ("magma", "percentile_high"),
    "valleys_raw": ("magma", "percentile_high"),
    "peaks_raw": ("magma", "percentile_high"),
    "valleys_smoothed": ("magma", "percentile_high"),
    "peaks_smoothed": ("magma", "percentile_high"),
    "count": ("gray", "count"),
    "coverage": ("gray", "unit"),
}


def limits_for(values: NDArray[Any], stretch: str) -> tuple[float, float]:
    """Display limits of ``values`` (finite ones) for a stretch of :data:`STYLES`."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return (0.0, 1.0)
    if stretch == "symmetric":
        hi = float(np.percentile(np.abs(finite), 99))
        lo = -hi
    elif stretch == "count":
        lo, hi = 0.0, float(np.percentile(finite, 99))
    elif stretch == "unit":
        lo, hi = 0.0, 1.0
    elif stretch == "percentile_high":
        lo, hi = (float(x) for x in np.percentile(finite, [1, 99.5]))
    else:
        lo, hi = (float(x) for x in np.percentile(finite, [1, 99]))
    if not hi > lo:
        hi = lo + 1.0
    return lo, hi


def render(
    values: NDArray[Any], *, cmap: str = "gray", limits: tuple[float, float] | None = None
) -> NDArray[np.uint8]:
    """RGBA uint8 image of shape (M, N, 4) of a 2D map; NaN pixels are transparent.

    Examples
    --------
    >>> import numpy as np
    >>> render(np.array([[0.0, 1.0], [np.nan, 0.5]]), limits=(0, 1))[1, 0]
    array([0, 0, 0, 0], dtype=uint8)
    """
    import matplotlib

    arr = np.asarray(values, dtype=np.float64)
    lo, hi = limits if limits is not None else limits_for(arr, "percentile")
    scaled = np.clip((arr - lo) / (hi - lo), 0.0, 1.0)
    rgba = matplotlib.colormaps[cmap](np.nan_to_num(scaled, nan=0.0), bytes=True)
    rgba[~np.isfinite(arr)] = 0
    return np.asarray(rgba, dtype=np.uint8)


def render_map(name: str, values: NDArray[Any]) -> NDArray[np.uint8]:
    """Render a map by its name with the colour map and stretch of :data:`STYLES`."""
    cmap, stretch = STYLES.get(name, ("gray", "percentile"))
    return render(values, cmap=cmap, limits=limits_for(np.asarray(values, float), stretch))


def hillshade(
    depth: NDArray[Any], resolution: float, *, azimuth: float = 315.0, altitude: float = 35.0
) -> NDArray[np.float64]:
    """Shaded relief in [0, 1] of a depth map lit from ``azimuth``/``altitude`` degrees.

    Height is minus the depth; NaN stays NaN. Azimuth is measured clockwise from the top of
    the image (the default lights from the top left, as cartographers do).
    """
    height = -np.asarray(depth, dtype=np.float64)
    gy, gx = np.gradient(height, resolution)  # gy along rows (down the image)
    az, alt = np.radians(azimuth), np.radians(altitude)
    # light direction in (x right, y up, z toward the viewer); image rows go down
    lx, ly, lz = np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)
    nx, ny, nz = -gx, gy, np.ones_like(gx)
    shade = (lx * nx + ly * ny + lz * nz) / np.sqrt(nx * nx + ny * ny + nz * nz)
    return np.asarray(np.clip(shade, 0.0, 1.0))


def write_png(path: str | os.PathLike[str], rgba: NDArray[np.uint8]) -> None:
    """Write an RGB(A) uint8 image as PNG (deterministic bytes: no time stamp)."""
    from PIL import Image

    mode = "RGBA" if rgba.shape[-1] == 4 else "RGB"
    Image.fromarray(np.ascontiguousarray(rgba), mode=mode).save(path, format="PNG")
