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
    256 rows at a time). The rows of a block are grouped apart by whether they hold a
    NaN: groups without one skip the NaN test. ``out[i] = baseline + the sum over the
    trees``, for the rows of the blocks ``lo <= block < hi``.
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
        for part in range(2):
            lo = 0 if part == 0 else ROW_BLOCK - n_nan
            hi = n_clean if part == 0 else ROW_BLOCK
            for g0 in range(lo, hi, GROUP):
                m = min(hi, g0 + GROUP) - g0
                for k in range(GROUP):
                    rows[k] = order[g0 + min(k, m - 1)]
                acc[:] = baseline
                for t in range(n_trees):
                    node[:] = roots[t]
                    if part == 1:
                        for _ in range(depths[t]):
                            for k in range(GROUP):
                                nd = node[k]
                                x = X[rows[k], feature[nd]]
                                go = (x > threshold[nd]) | ((x != x) & (nan_right[nd] != 0))
                                node[k] = child[nd] + np.int32(go)
                    else:
                        for _ in range(depths[t]):
                            for k in range(GROUP):
                                nd = node[k]
                                go = X[rows[k], feature[nd]] > threshold[nd]
                                node[k] = child[nd] + np.int32(go)
                    for k in range(GROUP):
                        acc[k] += value[node[k]]
                for k in range(m):
                    out[rows[k]] = acc[k]
