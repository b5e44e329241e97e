"""Per-pixel features: a multi-scale filter bank on the maps of an extraction.

Where block features describe a square of pixels, these describe **every pixel**, so a
classifier can say *where* an engraving is at the resolution of the scan (the filter-bank
approach of interactive segmentation tools). All are computed from one extraction
(:class:`~microtopo.TopographyMaps`) with Gaussian means normalised by the Gaussian of
the data mask, so holes and borders do not pull them toward zero. Scales below
:data:`PYRAMID_MIN_PX` pixels use the truncated (exact) Gaussian on the full grid; larger
ones are computed on a level of a pyramid of 2 x 2 means, where they are 2-4 pixels wide,
and read back by bilinear interpolation (:func:`pyramid_level`): the cost of a scale does
not grow with it, and the large ones cost a fraction of a small one. For every scale
sigma_k (cloud units; :func:`pixel_feature_names` lists the columns):

=============  ========================================================================
``t_k``        T minus its local mean at the scale, G_k*(T.M) / G_k*M (valleys > 0);
               empty pixels take the finest local mean as their T
``std_k``      local standard deviation of the extraction's T (Gaussian weights)
``ev_k``       log of the Gaussian mean of T+ (the enhanced valleys at that scale)
``ep_k``       log of the Gaussian mean of T- (the enhanced peaks)
``hmax_k``     larger Hessian eigenvalue of D^_k times sigma_k^2 (a ridge or valley
``hmin_k``     response; the smaller one: both signs, so a model learns whether the
               labelled class is the valleys or the peaks of the scan)
``grad_k``     |grad D^_k| times sigma_k
``grey_k``     (colour scans) Gaussian mean of the grey level
``contrast_k`` (colour scans) grey level minus ``grey_k``
=============  ========================================================================

plus two scale-free columns: ``t`` (the extraction's own T; where a pixel has no data,
the finest local mean) and ``dgm`` (|grad D| of the filled depth). The log floor is the
extraction's. Values are float32. On a pyramid level the linear quantities (means,
derivatives) are interpolated and the eigenvalues and |grad| taken after, so that a
change of sign of one curvature does not leak into the other.

**Memory.** The features of a large scan are never all held at once:
:func:`iter_pixel_features` computes them band of rows by band of rows (the pyramid
levels, a quarter of the map and less, are whole); a band's halo is the exact kernel's
radius, so a band's result equals the whole-map computation (to rounding; tested).

Examples
--------
>>> import numpy as np
>>> import microtopo
>>> from microtopo.features.pixels import pixel_features, pixel_feature_names
>>> g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
>>> maps = microtopo.extract(np.c_[g, 0.02 * np.sin(g[:, 0] * 4)], resolution=0.1, sigma=0.5)
>>> X = pixel_features(maps, scales=[0.1, 0.4])
>>> X.shape, X.dtype, pixel_feature_names(2)[:4]
((3600, 16), dtype('float32'), ['t', 'dgm', 't_0', 'std_0'])
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import in_bands
from ..errors import InputError
from ..topography import EXACT_TRUNCATE
from . import _kernels
from .representations import GREY_WEIGHTS

if TYPE_CHECKING:
    from ..topography import TopographyMaps

__all__ = [
    "DEFAULT_BAND_BYTES",
    "FEATURES_VERSION",
    "SCALE_FEATURES",
    "check_scales",
    "iter_pixel_features",
    "pixel_feature_names",
    "pixel_features",
    "relief_scale",
]

#: Version of the features' definition, stored in dense models: a model is refused by a
#: microtopo whose features differ (2: pyramid levels from 4 px up, exact filter below).
FEATURES_VERSION = 2
#: Per-scale feature columns (see the module docstring).
SCALE_FEATURES = ("t", "std", "ev", "ep", "hmax", "hmin", "grad")
#: Per-scale colour columns.
COLOUR_FEATURES = ("grey", "contrast")
#: Buffer budget of one band of :func:`iter_pixel_features`, bytes.
DEFAULT_BAND_BYTES = 512 * 2**20
#: A pixel whose Gaussian weight of data is below this has no features at that scale.
MIN_WEIGHT = 1e-3
#: Scales from this many pixels up are computed on a level of a pyramid (:func:`pyramid_level`).
PYRAMID_MIN_PX = 4.0
_N_BUFFERS = 14  # float32 maps per band row besides the output
_NONE = np.empty((0, 0), dtype=np.float32)  # a map a kernel is told there is not


def pixel_feature_names(n_scales: int, colour: bool = False) -> list[str]:
    """Column names of :func:`pixel_features` for ``n_scales`` scales.

    >>> pixel_feature_names(1, colour=True)[2:]
    ['t_0', 'std_0', 'ev_0', 'ep_0', 'hmax_0', 'hmin_0', 'grad_0', 'grey_0', 'contrast_0']
    """
    names = ["t", "dgm"]
    for k in range(n_scales):
        names += [f"{f}_{k}" for f in SCALE_FEATURES]
    if colour:
        for k in range(n_scales):
            names += [f"{f}_{k}" for f in COLOUR_FEATURES]
    return names


def check_scales(scales: ArrayLike) -> tuple[float, ...]:
    """Validated scales (cloud units), sorted ascending.

    >>> check_scales([0.4, 0.1])
    (0.1, 0.4)
    """
    try:
        vals = [float(s) for s in np.atleast_1d(np.asarray(scales, dtype=float))]
    except (TypeError, ValueError):
        raise InputError(f"scales must be lengths > 0 (cloud units), got {scales!r}") from None
    if not vals or not all(math.isfinite(s) and s > 0 for s in vals):
        raise InputError(f"scales must be one or more finite lengths > 0, got {scales!r}")
    if len(set(vals)) != len(vals):
        raise InputError(f"scales must differ from one another, got {scales!r}")
    return tuple(sorted(vals))


def _grey(maps: TopographyMaps) -> NDArray[np.float32] | None:
    rgb = maps.raster.rgb
    if rgb is None:
        return None
    grey = rgb.astype(np.float32) @ np.asarray(GREY_WEIGHTS, dtype=np.float32)
    grey[maps.count == 0] = np.nan
    return grey


def relief_scale(maps: TopographyMaps) -> float:
    """The scan's relief amplitude: 1.4826 x the median |T| (the MAD-scale of the
    topography about 0) over the pixels with data, from a strided sample of at most a
    million pixels; the log floor if the scan is flat.

    >>> import numpy as np, microtopo
    >>> g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
    >>> maps = microtopo.extract(np.c_[g, 0.02 * np.sin(g[:, 0] * 4)], resolution=0.1, sigma=0.5)
    >>> 0.005 < relief_scale(maps) < 0.03
    True
    """
    t = maps.topography.ravel()
    t = t[:: max(1, t.size // 1_000_000)]
    t = t[np.isfinite(t)]
    scale = 1.4826 * float(np.median(np.abs(t))) if t.size else 0.0
    return max(scale, float(maps.log_floor))


def pyramid_level(sigma_px: float) -> tuple[int, float]:
    """Where a scale of ``sigma_px`` pixels is computed: the pyramid factor ``f`` (1: the
    full grid; from :data:`PYRAMID_MIN_PX` up, the power of 2 that leaves 2-4 pixels of
    the level) and the sigma on that level, in its pixels. The level's pixels are means of
    f x f pixels and are read back by bilinear interpolation; box (variance ~f^2/12) and
    interpolation (~f^2/6) are taken off the level's Gaussian, so the three together have
    the scale's variance.

    >>> pyramid_level(2.0), pyramid_level(16.0)[0], round(pyramid_level(16.0)[1], 3)
    ((1, 2.0), 8, 1.936)
    """
    if sigma_px < PYRAMID_MIN_PX:
        return 1, float(sigma_px)
    factor = 2 ** math.floor(math.log2(sigma_px / 2.0))
    return factor, math.sqrt((sigma_px / factor) ** 2 - 0.25)


def _pyramid(stack: NDArray[np.float32], factors: Sequence[int]) -> dict[int, NDArray[np.float32]]:
    """Levels of ``stack`` (n, rows, cols) at the given factors (powers of 2), by halving."""
    levels: dict[int, NDArray[np.float32]] = {}
    cur, f = stack, 1
    top = max(factors, default=1)
    while f < top:
        n, r, c = cur.shape
        nxt = np.empty((n, (r + 1) // 2, (c + 1) // 2), dtype=np.float32)
        in_bands(_kernels.halve, nxt.shape[1], cur, nxt)
        cur, f = nxt, 2 * f
        if f in factors:
            levels[f] = cur
    return levels


def _local_shape(
    sums: NDArray[np.float32],
    step: float,
    sigma: float,
    inv: float,
    smooth: NDArray[np.float32],
    shape: NDArray[np.float32],
) -> None:
    """The local mean of T from the smoothed inputs ``sums`` (mask, T+, T-, ...) into
    ``smooth``, and its shape maps into ``shape`` (lengths: ``step`` the pixel, ``sigma``
    the scale)."""
    rows = smooth.shape[0]
    in_bands(_kernels.local_mean, rows, sums[0], sums[1], sums[2], MIN_WEIGHT, smooth)
    in_bands(_kernels.shape_maps, rows, smooth, step, sigma, inv, shape)


def _filter_stack(
    stack: NDArray[np.float32],
    sigma_px: float,
    out: NDArray[np.float32] | None = None,
    scratch: NDArray[np.float32] | None = None,
) -> NDArray[np.float32]:
    """Every map of ``stack`` (n, rows, cols) smoothed by the truncated Gaussian, into
    ``out`` (default: a new array; ``scratch``: one map)."""
    from ..topography import filter_into

    out = np.empty_like(stack) if out is None else out
    scratch = np.empty(stack.shape[1:], dtype=np.float32) if scratch is None else scratch
    for k in range(stack.shape[0]):
        filter_into(stack[k], sigma_px, "exact", out[k], scratch)
    return out


def smooth_maps(
    images: Sequence[NDArray[np.floating]] | NDArray[np.float32], sigmas_px: Sequence[float]
) -> Iterator[NDArray[np.float32]]:
    """Gaussian means of whole maps at every scale of ``sigmas_px`` (pixels, ascending), as
    the filter bank computes them: the truncated Gaussian below :data:`PYRAMID_MIN_PX`, a
    pyramid level above (:func:`pyramid_level`; the levels are made once for all scales).
    NaN counts as 0. Yields one array (n_images, rows, cols) of float32 per scale: the
    same buffer each time (fresh pages for each scale's maps cost more than the filter
    of a pyramid scale), so copy it to keep it past the next scale.

    >>> img = np.zeros((64, 64), np.float32); img[32, 32] = 1
    >>> [round(float(m.sum()), 3) for m in smooth_maps([img], [1.0, 8.0])]
    [1.0, 1.0]
    """
    stack = np.stack([np.asarray(m, dtype=np.float32) for m in images])
    np.copyto(stack, 0.0, where=~np.isfinite(stack))
    levels = [pyramid_level(s) for s in sigmas_px]
    pyr = {1: stack, **_pyramid(stack, sorted({f for f, _ in levels if f > 1}))}
    full = np.empty_like(stack)
    scratch = np.empty(stack.shape[1:], dtype=np.float32)
    for f, sig in levels:
        if f == 1:
            yield _filter_stack(stack, sig, full, scratch)
            continue
        smoothed = _filter_stack(pyr[f], sig)
        in_bands(_kernels.upsample, full.shape[1], smoothed, f, full)
        del smoothed
        yield full


def iter_pixel_features(
    maps: TopographyMaps,
    *,
    scales: Sequence[float],
    colour: bool = False,
    relative: bool = False,
    band_bytes: int = DEFAULT_BAND_BYTES,
) -> Iterator[tuple[int, int, NDArray[np.float32]]]:
    """The features of every pixel, band of rows by band of rows.

    Parameters
    ----------
    maps : TopographyMaps
    scales : sequence of float
        Gaussian standard deviations, cloud units.
    colour : bool
        Add the colour columns (the scan must have colours).
    relative : bool
        Divide the relief columns by the scan's relief amplitude (:func:`relief_scale`;
        the logs are shifted by its log), so that a model sees shapes, not depths: scans
        of one kind whose relief is deeper or shallower look alike.
    band_bytes : int
        Budget of a band's buffers and result.

    Yields
    ------
    r0, r1 : int
        The band's rows.
    X : ndarray of shape ((r1 - r0) * cols, n_features), float32
        Row-major over the band's pixels; columns as :func:`pixel_feature_names`. One
        buffer serves every band (fresh pages for the features of a 12 M-pixel map cost
        seconds): copy it to keep it past the next band.
    """
    from ..topography import filter_into

    sc = check_scales(scales)
    res = float(maps.resolution)
    spx = [s / res for s in sc]
    grey = _grey(maps) if colour else None
    if colour and grey is None:
        raise InputError("colour features need a scan with colours; this one has none")
    names = pixel_feature_names(len(sc), colour)
    n_feat = len(names)
    rows, cols = maps.grid.shape
    floor = float(maps.log_floor)
    inv = 1.0 / relief_scale(maps) if relative else 1.0
    # the bank's inputs, whole maps: mask, T+, T-, T^2 (and grey x mask)
    n_in = 5 if grey is not None else 4
    stack = np.empty((n_in, rows, cols), dtype=np.float32)
    t_full = np.asarray(maps.topography, dtype=np.float32)
    in_bands(
        _kernels.bank_inputs, rows, t_full, maps.count, grey if grey is not None else _NONE,
        stack[1], stack[2], stack[3], stack[0], stack[4] if grey is not None else stack[0],
    )  # fmt: skip
    levels = [pyramid_level(s) for s in spx]
    pyr = _pyramid(stack, sorted({f for f, _ in levels if f > 1}))
    # coarse scales: the level's smoothed inputs and the shape of their mean, whole maps
    coarse: dict[int, NDArray[np.float32]] = {}
    for k, (f, sig) in enumerate(levels):
        if f == 1:
            continue
        sm = _filter_stack(pyr[f], sig)
        shape = np.empty((_kernels.N_SHAPE, *sm.shape[1:]), dtype=np.float32)
        smooth = np.empty(sm.shape[1:], dtype=np.float32)
        _local_shape(sm, res * f, sc[k], inv, smooth, shape)
        coarse[k] = np.empty((*sm.shape[1:], _kernels.N_LEVEL + (grey is not None)), np.float32)
        in_bands(
            _kernels.level_features, sm.shape[1], sm[0], sm[1], sm[2], sm[3],
            sm[4] if grey is not None else _NONE, shape, floor, MIN_WEIGHT, inv, coarse[k],
        )  # fmt: skip
    del pyr
    fine_px = [sig for f, sig in levels if f == 1]
    halo = (int(EXACT_TRUNCATE * max(fine_px) + 0.5) + 1) if fine_px else 1
    per_row = 4 * cols * (_N_BUFFERS + n_feat)
    band = max(16, int(band_bytes) // per_row - 2 * halo)
    depth = maps.depth
    n_maps = n_in + _kernels.N_SHAPE  # a scale's maps: the smoothed inputs and its shape
    whole = np.empty((min(band, rows) * cols, n_feat), dtype=np.float32)
    for r0 in range(0, rows, band):
        r1 = min(rows, r0 + band)
        a0, a1 = max(0, r0 - halo), min(rows, r1 + halo)
        h0 = r0 - a0
        out = whole[: (r1 - r0) * cols]
        t = t_full[a0:a1]
        d = np.where(np.isfinite(depth[a0:a1]), depth[a0:a1], maps.smoothed[a0:a1])
        in_bands(_kernels.gradient_column, r1 - r0, d, res, h0, out, 1)
        del d
        buf = np.empty((n_maps, a1 - a0, cols), dtype=np.float32)
        smooth = np.empty((a1 - a0, cols), dtype=np.float32)
        scratch = np.empty((a1 - a0, cols), dtype=np.float32)
        fine = np.empty((a1 - a0, cols), dtype=np.float32)
        grey_band = grey[a0:a1] if grey is not None else fine
        col = 2
        ccol = 2 + len(SCALE_FEATURES) * len(sc)
        for k, (f, sig) in enumerate(levels):
            if f == 1:
                for j in range(n_in):
                    filter_into(stack[j, a0:a1], sig, "exact", buf[j], scratch)
                shape = buf[n_in:]
                _local_shape(buf, res, sc[k], inv, smooth, shape)
                if k == 0:
                    _kernels.fill_where_empty(t, smooth, fine)
                in_bands(
                    _kernels.scale_features, r1 - r0, buf[0], buf[1], buf[2], buf[3], shape,
                    fine, floor, MIN_WEIGHT, inv, h0, out, col,
                )  # fmt: skip
                if grey is not None:
                    in_bands(
                        _kernels.colour_features, r1 - r0, buf[0], buf[4], grey_band,
                        MIN_WEIGHT, h0, out, ccol,
                    )  # fmt: skip
            else:
                in_bands(
                    _kernels.coarse_features, r1 - r0, coarse[k], f, r0, h0 - r0, t, fine,
                    k == 0, grey_band, MIN_WEIGHT, inv, out, col,
                    ccol if grey is not None else -1,
                )  # fmt: skip
            col += len(SCALE_FEATURES)
            ccol += len(COLOUR_FEATURES)
        in_bands(_kernels.scaled_column, r1 - r0, fine, np.float32(inv), h0, out, 0)
        yield r0, r1, out


def pixel_features(
    maps: TopographyMaps,
    *,
    scales: Sequence[float],
    colour: bool = False,
    relative: bool = False,
    pixels: ArrayLike | None = None,
    band_bytes: int = DEFAULT_BAND_BYTES,
) -> NDArray[np.float32]:
    """The features of the given pixels (flat indices; default: all), see the module.

    Returns
    -------
    ndarray of shape (n_pixels, n_features), float32
        In the order of ``pixels``.
    """
    rows, cols = maps.grid.shape
    if pixels is None:
        bands = iter_pixel_features(
            maps, scales=scales, colour=colour, relative=relative, band_bytes=band_bytes
        )
        parts = [X.copy() for _, _, X in bands]
        return np.concatenate(parts) if len(parts) > 1 else parts[0]
    idx = np.asarray(pixels, dtype=np.int64).ravel()
    if idx.size and (idx.min() < 0 or idx.max() >= rows * cols):
        raise InputError(f"pixel indices must lie in 0..{rows * cols - 1}")
    n_feat = len(pixel_feature_names(len(check_scales(scales)), colour))
    out = np.empty((idx.size, n_feat), dtype=np.float32)
    for r0, r1, X in iter_pixel_features(
        maps, scales=scales, colour=colour, relative=relative, band_bytes=band_bytes
    ):
        sel = np.flatnonzero((idx >= r0 * cols) & (idx < r1 * cols))
        out[sel] = X[idx[sel] - r0 * cols]
    return out
