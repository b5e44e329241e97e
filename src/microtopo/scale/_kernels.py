"""Numba kernels of the out-of-core passes: grouping a chunk's points by row band.

Private: arrays and scalars only, no validation (see ``_store.py``).
"""

from __future__ import annotations

import numpy as np

from .._jit import jit


@jit()
def band_order(pix, cols, band_of_row, band_pixel0, order, local, edges):
    """A stable counting sort of the points by row band.

    ``pix``: flat pixel of every point; ``band_of_row[r]``: the band of grid row ``r``;
    ``band_pixel0[b]``: the flat index of band ``b``'s first pixel. Fills ``order`` (the
    points, band after band, input order kept within each band), ``local`` (their pixel
    within the band, in that order) and ``edges`` (band ``b`` is
    ``order[edges[b]:edges[b + 1]]``; ``edges`` has one entry more than there are bands).
    """
    n = pix.shape[0]
    nb = edges.shape[0] - 1
    band = np.empty(n, dtype=np.int32)
    edges[:] = 0
    for i in range(n):
        b = band_of_row[pix[i] // cols]
        band[i] = b
        edges[b + 1] += 1
    for b in range(nb):
        edges[b + 1] += edges[b]
    pos = edges[:nb].copy()
    for i in range(n):
        b = band[i]
        k = pos[b]
        pos[b] = k + 1
        order[k] = i
        local[k] = pix[i] - band_pixel0[b]
