"""Numba kernels for plane fitting: weighted moments of large clouds in one pass.

Private: arrays and scalars only, no validation (see ``_plane.py``).
"""

from __future__ import annotations

from .._jit import jit

#: Points per chunk of :func:`chunk_moments` (its rows).
CHUNK = 1 << 16
#: Sums per chunk: weight, 3 first moments, 6 second moments, weighted r^2, points used.
MOMENTS = 12


@jit()
def chunk_moments(xyz, centre, normal, scale, parts, c0, c1):
    """Weighted sum, first and second moments about ``centre`` of the chunks
    ``c0 <= chunk < c1`` (:data:`CHUNK` points each) into the rows of ``parts``
    (chunks, :data:`MOMENTS`): ``[sum_w, sum_w_d (3), sum_w_d_d (xx, xy, xz, yy, yz, zz),
    sum_w_r2, n_used]`` with ``d = x - centre``.

    ``scale <= 0``: every weight is 1 (least squares). Otherwise Tukey's biweight of the
    residual ``r = (x - centre) . normal``: ``w = (1 - (r/scale)^2)^2`` for ``|r| < scale``.
    Summed in scalars per chunk (12 independent chains, the pass is compute-bound); the
    caller adds the chunks' sums in chunk order, so the bits do not depend on how the
    chunks were shared among threads (run in bands by :func:`microtopo._jit.in_bands`).
    """
    n = xyz.shape[0]
    for chunk in range(c0, c1):
        lo = chunk * CHUNK
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = s10 = s11 = 0.0
        for i in range(lo, min(n, lo + CHUNK)):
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
        row = parts[chunk]
        row[0], row[1], row[2], row[3] = s0, s1, s2, s3
        row[4], row[5], row[6], row[7] = s4, s5, s6, s7
        row[8], row[9], row[10], row[11] = s8, s9, s10, s11
