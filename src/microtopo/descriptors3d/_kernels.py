"""Numba kernels of the dense 3D descriptors: plain loops over plain arrays.

The wrappers in :mod:`microtopo.descriptors3d._describe` validate the inputs, find the
neighbours and allocate the outputs; nothing here checks its arguments. Conventions shared
by every kernel:

- ``points`` (P, 3) and ``normals`` (P, 3) are float64; a normal may be NaN (no normal);
- ``queries`` (n,) holds the point index of every query point;
- ``nbr`` (n, K) holds the indices of its neighbours within the radius, sorted by distance
  (the query itself among them), and ``cnt`` (n,) how many of each row are valid;
- every query owns its output row, so the loops over queries run in parallel.

The definitions (PCL 1.13's conventions) are in the docstrings of the public functions and
in DESIGN.md ("Dense 3D descriptors").
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, prange

#: PFH subdivisions per pair feature (125 = 5**3 bins).
PFH_SUBDIV = 5
#: FPFH bins per pair feature (33 = 3 x 11).
FPFH_BINS = 11
#: SHOT: cosine bins (11 slots per volume), volumes (8 azimuth x 2 radial x 2 elevation).
SHOT_COS_BINS = 10
SHOT_VOLUMES = 32
SHOT_SIZE = SHOT_VOLUMES * (SHOT_COS_BINS + 1)
#: 3DSC bins: radial (fastest), elevation, azimuth.
SC_RADIAL = 15
SC_ELEVATION = 11
SC_AZIMUTH = 12
SC_SIZE = SC_RADIAL * SC_ELEVATION * SC_AZIMUTH

# --------------------------------------------------------------------------- helpers


@jit()
def eigh3(a, w, v):
    """Eigen-decomposition of the symmetric 3x3 ``a`` (overwritten) by cyclic Jacobi.

    ``w`` receives the eigenvalues in ascending order, the columns of ``v`` the unit
    eigenvectors in the same order.
    """
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    for _ in range(32):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        scale = abs(a[0, 0]) + abs(a[1, 1]) + abs(a[2, 2])
        if off == 0.0 or math.sqrt(off) <= 1e-17 * scale:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = a[p, q]
            if apq == 0.0:
                continue
            theta = (a[q, q] - a[p, p]) / (2.0 * apq)
            if abs(theta) > 1e150:
                t = 0.5 / theta
            else:
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            r = 3 - p - q  # the third index
            arp = a[r, p]
            arq = a[r, q]
            a[r, p] = a[p, r] = c * arp - s * arq
            a[r, q] = a[q, r] = s * arp + c * arq
            a[p, p] -= t * apq
            a[q, q] += t * apq
            a[p, q] = a[q, p] = 0.0
            for k in range(3):
                vkp = v[k, p]
                vkq = v[k, q]
                v[k, p] = c * vkp - s * vkq
                v[k, q] = s * vkp + c * vkq
    for i in range(3):
        w[i] = a[i, i]
    # sort ascending (three elements), moving the eigenvector columns along
    for i in range(2):
        m = i
        for j in range(i + 1, 3):
            if w[j] < w[m]:
                m = j
        if m != i:
            w[i], w[m] = w[m], w[i]
            for k in range(3):
                v[k, i], v[k, m] = v[k, m], v[k, i]


@jit()
def pair_features(points, normals, a, b):
    """PCL's pair features ``(f1, f2, f3)`` of source ``a`` and target ``b``, and whether
    they are finite.

    Degenerate pairs (coincident points, or the source normal along the line joining
    them) give (0, 0, 0), as in PCL, and are counted by the callers.
    """
    dx = points[b, 0] - points[a, 0]
    dy = points[b, 1] - points[a, 1]
    dz = points[b, 2] - points[a, 2]
    f4 = math.sqrt(dx * dx + dy * dy + dz * dz)
    if f4 == 0.0:
        return 0.0, 0.0, 0.0, True
    n1x, n1y, n1z = normals[a, 0], normals[a, 1], normals[a, 2]
    n2x, n2y, n2z = normals[b, 0], normals[b, 1], normals[b, 2]
    a1 = (n1x * dx + n1y * dy + n1z * dz) / f4
    a2 = (n2x * dx + n2y * dy + n2z * dz) / f4
    if not (math.isfinite(a1) and math.isfinite(a2)):
        return 0.0, 0.0, 0.0, False
    # PCL swaps when acos|a1| > acos|a2|; acos of |a2| > 1 (rounding) is NaN: no swap
    if abs(a1) < abs(a2) and abs(a2) <= 1.0:
        ux, uy, uz = n2x, n2y, n2z
        tx, ty, tz = n1x, n1y, n1z
        dx, dy, dz = -dx, -dy, -dz
        f3 = -a2
    else:
        ux, uy, uz = n1x, n1y, n1z
        tx, ty, tz = n2x, n2y, n2z
        f3 = a1
    # Darboux frame: u, v = d x u / |d x u|, w = u x v
    vx = dy * uz - dz * uy
    vy = dz * ux - dx * uz
    vz = dx * uy - dy * ux
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vn == 0.0:
        return 0.0, 0.0, 0.0, True
    vx /= vn
    vy /= vn
    vz /= vn
    wx = uy * vz - uz * vy
    wy = uz * vx - ux * vz
    wz = ux * vy - uy * vx
    f2 = vx * tx + vy * ty + vz * tz
    f1 = math.atan2(wx * tx + wy * ty + wz * tz, ux * tx + uy * ty + uz * tz)
    return f1, f2, f3, True


@jit()
def bin_angle(f, nbins):
    """Bin of an angle in [-pi, pi] among ``nbins`` equal bins (clamped)."""
    h = math.floor(nbins * ((f + math.pi) / (2.0 * math.pi)))
    return min(max(h, 0), nbins - 1)


@jit()
def bin_unit(f, nbins):
    """Bin of a value in [-1, 1] among ``nbins`` equal bins (clamped)."""
    h = math.floor(nbins * ((f + 1.0) * 0.5))
    return min(max(h, 0), nbins - 1)


@jit()
def _dist2(points, a, b):
    dx = points[b, 0] - points[a, 0]
    dy = points[b, 1] - points[a, 1]
    dz = points[b, 2] - points[a, 2]
    return dx * dx + dy * dy + dz * dz


# --------------------------------------------------------------------------- normals


@jit(parallel=True)
def normals(points, queries, nbr, cnt, ux, uy, uz, out):
    """Unit normals by PCA of the neighbours (centroid-centred covariance; the eigenvector
    of the smallest eigenvalue), oriented toward (ux, uy, uz); NaN with < 3 neighbours."""
    for i in prange(queries.shape[0]):
        k = cnt[i]
        if k < 3:
            out[i, 0] = out[i, 1] = out[i, 2] = np.nan
            continue
        cx = cy = cz = 0.0
        for j in range(k):
            q = nbr[i, j]
            cx += points[q, 0]
            cy += points[q, 1]
            cz += points[q, 2]
        cx /= k
        cy /= k
        cz /= k
        a = np.zeros((3, 3))
        for j in range(k):
            q = nbr[i, j]
            x = points[q, 0] - cx
            y = points[q, 1] - cy
            z = points[q, 2] - cz
            a[0, 0] += x * x
            a[0, 1] += x * y
            a[0, 2] += x * z
            a[1, 1] += y * y
            a[1, 2] += y * z
            a[2, 2] += z * z
        a[1, 0] = a[0, 1]
        a[2, 0] = a[0, 2]
        a[2, 1] = a[1, 2]
        w = np.empty(3)
        v = np.empty((3, 3))
        eigh3(a, w, v)
        nx, ny, nz = v[0, 0], v[1, 0], v[2, 0]
        if nx * ux + ny * uy + nz * uz < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        out[i, 0] = nx
        out[i, 1] = ny
        out[i, 2] = nz


# --------------------------------------------------------------------------- PFH, FPFH


@jit(parallel=True)
def pfh(points, normals, queries, nbr, cnt, out):
    """PFH: every pair (i > j) of the neighbourhood (the query included) binned in 5**3
    bins (index b1 + 5 b2 + 25 b3); each pair adds 100 / (k (k - 1) / 2)."""
    nb = PFH_SUBDIV
    for i in prange(queries.shape[0]):
        for h in range(out.shape[1]):
            out[i, h] = 0.0
        k = cnt[i]
        if k < 2:
            continue
        inc = 100.0 / ((k * (k - 1)) // 2)
        for a in range(k):
            pa = nbr[i, a]
            for b in range(a):
                f1, f2, f3, ok = pair_features(points, normals, pa, nbr[i, b])
                if ok:
                    h = bin_angle(f1, nb) + nb * bin_unit(f2, nb) + nb * nb * bin_unit(f3, nb)
                    out[i, h] += inc


@jit(parallel=True)
def spfh(points, normals, queries, nbr, cnt, out):
    """SPFH: the pairs (query, neighbour) for every neighbour other than the query itself
    (by index), in three 11-bin histograms; each pair adds 100 / (k - 1)."""
    nb = FPFH_BINS
    for i in prange(queries.shape[0]):
        for h in range(out.shape[1]):
            out[i, h] = 0.0
        k = cnt[i]
        if k < 2:
            continue
        p = queries[i]
        inc = 100.0 / (k - 1)
        for j in range(k):
            q = nbr[i, j]
            if q == p:
                continue
            f1, f2, f3, ok = pair_features(points, normals, p, q)
            if ok:
                out[i, bin_angle(f1, nb)] += inc
                out[i, nb + bin_unit(f2, nb)] += inc
                out[i, 2 * nb + bin_unit(f3, nb)] += inc


@jit(parallel=True)
def fpfh(points, queries, nbr, cnt, row_of, spfh, out):
    """FPFH in PCL's form: sum over the neighbours at a distance d > 0 of SPFH / d**2
    (``row_of[q]`` is the row of point q in ``spfh``), each 11-bin block rescaled to sum
    to 100; no SPFH of the query itself (every neighbour at distance 0 is left out)."""
    nb = FPFH_BINS
    for i in prange(queries.shape[0]):
        for h in range(out.shape[1]):
            out[i, h] = 0.0
        p = queries[i]
        for j in range(cnt[i]):
            d2 = _dist2(points, p, nbr[i, j])
            if d2 == 0.0:
                continue
            w = 1.0 / d2
            r = row_of[nbr[i, j]]
            for h in range(3 * nb):
                out[i, h] += spfh[r, h] * w
        for blk in range(3):
            s = 0.0
            for h in range(blk * nb, (blk + 1) * nb):
                s += out[i, h]
            if s != 0.0:
                s = 100.0 / s
                for h in range(blk * nb, (blk + 1) * nb):
                    out[i, h] *= s


# --------------------------------------------------------------------------- SHOT


@jit()
def _majority_sign(vij, m, ax, ay, az):
    """+1 or -1: the sign that puts most neighbours on the positive side of axis a (ties:
    the 5 neighbours around the median distance decide, as in PCL)."""
    plus = 0
    for j in range(m):
        if vij[j, 0] * ax + vij[j, 1] * ay + vij[j, 2] * az >= 0.0:
            plus += 1
    balance = 2 * plus - m
    if balance == 0:
        mid = m // 2
        count = 0
        for j in range(mid - 2, mid + 3):
            if vij[j, 0] * ax + vij[j, 1] * ay + vij[j, 2] * az > 0.0:
                count += 1
        return -1.0 if count < 3 else 1.0
    return -1.0 if balance < 0 else 1.0


@jit(parallel=True)
def shot_lrf(points, queries, nbr, cnt, radius, out):
    """SHOT's local reference frame: rows x, y, z of ``out[i]`` (NaN with < 5 neighbours
    distinct from the query point)."""
    for i in prange(queries.shape[0]):
        p = queries[i]
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        k = cnt[i]
        vij = np.empty((max(k, 1), 3))
        a = np.zeros((3, 3))
        total = 0.0
        m = 0
        for j in range(k):
            q = nbr[i, j]
            x = points[q, 0] - px
            y = points[q, 1] - py
            z = points[q, 2] - pz
            if x == 0.0 and y == 0.0 and z == 0.0:
                continue
            vij[m, 0] = x
            vij[m, 1] = y
            vij[m, 2] = z
            w = radius - math.sqrt(x * x + y * y + z * z)
            a[0, 0] += w * x * x
            a[0, 1] += w * x * y
            a[0, 2] += w * x * z
            a[1, 1] += w * y * y
            a[1, 2] += w * y * z
            a[2, 2] += w * z * z
            total += w
            m += 1
        if m < 5:
            for r in range(3):
                for c in range(3):
                    out[i, r, c] = np.nan
            continue
        a[1, 0] = a[0, 1]
        a[2, 0] = a[0, 2]
        a[2, 1] = a[1, 2]
        for r in range(3):
            for c in range(3):
                a[r, c] /= total
        w3 = np.empty(3)
        v = np.empty((3, 3))
        eigh3(a, w3, v)
        sx = _majority_sign(vij, m, v[0, 2], v[1, 2], v[2, 2])
        sz = _majority_sign(vij, m, v[0, 0], v[1, 0], v[2, 0])
        xx, xy, xz = sx * v[0, 2], sx * v[1, 2], sx * v[2, 2]
        zx, zy, zz = sz * v[0, 0], sz * v[1, 0], sz * v[2, 0]
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2] = xx, xy, xz
        out[i, 2, 0], out[i, 2, 1], out[i, 2, 2] = zx, zy, zz
        out[i, 1, 0] = zy * xz - zz * xy
        out[i, 1, 1] = zz * xx - zx * xz
        out[i, 1, 2] = zx * xy - zy * xx


@jit()
def _shot_sector(x, y):
    """Azimuth sector 0-7 of (x, y): 45-degree sectors from -pi, with PCL's ties."""
    upper = y > 0.0 or (y == 0.0 and x < 0.0)
    right = x > 0.0 or (x == 0.0 and y > 0.0)
    half = 1 if (right != upper) else 0  # the quadrant within the half plane
    sector = 4 * (1 if upper else 0) + 2 * half
    if x * y > 0.0 or x == 0.0:
        if abs(x) < abs(y):
            sector += 1
    elif abs(x) > abs(y):
        sector += 1
    return sector


