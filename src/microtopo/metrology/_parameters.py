"""ISO 25178-2 areal parameters of a whole surface."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..features import height_parameters
from . import _kernels

__all__ = ["PARAMETERS", "areal_parameters"]

#: name -> (family, unit: "length", "1" (dimensionless) or "%", definition).
PARAMETERS: dict[str, tuple[str, str, str]] = {
    "Sa": ("height", "length", "arithmetic mean height: mean |z|"),
    "Sq": ("height", "length", "root mean square height: sqrt(mean z^2)"),
    "Ssk": ("height", "1", "skewness: mean z^3 / Sq^3"),
    "Sku": ("height", "1", "kurtosis: mean z^4 / Sq^4"),
    "Sp": ("height", "length", "maximum peak height: max z"),
    "Sv": ("height", "length", "maximum pit height: -min z"),
    "Sz": ("height", "length", "maximum height: Sp + Sv"),
    "Sdq": (
        "hybrid",
        "1",
        "root mean square gradient: sqrt(mean (dz/dx)^2 + mean (dz/dy)^2), forward "
        "differences between measured neighbours",
    ),
    "Sdr": (
        "hybrid",
        "%",
        "developed interfacial area ratio: (surface area / projected area - 1) x 100, over the "
        "cells with four measured corners, each cell the mean of its two triangulations "
        "(ISO 25178-2:2021 eq. D.15)",
    ),
    "Sal": (
        "spatial",
        "length",
        "autocorrelation length: the shortest lag at which the autocorrelation falls to s "
        "(0.2) of its value at zero lag",
    ),
    "Str": (
        "spatial",
        "1",
        "texture aspect ratio: Sal over the longest such lag (NaN when the autocorrelation "
        "does not fall to s within half the map in some direction)",
    ),
}
#: Directions searched for the decay of the autocorrelation (over a half turn: it is
#: point-symmetric).
ACF_DIRECTIONS = 360
#: First lag range of the autocorrelation, as a fraction of each side (widened to one
#: half when the decay is not found within it).
ACF_FIRST_RANGE = 1 / 8


def areal_parameters(
    surface: ArrayLike,
    *,
    pixel_size: float,
    units: str | None = None,
    s: float = 0.2,
) -> dict[str, Any]:
    """ISO 25178-2 areal parameters of a scale-limited surface of heights.

    Parameters
    ----------
    surface : ndarray of shape (rows, cols)
        Heights, upward positive (an S-L surface such as ``TopographyMaps.sl_surface``);
        NaN where not measured. The heights are taken about their mean, as ISO does.
    pixel_size : float
        Side of a (square) pixel, in the unit of the heights.
    units : str, optional
        Recorded only (``"unit"`` of the result).
    s : float
        Threshold of the autocorrelation for Sal and Str (ISO 25178-3 default 0.2).

    Returns
    -------
    dict
        Every name of :data:`PARAMETERS` -> float (lengths in the unit of the heights,
        Sdr in %), plus ``n_measured`` and ``unit``.

    Examples
    --------
    >>> import math
    >>> import numpy as np
    >>> x = np.arange(400) * 0.5
    >>> z = np.tile(np.sin(2 * np.pi * x / 20.0), (300, 1))   # waves of 20 along x
    >>> p = areal_parameters(z, pixel_size=0.5)
    >>> round(p["Sa"], 2), round(p["Sq"], 3), round(p["Sdq"], 3)   # 2/pi, 1/sqrt 2, 2 pi/20/sqrt 2
    (0.64, 0.707, 0.222)
    >>> math.isnan(p["Str"])   # a lay: no decay along it
    True
    """
    z = np.asarray(surface)
    if z.ndim != 2 or min(z.shape) < 2 or z.dtype.kind not in "iuf":
        raise InputError(
            f"surface must be a numeric 2D array of at least 2 x 2 pixels, got shape {z.shape}"
        )
    if not (math.isfinite(pixel_size) and pixel_size > 0):
        raise InputError(f"pixel_size must be a finite length > 0, got {pixel_size!r}")
    if not 0 < s < 1:
        raise InputError(f"s must be within (0, 1), got {s}")
    if z.dtype.kind != "f":
        z = z.astype(np.float64)
    measured = np.isfinite(z)
    n = int(np.count_nonzero(measured))
    if n < 4:
        raise InputError(f"the surface has {n} measured pixels; the parameters need at least 4")
    out: dict[str, Any] = {}
    out.update(height_parameters(z))
    sums = np.empty((z.shape[0], 6), dtype=np.float64)
    _kernels.gradient_sums(z, float(pixel_size), sums)
    gx, nx, gy, ny, area, cells = sums.sum(axis=0)
    slope2 = (gx / nx if nx else math.nan) + (gy / ny if ny else math.nan)
    out["Sdq"] = math.sqrt(slope2)
    out["Sdr"] = (area / (cells * pixel_size**2) - 1.0) * 100.0 if cells else math.nan
    mean = float(np.mean(z, where=measured))
    out["Sal"], out["Str"] = _spatial(z, mean, measured, n == z.size, float(pixel_size), s)
    out["n_measured"] = n
    out["unit"] = units
    return out


def _spatial(
    z: NDArray[np.floating],
    mean: float,
    measured: NDArray[np.bool_],
    full: bool,
    pixel_size: float,
    s: float,
) -> tuple[float, float]:
    """Sal and Str from the linear (zero-padded) autocorrelation, normalised by the number
    of measured pixel pairs at each lag (the unbiased estimator)."""
    centred = np.where(measured, z - mean, 0.0).astype(np.float32)
    mask = None if full else measured.astype(np.float32)
    rows, cols = z.shape
    for fraction in (ACF_FIRST_RANGE, 0.5):
        lr = max(2, min(rows // 2, math.ceil(rows * fraction)))
        lc = max(2, min(cols // 2, math.ceil(cols * fraction)))
        acf = _acf(centred, mask, lr, lc)
        lengths = _decay_lengths(acf, lr, lc, s)
        if np.isfinite(lengths).all() or fraction == 0.5:
            break
    if not np.isfinite(lengths).any():
        return math.nan, math.nan
    sal = float(np.nanmin(lengths)) * pixel_size
    longest = float(np.max(lengths)) * pixel_size  # inf where a direction does not decay
    return sal, sal / longest if math.isfinite(longest) else math.nan


def _acf(
    centred: NDArray[np.float32], mask: NDArray[np.float32] | None, lr: int, lc: int
) -> NDArray[np.float64]:
    """Autocorrelation for lags |t_row| < lr, |t_col| < lc; zero lag at (lr - 1, lc - 1)."""
    import scipy.fft as sfft

    rows, cols = centred.shape
    shape = (sfft.next_fast_len(rows + lr, real=True), sfft.next_fast_len(cols + lc, real=True))

    def auto(a: NDArray[np.float32]) -> NDArray[np.float64]:
        f = sfft.rfft2(a, s=shape, workers=-1)
        f *= f.conj()
        full = sfft.irfft2(f, s=shape, workers=-1)
        idx_r = np.r_[-(lr - 1) : lr] % shape[0]
        idx_c = np.r_[-(lc - 1) : lc] % shape[1]
        return np.asarray(full[np.ix_(idx_r, idx_c)], dtype=np.float64)

    raw = auto(centred)
    if mask is None:
        pairs = np.outer(rows - np.abs(np.r_[-(lr - 1) : lr]), cols - np.abs(np.r_[-(lc - 1) : lc]))
    else:
        pairs = np.rint(auto(mask))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(pairs > 0.5, raw / np.maximum(pairs, 1.0), np.nan)


def _decay_lengths(acf: NDArray[np.float64], lr: int, lc: int, s: float) -> NDArray[np.float64]:
    """Per direction (over a half turn), the lag in pixels at which ``acf`` first falls to
    ``s`` times its zero-lag value (linear interpolation between samples a quarter pixel
    apart); inf where it does not within the lag range."""
    from scipy.ndimage import map_coordinates

    threshold = s * acf[lr - 1, lc - 1]
    theta = np.arange(ACF_DIRECTIONS) * (np.pi / ACF_DIRECTIONS)
    reach = np.minimum(
        (lr - 1) / np.maximum(np.abs(np.sin(theta)), 1e-12),
        (lc - 1) / np.maximum(np.abs(np.cos(theta)), 1e-12),
    )
    step = 0.25
    radii = np.arange(0.0, float(reach.max()) + step, step)
    rr = (lr - 1) - radii[None, :] * np.sin(theta)[:, None]
    cc = (lc - 1) + radii[None, :] * np.cos(theta)[:, None]
    values = map_coordinates(np.nan_to_num(acf, nan=np.inf), [rr, cc], order=1, cval=np.inf)
    values = values.reshape(theta.size, radii.size)
    inside = radii[None, :] <= reach[:, None]
    below = (values <= threshold) & inside
    first = np.argmax(below, axis=1)
    found = below[np.arange(theta.size), first]
    k = np.maximum(first, 1)
    v0 = values[np.arange(theta.size), k - 1]
    v1 = values[np.arange(theta.size), k]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(v0 > v1, (v0 - threshold) / (v0 - v1), 0.0)
    lengths = radii[k - 1] + np.clip(frac, 0.0, 1.0) * step
    return np.where(found, lengths, np.inf)
