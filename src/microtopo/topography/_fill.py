"""Gap filling of the maps (``--fill``).

A depth map of a point cloud is speckled with empty pixels where no point fell (about a
third of the pixels at the default resolution of one point per pixel); DEM tools then show
holes and their slopes break at every one. :func:`fill_gaps` fills the scattered ones by
normalised convolution within a bounded radius and leaves large holes alone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["fill_depth", "fill_gaps"]
#: How much more of the Gaussian weight than an empty pixel on the straight edge of a large
#: hole sees (the half-plane beyond its own row) an empty pixel needs on pixels with data
#: for :func:`fill_gaps` to fill it: speckle is filled, large holes do not grow.
FILL_MARGIN = 0.05


def fill_gaps(values: ArrayLike, radius: int) -> NDArray[np.float32]:
    """Fill the scattered empty (NaN) pixels of a map, never across large holes.

    Each empty pixel takes the Gaussian-weighted mean (sigma = ``radius`` / 2, truncated at
    ``radius`` pixels) of the pixels with data around it, where those hold more of the
    weight than an empty pixel on the straight edge of a large hole sees (that pixel sees
    the half-plane beyond its own row: 30 % of the weight at ``radius`` 2, just under
    half at large radii), by :data:`FILL_MARGIN`. So isolated empty pixels and gaps
    narrower than about ``radius`` are filled, while a hole wider than that keeps its
    empty interior and its straight edges do not move (its corners round off by a
    pixel). Pixels with data are returned unchanged.

    Parameters
    ----------
    values : ndarray of shape (rows, cols)
        The map, NaN where empty.
    radius : int
        Largest distance, in pixels, a value is carried (>= 1).

    Returns
    -------
    ndarray of the same shape (float64 for a float64 map, else float32)

    Examples
    --------
    >>> import numpy as np
    >>> z = np.arange(36, dtype=float).reshape(6, 6)
    >>> z[2, 3] = np.nan  # one empty pixel on a plane: filled exactly
    >>> round(float(fill_gaps(z, 2)[2, 3]), 6)
    15.0
    >>> hole = np.ones((40, 40)); hole[10:30, 10:30] = np.nan  # a 20 px hole stays,
    >>> int(np.isnan(fill_gaps(hole, 2)).sum())  # all but its 4 corner pixels
    396
    """
    from scipy.ndimage import gaussian_filter

    if isinstance(radius, bool) or not isinstance(radius, int | np.integer) or radius < 1:
        raise InputError(f"the fill radius must be a whole number of pixels >= 1, got {radius!r}")
    arr = np.asarray(values)
    arr = arr.astype(np.float64 if arr.dtype == np.float64 else np.float32, copy=False)
    if arr.ndim != 2:
        raise InputError(f"fill_gaps takes a 2D map, got shape {arr.shape}")
    empty = np.isnan(arr)
    out = arr.copy()
    if not empty.any() or empty.all():
        return out
    sigma = radius / 2.0
    # the kernel sums to 1, so ``mass`` is the fraction of the weight on pixels with data
    # (beyond the border the edge pixels repeat, for the mask and the values alike)
    kw = {"sigma": sigma, "truncate": radius / sigma, "mode": "nearest"}
    mass = gaussian_filter((~empty).astype(np.float32), **kw)
    total = gaussian_filter(np.where(empty, 0, arr), **kw)
    x = np.arange(-radius, radius + 1)
    profile = np.exp(-0.5 * (x / sigma) ** 2)
    edge = float(profile[x < 0].sum() / profile.sum())  # the half-plane beyond the row
    fill = empty & (mass >= edge + FILL_MARGIN)
    out[fill] = total[fill] / mass[fill]
    return out


def fill_depth(
    depth: NDArray[np.floating],
    smoothed: NDArray[np.floating],
    topography: NDArray[np.floating],
    radius: int,
) -> tuple[NDArray[np.floating], NDArray[np.float32], int]:
    """The depth map with its scattered gaps filled (:func:`fill_gaps`), the topography
    with the same pixels filled (``T = D - D^`` there, as
    :func:`~microtopo.topography.finish_maps` makes it; the others unchanged; ``smoothed`` and
    ``topography`` may be (scales, rows, cols) stacks) and the number of pixels filled.
    Inputs are not modified.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.zeros((8, 8)); d[4, 4] = np.nan
    >>> t = np.where(np.isnan(d), np.nan, 1.0)
    >>> filled, topo, n = fill_depth(d, np.full((8, 8), -1.0), t, 2)
    >>> float(filled[4, 4]), float(topo[4, 4]), n
    (0.0, 1.0, 1)
    """
    filled = fill_gaps(depth, radius)
    new = np.isnan(depth) & ~np.isnan(filled)
    topo = np.array(topography, dtype=np.float32)
    topo[..., new] = filled[new] - smoothed[..., new]  # every band of a multi-scale stack
    return filled, topo, int(new.sum())
