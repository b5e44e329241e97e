"""Numba kernels of the recursive (IIR) Gaussian filter.

The Gaussian is approximated, as by Deriche (1993), by a sum of two damped cosines on each
side of the origin: for ``x >= 0``, ``g(x) = sum_k Re(c_k z_k^x)`` with two complex poles
``z_k``. Each side is then a pair of first-order complex recursions, run forward (causal,
``x >= 0``) and backward (anti-causal, ``x >= 1``) over a line, independently of each other.
Because the two sides run in parallel, not in cascade, starting each recursion from a zero
state is *exactly* zero padding beyond the borders: no boundary initialisation is needed.
The cost is a constant ~40 flops per pixel and axis, whatever sigma.

Every kernel here is serial and works on a band of its image (the last two arguments, in
lines or blocks of lines), so :func:`microtopo._jit.in_bands` runs the bands on all cores
from threads: a ``parallel=True`` loop cost 4-11 s of compile time per kernel on the first
run (measured; ``DESIGN.md``, "First run") for the same run time.

Private: arrays and scalars only, no validation (see ``_gaussian.py``). ``coef`` is the
array ``[zr0, zi0, cr0, ci0, dr0, di0, zr1, zi1, cr1, ci1, dr1, di1, scale]`` with poles
``z``, causal weights ``c``, anti-causal weights ``d = c z`` and the normalisation ``scale``.
"""

from __future__ import annotations

import numba
import numpy as np

from .._jit import jit

_COL_WIDTH = 4096  # the widest block of columns filtered together along axis 0 (vectorised)
_ROW_BLOCK = 16  # rows filtered together along axis 1, through a transposed buffer


@numba.njit(inline="always")
def _forward(x, y, s0, s1, s2, s3, coef):
    """One causal step of ``len(y)`` independent lines: ``s = x + z s``, ``y = Re(c s)``.

    ``x`` is the lines' next sample, never NaN (a rows pass's buffer made by
    :func:`_input`, or its output in a columns pass: no NaN test here, 1.2x faster
    measured); the loop over lines vectorises.
    """
    zr0, zi0, cr0, ci0 = coef[0], coef[1], coef[2], coef[3]
    zr1, zi1, cr1, ci1 = coef[6], coef[7], coef[8], coef[9]
    for j in range(y.shape[0]):
        v = x[j]
        a, b, c, d = s0[j], s1[j], s2[j], s3[j]
        a, b = v + zr0 * a - zi0 * b, zr0 * b + zi0 * a
        c, d = v + zr1 * c - zi1 * d, zr1 * d + zi1 * c
        s0[j], s1[j], s2[j], s3[j] = a, b, c, d
        y[j] = cr0 * a - ci0 * b + cr1 * c - ci1 * d


@numba.njit(inline="always")
def _backward(x, y, s0, s1, s2, s3, coef):
    """One anti-causal step: ``y = scale (y + Re(d s))`` with the states of the samples
    after this one, then ``s = x + z s``."""
    zr0, zi0, dr0, di0 = coef[0], coef[1], coef[4], coef[5]
    zr1, zi1, dr1, di1 = coef[6], coef[7], coef[10], coef[11]
    scale = coef[12]
    for j in range(y.shape[0]):
        a, b, c, d = s0[j], s1[j], s2[j], s3[j]
        y[j] = scale * (y[j] + dr0 * a - di0 * b + dr1 * c - di1 * d)
        v = x[j]
        s0[j], s1[j] = v + zr0 * a - zi0 * b, zr0 * b + zi0 * a
        s2[j], s3[j] = v + zr1 * c - zi1 * d, zr1 * d + zi1 * c


#: What :func:`iir_rows` filters: ``src`` as it is, its positive part, the positive part
#: of ``-src``, or the indicator ``src > 0`` (NaN counts as zero in every case).
AS_IS, POSITIVE, NEGATIVE, INDICATOR = 0, 1, -1, 2


@numba.njit(inline="always")
def _input(x, what):
    """One sample of the filter's input (see :data:`AS_IS` ...)."""
    if what == INDICATOR:
        return 1.0 if x > 0 else 0.0
    v = np.float64(x)
    if what == POSITIVE:
        return v if v > 0.0 else 0.0
    if what == NEGATIVE:
        return -v if v < 0.0 else 0.0
    return 0.0 if v != v else v


