"""Numba kernels of the recursive (IIR) Gaussian filter.

The Gaussian is approximated, as by Deriche (1993), by a sum of two damped cosines on each
side of the origin: for ``x >= 0``, ``g(x) = sum_k Re(c_k z_k^x)`` with two complex poles
``z_k``. Each side is then a pair of first-order complex recursions, run forward (causal,
``x >= 0``) and backward (anti-causal, ``x >= 1``) over a line, independently of each other.
Because the two sides run in parallel, not in cascade, starting each recursion from a zero
state is *exactly* zero padding beyond the borders: no boundary initialisation is needed.
The cost is a constant ~40 flops per pixel and axis, whatever sigma.

Private: arrays and scalars only, no validation (see ``_gaussian.py``). ``coef`` is the
array ``[zr0, zi0, cr0, ci0, dr0, di0, zr1, zi1, cr1, ci1, dr1, di1, scale]`` with poles
``z``, causal weights ``c``, anti-causal weights ``d = c z`` and the normalisation ``scale``.
"""

from __future__ import annotations

import numpy as np

from .._jit import jit, prange

_BLOCK = 128  # columns filtered together along axis 0 (measured: 128 beats 16-64)


@jit(parallel=True)
def iir_rows(src, dst, coef):
    """Filter every row of ``src`` (axis 1) into ``dst``; NaN counts as zero."""
    zr0, zi0, cr0, ci0, dr0, di0 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]
    zr1, zi1, cr1, ci1, dr1, di1 = coef[6], coef[7], coef[8], coef[9], coef[10], coef[11]
    scale = coef[12]
    rows, cols = src.shape
    for r in prange(rows):
        ar = 0.0
        ai = 0.0
        br = 0.0
        bi = 0.0
        for c in range(cols):
            x = src[r, c]
            if x != x:
                x = 0.0
            t = x + zr0 * ar - zi0 * ai
            ai = zr0 * ai + zi0 * ar
            ar = t
            t = x + zr1 * br - zi1 * bi
            bi = zr1 * bi + zi1 * br
            br = t
            dst[r, c] = cr0 * ar - ci0 * ai + cr1 * br - ci1 * bi
        ar = 0.0
        ai = 0.0
        br = 0.0
        bi = 0.0
        for c in range(cols - 1, -1, -1):
            dst[r, c] = scale * (dst[r, c] + dr0 * ar - di0 * ai + dr1 * br - di1 * bi)
            x = src[r, c]
            if x != x:
                x = 0.0
            t = x + zr0 * ar - zi0 * ai
            ai = zr0 * ai + zi0 * ar
            ar = t
            t = x + zr1 * br - zi1 * bi
            bi = zr1 * bi + zi1 * br
            br = t


@jit(parallel=True)
def iir_cols(src, dst, coef):
    """Filter every column of ``src`` (axis 0) into ``dst``, a block of columns at a time."""
    zr0, zi0, cr0, ci0, dr0, di0 = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]
    zr1, zi1, cr1, ci1, dr1, di1 = coef[6], coef[7], coef[8], coef[9], coef[10], coef[11]
    scale = coef[12]
    rows, cols = src.shape
    nblock = (cols + _BLOCK - 1) // _BLOCK
    for blk in prange(nblock):
        c0 = blk * _BLOCK
        width = min(_BLOCK, cols - c0)
        ar = np.zeros(_BLOCK)
        ai = np.zeros(_BLOCK)
        br = np.zeros(_BLOCK)
        bi = np.zeros(_BLOCK)
        for r in range(rows):
            for j in range(width):
                x = src[r, c0 + j]
                t = x + zr0 * ar[j] - zi0 * ai[j]
                ai[j] = zr0 * ai[j] + zi0 * ar[j]
                ar[j] = t
                t = x + zr1 * br[j] - zi1 * bi[j]
                bi[j] = zr1 * bi[j] + zi1 * br[j]
                br[j] = t
                dst[r, c0 + j] = cr0 * ar[j] - ci0 * ai[j] + cr1 * br[j] - ci1 * bi[j]
        ar[:] = 0.0
        ai[:] = 0.0
        br[:] = 0.0
        bi[:] = 0.0
        for r in range(rows - 1, -1, -1):
            for j in range(width):
                dst[r, c0 + j] = scale * (
                    dst[r, c0 + j] + dr0 * ar[j] - di0 * ai[j] + dr1 * br[j] - di1 * bi[j]
                )
                x = src[r, c0 + j]
                t = x + zr0 * ar[j] - zi0 * ai[j]
                ai[j] = zr0 * ai[j] + zi0 * ar[j]
                ar[j] = t
                t = x + zr1 * br[j] - zi1 * bi[j]
                bi[j] = zr1 * bi[j] + zi1 * br[j]
                br[j] = t


@jit(parallel=True)
def topography(depth, coverage, num, threshold, smoothed, topo):
    """Smoothed surface ``num / coverage`` and topography ``depth - smoothed``, fused.

    ``depth`` is NaN where no point fell; the smoothed surface is kept there too where
    ``coverage >= threshold`` (a small hole inside the data), NaN otherwise.
    """
    rows, cols = depth.shape
    for r in prange(rows):
        for c in range(cols):
            d = depth[r, c]
            w = coverage[r, c]
            s = np.nan
            if (d == d or w >= threshold) and w > 1e-12:
                s = num[r, c] / w
            smoothed[r, c] = s
            topo[r, c] = d - s


@jit(parallel=True)
def valid_mask(count, out):
    """``out = 1`` where ``count > 0``, else 0."""
    rows, cols = count.shape
    for r in prange(rows):
        for c in range(cols):
            out[r, c] = 1.0 if count[r, c] > 0 else 0.0


@jit(parallel=True)
def positive_part(values, sign, out):
    """``out = max(sign * values, 0)``, NaN where ``values`` is NaN."""
    rows, cols = values.shape
    for r in prange(rows):
        for c in range(cols):
            v = sign * values[r, c]
            out[r, c] = v if (v > 0.0 or v != v) else 0.0


@jit(parallel=True)
def enhance(num, coverage, smoothed, floor, out_smoothed, out_log):
    """``out_smoothed = num / coverage`` and ``out_log = log(max(out_smoothed, floor))``.

    Both are NaN where ``smoothed`` is (outside the data).
    """
    rows, cols = num.shape
    for r in prange(rows):
        for c in range(cols):
            if smoothed[r, c] != smoothed[r, c]:
                out_smoothed[r, c] = np.nan
                out_log[r, c] = np.nan
            else:
                v = num[r, c] / coverage[r, c]
                out_smoothed[r, c] = v
                out_log[r, c] = np.log(v if v > floor else floor)
