"""Numba kernels for plane fitting: weighted moments of large clouds in one pass.

Private: arrays and scalars only, no validation (see ``_plane.py``).
"""

from __future__ import annotations

import numpy as np

from .._jit import jit, prange

_CHUNK = 1 << 16


@jit(parallel=True)
def weighted_moments(xyz, centre, normal, scale):
    """Weighted sum, first and second moments about ``centre``.

    ``scale <= 0``: every weight is 1 (least squares). Otherwise Tukey's biweight of the
    residual ``r = (x - centre) . normal``: ``w = (1 - (r/scale)^2)^2`` for ``|r| < scale``.
    Returns ``(sum_w, sum_w_d (3,), sum_w_d_d (3, 3), sum_w_r2)`` with ``d = x - centre``.
    """
    n = xyz.shape[0]
    nchunk = (n + _CHUNK - 1) // _CHUNK
    part = np.zeros((nchunk, 14))
    for c in prange(nchunk):
        acc = np.zeros(14)
        for i in range(c * _CHUNK, min(n, (c + 1) * _CHUNK)):
            d0 = xyz[i, 0] - centre[0]
            d1 = xyz[i, 1] - centre[1]
            d2 = xyz[i, 2] - centre[2]
            r = d0 * normal[0] + d1 * normal[1] + d2 * normal[2]
            w = 1.0
            if scale > 0.0:
                t = r / scale
                if t * t >= 1.0:
                    continue
                w = (1.0 - t * t) * (1.0 - t * t)
            acc[0] += w
            acc[1] += w * d0
            acc[2] += w * d1
            acc[3] += w * d2
            acc[4] += w * d0 * d0
            acc[5] += w * d0 * d1
            acc[6] += w * d0 * d2
            acc[7] += w * d1 * d1
            acc[8] += w * d1 * d2
            acc[9] += w * d2 * d2
            acc[10] += w * r * r
            acc[11] += 1.0
        part[c] = acc
    tot = np.zeros(14)
    for c in range(nchunk):  # in chunk order: the same sums on every machine and thread count
        for k in range(14):
            tot[k] += part[c, k]
    m1 = np.empty(3)
    for k in range(3):
        m1[k] = tot[1 + k]
    m2 = np.empty((3, 3))
    m2[0, 0] = tot[4]
    m2[0, 1] = m2[1, 0] = tot[5]
    m2[0, 2] = m2[2, 0] = tot[6]
    m2[1, 1] = tot[7]
    m2[1, 2] = m2[2, 1] = tot[8]
    m2[2, 2] = tot[9]
    return tot[0], m1, m2, tot[10], tot[11]
