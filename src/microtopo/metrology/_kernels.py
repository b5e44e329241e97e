"""Numba kernels of the whole-surface parameters: plain loops over plain arrays, no checks."""

from __future__ import annotations

import math

from .._jit import jit, prange


@jit(parallel=True)
def gradient_sums(z, dx, out):
    """Per-row sums for Sdq and Sdr of the finite heights ``z`` on square pixels ``dx``.

    ``out[r]`` = (sum of (dz/dx)^2 over the measured x-neighbour pairs of row r, their
    number, sum of (dz/dy)^2 over the measured pairs of rows r and r+1, their number,
    surface area of the cells between rows r and r+1 whose four corners are measured,
    their number). The area of a cell is ISO 25178-2:2021 eq. (D.15): the mean of its two
    triangulations, i.e. half the sum of its four corner triangles.
    """
    rows, cols = z.shape
    cell = dx * dx
    for r in prange(rows):
        gx = 0.0
        nx = 0
        gy = 0.0
        ny = 0
        area = 0.0
        cells = 0
        for c in range(cols - 1):
            a = z[r, c]
            b = z[r, c + 1]
            if math.isfinite(a) and math.isfinite(b):
                d = (b - a) / dx
                gx += d * d
                nx += 1
        if r + 1 < rows:
            for c in range(cols):
                a = z[r, c]
                b = z[r + 1, c]
                if math.isfinite(a) and math.isfinite(b):
                    d = (b - a) / dx
                    gy += d * d
                    ny += 1
            for c in range(cols - 1):
                z00 = z[r, c]
                z01 = z[r, c + 1]
                z10 = z[r + 1, c]
                z11 = z[r + 1, c + 1]
                if not (
                    math.isfinite(z00)
                    and math.isfinite(z01)
                    and math.isfinite(z10)
                    and math.isfinite(z11)
                ):
                    continue
                # x edges (bottom = row r, top = row r+1) and y edges (left, right), scaled
                xb = (dx * (z01 - z00)) ** 2
                xt = (dx * (z11 - z10)) ** 2
                yl = (dx * (z10 - z00)) ** 2
                yr = (dx * (z11 - z01)) ** 2
                cz = cell * cell
                area += 0.25 * (
                    math.sqrt(xb + yl + cz)
                    + math.sqrt(xb + yr + cz)
                    + math.sqrt(xt + yr + cz)
                    + math.sqrt(xt + yl + cz)
                )
                cells += 1
        out[r, 0] = gx
        out[r, 1] = nx
        out[r, 2] = gy
        out[r, 3] = ny
        out[r, 4] = area
        out[r, 5] = cells