@jit(parallel=True)
def shot(points, normals, queries, nbr, cnt, lrf, radius, out):
    """SHOT 352 (see :func:`microtopo.descriptors3d.shot`): each neighbour at distance > 0
    votes in its volume (8 azimuth sectors x 2 shells x 2 elevations) and cosine slot of
    ``normal . z``, shared linearly with the next cosine slot, shell, elevation and
    sector (a sum of four 1D interpolations); L2-normalised. NaN with < 5 neighbours or
    an invalid frame."""
    nslot = SHOT_COS_BINS + 1
    half = radius / 2.0
    quarter = radius / 4.0
    three_q = 3.0 * radius / 4.0
    q45 = math.pi / 4.0
    q90 = math.pi / 2.0
    q135 = 3.0 * math.pi / 4.0
    for i in prange(queries.shape[0]):
        k = cnt[i]
        if k < 5 or not math.isfinite(lrf[i, 0, 0] + lrf[i, 1, 0] + lrf[i, 2, 0]):
            for h in range(SHOT_SIZE):
                out[i, h] = np.nan
            continue
        for h in range(SHOT_SIZE):
            out[i, h] = 0.0
        p = queries[i]
        xx, xy, xz = lrf[i, 0, 0], lrf[i, 0, 1], lrf[i, 0, 2]
        yx, yy, yz = lrf[i, 1, 0], lrf[i, 1, 1], lrf[i, 1, 2]
        zx, zy, zz = lrf[i, 2, 0], lrf[i, 2, 1], lrf[i, 2, 2]
        for j in range(k):
            q = nbr[i, j]
            cosine = normals[q, 0] * zx + normals[q, 1] * zy + normals[q, 2] * zz
            if not math.isfinite(cosine):
                continue
            dx = points[q, 0] - points[p, 0]
            dy = points[q, 1] - points[p, 1]
            dz = points[q, 2] - points[p, 2]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            if dist < 1e-15:
                continue
            cosine = min(max(cosine, -1.0), 1.0)
            bd = (1.0 + cosine) * SHOT_COS_BINS / 2.0
            x = dx * xx + dy * xy + dz * xz
            y = dx * yx + dy * yy + dz * yz
            z = dx * zx + dy * zy + dz * zz
            if abs(x) < 1e-30:
                x = 0.0
            if abs(y) < 1e-30:
                y = 0.0
            if abs(z) < 1e-30:
                z = 0.0
            vol = 4 * _shot_sector(x, y) + (2 if dist > half else 0) + (1 if z > 0.0 else 0)
            step = math.floor(bd + 0.5)
            bd -= step
            weight = 1.0 - abs(bd)
            # cosine: the next slot up or down; slot indices wrap modulo 10 (PCL)
            if bd > 0.0:
                out[i, vol * nslot + (step + 1) % SHOT_COS_BINS] += bd
            else:
                out[i, vol * nslot + (step - 1 + SHOT_COS_BINS) % SHOT_COS_BINS] -= bd
            # radial: the other shell between the shell centres R/4 and 3R/4
            if dist > half:
                rd = (dist - three_q) / half
                if dist > three_q:
                    weight += 1.0 - rd
                else:
                    weight += 1.0 + rd
                    out[i, (vol - 2) * nslot + step] -= rd
            else:
                rd = (dist - quarter) / half
                if dist < quarter:
                    weight += 1.0 + rd
                else:
                    weight += 1.0 - rd
                    out[i, (vol + 2) * nslot + step] += rd
            # elevation: the other hemisphere between the centres 45 and 135 degrees
            inclination = math.acos(min(max(z / dist, -1.0), 1.0))
            if inclination > q90 or (abs(inclination - q90) < 1e-30 and z <= 0.0):
                idist = (inclination - q135) / q90
                if inclination > q135:
                    weight += 1.0 - idist
                else:
                    weight += 1.0 + idist
                    out[i, (vol + 1) * nslot + step] -= idist
            else:
                idist = (inclination - q45) / q90
                if inclination < q45:
                    weight += 1.0 + idist
                else:
                    weight += 1.0 - idist
                    out[i, (vol - 1) * nslot + step] += idist
            # azimuth: the neighbouring sector, circularly
            if y != 0.0 or x != 0.0:
                sector = vol >> 2
                ad = (math.atan2(y, x) - (-7.0 * math.pi / 8.0 + sector * q45)) / q45
                ad = max(-0.5, min(ad, 0.5))
                if ad > 0.0:
                    weight += 1.0 - ad
                    out[i, ((vol + 4) % SHOT_VOLUMES) * nslot + step] += ad
                else:
                    weight += 1.0 + ad
                    out[i, ((vol - 4 + SHOT_VOLUMES) % SHOT_VOLUMES) * nslot + step] -= ad
            out[i, vol * nslot + step] += weight
        norm = 0.0
        for h in range(SHOT_SIZE):
            norm += out[i, h] * out[i, h]
        if norm > 0.0:
            norm = math.sqrt(norm)
            for h in range(SHOT_SIZE):
                out[i, h] /= norm


