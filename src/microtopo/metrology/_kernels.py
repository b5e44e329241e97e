"""Numba kernels of the whole-surface parameters: plain loops over plain arrays, no checks."""

from __future__ import annotations

import math

import numpy as np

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
    inv2 = 1.0 / (dx * dx)
    dx2 = dx * dx
    # ``s - s == 0`` holds for a finite sum only (NaN or inf heights are not measured). The
    # cells' areas go into a row buffer first: that loop has no reduction, so it vectorises
    # (4 square roots a cell) without reordering any sum; the buffer is then summed in order
    for r in prange(rows):
        buf = np.empty(max(cols - 1, 1))
        gx = 0.0
        nx = 0
        gy = 0.0
        ny = 0
        area = 0.0
        cells = 0
        for c in range(cols - 1):
            d = z[r, c + 1] - z[r, c]
            ok = d - d == 0.0
            gx += d * d if ok else 0.0
            nx += 1 if ok else 0
        if r + 1 < rows:
            for c in range(cols):
                d = z[r + 1, c] - z[r, c]
                ok = d - d == 0.0
                gy += d * d if ok else 0.0
                ny += 1 if ok else 0
            for c in range(cols - 1):
                z00 = z[r, c]
                z01 = z[r, c + 1]
                z10 = z[r + 1, c]
                z11 = z[r + 1, c + 1]
                total = z00 + z01 + z10 + z11
                ok = total - total == 0.0
                # x edges (bottom = row r, top = row r+1) and y edges (left, right); the
                # triangle of edges a, b has area dx sqrt(a^2 + b^2 + dx^2) / 2
                xb = (z01 - z00) ** 2
                xt = (z11 - z10) ** 2
                yl = (z10 - z00) ** 2
                yr = (z11 - z01) ** 2
                a = (
                    math.sqrt(xb + yl + dx2)
                    + math.sqrt(xb + yr + dx2)
                    + math.sqrt(xt + yr + dx2)
                    + math.sqrt(xt + yl + dx2)
                )
                buf[c] = a if ok else 0.0
                cells += 1 if ok else 0
            for c in range(cols - 1):
                area += buf[c]
        out[r, 0] = gx * inv2
        out[r, 1] = nx
        out[r, 2] = gy * inv2
        out[r, 3] = ny
        out[r, 4] = 0.25 * dx * area
        out[r, 5] = cells
