"""Numba kernel of the shaded relief (:func:`microtopo.viz.hillshade`).

Private: arrays and scalars only, no validation. Serial over a band of rows (the last two
arguments), so :func:`microtopo._jit.in_bands` runs the bands on all cores.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._jit import jit


@jit()
def hillshade(height, resolution, z_factor, lx, ly, sin_alt, cos_alt, out, lo, hi):
    """Shade in [0, 1] (NaN where ``height`` is NaN) of rows ``lo:hi`` into ``out``."""
    for r in range(lo, hi):
        for c in range(height.shape[1]):
            out[r, c] = _shade(height, r, c, resolution, z_factor, lx, ly, sin_alt, cos_alt)


@jit()
def hillshade_bytes(height, resolution, z_factor, lx, ly, sin_alt, cos_alt, out, lo, hi):
    """The shade stored as gdaldem stores it, ``1 + round(254 shade)`` (uint8, 0 where
    ``height`` is NaN), of rows ``lo:hi`` into ``out``."""
    for r in range(lo, hi):
        for c in range(height.shape[1]):
            s = _shade(height, r, c, resolution, z_factor, lx, ly, sin_alt, cos_alt)
            out[r, c] = 0 if s != s else np.uint8(1.0 + math.floor(254.0 * s + 0.5))


@numba.njit(inline="always")
def _shade(height, r, c, resolution, z_factor, lx, ly, sin_alt, cos_alt):
    """The shade of pixel ``(r, c)``: Horn's 3 x 3 gradient of ``z_factor * height``, edge
    pixels repeated beyond the borders, a NaN neighbour taking the centre's value;
    Lambert's shade of each light ``(lx, ly)`` (horizontal unit vectors) at elevation
    ``asin(sin_alt)``, several lights weighted by the squared gradient component along
    each (``sin_alt`` on a flat pixel); NaN where the pixel is."""
    rows, cols = height.shape
    z = np.float64(height[r, c])
    if z != z:
        return np.nan
    ru = r - 1 if r > 0 else 0
    rd = r + 1 if r < rows - 1 else rows - 1
    cl = c - 1 if c > 0 else 0
    cr = c + 1 if c < cols - 1 else cols - 1
    ul, u, ur = height[ru, cl], height[ru, c], height[ru, cr]
    ml, mr = height[r, cl], height[r, cr]
    dl, d, dr = height[rd, cl], height[rd, c], height[rd, cr]
    ul = z if ul != ul else ul
    u = z if u != u else u
    ur = z if ur != ur else ur
    ml = z if ml != ml else ml
    mr = z if mr != mr else mr
    dl = z if dl != dl else dl
    d = z if d != d else d
    dr = z if dr != dr else dr
    scale = z_factor / (8.0 * resolution)
    gx = ((ur + 2.0 * mr + dr) - (ul + 2.0 * ml + dl)) * scale  # east
    gy = ((ul + 2.0 * u + ur) - (dl + 2.0 * d + dr)) * scale  # north: up the rows
    norm = math.sqrt(1.0 + gx * gx + gy * gy)
    if lx.shape[0] == 1:
        shade = (sin_alt - cos_alt * (lx[0] * gx + ly[0] * gy)) / norm
    else:
        num = 0.0
        den = 0.0
        for j in range(lx.shape[0]):
            along = lx[j] * gx + ly[j] * gy
            lit = (sin_alt - cos_alt * along) / norm
            w = along * along
            num += w * (lit if lit > 0.0 else 0.0)
            den += w
        shade = num / den if den > 0.0 else sin_alt
    return min(max(shade, 0.0), 1.0)
