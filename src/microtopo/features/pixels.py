"""Per-pixel features: a multi-scale filter bank on the maps of an extraction.

Where block features describe a square of pixels, these describe **every pixel**, so a
classifier can say *where* an engraving is at the resolution of the scan (the filter-bank
approach of interactive segmentation tools). All are computed from one extraction
(:class:`~microtopo.TopographyMaps`) with the recursive Gaussian of
:mod:`microtopo.topography` (the exact one below 3 px), normalised by the Gaussian of the
data mask, so holes and borders do not pull them toward zero. For every scale sigma_k
(cloud units; :func:`pixel_feature_names` lists the columns):

=============  ========================================================================
``t_k``        topography at the scale: D - D^_k, D^_k = G_k*(D.M) / G_k*M (valleys > 0);
               empty pixels take D^ of the finest scale as their D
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

plus two scale-free columns: ``t`` (the extraction's own T) and ``dgm`` (|grad D| of the
filled depth). The log floor is the extraction's. Values are float32.

**Memory.** The features of a large scan are never all held at once:
:func:`iter_pixel_features` computes them band of rows by band of rows, each band with a
halo of 4 sigma of the largest scale on both sides (the Gaussian mass beyond it is below
1e-4, smaller than the recursive filter's own error), in at most ``band_bytes`` of
buffers; a band's result is within 1e-4 (relative) of the whole-map computation (tested).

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

from ..errors import InputError
from . import _kernels
from .representations import GREY_WEIGHTS

if TYPE_CHECKING:
    from ..topography import TopographyMaps

__all__ = [
    "DEFAULT_BAND_BYTES",
    "SCALE_FEATURES",
    "check_scales",
    "iter_pixel_features",
    "pixel_feature_names",
    "pixel_features",
    "relief_scale",
]

#: Per-scale feature columns (see the module docstring).
SCALE_FEATURES = ("t", "std", "ev", "ep", "hmax", "hmin", "grad")
#: Per-scale colour columns.
COLOUR_FEATURES = ("grey", "contrast")
#: Buffer budget of one band of :func:`iter_pixel_features`, bytes.
DEFAULT_BAND_BYTES = 512 * 2**20
#: A pixel whose Gaussian weight of data is below this has no features at that scale.
MIN_WEIGHT = 1e-3
#: Halo of a band, in sigmas of the largest scale.
HALO_SIGMAS = 8.0
_N_BUFFERS = 11  # float32 maps per band row besides the output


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
    grey = (rgb.astype(np.float32) @ np.asarray(GREY_WEIGHTS, dtype=np.float32)).astype(np.float32)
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
        Row-major over the band's pixels; columns as :func:`pixel_feature_names`.
    """
    from ..topography._gaussian import _resolve, filter_into
    from ..topography._kernels import AS_IS, INDICATOR, NEGATIVE, POSITIVE

    sc = check_scales(scales)
    res = float(maps.resolution)
    spx = [s / res for s in sc]
    grey = _grey(maps) if colour else None
    if colour and grey is None:
        raise InputError("colour features need a scan with colours; this one has none")
    names = pixel_feature_names(len(sc), colour)
    n_feat = len(names)
    rows, cols = maps.grid.shape
    halo = math.ceil(HALO_SIGMAS * max(spx)) + 2
    per_row = 4 * cols * (_N_BUFFERS + n_feat)
    band = max(16, int(band_bytes) // per_row - 2 * halo)
    depth = maps.depth
    floor = float(maps.log_floor)
    inv = 1.0 / relief_scale(maps) if relative else 1.0
    methods = [_resolve(s, "auto") for s in spx]
    for r0 in range(0, rows, band):
        r1 = min(rows, r0 + band)
        a0, a1 = max(0, r0 - halo), min(rows, r1 + halo)
        cnt = np.ascontiguousarray(maps.count[a0:a1])
        t = np.ascontiguousarray(maps.topography[a0:a1], dtype=np.float32)
        t2 = t * t
        shape = t.shape
        w, smooth, tv, tp, ts, scratch, fine = (np.empty(shape, np.float32) for _ in range(7))
        out = np.empty(((r1 - r0) * cols, n_feat), dtype=np.float32)
        core = slice(r0 - a0, r1 - a0)
        out[:, 0] = t[core].ravel() * np.float32(inv)
        d = np.where(np.isfinite(depth[a0:a1]), depth[a0:a1], maps.smoothed[a0:a1])
        g = np.empty(shape, np.float64)
        _kernels.gradient_magnitude(d, res, g)
        out[:, 1] = g[core].ravel()
        del d, g
        col = 2
        for k, (s, m) in enumerate(zip(spx, methods, strict=True)):
            filter_into(cnt, s, m, w, scratch, INDICATOR)
            filter_into(t, s, m, tv, scratch, POSITIVE)
            filter_into(t, s, m, tp, scratch, NEGATIVE)
            filter_into(t2, s, m, ts, scratch, AS_IS)
            _kernels.mean_of_parts(tv, tp, w, MIN_WEIGHT, smooth)
            if k == 0:
                _kernels.fill_where_empty(t, smooth, fine)
            _kernels.scale_features(
                w, smooth, tv, tp, ts, fine, floor, res, s * res, MIN_WEIGHT, inv,
                r0 - a0, r1 - a0, out, col,
            )  # fmt: skip
            col += len(SCALE_FEATURES)
        if grey is not None:
            gb = np.ascontiguousarray(grey[a0:a1])
            gfine = None
            for s, m in zip(spx, methods, strict=True):
                filter_into(cnt, s, m, w, scratch, INDICATOR)
                filter_into(gb, s, m, tv, scratch, AS_IS)
                _kernels.normalise_rows(tv, w, MIN_WEIGHT, smooth)
                if gfine is None:
                    gfine = np.where(np.isfinite(gb), gb, smooth)
                out[:, col] = smooth[core].ravel()
                out[:, col + 1] = (gfine - smooth)[core].ravel()
                col += len(COLOUR_FEATURES)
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
        parts = [X for _, _, X in bands]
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
