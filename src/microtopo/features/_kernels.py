"""Numba kernels of the block features: plain loops over plain arrays.

The wrappers in the other modules of :mod:`microtopo.features` validate the inputs and
allocate the outputs; nothing here checks its arguments. Every block is described by the
(row, col) of its top-left pixel in ``origins`` and the common side ``size``; blocks lie
inside the map. NaN marks a pixel without a value. Kernels that loop over blocks run the
blocks in parallel: every block owns its output row and its own scratch arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._jit import jit, prange

# --------------------------------------------------------------------------- whole maps


@jit(parallel=True)
def fill_gaps(values, out):
    """``out`` = ``values`` where finite, else the mean of the finite 8-neighbours (or NaN)."""
    rows, cols = values.shape
    for r in prange(rows):
        for c in range(cols):
            v = values[r, c]
            if math.isfinite(v):
                out[r, c] = v
                continue
            total = 0.0
            n = 0
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= rows:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if cc < 0 or cc >= cols:
                        continue
                    w = values[rr, cc]
                    if math.isfinite(w):
                        total += w
                        n += 1
            out[r, c] = total / n if n > 0 else np.nan


@jit()
def _derivative(left, centre, right, step):
    """Central difference if both neighbours are valid, else one-sided, else NaN."""
    lok = math.isfinite(left)
    rok = math.isfinite(right)
    if lok and rok:
        return (right - left) / (2.0 * step)
    if rok:
        return (right - centre) / step
    if lok:
        return (centre - left) / step
    return np.nan


@numba.njit(inline="always")
def _gradient_at(depth, r, c, step):
    """|grad D| at pixel ``(r, c)`` with differences that use only valid neighbours; NaN
    where undefined."""
    rows, cols = depth.shape
    z = depth[r, c]
    if not math.isfinite(z):
        return np.nan
    left = depth[r, c - 1] if c > 0 else np.nan
    right = depth[r, c + 1] if c + 1 < cols else np.nan
    up = depth[r - 1, c] if r > 0 else np.nan
    down = depth[r + 1, c] if r + 1 < rows else np.nan
    gx = _derivative(left, z, right, step)
    gy = _derivative(up, z, down, step)
    return math.sqrt(gx * gx + gy * gy)  # NaN if either is NaN


@jit(parallel=True)
def gradient_magnitude(depth, step, out):
    """|grad D| with differences that use only valid neighbours; NaN where undefined."""
    rows, cols = depth.shape
    for r in prange(rows):
        for c in range(cols):
            out[r, c] = _gradient_at(depth, r, c, step)


@jit()
def gradient_column(depth, step, r0, out, col, lo, hi):
    """|grad D| (:func:`gradient_magnitude`) of the rows ``r0 + lo:r0 + hi`` of ``depth``
    into the feature column ``out[(r - r0) * cols + c, col]`` (rounded to its type)."""
    cols = depth.shape[1]
    for i in range(lo, hi):
        for c in range(cols):
            out[i * cols + c, col] = _gradient_at(depth, r0 + i, c, step)


@jit()
def scaled_column(src, scale, r0, out, col, lo, hi):
    """``src * scale`` of the rows ``r0 + lo:r0 + hi`` of ``src`` into the feature column
    ``out[(r - r0) * cols + c, col]`` (in the type of ``scale``)."""
    cols = src.shape[1]
    for i in range(lo, hi):
        for c in range(cols):
            out[i * cols + c, col] = src[r0 + i, c] * scale


# --------------------------------------------------------------------------- block statistics


@jit(parallel=True)
def block_counts(mask, origins, size, out):
    """Number of True pixels of ``mask`` in every block."""
    for b in prange(origins.shape[0]):
        r0 = origins[b, 0]
        c0 = origins[b, 1]
        n = 0
        for r in range(r0, r0 + size):
            for c in range(c0, c0 + size):
                if mask[r, c]:
                    n += 1
        out[b] = n


@jit()
def _finite_sum(values, r0, c0, rows, cols):
    """Number and sum of the finite values of the ``rows x cols`` window at ``(r0, c0)``."""
    n = 0
    total = 0.0
    for r in range(r0, r0 + rows):
        for c in range(c0, c0 + cols):
            v = values[r, c]
            if math.isfinite(v):
                total += v
                n += 1
    return n, total


@jit(parallel=True)
def block_finite(values, origins, size, counts, means):
    """Number and mean of the finite values of every block (mean NaN if there are none)."""
    for b in prange(origins.shape[0]):
        n, total = _finite_sum(values, origins[b, 0], origins[b, 1], size, size)
        counts[b] = n
        means[b] = total / n if n > 0 else np.nan


@jit(parallel=True)
def block_labels(labels, origins, size, n_classes, out, purity):
    """Majority label (ties: the smaller) of the labelled pixels (>= 0) of every block.

    ``out`` gets -1 and ``purity`` NaN for a block without labelled pixels; ``purity`` is
    the share of the majority label among the labelled pixels.
    """
    for b in prange(origins.shape[0]):
        r0 = origins[b, 0]
        c0 = origins[b, 1]
        counts = np.zeros(n_classes, dtype=np.int64)
        for r in range(r0, r0 + size):
            for c in range(c0, c0 + size):
                lab = labels[r, c]
                if lab >= 0:
                    counts[lab] += 1
        best = -1
        best_n = 0
        total = 0
        for k in range(n_classes):
            total += counts[k]
            if counts[k] > best_n:
                best_n = counts[k]
                best = k
        out[b] = best
        purity[b] = best_n / total if total > 0 else np.nan


@jit(parallel=True)
def patches(values, origins, size, margin, fill, out):
    """Copy every block plus ``margin`` pixels around it; NaN or off-map pixels -> ``fill[b]``."""
    rows, cols = values.shape
    side = size + 2 * margin
    for b in prange(origins.shape[0]):
        r0 = origins[b, 0] - margin
        c0 = origins[b, 1] - margin
        f = fill[b]
        for i in range(side):
            r = r0 + i
            for j in range(side):
                c = c0 + j
                v = f
                if 0 <= r < rows and 0 <= c < cols:
                    w = values[r, c]
                    if math.isfinite(w):
                        v = w
                out[b, i, j] = v


@jit(parallel=True)
def value_histograms(values, origins, size, lo, hi, out):
    """Normalised histogram of the finite values of every block on fixed bins.

    ``out`` has shape (n, bins); bin k covers ``lo + k (hi - lo) / bins`` up to the next
    edge; values below ``lo`` count in bin 0 and values above ``hi`` in the last bin.
    """
    bins = out.shape[1]
    scale = bins / (hi - lo)
    for b in prange(origins.shape[0]):
        r0 = origins[b, 0]
        c0 = origins[b, 1]
        for k in range(bins):
            out[b, k] = 0.0
        n = 0
        for r in range(r0, r0 + size):
            for c in range(c0, c0 + size):
                v = values[r, c]
                if not math.isfinite(v):
                    continue
                x = (v - lo) * scale
                k = 0 if x < 0.0 else (bins - 1 if x >= bins else int(x))
                out[b, k] += 1.0
                n += 1
        if n > 0:
            for k in range(bins):
                out[b, k] /= n
        else:
            for k in range(bins):
                out[b, k] = np.nan


@jit()
def height_parameters(values, r0, c0, rows, cols, sign, out):
    """ISO 25178-2 height parameters of the finite values of one ``rows x cols`` window.

    Heights are ``z = sign * (v - mean(v))``: ``sign = 1`` for heights, ``-1`` for maps
    positive downward (depth, topography). ``out`` = Sa, Sq, Ssk, Sku, Sp, Sv, Sz; all NaN
    without finite values, Ssk and Sku NaN where Sq = 0. Two passes (mean, then moments
    about it), so the moments do not lose digits to a large mean.
    """
    n, total = _finite_sum(values, r0, c0, rows, cols)
    if n == 0:
        for k in range(7):
            out[k] = np.nan
        return
    mean = total / n
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    s4 = 0.0
    zmax = -np.inf
    zmin = np.inf
    for r in range(r0, r0 + rows):
        for c in range(c0, c0 + cols):
            v = values[r, c]
            if not math.isfinite(v):
                continue
            z = sign * (v - mean)
            z2 = z * z
            s1 += abs(z)
            s2 += z2
            s3 += z2 * z
            s4 += z2 * z2
            zmax = max(zmax, z)
            zmin = min(zmin, z)
    sq = math.sqrt(s2 / n)
    out[0] = s1 / n
    out[1] = sq
    if sq > 0.0:
        out[2] = s3 / n / sq**3
        out[3] = s4 / n / sq**4
    else:
        out[2] = np.nan
        out[3] = np.nan
    out[4] = zmax
    out[5] = -zmin
    out[6] = zmax - zmin


@jit(parallel=True)
def areal_parameters(values, origins, size, out):
    """ISO 25178 height parameters of every block (:func:`height_parameters`).

    The maps are positive downward, ISO heights upward: ``z = -(v - mean(v))``.
    ``out[b]`` = Sa, Sq, Ssk, Sku, Sp, Sv, Sz.
    """
    for b in prange(origins.shape[0]):
        height_parameters(values, origins[b, 0], origins[b, 1], size, size, -1.0, out[b])


# --------------------------------------------------------------------------- LBP


@jit(parallel=True)
def lbp_histograms(values, patches, origins, size, margin, rp, cp, out):
    """Rotation-invariant uniform LBP (riu2, scikit-image's ``"uniform"``) histograms.

    ``patches`` (n, B + 2m, B + 2m) holds every block (side ``size`` = B) of the gap-filled
    map with a margin m = ``margin`` >= R, without NaN. A code is computed at every pixel
    of a block whose own value (in ``values``) is finite; its P neighbours at offsets
    (``rp``, ``cp``) are interpolated bilinearly in the patch exactly as scikit-image does
    (floor and ceil corners). Codes 0..P count the neighbours >= the centre of a uniform
    pattern (at most two 0/1 transitions), P+1 marks the others; ``out[b]`` is the
    normalised histogram of the P+2 codes (NaN if no code).
    """
    n_points = rp.shape[0]
    n_codes = out.shape[1]
    r_lo = np.empty(n_points, dtype=np.int64)
    r_hi = np.empty(n_points, dtype=np.int64)
    c_lo = np.empty(n_points, dtype=np.int64)
    c_hi = np.empty(n_points, dtype=np.int64)
    fr = np.empty(n_points, dtype=np.float64)
    fc = np.empty(n_points, dtype=np.float64)
    for i in range(n_points):
        r_lo[i] = math.floor(rp[i])
        r_hi[i] = math.ceil(rp[i])
        c_lo[i] = math.floor(cp[i])
        c_hi[i] = math.ceil(cp[i])
        fr[i] = rp[i] - r_lo[i]
        fc[i] = cp[i] - c_lo[i]
    for b in prange(origins.shape[0]):
        r0 = origins[b, 0]
        c0 = origins[b, 1]
        hist = np.zeros(n_codes, dtype=np.float64)
        signs = np.empty(n_points, dtype=np.int64)
        n = 0
        for i in range(size):
            for j in range(size):
                centre = values[r0 + i, c0 + j]
                if not math.isfinite(centre):
                    continue
                pi = i + margin
                pj = j + margin
                ones = 0
                for k in range(n_points):
                    dr = fr[k]
                    dc = fc[k]
                    tl = patches[b, pi + r_lo[k], pj + c_lo[k]]
                    tr = patches[b, pi + r_lo[k], pj + c_hi[k]]
                    bl = patches[b, pi + r_hi[k], pj + c_lo[k]]
                    br = patches[b, pi + r_hi[k], pj + c_hi[k]]
                    top = (1 - dc) * tl + dc * tr
                    bottom = (1 - dc) * bl + dc * br
                    v = (1 - dr) * top + dr * bottom
                    sgn = 1 if v - centre >= 0 else 0
                    signs[k] = sgn
                    ones += sgn
                changes = 0
                for k in range(n_points - 1):
                    if signs[k] != signs[k + 1]:
                        changes += 1
                code = ones if changes <= 2 else n_points + 1
                hist[code] += 1.0
                n += 1
        for k in range(n_codes):
            out[b, k] = hist[k] / n if n > 0 else np.nan


# --------------------------------------------------------------------------- GLCM


@jit(parallel=True)
def glcm_properties(values, origins, size, lo, hi, levels, offsets, out):
    """Symmetric, normalised grey-level co-occurrence matrices and their properties.

    Values are quantised to ``levels`` levels on the fixed range [lo, hi] (clipped); a
    pair with a missing (non-finite) pixel is not counted, nor is one leaving the block.
    ``out[b, p, k]`` holds property p (contrast, dissimilarity, homogeneity, energy,
    correlation, ASM) for offset k = (d_row, d_col); NaN if the offset has no pair.
    Correlation is 1 where a marginal standard deviation is 0 (a constant block), as in
    scikit-image.
    """
    scale = levels / (hi - lo)
    n_off = offsets.shape[0]
    for b in prange(origins.shape[0]):
        r0 = origins[b, 0]
        c0 = origins[b, 1]
        q = np.empty((size, size), dtype=np.int64)
        for i in range(size):
            for j in range(size):
                v = values[r0 + i, c0 + j]
                if math.isfinite(v):
                    x = (v - lo) * scale
                    q[i, j] = 0 if x < 0.0 else (levels - 1 if x >= levels else int(x))
                else:
                    q[i, j] = -1
        mat = np.empty((levels, levels), dtype=np.float64)
        for k in range(n_off):
            dr = offsets[k, 0]
            dc = offsets[k, 1]
            mat[:, :] = 0.0
            total = 0.0
            for i in range(max(0, -dr), min(size, size - dr)):
                for j in range(max(0, -dc), min(size, size - dc)):
                    a = q[i, j]
                    c = q[i + dr, j + dc]
                    if a < 0 or c < 0:
                        continue
                    mat[a, c] += 1.0
                    mat[c, a] += 1.0
                    total += 2.0
            if total == 0.0:
                for p in range(6):
                    out[b, p, k] = np.nan
                continue
            contrast = 0.0
            dissim = 0.0
            homog = 0.0
            asm = 0.0
            mean_i = 0.0
            mean_j = 0.0
            for i in range(levels):
                for j in range(levels):
                    p_ij = mat[i, j] / total
                    mat[i, j] = p_ij
                    d = i - j
                    contrast += p_ij * d * d
                    dissim += p_ij * abs(d)
                    homog += p_ij / (1.0 + d * d)
                    asm += p_ij * p_ij
                    mean_i += p_ij * i
                    mean_j += p_ij * j
            var_i = 0.0
            var_j = 0.0
            cov = 0.0
            for i in range(levels):
                for j in range(levels):
                    p_ij = mat[i, j]
                    var_i += p_ij * (i - mean_i) ** 2
                    var_j += p_ij * (j - mean_j) ** 2
                    cov += p_ij * (i - mean_i) * (j - mean_j)
            std_i = math.sqrt(var_i)
            std_j = math.sqrt(var_j)
            out[b, 0, k] = contrast
            out[b, 1, k] = dissim
            out[b, 2, k] = homog
            out[b, 3, k] = math.sqrt(asm)
            out[b, 4, k] = 1.0 if (std_i < 1e-15 or std_j < 1e-15) else cov / (std_i * std_j)
            out[b, 5, k] = asm


# --------------------------------------------------------------------------- SIFT


@jit(parallel=True)
def sift_descriptors(patches, size, cells, n_orient, out):
    """Upright SIFT descriptors (Lowe 2004; OpenCV's ``calcSIFTDescriptor`` layout).

    ``patches`` has shape (n, B+2m, B+2m): every block of side ``size`` = B with a margin
    of m >= B/(2 cells) + 1 pixels, already smoothed at the descriptor's scale and without
    NaN. The descriptor window is the block: ``cells`` x ``cells`` cells of B/cells pixels
    and ``n_orient`` orientation bins; samples up to half a cell beyond the window vote
    too (trilinear interpolation into the bins), weighted by a Gaussian of sigma = B/2;
    then L2 normalisation, clipping at 0.2 and renormalisation. A block without gradient
    gives the zero vector.
    """
    n = patches.shape[0]
    margin = (patches.shape[1] - size) // 2
    width = size / cells
    half = (size - 1) / 2.0
    sig2 = 2.0 * (0.5 * cells) ** 2  # in cell units: sigma = cells / 2 cells = B / 2 px
    bins_per_rad = n_orient / (2.0 * math.pi)
    n_out = out.shape[1]
    for b in prange(n):
        hist = np.zeros((cells + 2, cells + 2, n_orient + 2), dtype=np.float64)
        for pr in range(1, size + 2 * margin - 1):
            # position in cell units relative to the block centre, y down the rows
            yc = (pr - margin - half) / width
            rbin = yc + cells / 2.0 - 0.5
            if rbin <= -1.0 or rbin >= cells:
                continue
            for pc in range(1, size + 2 * margin - 1):
                xc = (pc - margin - half) / width
                cbin = xc + cells / 2.0 - 0.5
                if cbin <= -1.0 or cbin >= cells:
                    continue
                dx = patches[b, pr, pc + 1] - patches[b, pr, pc - 1]
                dy = patches[b, pr - 1, pc] - patches[b, pr + 1, pc]  # y up the image
                mag = math.sqrt(dx * dx + dy * dy)
                if mag == 0.0:
                    continue
                angle = math.atan2(dy, dx)
                if angle < 0.0:
                    angle += 2.0 * math.pi
                obin = angle * bins_per_rad
                w = mag * math.exp(-(xc * xc + yc * yc) / sig2)
                r0 = math.floor(rbin)
                c0 = math.floor(cbin)
                o0 = math.floor(obin)
                fr = rbin - r0
                fc = cbin - c0
                fo = obin - o0
                if o0 >= n_orient:
                    o0 -= n_orient
                # trilinear votes into hist[r0+1 .. r0+2, c0+1 .. c0+2, o0 .. o0+1]
                for a in range(2):
                    wr = w * (fr if a == 1 else 1.0 - fr)
                    for e in range(2):
                        wc = wr * (fc if e == 1 else 1.0 - fc)
                        hist[r0 + 1 + a, c0 + 1 + e, o0] += wc * (1.0 - fo)
                        hist[r0 + 1 + a, c0 + 1 + e, o0 + 1] += wc * fo
        # fold the orientation wrap-around and keep the inner cells
        k = 0
        for i in range(cells):
            for j in range(cells):
                hist[i + 1, j + 1, 0] += hist[i + 1, j + 1, n_orient]
                for o in range(n_orient):
                    out[b, k] = hist[i + 1, j + 1, o]
                    k += 1
        norm = 0.0
        for k in range(n_out):
            norm += out[b, k] ** 2
        norm = math.sqrt(norm)
        if norm == 0.0:
            continue
        clip = 0.2 * norm
        norm2 = 0.0
        for k in range(n_out):
            v = min(out[b, k], clip)
            out[b, k] = v
            norm2 += v * v
        norm2 = math.sqrt(norm2)
        for k in range(n_out):
            out[b, k] /= norm2


# --------------------------------------------------------------------------- per-pixel filter bank


@jit(parallel=True)
def fill_where_empty(depth, fallback, out):
    """``out`` = ``depth`` where finite, else ``fallback``."""
    rows, cols = depth.shape
    for r in prange(rows):
        for c in range(cols):
            d = depth[r, c]
            out[r, c] = d if math.isfinite(d) else fallback[r, c]


@jit()
def bank_inputs(t, count, grey, t_pos, t_neg, t_sq, mask, grey_m, lo, hi):
    """The filter bank's inputs from the topography ``t`` (NaN: none): its positive
    part, the positive part of ``-t``, ``t^2``, the data mask ``count > 0`` (as 0/1) and,
    where ``grey`` has rows, the grey level times the mask (NaN counts as 0 everywhere)."""
    rows, cols = t.shape
    has_grey = grey.shape[0] == rows
    for r in range(lo, hi):
        for c in range(cols):
            v = t[r, c]
            if v != v:
                v = 0.0
            t_pos[r, c] = v if v > 0.0 else 0.0
            t_neg[r, c] = -v if v < 0.0 else 0.0
            t_sq[r, c] = v * v
            mask[r, c] = 1.0 if count[r, c] > 0 else 0.0
            if has_grey:
                g = grey[r, c]
                grey_m[r, c] = g if g == g and count[r, c] > 0 else 0.0


@jit()
def halve(src, out, lo, hi):
    """Means of 2 x 2 blocks of every map of ``src`` (n, R, C) into ``out``
    (n, ceil(R/2), ceil(C/2)); pixels beyond the border count as 0."""
    n, rows, cols = src.shape
    ocols = out.shape[2]
    for r in range(lo, hi):
        r0 = 2 * r
        r1 = min(r0 + 1, rows - 1)
        last = r1 == r0
        for k in range(n):
            for c in range(ocols):
                c0 = 2 * c
                c1 = c0 + 1
                acc = src[k, r0, c0]
                if c1 < cols:
                    acc += src[k, r0, c1]
                if not last:
                    acc += src[k, r1, c0]
                    if c1 < cols:
                        acc += src[k, r1, c1]
                out[k, r, c] = 0.25 * acc


@numba.njit(inline="always")
def _corner(u, n):
    """Bilinear neighbours of the level coordinate ``u`` on ``n`` samples (clamped)."""
    u = min(max(u, 0.0), n - 1.0)
    i0 = min(int(u), n - 1)
    return i0, min(i0 + 1, n - 1), u - i0


@jit()
def _columns_of(factor, cols, ccols):
    """Bilinear neighbours and weights of every full-resolution column on a level."""
    j0 = np.empty(cols, dtype=np.int64)
    j1 = np.empty(cols, dtype=np.int64)
    fv = np.empty(cols)
    for c in range(cols):
        j0[c], j1[c], fv[c] = _corner((c + 0.5) / factor - 0.5, ccols)
    return j0, j1, fv


@jit()
def upsample(coarse, factor, out, lo, hi):
    """Bilinear interpolation of the pyramid levels ``coarse`` (n maps, rows, cols; each
    pixel the mean of ``factor`` x ``factor`` pixels) on the full-resolution grid of
    ``out`` (n, rows, cols)."""
    n, crows, ccols = coarse.shape
    cols = out.shape[2]
    jj0, jj1, ff = _columns_of(factor, cols, ccols)
    for r in range(lo, hi):
        i0, i1, fu = _corner((r + 0.5) / factor - 0.5, crows)
        for m in range(n):
            for c in range(cols):
                j0, j1, fv = jj0[c], jj1[c], ff[c]
                top = (1.0 - fv) * coarse[m, i0, j0] + fv * coarse[m, i0, j1]
                bottom = (1.0 - fv) * coarse[m, i1, j0] + fv * coarse[m, i1, j1]
                out[m, r, c] = (1.0 - fu) * top + fu * bottom


#: Shape maps of a scale (:func:`shape_maps`): the Hessian's dxx, dyy, dxy times
#: sigma^2 and the gradient's dx, dy times sigma.
N_SHAPE = 5


@numba.njit(inline="always")
def _shape_columns(dxx, dyy, dxy, gx, gy, out, p, col):
    """hmax, hmin (the Hessian's eigenvalues, larger first) and |grad| at ``out[p, col:]``."""
    half = 0.5 * (dxx + dyy)
    rad = math.sqrt(0.25 * (dxx - dyy) * (dxx - dyy) + dxy * dxy)
    out[p, col] = half + rad
    out[p, col + 1] = half - rad
    out[p, col + 2] = math.sqrt(gx * gx + gy * gy)


@jit()
def local_mean(weight, pos, neg, min_weight, smooth, lo, hi):
    """The normalised local mean of T, ``smooth = (pos - neg) / weight`` (NaN where the
    weight is below ``min_weight``), rows ``lo:hi``."""
    cols = weight.shape[1]
    for r in range(lo, hi):
        for c in range(cols):
            w = weight[r, c]
            smooth[r, c] = (pos[r, c] - neg[r, c]) / w if w >= min_weight else np.nan


@jit()
def shape_maps(smooth, step, sigma, inv, shape, lo, hi):
    """The shape of the local mean ``smooth`` at the scale, rows ``lo:hi``, into ``shape``
    (:data:`N_SHAPE`, rows, cols): second derivatives times ``sigma^2``, first ones times
    ``sigma`` (lengths times ``inv``), from differences of valid neighbours (a missing one
    takes the centre's value); NaN where ``smooth`` is."""
    rows, cols = smooth.shape
    s2 = sigma * sigma * inv / (step * step)
    s1 = sigma * inv / (2.0 * step)
    for r in range(lo, hi):
        for c in range(cols):
            s = smooth[r, c]
            if not math.isfinite(s):
                for k in range(N_SHAPE):
                    shape[k, r, c] = np.nan
                continue
            left = smooth[r, c - 1] if c > 0 else np.nan
            right = smooth[r, c + 1] if c + 1 < cols else np.nan
            up = smooth[r - 1, c] if r > 0 else np.nan
            down = smooth[r + 1, c] if r + 1 < rows else np.nan
            if not math.isfinite(left):
                left = s
            if not math.isfinite(right):
                right = s
            if not math.isfinite(up):
                up = s
            if not math.isfinite(down):
                down = s
            dxy = 0.0
            if 0 < r < rows - 1 and 0 < c < cols - 1:
                a = smooth[r + 1, c + 1] - smooth[r + 1, c - 1]
                b = smooth[r - 1, c + 1] - smooth[r - 1, c - 1]
                if math.isfinite(a) and math.isfinite(b):
                    dxy = (a - b) * 0.25
            shape[0, r, c] = (left - 2.0 * s + right) * s2
            shape[1, r, c] = (up - 2.0 * s + down) * s2
            shape[2, r, c] = dxy * s2
            shape[3, r, c] = (right - left) * s1
            shape[4, r, c] = (down - up) * s1


@jit()
def scale_features(weight, pos, neg, sq, shape, fine, floor, min_weight, inv, r0, out, col, lo, hi):
    """The seven per-pixel features of one scale into ``out[r * cols + c, col:col + 7]``
    from the band maps' rows ``r0:r0 + out.shape[0] // cols``: ``fine`` minus the local mean
    of T, the local standard deviation of T, the log-enhanced valleys and peaks, the
    Hessian's eigenvalues and |grad| (from the ``shape`` maps, :func:`shape_maps`); output
    rows ``lo:hi``.
    ``weight``, ``pos``, ``neg``, ``sq`` are the Gaussian means of the data mask, T+, T- and
    T^2; NaN where the weight is below ``min_weight``. Lengths are multiplied by ``inv``
    and the logs shifted by ``log(inv)``."""
    cols = weight.shape[1]
    nan = np.float32(np.nan)
    log_inv = math.log(inv)
    for i in range(lo, hi):
        r = r0 + i
        for c in range(cols):
            p = i * cols + c
            w = weight[r, c]
            if not (w >= min_weight) or not math.isfinite(shape[0, r, c]):
                for k in range(7):
                    out[p, col + k] = nan
                continue
            mv = pos[r, c] / w
            mp = neg[r, c] / w
            mean = mv - mp
            var = sq[r, c] / w - mean * mean
            out[p, col] = (fine[r, c] - mean) * inv
            out[p, col + 1] = math.sqrt(var) * inv if var > 0.0 else 0.0
            out[p, col + 2] = math.log(mv if mv > floor else floor) + log_inv
            out[p, col + 3] = math.log(mp if mp > floor else floor) + log_inv
            _shape_columns(
                shape[0, r, c], shape[1, r, c], shape[2, r, c], shape[3, r, c], shape[4, r, c],
                out, p, col + 4,
            )  # fmt: skip


#: Maps of a pyramid level (:func:`level_features`) before the colour one.
N_LEVEL = 5 + N_SHAPE


@jit()
def level_features(weight, pos, neg, sq, grey_m, shape, floor, min_weight, inv, out, lo, hi):
    """The values of one scale on its pyramid level, for :func:`coarse_features`: into
    ``out`` (rows, cols, maps) the mask's mean, the local mean of T, the local standard
    deviation, the log-enhanced valleys and peaks, the :data:`N_SHAPE` shape maps and (if
    ``grey_m`` has rows) the grey level's mean; 0 where the weight is below
    ``min_weight`` (the mask's mean says where). Interpolating these linear quantities, and
    not the eigenvalues or |grad|, keeps a sign change of a curvature from leaking into
    the other eigenvalue between level pixels."""
    rows, cols = weight.shape
    log_inv = math.log(inv)
    has_grey = grey_m.shape[0] == rows
    for r in range(lo, hi):
        for c in range(cols):
            w = weight[r, c]
            out[r, c, 0] = w
            if not (w >= min_weight) or not math.isfinite(shape[0, r, c]):
                out[r, c, 0] = 0.0
                for k in range(1, out.shape[2]):
                    out[r, c, k] = 0.0
                continue
            mv = pos[r, c] / w
            mp = neg[r, c] / w
            mean = mv - mp
            var = sq[r, c] / w - mean * mean
            out[r, c, 1] = mean
            out[r, c, 2] = math.sqrt(var) * inv if var > 0.0 else 0.0
            out[r, c, 3] = math.log(mv if mv > floor else floor) + log_inv
            out[r, c, 4] = math.log(mp if mp > floor else floor) + log_inv
            for k in range(N_SHAPE):
                out[r, c, 5 + k] = shape[k, r, c]
            if has_grey:
                out[r, c, N_LEVEL] = grey_m[r, c] / w


@jit()
def coarse_features(
    level, factor, r0, off, t, fine, make_fine, grey, min_weight, inv, out, col, ccol, lo, hi
):
    """The features of one pyramid scale at the full-resolution rows ``r0 + lo:r0 + hi``
    into ``out[(r - r0) * cols + c]``, by bilinear interpolation of its ``level`` (see
    :func:`level_features`; each level pixel the mean of ``factor`` x ``factor`` pixels)
    over the corners where it is defined; ``t_k`` is ``fine`` minus the interpolated local
    mean, the eigenvalues and |grad| come from the interpolated derivatives. Band arrays
    ``t``, ``fine``, ``grey`` are indexed by row ``r + off``; with ``make_fine``, ``fine``
    (T, or the local mean where T is missing) is written first. Colour columns at ``ccol``
    (if >= 0). NaN where the interpolated mask mean is below ``min_weight``."""
    crows, ccols, n = level.shape
    cols = t.shape[1]
    nan = np.float32(np.nan)
    jj0, jj1, ff = _columns_of(factor, cols, ccols)
    for r in range(r0 + lo, r0 + hi):
        i0, i1, fu = _corner((r + 0.5) / factor - 0.5, crows)
        rr = r + off
        v = np.empty(n)
        for c in range(cols):
            j0, j1, fv = jj0[c], jj1[c], ff[c]
            w00, w01 = (1.0 - fu) * (1.0 - fv), (1.0 - fu) * fv
            w10, w11 = fu * (1.0 - fv), fu * fv
            p = (r - r0) * cols + c
            a00, a01 = level[i0, j0, 0], level[i0, j1, 0]
            a10, a11 = level[i1, j0, 0], level[i1, j1, 0]
            w = w00 * a00 + w01 * a01 + w10 * a10 + w11 * a11
            if not (w >= min_weight):
                if make_fine:
                    fine[rr, c] = t[rr, c]
                for k in range(7):
                    out[p, col + k] = nan
                if ccol >= 0:
                    out[p, ccol] = nan
                    out[p, ccol + 1] = nan
                continue
            # a level pixel without values holds 0s: renormalise over the defined corners
            d00 = w00 if a00 > 0.0 else 0.0
            d01 = w01 if a01 > 0.0 else 0.0
            d10 = w10 if a10 > 0.0 else 0.0
            d11 = w11 if a11 > 0.0 else 0.0
            norm = 1.0 / (d00 + d01 + d10 + d11)
            d00, d01, d10, d11 = d00 * norm, d01 * norm, d10 * norm, d11 * norm
            for m in range(1, n):
                v[m] = (
                    d00 * level[i0, j0, m] + d01 * level[i0, j1, m]
                    + d10 * level[i1, j0, m] + d11 * level[i1, j1, m]
                )  # fmt: skip
            if make_fine:
                x = t[rr, c]
                fine[rr, c] = x if math.isfinite(x) else v[1]
            out[p, col] = (fine[rr, c] - v[1]) * inv
            out[p, col + 1] = v[2]
            out[p, col + 2] = v[3]
            out[p, col + 3] = v[4]
            _shape_columns(v[5], v[6], v[7], v[8], v[9], out, p, col + 4)
            if ccol >= 0:
                g = grey[rr, c]
                out[p, ccol] = v[N_LEVEL]
                out[p, ccol + 1] = (g if g == g else v[N_LEVEL]) - v[N_LEVEL]


@jit()
def colour_features(weight, grey_m, grey, min_weight, r0, out, col, lo, hi):
    """The colour columns of one scale (``grey_k``: the Gaussian mean of the grey level;
    ``contrast_k``: the pixel's grey level, or that mean where it has none, minus it) into
    ``out[i * cols + c, col:col + 2]``, output rows ``lo <= i < hi`` (row ``r0 + i`` of the
    band maps)."""
    cols = weight.shape[1]
    for i in range(lo, hi):
        r = r0 + i
        for c in range(cols):
            p = i * cols + c
            w = weight[r, c]
            m = grey_m[r, c] / w if w >= min_weight else np.nan
            g = grey[r, c]
            out[p, col] = m
            out[p, col + 1] = (g if g == g else m) - m
