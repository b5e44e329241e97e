"""Numba kernels of the synthetic scan generator.

Private: arrays and scalars only, no validation (see ``_synthetic.py``). Grids are node
grids: node ``(iy, ix)`` of an array sits at the plane position ``(gu0 + ix*g, gv0 + iy*g)``.
Every kernel is serial: compiling a parallel loop costs 3-6 s per kernel on the first run
(the demo's scan), for a few hundredths of a second of run time (measured; DESIGN.md).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit


@jit()
def render_strokes(sd, relief, gu0, gv0, g, xs, ys, hws, deps, starts, profiles):
    """Rasterise polyline strokes of varying half-width and depth.

    Stroke ``s`` uses vertices ``starts[s]:starts[s+1]``; one vertex is a disc. For each node
    ``sd`` becomes the minimum of (distance to the stroke's centre line - local half-width),
    negative inside a footprint, and ``relief`` the maximum of ``depth * profile``. Profiles:
    0 V groove ``1 - x``, 1 U groove ``sqrt(1 - x**6)``, 2 bowl ``1 - x**2``, with ``x`` the
    distance over the half-width.
    """
    ny, nx = sd.shape
    for s in range(starts.shape[0] - 1):
        a0 = starts[s]
        a1 = starts[s + 1]
        prof = profiles[s]
        nseg = max(a1 - a0 - 1, 1)
        for k in range(nseg):
            i = a0 + k
            j = i + 1 if a1 - a0 > 1 else i
            ax = xs[i]
            ay = ys[i]
            dx = xs[j] - ax
            dy = ys[j] - ay
            ha = hws[i]
            dh = hws[j] - ha
            da = deps[i]
            dd = deps[j] - da
            margin = max(ha, hws[j]) + 2.0 * g
            ix0 = max(math.floor((min(ax, xs[j]) - margin - gu0) / g), 0)
            ix1 = min(math.ceil((max(ax, xs[j]) + margin - gu0) / g), nx - 1)
            iy0 = max(math.floor((min(ay, ys[j]) - margin - gv0) / g), 0)
            iy1 = min(math.ceil((max(ay, ys[j]) + margin - gv0) / g), ny - 1)
            len2 = dx * dx + dy * dy
            for iy in range(iy0, iy1 + 1):
                py = gv0 + iy * g - ay
                for ix in range(ix0, ix1 + 1):
                    px = gu0 + ix * g - ax
                    t = 0.0
                    if len2 > 0.0:
                        t = (px * dx + py * dy) / len2
                        t = min(max(t, 0.0), 1.0)
                    qx = px - t * dx
                    qy = py - t * dy
                    dist = math.sqrt(qx * qx + qy * qy)
                    hw = ha + t * dh
                    sdist = dist - hw
                    if sdist < sd[iy, ix]:
                        sd[iy, ix] = sdist
                    if dist < hw:
                        x = dist / hw
                        if prof == 0:
                            p = 1.0 - x
                        elif prof == 1:
                            p = math.sqrt(1.0 - x**6)
                        else:
                            p = 1.0 - x * x
                        val = (da + t * dd) * p
                        if val > relief[iy, ix]:
                            relief[iy, ix] = val


@jit()
def render_craters(relief, gu0, gv0, g, cx, cy, r, d):
    """Union (maximum) of paraboloid impact craters ``d * (1 - (rho / r)**2)``."""
    ny, nx = relief.shape
    for c in range(cx.shape[0]):
        rc = r[c]
        ix0 = max(math.floor((cx[c] - rc - gu0) / g), 0)
        ix1 = min(math.ceil((cx[c] + rc - gu0) / g), nx - 1)
        iy0 = max(math.floor((cy[c] - rc - gv0) / g), 0)
        iy1 = min(math.ceil((cy[c] + rc - gv0) / g), ny - 1)
        inv = 1.0 / (rc * rc)
        for iy in range(iy0, iy1 + 1):
            py = gv0 + iy * g - cy[c]
            for ix in range(ix0, ix1 + 1):
                px = gu0 + ix * g - cx[c]
                q = (px * px + py * py) * inv
                if q < 1.0:
                    val = d[c] * (1.0 - q)
                    if val > relief[iy, ix]:
                        relief[iy, ix] = val


@jit()
def _blob_reach(r0, amps, b):
    """The largest radius the outline of blob ``b`` can reach (a loop, not an array
    expression: those cost seconds of compile time each)."""
    total = 1.0
    for k in range(amps.shape[1]):
        total += abs(amps[b, k])
    return r0 * total


@jit()
def _blob_radius(r0, amps, phases, b, theta):
    f = 1.0
    for k in range(amps.shape[1]):
        f += amps[b, k] * math.cos((k + 1) * theta + phases[b, k])
    return r0 * max(f, 0.2)


@jit()
def render_blobs(
    relief,
    code,
    tone,
    gu0,
    gv0,
    g,
    cx,
    cy,
    r0,
    depth,
    edge,
    gamma,
    amps,
    phases,
    shapes,
    codes,
    tones,
):
    """Irregular depressions with outline ``r0 * (1 + sum_k a_k cos(k theta + phi_k))``.

    Shape 0 is a pit with profile ``(1 - x**2)**gamma``; shape 1 a flake scar (spall): a flat
    floor reached by a steep wall ``edge`` wide. Inside, ``code`` is set and ``tone`` raised
    to the blob's tone (with a 0.2 mm soft edge).
    """
    ny, nx = relief.shape
    for b in range(cx.shape[0]):
        reach = _blob_reach(r0[b], amps, b) + 2.0 * g
        ix0 = max(math.floor((cx[b] - reach - gu0) / g), 0)
        ix1 = min(math.ceil((cx[b] + reach - gu0) / g), nx - 1)
        iy0 = max(math.floor((cy[b] - reach - gv0) / g), 0)
        iy1 = min(math.ceil((cy[b] + reach - gv0) / g), ny - 1)
        for iy in range(iy0, iy1 + 1):
            py = gv0 + iy * g - cy[b]
            for ix in range(ix0, ix1 + 1):
                px = gu0 + ix * g - cx[b]
                rho = math.sqrt(px * px + py * py)
                if rho >= reach:
                    continue
                rr = _blob_radius(r0[b], amps, phases, b, math.atan2(py, px))
                if rho >= rr:
                    continue
                x = rho / rr
                if shapes[b] == 0:
                    p = (1.0 - x * x) ** gamma[b]
                else:
                    w = min((rr - rho) / edge[b], 1.0)
                    p = w * w * (3.0 - 2.0 * w) * (1.0 - 0.3 * x)
                val = depth[b] * p
                if val > relief[iy, ix]:
                    relief[iy, ix] = val
                code[iy, ix] = codes[b]
                tv = tones[b] * min((rr - rho) / 0.2, 1.0)
                if tv > tone[iy, ix]:
                    tone[iy, ix] = tv


@jit()
def in_blobs(u, v, cx, cy, r0, amps, phases):
    """Mask of the points inside any of the blobs (outline as in :func:`render_blobs`)."""
    n = u.shape[0]
    nb = cx.shape[0]
    reach = np.empty(nb)
    for b in range(nb):
        reach[b] = _blob_reach(r0[b], amps, b)
    out = np.zeros(n, dtype=np.bool_)
    for p in range(n):
        for b in range(nb):
            dx = u[p] - cx[b]
            dy = v[p] - cy[b]
            rho = math.sqrt(dx * dx + dy * dy)
            if rho < reach[b] and rho < _blob_radius(r0[b], amps, phases, b, math.atan2(dy, dx)):
                out[p] = True
                break
    return out


@jit()
def sample_bilinear(field, gu0, gv0, g, u, v):
    """Bilinear interpolation of a node grid at the points (clamped at the grid edge)."""
    ny, nx = field.shape
    n = u.shape[0]
    out = np.empty(n)
    for p in range(n):
        fx = (u[p] - gu0) / g
        fy = (v[p] - gv0) / g
        ix = min(max(math.floor(fx), 0), nx - 2)
        iy = min(max(math.floor(fy), 0), ny - 2)
        tx = min(max(fx - ix, 0.0), 1.0)
        ty = min(max(fy - iy, 0.0), 1.0)
        a = (1.0 - tx) * field[iy, ix] + tx * field[iy, ix + 1]
        b = (1.0 - tx) * field[iy + 1, ix] + tx * field[iy + 1, ix + 1]
        out[p] = (1.0 - ty) * a + ty * b
    return out


@jit()
def sample_with_gradient(field, gu0, gv0, g, u, v):
    """Bilinear value and gradient (central differences, interpolated) at the points.

    The grid must extend at least two nodes beyond every point.
    """
    ny, nx = field.shape
    n = u.shape[0]
    h = np.empty(n)
    hx = np.empty(n)
    hy = np.empty(n)
    inv2g = 0.5 / g
    for p in range(n):
        fx = (u[p] - gu0) / g
        fy = (v[p] - gv0) / g
        ix = min(max(math.floor(fx), 1), nx - 3)
        iy = min(max(math.floor(fy), 1), ny - 3)
        tx = min(max(fx - ix, 0.0), 1.0)
        ty = min(max(fy - iy, 0.0), 1.0)
        w00 = (1.0 - tx) * (1.0 - ty)
        w01 = tx * (1.0 - ty)
        w10 = (1.0 - tx) * ty
        w11 = tx * ty
        h[p] = (
            w00 * field[iy, ix]
            + w01 * field[iy, ix + 1]
            + w10 * field[iy + 1, ix]
            + w11 * field[iy + 1, ix + 1]
        )
        gx = (
            w00 * (field[iy, ix + 1] - field[iy, ix - 1])
            + w01 * (field[iy, ix + 2] - field[iy, ix])
            + w10 * (field[iy + 1, ix + 1] - field[iy + 1, ix - 1])
            + w11 * (field[iy + 1, ix + 2] - field[iy + 1, ix])
        )
        gy = (
            w00 * (field[iy + 1, ix] - field[iy - 1, ix])
            + w01 * (field[iy + 1, ix + 1] - field[iy - 1, ix + 1])
            + w10 * (field[iy + 2, ix] - field[iy, ix])
            + w11 * (field[iy + 2, ix + 1] - field[iy, ix + 1])
        )
        hx[p] = gx * inv2g
        hy[p] = gy * inv2g
    return h, hx, hy


@jit()
def global_shape(u, v, qa, qb, qc, wkx, wky, wamp, wph):
    """Height and gradient of ``qa u^2 + qb u v + qc v^2 + sum_k A_k sin(k . (u, v) + phi_k)``."""
    n = u.shape[0]
    h = np.empty(n)
    hx = np.empty(n)
    hy = np.empty(n)
    for p in range(n):
        uu = u[p]
        vv = v[p]
        val = qa * uu * uu + qb * uu * vv + qc * vv * vv
        gx = 2.0 * qa * uu + qb * vv
        gy = qb * uu + 2.0 * qc * vv
        for k in range(wkx.shape[0]):
            ph = wkx[k] * uu + wky[k] * vv + wph[k]
            val += wamp[k] * math.sin(ph)
            c = wamp[k] * math.cos(ph)
            gx += c * wkx[k]
            gy += c * wky[k]
        h[p] = val
        hx[p] = gx
        hy[p] = gy
    return h, hx, hy
