"""Numba kernels for plane fitting: weighted moments of large clouds in one pass.

Private: arrays and scalars only, no validation (see ``_plane.py``).
"""

from __future__ import annotations

import numpy as np

from .._jit import jit

_CHUNK = 1 << 16


@jit()
def weighted_moments(xyz, centre, normal, scale):
    """Weighted sum, first and second moments about ``centre``.

    ``scale <= 0``: every weight is 1 (least squares). Otherwise Tukey's biweight of the
    residual ``r = (x - centre) . normal``: ``w = (1 - (r/scale)^2)^2`` for ``|r| < scale``.
    Returns ``(sum_w, sum_w_d (3,), sum_w_d_d (3, 3), sum_w_r2, n_used)`` with
    ``d = x - centre``. Summed in scalars per chunk of points, the chunks' sums then added
    in order (two-level summation: the same bits on every machine); serial, since the pass
    is memory-bound (a parallel loop ran no faster on 2 cores and cost 10 s of compile
    time).
    """
    n = xyz.shape[0]
    tot = np.zeros(12)
    for lo in range(0, n, _CHUNK):
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = s10 = s11 = 0.0
        for i in range(lo, min(n, lo + _CHUNK)):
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
            s0 += w
            s1 += w * d0
            s2 += w * d1
            s3 += w * d2
            s4 += w * d0 * d0
            s5 += w * d0 * d1
            s6 += w * d0 * d2
            s7 += w * d1 * d1
            s8 += w * d1 * d2
            s9 += w * d2 * d2
            s10 += w * r * r
            s11 += 1.0
        tot[0] += s0
        tot[1] += s1
        tot[2] += s2
        tot[3] += s3
        tot[4] += s4
        tot[5] += s5
        tot[6] += s6
        tot[7] += s7
        tot[8] += s8
        tot[9] += s9
        tot[10] += s10
        tot[11] += s11
    m1 = np.empty(3)
    m1[0], m1[1], m1[2] = tot[1], tot[2], tot[3]
    m2 = np.empty((3, 3))
    m2[0, 0] = tot[4]
    m2[0, 1] = m2[1, 0] = tot[5]
    m2[0, 2] = m2[2, 0] = tot[6]
    m2[1, 1] = tot[7]
    m2[1, 2] = m2[2, 1] = tot[8]
    m2[2, 2] = tot[9]
    return tot[0], m1, m2, tot[10], tot[11]
