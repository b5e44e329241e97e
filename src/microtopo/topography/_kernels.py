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

import numba
import numpy as np

from .._jit import jit, prange

_BLOCK = 128  # columns filtered together along axis 0 (measured: 128 beats 16-64)


@numba.njit(inline="always")
def _push(x, ar, ai, br, bi, coef):
    """Feed ``x`` (NaN counts as 0) into the two complex states: ``s = x + z s``."""
    if x != x:
        x = 0.0
    zr0, zi0, zr1, zi1 = coef[0], coef[1], coef[6], coef[7]
    return (
        x + zr0 * ar - zi0 * ai,
        zr0 * ai + zi0 * ar,
        x + zr1 * br - zi1 * bi,
        zr1 * bi + zi1 * br,
    )


@numba.njit(inline="always")
def _causal(ar, ai, br, bi, coef):
    """Causal output ``Re(c0 s0 + c1 s1)``."""
    return coef[2] * ar - coef[3] * ai + coef[8] * br - coef[9] * bi


@numba.njit(inline="always")
def _anticausal(ar, ai, br, bi, coef):
    """Anti-causal output ``Re(d0 s0 + d1 s1)`` (the states hold x[n+1], x[n+2], ...)."""
    return coef[4] * ar - coef[5] * ai + coef[10] * br - coef[11] * bi


@jit(parallel=True)
def iir_rows(src, dst, coef):
    """Filter every row of ``src`` (axis 1) into ``dst``; NaN counts as zero."""
    scale = coef[12]
    rows, cols = src.shape
    for r in prange(rows):
        ar = ai = br = bi = 0.0
        for c in range(cols):
            ar, ai, br, bi = _push(src[r, c], ar, ai, br, bi, coef)
            dst[r, c] = _causal(ar, ai, br, bi, coef)
        ar = ai = br = bi = 0.0
        for c in range(cols - 1, -1, -1):
            dst[r, c] = scale * (dst[r, c] + _anticausal(ar, ai, br, bi, coef))
            ar, ai, br, bi = _push(src[r, c], ar, ai, br, bi, coef)


@jit(parallel=True)
def iir_cols(src, dst, coef):
    """Filter every column of ``src`` (axis 0) into ``dst``, a block of columns at a time."""
    scale = coef[12]
    rows, cols = src.shape
    nblock = (cols + _BLOCK - 1) // _BLOCK
    for blk in prange(nblock):
        c0 = blk * _BLOCK
        width = min(_BLOCK, cols - c0)
        state = np.zeros((4, _BLOCK))
        for r in range(rows):
            for j in range(width):
                ar, ai, br, bi = _push(
                    src[r, c0 + j], state[0, j], state[1, j], state[2, j], state[3, j], coef
                )
                state[0, j], state[1, j], state[2, j], state[3, j] = ar, ai, br, bi
                dst[r, c0 + j] = _causal(ar, ai, br, bi, coef)
        state[:] = 0.0
        for r in range(rows - 1, -1, -1):
            for j in range(width):
                ar, ai, br, bi = state[0, j], state[1, j], state[2, j], state[3, j]
                dst[r, c0 + j] = scale * (dst[r, c0 + j] + _anticausal(ar, ai, br, bi, coef))
                ar, ai, br, bi = _push(src[r, c0 + j], ar, ai, br, bi, coef)
                state[0, j], state[1, j], state[2, j], state[3, j] = ar, ai, br, bi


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
