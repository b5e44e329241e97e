"""Numba kernels of the out-of-core passes: grouping a chunk's points by row band.

Private: arrays and scalars only, no validation (see ``_store.py``).
"""

from __future__ import annotations

import numpy as np

from .._jit import jit


@jit()
def band_order(pix, band_pixel0, order, local, edges):
    """A stable counting sort of the points by row band.

    ``pix``: flat pixel of every point; band ``b`` holds the pixels
    ``band_pixel0[b] <= p < band_pixel0[b + 1]`` (``band_pixel0`` ascending, one entry more
    than there are bands). Fills ``order`` (the points, band after band, input order kept
    within each band), ``local`` (their pixel within the band, in that order) and ``edges``
    (band ``b`` is ``order[edges[b]:edges[b + 1]]``; as long as ``band_pixel0``).
    """
    n = pix.shape[0]
    nb = edges.shape[0] - 1
    band = np.empty(n, dtype=np.int32)
    edges[:] = 0
    b = 0
    for i in range(n):
        p = pix[i]
        if not band_pixel0[b] <= p < band_pixel0[b + 1]:  # scan order: rarely
            lo, hi = 0, nb
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if band_pixel0[mid] <= p:
                    lo = mid
                else:
                    hi = mid
            b = lo
        band[i] = b
        edges[b + 1] += 1
    for k in range(nb):
        edges[k + 1] += edges[k]
    pos = edges[:nb].copy()
    for i in range(n):
        k = band[i]
        j = pos[k]
        pos[k] = j + 1
        order[j] = i
        local[j] = pix[i] - band_pixel0[k]