# --------------------------------------------------------------------------- 3DSC


@jit()
def _upper_bin(edges, value):
    """Bin j of ``value`` with edges[j] < value <= edges[j + 1] (value below edges[1]:
    bin 0; beyond the last edge: the last bin)."""
    n = edges.shape[0] - 1
    for e in range(1, n + 1):
        if edges[e] >= value:
            return e - 1
    return n - 1


@jit(parallel=True)
def shape_context(points, normals, queries, nbr, cnt, density, ref, alt, r_edges, lut, out):
    """3DSC 1980 (see :func:`microtopo.descriptors3d.shape_context`): each neighbour at a
    distance > 0 adds ``lut[bin] / density[neighbour]`` to its (azimuth, elevation, radial)
    bin, index ``l * 165 + k * 15 + j``. The frame: the normal of the nearest neighbour;
    the azimuth origin ``ref[i]`` projected onto the tangent plane, or ``alt[i]`` where that
    projection is shorter than 0.1. NaN without neighbours or normal."""
    t_edges = np.empty(SC_ELEVATION + 1)
    for e in range(SC_ELEVATION + 1):
        t_edges[e] = e * 180.0 / SC_ELEVATION
    p_edges = np.empty(SC_AZIMUTH + 1)
    for e in range(SC_AZIMUTH + 1):
        p_edges[e] = e * 360.0 / SC_AZIMUTH
    per_az = SC_ELEVATION * SC_RADIAL
    for i in prange(queries.shape[0]):
        k = cnt[i]
        nearest = -1
        best = np.inf
        p = queries[i]
        for j in range(k):
            d2 = _dist2(points, p, nbr[i, j])
            if d2 < best:
                best = d2
                nearest = nbr[i, j]
        nx = ny = nz = np.nan
        if nearest >= 0:
            nx, ny, nz = normals[nearest, 0], normals[nearest, 1], normals[nearest, 2]
        if not math.isfinite(nx + ny + nz):
            for h in range(SC_SIZE):
                out[i, h] = np.nan
            continue
        for h in range(SC_SIZE):
            out[i, h] = 0.0
        rx, ry, rz = ref[i, 0], ref[i, 1], ref[i, 2]
        c = rx * nx + ry * ny + rz * nz
        xx, xy, xz = rx - c * nx, ry - c * ny, rz - c * nz
        xn = math.sqrt(xx * xx + xy * xy + xz * xz)
        if xn < 0.1:
            rx, ry, rz = alt[i, 0], alt[i, 1], alt[i, 2]
            c = rx * nx + ry * ny + rz * nz
            xx, xy, xz = rx - c * nx, ry - c * ny, rz - c * nz
            xn = math.sqrt(xx * xx + xy * xy + xz * xz)
        xx /= xn
        xy /= xn
        xz /= xn
        yx = ny * xz - nz * xy
        yy = nz * xx - nx * xz
        yz = nx * xy - ny * xx
        for j in range(k):
            q = nbr[i, j]
            dx = points[q, 0] - points[p, 0]
            dy = points[q, 1] - points[p, 1]
            dz = points[q, 2] - points[p, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 == 0.0:
                continue
            r = math.sqrt(d2)
            h = dx * nx + dy * ny + dz * nz  # height over the tangent plane
            phi = math.degrees(
                math.atan2(
                    (dx - h * nx) * yx + (dy - h * ny) * yy + (dz - h * nz) * yz,
                    (dx - h * nx) * xx + (dy - h * ny) * xy + (dz - h * nz) * xz,
                )
            )
            if phi < 0.0:
                phi += 360.0
            theta = math.degrees(math.acos(min(1.0, max(-1.0, h / r))))
            jr = _upper_bin(r_edges, r)
            kt = _upper_bin(t_edges, theta)
            lp = _upper_bin(p_edges, phi)
            b = lp * per_az + kt * SC_RADIAL + jr
            out[i, b] += lut[b] / density[q]


# --------------------------------------------------------------------------- pooling


@jit()
def pool_add(desc, groups, sums, counts):
    """Add every finite row of ``desc`` to the rows ``groups[i, :]`` (-1: none) of
    ``sums`` and count it in ``counts``."""
    n, d = desc.shape
    for i in range(n):
        ok = True
        for h in range(d):
            if not math.isfinite(desc[i, h]):
                ok = False
                break
        if not ok:
            continue
        for s in range(groups.shape[1]):
            g = groups[i, s]
            if g < 0:
                continue
            counts[g] += 1
            for h in range(d):
                sums[g, h] += desc[i, h]
