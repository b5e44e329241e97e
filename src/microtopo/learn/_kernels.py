"""Numba kernels of :mod:`microtopo.learn`: plain loops over plain arrays, no checks."""

from __future__ import annotations

import numpy as np

from .._jit import jit

#: Rows per parallel block of :func:`forest_raw`.
ROW_BLOCK = 256
#: Rows walked together through one tree (their steps are independent, so they overlap).
GROUP = 8


@jit()
def forest_raw(
    X, feature, threshold, nan_right, child, value, roots, depths, baseline, out, lo, hi
):
    """Raw score (log-odds) of every row of ``X`` under a forest of binary trees.

    Node ``n`` sends a row to ``child[n] + 1`` where ``X[i, feature[n]] > threshold[n]``
    (or the value is NaN and ``nan_right[n]``), else to ``child[n]``; a leaf is its own
    child with an infinite threshold, so every row walks exactly ``depths[t]`` steps in
    tree ``t`` (from ``roots[t]``), without branches, and adds ``value`` of the leaf it
    reaches. A group of :data:`GROUP` rows walks all the trees together, one level of the
    group at a time: its steps are independent, so they overlap in the processor, and the
    group's features stay in the first-level cache (measured 2x faster than one level of
    256 rows at a time); the eight walks of a group without NaN are eight scalars (in
    registers, not an array the loop stores to and reloads: 1.3x). The rows of a block
    are grouped apart by whether they hold a NaN: groups without one skip the NaN test.
    ``out[i] = baseline + the sum over the trees``, for the rows of the blocks
    ``lo <= block < hi``.
    """
    n, d = X.shape
    n_trees = roots.shape[0]
    for b in range(lo, hi):
        order = np.empty(ROW_BLOCK, dtype=np.int64)
        rows = np.empty(GROUP, dtype=np.int64)
        node = np.empty(GROUP, dtype=np.int32)
        acc = np.empty(GROUP, dtype=np.float64)
        b0 = b * ROW_BLOCK
        b1 = min(n, b0 + ROW_BLOCK)
        n_clean = 0
        n_nan = 0
        for i in range(b0, b1):  # clean rows from the front of `order`, NaN rows from the back
            has_nan = False
            for j in range(d):
                v = X[i, j]
                if v != v:
                    has_nan = True
                    break
            if has_nan:
                n_nan += 1
                order[ROW_BLOCK - n_nan] = i
            else:
                order[n_clean] = i
                n_clean += 1
        for g0 in range(0, n_clean, GROUP):  # rows without NaN: 8 walks in registers
            last = min(n_clean, g0 + GROUP) - 1
            r0 = order[g0]
            r1 = order[min(g0 + 1, last)]
            r2 = order[min(g0 + 2, last)]
            r3 = order[min(g0 + 3, last)]
            r4 = order[min(g0 + 4, last)]
            r5 = order[min(g0 + 5, last)]
            r6 = order[min(g0 + 6, last)]
            r7 = order[min(g0 + 7, last)]
            a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = baseline
            for t in range(n_trees):
                n0 = n1 = n2 = n3 = n4 = n5 = n6 = n7 = roots[t]
                for _ in range(depths[t]):
                    n0 = child[n0] + np.int32(X[r0, feature[n0]] > threshold[n0])
                    n1 = child[n1] + np.int32(X[r1, feature[n1]] > threshold[n1])
                    n2 = child[n2] + np.int32(X[r2, feature[n2]] > threshold[n2])
                    n3 = child[n3] + np.int32(X[r3, feature[n3]] > threshold[n3])
                    n4 = child[n4] + np.int32(X[r4, feature[n4]] > threshold[n4])
                    n5 = child[n5] + np.int32(X[r5, feature[n5]] > threshold[n5])
                    n6 = child[n6] + np.int32(X[r6, feature[n6]] > threshold[n6])
                    n7 = child[n7] + np.int32(X[r7, feature[n7]] > threshold[n7])
                a0 += value[n0]
                a1 += value[n1]
                a2 += value[n2]
                a3 += value[n3]
                a4 += value[n4]
                a5 += value[n5]
                a6 += value[n6]
                a7 += value[n7]
            # the rows past the last repeat it: they write its own value again
            out[r7] = a7
            out[r6] = a6
            out[r5] = a5
            out[r4] = a4
            out[r3] = a3
            out[r2] = a2
            out[r1] = a1
            out[r0] = a0
        for g0 in range(ROW_BLOCK - n_nan, ROW_BLOCK, GROUP):  # rows with a NaN
            m = min(ROW_BLOCK, g0 + GROUP) - g0
            for k in range(GROUP):
                rows[k] = order[g0 + min(k, m - 1)]
            acc[:] = baseline
            for t in range(n_trees):
                node[:] = roots[t]
                for _ in range(depths[t]):
                    for k in range(GROUP):
                        nd = node[k]
                        x = X[rows[k], feature[nd]]
                        go = (x > threshold[nd]) | ((x != x) & (nan_right[nd] != 0))
                        node[k] = child[nd] + np.int32(go)
                for k in range(GROUP):
                    acc[k] += value[node[k]]
            for k in range(m):
                out[rows[k]] = acc[k]


@jit()
def context_columns(
    weight, total, squares, probability, pixels, min_weight, out, col, sd_col, p_col, lo, hi
):
    """One scale's columns of the context features (:func:`~microtopo.learn.dense.context_features`)
    for output rows ``lo:hi``, from the flat Gaussian means of the mask (``weight``), of
    the probability (``total``) and, where ``sd_col >= 0``, of its square (``squares``):
    ``out[i, col]`` the normalised mean (NaN where the weight is at or below
    ``min_weight``), ``out[i, sd_col]`` the local standard deviation and, where
    ``p_col >= 0``, ``out[i, p_col]`` the probability itself, of pixel ``pixels[i]`` (or
    ``i`` where ``pixels`` is empty). float32 throughout, as NumPy computes them: the
    weight floored at 1e-12, the variance's negative values (not NaN) made 0."""
    nan = np.float32(np.nan)
    eps = np.float32(1e-12)
    zero = np.float32(0.0)
    direct = pixels.shape[0] == 0
    for i in range(lo, hi):
        j = i if direct else pixels[i]
        w = weight[j]
        wd = w if (w >= eps or w != w) else eps
        mean = total[j] / wd
        if w <= min_weight:
            mean = nan
        out[i, col] = mean
        if sd_col >= 0:
            var = squares[j] / wd - mean * mean
            var = var if (var > zero or var != var) else zero
            out[i, sd_col] = np.sqrt(var)
        if p_col >= 0:
            out[i, p_col] = probability[j]