def row_blocks(rows: int) -> int:
    """The number of row blocks :func:`iir_rows` works in."""
    return (rows + _ROW_BLOCK - 1) // _ROW_BLOCK


def col_blocks(cols: int, bands: int) -> tuple[int, int]:
    """The width and number of the column blocks :func:`iir_cols` works in, in ``bands``
    bands: blocks of equal width, :data:`_COL_WIDTH` at most, a multiple of ``bands`` of
    them (equal work per band). Wider blocks are faster (2225 columns against 256: 1.5x,
    measured: the loop over a block's columns in each step is longer, and the block's
    rows are longer runs of memory); the width does not change the result.

    >>> col_blocks(4449, 2), col_blocks(300, 2), col_blocks(1, 2)
    ((2225, 2), (150, 2), (1, 1))
    """
    n = bands * -(-cols // (bands * _COL_WIDTH))
    width = -(-cols // n)
    return width, -(-cols // width)


@jit()
def iir_rows(src, dst, coef, what, b0, b1):
    """Filter rows of ``src`` (axis 1), transformed as ``what`` says, into ``dst``: the row
    blocks ``b0 <= block < b1``.

    A block of rows is copied into a transposed buffer (in cache) and filtered like
    columns: the recursion along one line is a chain of dependent multiply-adds, so the
    lines of a block are stepped together, which vectorises. The copy applies ``what``
    (no separate pass over the image for a positive part or a mask).
    """
    rows, cols = src.shape
    for blk in range(b0, b1):
        r0 = blk * _ROW_BLOCK
        h = min(_ROW_BLOCK, rows - r0)
        xt = np.empty((cols, _ROW_BLOCK), dtype=src.dtype)  # exact for every `what`
        yt = np.empty((cols, _ROW_BLOCK), dtype=dst.dtype)
        # copies of a constant number of lines unroll (1.3x for the pass, measured): the
        # last block's lines past the image repeat its last row, and are not copied back
        for c in range(cols):
            for j in range(_ROW_BLOCK):
                xt[c, j] = _input(src[min(r0 + j, rows - 1), c], what)
        s0, s1 = np.zeros(_ROW_BLOCK), np.zeros(_ROW_BLOCK)
        s2, s3 = np.zeros(_ROW_BLOCK), np.zeros(_ROW_BLOCK)
        for c in range(cols):
            _forward(xt[c], yt[c], s0, s1, s2, s3, coef)
        s0[:], s1[:], s2[:], s3[:] = 0.0, 0.0, 0.0, 0.0
        for c in range(cols - 1, -1, -1):
            _backward(xt[c], yt[c], s0, s1, s2, s3, coef)
        if h == _ROW_BLOCK:
            for c in range(cols):
                for j in range(_ROW_BLOCK):
                    dst[r0 + j, c] = yt[c, j]
        else:
            for c in range(cols):
                for j in range(h):
                    dst[r0 + j, c] = yt[c, j]


@jit()
def iir_cols(src, dst, coef, width, b0, b1):
    """Filter the columns of ``src`` (axis 0) into ``dst``, a block of ``width`` columns
    at a time (stepped together: the loop over the block's columns vectorises): the
    column blocks ``b0 <= block < b1`` (:func:`col_blocks`)."""
    rows, cols = src.shape
    for blk in range(b0, b1):
        c0 = blk * width
        c1 = min(c0 + width, cols)
        w = c1 - c0
        s0, s1, s2, s3 = np.zeros(w), np.zeros(w), np.zeros(w), np.zeros(w)
        for r in range(rows):
            _forward(src[r, c0:c1], dst[r, c0:c1], s0, s1, s2, s3, coef)
        s0[:], s1[:], s2[:], s3[:] = 0.0, 0.0, 0.0, 0.0
        for r in range(rows - 1, -1, -1):
            _backward(src[r, c0:c1], dst[r, c0:c1], s0, s1, s2, s3, coef)


@jit()
def topography(depth, coverage, num, threshold, smoothed, topo, r0, r1):
    """Smoothed surface ``num / coverage`` and topography ``depth - smoothed``, fused, on
    the rows ``r0 <= row < r1``.

    ``depth`` is NaN where no point fell; the smoothed surface is kept there too where
    ``coverage >= threshold`` (a small hole inside the data), NaN otherwise.
    """
    cols = depth.shape[1]
    for r in range(r0, r1):
        for c in range(cols):
            d = depth[r, c]
            w = coverage[r, c]
            s = np.nan
            if (d == d or w >= threshold) and w > 1e-12:
                s = num[r, c] / w
            smoothed[r, c] = s
            topo[r, c] = d - s


_LN2 = 0.6931471805599453
_SQRT2_MANTISSA = 0x3504F3  # the float32 mantissa bits of sqrt(2)


@jit()
def enhance(num, coverage, smoothed, floor, out_smoothed, out_log, r0, r1):
    """``out_smoothed = num / coverage`` and ``out_log = log(max(out_smoothed, floor))`` on
    the rows ``r0 <= row < r1``.

    Both are NaN where ``smoothed`` is (outside the data). ``out_smoothed`` is float32
    and the log is taken of that float32 value (as it is stored), from its bits: with
    ``x = 2^e m``, ``m`` in [sqrt(1/2), sqrt(2)), ``log x = e log 2 + 2 atanh(s)``,
    ``s = (m - 1) / (m + 1)``, ``|s| <= 0.172``, summed to ``s^9`` (truncation below
    4e-10): within one float32 step of ``np.log`` and, unlike libm's scalar log, the
    loop vectorises (4x faster, measured).
    """
    cols = num.shape[1]
    x = np.empty(cols, dtype=np.float32)
    bits = x.view(np.int32)
    for r in range(r0, r1):
        for c in range(cols):
            v = num[r, c] / coverage[r, c]
            out_smoothed[r, c] = v if smoothed[r, c] == smoothed[r, c] else np.nan
            x[c] = v if v > floor else floor
        for c in range(cols):
            b = bits[c]
            e = (b >> 23) - 127
            mb = b & 0x7FFFFF
            m = np.float64(mb) * (1.0 / 8388608.0) + 1.0  # in [1, 2)
            if mb > _SQRT2_MANTISSA:
                m *= 0.5
                e += 1
            t = (m - 1.0) / (m + 1.0)
            t2 = t * t
            poly = t * (2.0 + t2 * (2.0 / 3.0 + t2 * (0.4 + t2 * (2.0 / 7.0 + t2 * (2.0 / 9.0)))))
            out_log[r, c] = e * _LN2 + poly if smoothed[r, c] == smoothed[r, c] else np.nan


@jit()
def fir_rows(src, dst, weights, what, r0, r1):
    """Correlate the rows ``r0 <= r < r1`` of ``src`` (axis 1, transformed as ``what``
    says) with the odd-length ``weights``, zero outside the image, into ``dst``: the
    truncated ("exact") Gaussian. Sums in the type of ``weights``; the inner loop runs
    along the row and vectorises."""
    cols = src.shape[1]
    radius = (weights.shape[0] - 1) // 2
    buf = np.zeros(cols + 2 * radius, dtype=weights.dtype)
    acc = np.empty(cols, dtype=weights.dtype)
    for r in range(r0, r1):
        for c in range(cols):
            buf[radius + c] = _input(src[r, c], what)
        acc[:] = 0.0
        for k in range(weights.shape[0]):
            w = weights[k]
            for c in range(cols):
                acc[c] += w * buf[c + k]
        for c in range(cols):
            dst[r, c] = acc[c]


@jit()
def fir_cols(src, dst, weights, r0, r1):
    """Correlate the columns of ``src`` (axis 0; no NaN: the rows pass's output) with
    ``weights`` into the rows ``r0 <= r < r1`` of ``dst`` (zero outside the image)."""
    rows, cols = src.shape
    radius = (weights.shape[0] - 1) // 2
    acc = np.empty(cols, dtype=weights.dtype)
    for r in range(r0, r1):
        acc[:] = 0.0
        for k in range(weights.shape[0]):
            rr = r + k - radius
            if rr < 0 or rr >= rows:
                continue
            w = weights[k]
            for c in range(cols):
                acc[c] += w * src[rr, c]
        for c in range(cols):
            dst[r, c] = acc[c]
