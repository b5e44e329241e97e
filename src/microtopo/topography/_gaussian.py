"""Gaussian smoothing with zero padding, and its mask-aware (normalised) form."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import in_bands, threads
from ..errors import InputError
from ..types import GAUSSIAN_METHODS, GaussianMethod
from . import _kernels

__all__ = [
    "EXACT_HEIGHT_MAP_PIXELS",
    "RECURSIVE_MIN_SIGMA",
    "GaussianMethod",
    "auto_method",
    "gaussian",
    "masked_gaussian",
]


#: Below this sigma (pixels) ``"auto"`` uses the exact filter: its kernel is short anyway,
#: and the recursive approximation loses accuracy on so few samples.
RECURSIVE_MIN_SIGMA = 3.0
#: Height maps of at most this many pixels are filtered exactly by ``"auto"``: their form
#: can be hundreds of times their S-L surface (polished silicon: 700 times), and the
#: recursive kernel's shape error (5e-4 of its peak, relatively large in the tail that
#: the normalised convolution sees near borders and holes) then shows in T: correlation
#: 0.99927 with the ISO filter on mnt-2, 1 - 1e-10 exact. The exact filter runs by FFT,
#: 2-4 times the recursive cost at these sizes; beyond them the recursive one keeps the
#: cost flat (a 4000 x 4000 map: 0.1 against 1 s per filter).
EXACT_HEIGHT_MAP_PIXELS = 1 << 22
#: The exact filter truncates the kernel at this many sigmas (scipy's default).
EXACT_TRUNCATE = 4.0
#: Kernels of more than this half-width (pixels) are applied by FFT (same result; the
#: direct filter's cost grows with the kernel, the FFT's does not: measured crossover).
FFT_MIN_RADIUS = 24

# Deriche (1993): g(x) ~ exp(-x^2 / 2) for x >= 0 as two damped cosines (max error 5.2e-4).
_A0, _A1, _B0, _B1 = 1.6800, 3.7350, 1.7830, 1.7230
_C0, _C1, _W0, _W1 = -0.6803, -0.2598, 0.6318, 1.9970


def iir_coefficients(sigma: float) -> NDArray[np.float64]:
    """Poles and weights of the recursive filter for ``sigma`` pixels (see ``_kernels``)."""
    z = np.exp(np.array([complex(-_B0, _W0), complex(-_B1, _W1)]) / sigma)
    c = np.array([complex(_A0, -_A1), complex(_C0, -_C1)])
    d = c * z
    total = float(np.real(np.sum(c * (1 + z) / (1 - z))))  # sum of g over all integers
    return np.array(
        [
            z[0].real,
            z[0].imag,
            c[0].real,
            c[0].imag,
            d[0].real,
            d[0].imag,
            z[1].real,
            z[1].imag,
            c[1].real,
            c[1].imag,
            d[1].real,
            d[1].imag,
            1.0 / total,
        ]
    )


def exact_weights(sigma: float) -> NDArray[np.float64]:
    """The "exact" filter's kernel: the Gaussian sampled on the integers within
    ``EXACT_TRUNCATE`` sigmas (radius rounded as scipy's), summing to 1.

    >>> w = exact_weights(1.0)
    >>> w.size, round(float(w.sum()), 12)
    (9, 1.0)
    """
    radius = int(EXACT_TRUNCATE * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    phi = np.exp(-0.5 * (x / float(sigma)) ** 2)
    return phi / phi.sum()


def _resolve(sigma: float, method: str) -> str:
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f"sigma must be a finite number of pixels > 0, got {sigma}")
    if method not in GAUSSIAN_METHODS:
        choices = ", ".join(map(repr, GAUSSIAN_METHODS))
        raise InputError(f"method must be one of {choices}; got {method!r}")
    return auto_method(sigma) if method == "auto" else method


def auto_method(sigma: float, *, height_map_pixels: int | None = None) -> str:
    """The filter ``"auto"`` stands for: ``"exact"`` below :data:`RECURSIVE_MIN_SIGMA`
    pixels and for height maps of up to :data:`EXACT_HEIGHT_MAP_PIXELS` pixels
    (``height_map_pixels``), ``"recursive"`` otherwise.

    Examples
    --------
    >>> auto_method(2.0), auto_method(10.0), auto_method(10.0, height_map_pixels=960 * 1280)
    ('exact', 'recursive', 'exact')
    """
    if sigma < RECURSIVE_MIN_SIGMA:
        return "exact"
    if height_map_pixels is not None and height_map_pixels <= EXACT_HEIGHT_MAP_PIXELS:
        return "exact"
    return "recursive"


def gaussian(
    image: ArrayLike,
    sigma: float,
    *,
    method: GaussianMethod = "auto",
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Separable Gaussian smoothing of a 2D image, zero outside the image.

    Parameters
    ----------
    image : ndarray of shape (M, N)
        NaN pixels count as zero (see :func:`masked_gaussian` for normalised smoothing).
    sigma : float
        Standard deviation in pixels.
    method : {"auto", "recursive", "exact"}
        ``"recursive"``: Deriche's 4th-order recursive filter, whose cost per pixel does not
        depend on sigma; it approximates the untruncated sampled Gaussian to within
        1e-3 of the kernel's peak (measured against ``"exact"`` in the tests and reported in
        ``DESIGN.md``). ``"exact"``: the sampled Gaussian truncated at 4 sigma, as
        :func:`scipy.ndimage.gaussian_filter` (equal to it to rounding, tested), in numba
        kernels, by FFT beyond a half-width of :data:`FFT_MIN_RADIUS` pixels (same result,
        a cost that does not grow with sigma). ``"auto"``: recursive from 3 pixels up,
        exact below (:func:`auto_method`).
    out : ndarray of shape (M, N), float64, optional
        Where to write the result (must not be ``image``).

    Returns
    -------
    ndarray of shape (M, N), float64

    Examples
    --------
    >>> import numpy as np
    >>> img = np.zeros((41, 41)); img[20, 20] = 1.0
    >>> out = gaussian(img, 5.0)
    >>> round(float(out.sum()), 3)
    1.0
    """
    arr = np.asarray(image, dtype=np.float64)
    if arr.ndim != 2:
        raise InputError(f"image must be 2D, got shape {arr.shape}")
    chosen = _resolve(float(sigma), method)
    if out is None:
        out = np.empty(arr.shape, dtype=np.float64)
    filter_into(np.ascontiguousarray(arr), float(sigma), chosen, out, None)
    return out


def filter_into(
    src: NDArray[np.number],
    sigma: float,
    method: str,
    out: NDArray[np.floating],
    scratch: NDArray[np.floating] | None,
    what: int = _kernels.AS_IS,
) -> NDArray[np.floating]:
    """:func:`gaussian` without validation, into ``out``; ``scratch`` (same shape) is
    reused between calls by callers that filter several maps. ``what`` filters a
    transform of ``src`` instead (``_kernels.POSITIVE``: its positive part,
    ``NEGATIVE``: that of ``-src``, ``INDICATOR``: ``src > 0``; NaN counts as zero)."""
    if what == _kernels.INDICATOR:
        # the mask is made in ``out`` (the rows pass reads all of it before the columns pass
        # writes): the row kernel then sees only the map types, not the count's integers,
        # which saves a compiled specialisation (4-5 s of the first run) for 10 ms of work
        np.greater(src, 0, out=out)
        src, what = out, _kernels.AS_IS
    if method == "exact" and exact_radius(sigma) > FFT_MIN_RADIUS:
        with np.errstate(invalid="ignore"):
            image = np.nan_to_num(src, nan=0.0)
            if what != _kernels.AS_IS:  # POSITIVE or NEGATIVE: the positive part of +-src
                image = np.maximum(what * image, 0.0)
        _fft_gaussian(image, sigma, out)
        return out
    tmp = np.empty(src.shape, dtype=out.dtype) if scratch is None else scratch
    if method == "exact":
        weights = exact_weights(sigma).astype(out.dtype)
        in_bands(_kernels.fir_rows, src.shape[0], src, tmp, weights, what)
        in_bands(_kernels.fir_cols, src.shape[0], tmp, out, weights)
        return out
    coef = iir_coefficients(sigma)
    in_bands(_kernels.iir_rows, _kernels.row_blocks(src.shape[0]), src, tmp, coef, what)
    width, blocks = _kernels.col_blocks(src.shape[1], threads())
    in_bands(_kernels.iir_cols, blocks, tmp, out, coef, width)
    return out


def exact_radius(sigma: float) -> int:
    """Half-width in pixels of the exact kernel (scipy's: ``int(truncate * sigma + 0.5)``)."""
    return int(EXACT_TRUNCATE * float(sigma) + 0.5)


def _fft_gaussian(image: NDArray[np.float64], sigma: float, out: NDArray[np.floating]) -> None:
    """scipy's truncated, zero-padded Gaussian computed by FFT along each axis: the same
    kernel (``exp(-x^2 / 2 sigma^2)`` for ``|x| <= radius``, normalised to sum 1) and the same
    result to rounding (1e-16 of the data's range), at a cost that does not grow with sigma.
    Each axis is padded to at least ``n + radius`` samples, so the circular convolution
    is the linear one on the map."""
    import scipy.fft as sfft

    radius = exact_radius(sigma)
    taps = exact_weights(sigma)
    result: NDArray[np.float64] = image
    for axis in (1, 0):
        n = result.shape[axis]
        length = sfft.next_fast_len(n + radius, real=True)
        kernel = np.zeros(length)
        kernel[: radius + 1] = taps[radius:]
        kernel[length - radius :] = taps[:radius]
        spectrum = sfft.rfft(result, n=length, axis=axis, workers=-1)
        spectrum *= sfft.rfft(kernel).reshape((-1, 1) if axis == 0 else (1, -1))
        full = sfft.irfft(spectrum, n=length, axis=axis, workers=-1)
        result = full[:, :n] if axis == 1 else full[:n]
    out[...] = result


def masked_gaussian(
    image: ArrayLike,
    sigma: float,
    *,
    mask: ArrayLike | None = None,
    method: GaussianMethod = "auto",
    min_weight: float = 1e-3,
) -> NDArray[np.float64]:
    """Gaussian smoothing that ignores missing pixels (normalised convolution).

    ``out = G * (image . M) / G * M`` where ``M`` marks the valid pixels: each output pixel
    is the Gaussian-weighted mean of the *valid* pixels around it, so holes and the image
    border do not pull the result toward zero.

    Parameters
    ----------
    image : ndarray of shape (M, N)
        NaN marks missing pixels (as does ``mask``).
    sigma : float
        Standard deviation in pixels.
    mask : ndarray of bool, shape (M, N), optional
        Valid pixels; default: the finite ones.
    method : {"auto", "recursive", "exact"}
        As in :func:`gaussian`.
    min_weight : float
        Where the Gaussian mass of valid pixels (a fraction in [0, 1]) is below this, the
        output is NaN.

    Returns
    -------
    ndarray of shape (M, N), float64

    Examples
    --------
    >>> import numpy as np
    >>> img = np.full((30, 30), 2.0); img[10:20, 10:20] = np.nan
    >>> out = masked_gaussian(img, 4.0)
    >>> bool(np.allclose(out[np.isfinite(out)], 2.0))
    True
    """
    arr = np.asarray(image, dtype=np.float64)
    valid = np.isfinite(arr) if mask is None else np.asarray(mask, dtype=bool) & np.isfinite(arr)
    if valid.shape != arr.shape:
        raise InputError(f"mask shape {valid.shape} differs from the image shape {arr.shape}")
    weight = gaussian(valid.astype(np.float64), sigma, method=method)
    num = gaussian(np.where(valid, arr, np.nan), sigma, method=method)
    return normalise(num, weight, min_weight)


def normalise(
    num: NDArray[np.float64], weight: NDArray[np.float64], min_weight: float
) -> NDArray[np.float64]:
    """``num / weight`` where ``weight >= min_weight``, NaN elsewhere."""
    out = np.full_like(num, np.nan)
    ok = weight >= min_weight
    np.divide(num, weight, out=out, where=ok)
    return out
