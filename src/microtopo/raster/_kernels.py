"""Numba kernels for projecting points into the plane frame and aggregating them per pixel.

Private: arrays and scalars only, no validation (see ``_rasterize.py``). The kernels of
the in-memory extraction are serial and work on a band (their last two arguments), run on
all cores by :func:`microtopo._jit.in_bands` (no ``parallel=True`` compile time).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, prange

#: Points per chunk of :func:`chunk_bounds_uv` (its rows).
BOUNDS_CHUNK = 1 << 16


@jit()
def chunk_bounds_uv(xyz, origin, e1, e2, parts, c0, c1):
    """Min and max of the plane coordinates ``(umin, umax, vmin, vmax)`` of the chunks
    ``c0 <= chunk < c1`` of :data:`BOUNDS_CHUNK` points into the rows of ``parts``
    (a band of :func:`microtopo._jit.in_bands`; the caller takes min and max over rows)."""
    n = xyz.shape[0]
    for chunk in range(c0, c1):
        umin = np.inf
        umax = -np.inf
        vmin = np.inf
        vmax = -np.inf
        for i in range(chunk * BOUNDS_CHUNK, min(n, (chunk + 1) * BOUNDS_CHUNK)):
            d0 = xyz[i, 0] - origin[0]
            d1 = xyz[i, 1] - origin[1]
            d2 = xyz[i, 2] - origin[2]
            u = d0 * e1[0] + d1 * e1[1] + d2 * e1[2]
            v = d0 * e2[0] + d1 * e2[1] + d2 * e2[2]
            umin = min(umin, u)
            umax = max(umax, u)
            vmin = min(vmin, v)
            vmax = max(vmax, v)
        parts[chunk, 0], parts[chunk, 1] = umin, umax
        parts[chunk, 2], parts[chunk, 3] = vmin, vmax


@jit(parallel=True)
def in_cells(xyz, origin, e1, e2, u0, v0, cell_u, cell_v, nu, nv, chosen):
    """Mask of the points whose (u, v) fall in a cell of a coarse grid marked in ``chosen``.

    Cell ``(i, j)`` covers ``u0 + i*cell_u <= u < u0 + (i+1)*cell_u`` (and likewise in v);
    ``chosen`` is a boolean array of shape ``(nu, nv)``.
    """
    n = xyz.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    inv_u = 1.0 / cell_u
    inv_v = 1.0 / cell_v
    for k in prange(n):
        d0 = xyz[k, 0] - origin[0]
        d1 = xyz[k, 1] - origin[1]
        d2 = xyz[k, 2] - origin[2]
        i = math.floor((d0 * e1[0] + d1 * e1[1] + d2 * e1[2] - u0) * inv_u)
        j = math.floor((d0 * e2[0] + d1 * e2[1] + d2 * e2[2] - v0) * inv_v)
        if 0 <= i < nu and 0 <= j < nv and chosen[i, j]:
            out[k] = True
    return out


@jit()
def pixel_depth(xyz, origin, e1, e2, normal, u0, v0, res, rows, cols, pix, depth, lo, hi):
    """Flat pixel index and depth (minus height above the plane) of the points
    ``lo <= i < hi`` (a band of :func:`microtopo._jit.in_bands`)."""
    inv = 1.0 / res
    for i in range(lo, hi):
        d0 = xyz[i, 0] - origin[0]
        d1 = xyz[i, 1] - origin[1]
        d2 = xyz[i, 2] - origin[2]
        u = d0 * e1[0] + d1 * e1[1] + d2 * e1[2]
        v = d0 * e2[0] + d1 * e2[1] + d2 * e2[2]
        h = d0 * normal[0] + d1 * normal[1] + d2 * normal[2]
        # clamp, then truncate: floor for the values kept, and it vectorises (1.4x)
        c = np.int64(max(min((u - u0) * inv, cols - 1.0), 0.0))
        r = np.int64(max(min((v0 - v) * inv, rows - 1.0), 0.0))
        pix[i] = r * cols + c
        depth[i] = -h


@jit()
def accumulate_layers(
    pix, values, rgb, labels, as_count, total, count, rgb_total, votes, rgb_out, labels_out, lo, hi
):
    """The per-pixel layers of the points whose pixel ``p = pix[i]`` lies in the band
    ``lo <= p < hi``, in one read of the points: each thread of
    :func:`microtopo._jit.in_bands` reads every point and writes only its own pixels.

    Always ``count`` (int32 zeros). A layer whose input is empty (length 0) is skipped:
    the mean of ``values`` into ``total`` (float64 zeros; the count instead with
    ``as_count``; NaN without points), the mean colour of ``rgb`` (P, 3) uint8 into
    ``rgb_out`` (rounded, 0 without points; sums in ``rgb_total`` uint32 zeros, exact up
    to 16 M points per pixel), the majority of ``labels`` (``0 <= label <
    votes.shape[1]``, negative: unlabelled; the smallest class winning ties) into
    ``labels_out`` (pre-filled with the no-label value; votes in ``votes`` int32 zeros).
    The tallies are numpy's zeros: its memory comes in huge pages and is faster to touch
    the first time than a kernel's own. One pass instead of three (sum, colour, labels):
    the points' pixel indices are read once.
    """
    sums = total.shape[0] > 0
    colour = rgb.shape[0] > 0
    voted = labels.shape[0] > 0
    for i in range(pix.shape[0]):
        p = pix[i]
        if lo <= p < hi:
            count[p] += 1
            if sums:
                total[p] += values[i]
            if colour:
                rgb_total[p, 0] += rgb[i, 0]
                rgb_total[p, 1] += rgb[i, 1]
                rgb_total[p, 2] += rgb[i, 2]
            if voted:
                k = labels[i]
                if k >= 0:
                    votes[p, k] += 1
    for p in range(lo, hi):
        n = count[p]
        if sums:
            if n == 0:
                total[p] = np.nan
            elif as_count:
                total[p] = n
            else:
                total[p] = total[p] / n
        if colour:
            for c in range(3):
                rgb_out[p, c] = np.uint8(np.rint(rgb_total[p, c] / n)) if n > 0 else 0
        if voted:
            best = 0
            for k in range(votes.shape[1]):
                if votes[p, k] > best:
                    best = votes[p, k]
                    labels_out[p] = k


@jit()
def accumulate_extreme(pix, values, out, use_max):
    """Per-pixel minimum (or maximum) of ``values`` into ``out`` (pre-filled with NaN; the
    values are finite)."""
    for i in range(pix.shape[0]):
        p = pix[i]
        x = values[i]
        o = out[p]
        if o != o or (x > o if use_max else x < o):
            out[p] = x


@jit()
def sorted_group_median(sorted_pix, sorted_values, out):
    """Median of each run of equal ``sorted_pix`` (values sorted within runs) into ``out``."""
    n = sorted_pix.shape[0]
    start = 0
    while start < n:
        p = sorted_pix[start]
        end = start + 1
        while end < n and sorted_pix[end] == p:
            end += 1
        m = end - start
        mid = start + m // 2
        if m % 2 == 1:
            out[p] = sorted_values[mid]
        else:
            out[p] = 0.5 * (sorted_values[mid - 1] + sorted_values[mid])
        start = end


# ----------------------------------------------------------------------- triangle meshes


@jit(parallel=True)
def plane_uvd(xyz, origin, e1, e2, normal, u, v, d):
    """Plane coordinates ``u``, ``v`` and depth ``d`` (minus height) of every vertex."""
    for i in prange(xyz.shape[0]):
        d0 = xyz[i, 0] - origin[0]
        d1 = xyz[i, 1] - origin[1]
        d2 = xyz[i, 2] - origin[2]
        u[i] = d0 * e1[0] + d1 * e1[1] + d2 * e1[2]
        v[i] = d0 * e2[0] + d1 * e2[1] + d2 * e2[2]
        d[i] = -(d0 * normal[0] + d1 * normal[1] + d2 * normal[2])


@jit()
def _edge(ax, ay, bx, by, px, py):
    """Edge function of (a -> b) at p, computed from the lexicographically smaller end.

    The two triangles sharing an edge see it in opposite directions; evaluating from the
    same end makes their values exact negatives, so the tie rule below gives a pixel
    centre on a shared edge to exactly one of them.
    """
    if ax < bx or (ax == bx and ay < by):
        return (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    return -((ax - bx) * (py - by) - (ay - by) * (px - bx))


@jit()
def _owns_edge(ax, ay, bx, by):
    """Tie rule for a centre exactly on edge (a -> b): true for one direction only."""
    dy = by - ay
    return dy > 0 or (dy == 0 and bx - ax < 0)


@jit(parallel=True)
def rasterize_triangles(
    u, v, d, faces, u0, v0, res, rows, cols, nbands, farthest, depth, count, winner
):
    """Z-buffer rasterization of triangles in the plane frame.

    Pixel centre ``(r, c)`` is at ``u = u0 + (c + 0.5) res``, ``v = v0 - (r + 0.5) res``.
    For every triangle (vertex indices ``faces[t]``; per-vertex ``u``, ``v``, depth ``d``)
    the pixels whose centres lie inside it get the barycentric depth; ``count`` counts the
    covering triangles and ``depth`` keeps the smallest depth (nearest to the viewer, or
    the largest when ``farthest``), ``winner`` the index of that triangle (first one on
    ties). ``depth`` must be pre-filled with +inf (-inf when ``farthest``), ``winner``
    with -1. Centres on an edge shared by two triangles are counted once (top-left rule).
    Thread ``b`` owns a band of rows: no two threads write the same pixel and the result
    does not depend on the number of threads. Triangles of zero projected area are skipped.
    """
    inv = 1.0 / res
    ntri = faces.shape[0]
    for b in prange(nbands):
        r_lo = b * rows // nbands
        r_hi = (b + 1) * rows // nbands
        for t in range(ntri):
            i0 = faces[t, 0]
            i1 = faces[t, 1]
            i2 = faces[t, 2]
            y0 = (v0 - v[i0]) * inv - 0.5
            y1 = (v0 - v[i1]) * inv - 0.5
            y2 = (v0 - v[i2]) * inv - 0.5
            rmin = max(math.ceil(min(y0, min(y1, y2))), r_lo)
            rmax = min(math.floor(max(y0, max(y1, y2))), r_hi - 1)
            if rmin > rmax:
                continue
            x0 = (u[i0] - u0) * inv - 0.5
            x1 = (u[i1] - u0) * inv - 0.5
            x2 = (u[i2] - u0) * inv - 0.5
            cmin = max(math.ceil(min(x0, min(x1, x2))), 0)
            cmax = min(math.floor(max(x0, max(x1, x2))), cols - 1)
            if cmin > cmax:
                continue
            z0 = d[i0]
            z1 = d[i1]
            z2 = d[i2]
            area = _edge(x0, y0, x1, y1, x2, y2)
            if area == 0.0 or not math.isfinite(area):
                continue
            if area < 0.0:  # make the vertex order positive in pixel space
                x1, x2 = x2, x1
                y1, y2 = y2, y1
                z1, z2 = z2, z1
                area = -area
            own0 = _owns_edge(x1, y1, x2, y2)
            own1 = _owns_edge(x2, y2, x0, y0)
            own2 = _owns_edge(x0, y0, x1, y1)
            for r in range(rmin, rmax + 1):
                py = float(r)
                for c in range(cmin, cmax + 1):
                    px = float(c)
                    w0 = _edge(x1, y1, x2, y2, px, py)
                    if w0 < 0.0 or (w0 == 0.0 and not own0):
                        continue
                    w1 = _edge(x2, y2, x0, y0, px, py)
                    if w1 < 0.0 or (w1 == 0.0 and not own1):
                        continue
                    w2 = _edge(x0, y0, x1, y1, px, py)
                    if w2 < 0.0 or (w2 == 0.0 and not own2):
                        continue
                    wsum = w0 + w1 + w2
                    if wsum <= 0.0:
                        continue
                    z = (w0 * z0 + w1 * z1 + w2 * z2) / wsum
                    p = r * cols + c
                    count[p] += 1
                    if (z > depth[p]) if farthest else (z < depth[p]):
                        depth[p] = z
                        winner[p] = t


@jit()
def level_row_sums(h, x, zref, out, lo, hi):
    """Per row r of the rows ``lo <= r < hi``: (count, sum x, sum x^2, sum z, sum x z) of
    the finite heights ``z = h - zref``, ``x`` the columns' centred coordinates."""
    cols = h.shape[1]
    for r in range(lo, hi):
        n = 0.0
        sx = 0.0
        sxx = 0.0
        sz = 0.0
        sxz = 0.0
        for c in range(cols):
            z = h[r, c]
            if math.isfinite(z):
                z -= zref
                xc = x[c]
                n += 1.0
                sx += xc
                sxx += xc * xc
                sz += z
                sxz += xc * z
        out[r, 0] = n
        out[r, 1] = sx
        out[r, 2] = sxx
        out[r, 3] = sz
        out[r, 4] = sxz


@jit()
def level_apply(h, x, y, z0, slope_x, slope_y, depth, count, squares, lo, hi):
    """``depth = z0 + slope_x x + slope_y y - h`` and ``count = 1`` where ``h`` is finite
    (NaN and 0 elsewhere), and per row the sum of the squared depths."""
    cols = h.shape[1]
    for r in range(lo, hi):
        base = z0 + slope_y * y[r]
        s = 0.0
        for c in range(cols):
            z = h[r, c]
            if math.isfinite(z):
                d = base + slope_x * x[c] - z
                depth[r, c] = d
                count[r, c] = 1
                s += d * d
            else:
                depth[r, c] = np.nan
                count[r, c] = 0
        squares[r] = s
