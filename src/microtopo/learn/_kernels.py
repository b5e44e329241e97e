"""Numba kernels of :mod:`microtopo.learn`: plain loops over plain arrays, no checks."""

from __future__ import annotations

import numpy as np

from .._jit import jit, prange

#: Rows per parallel block of :func:`forest_raw`.
ROW_BLOCK = 256
#: Rows walked together through one tree (their steps are independent, so they overlap).
GROUP = 8


@jit(parallel=True)
def forest_raw(X, feature, threshold, nan_right, child, value, roots, depths, baseline, out):
    """Raw score (log-odds) of every row of ``X`` under a forest of binary trees.

    Node ``n`` sends a row to ``child[n] + 1`` where ``X[i, feature[n]] > threshold[n]``
    (or the value is NaN and ``nan_right[n]``), else to ``child[n]``; a leaf is its own
    child with an infinite threshold, so every row walks exactly ``depths[t]`` steps in
    tree ``t`` (from ``roots[t]``), without branches, and adds ``value`` of the leaf it
    reaches. A group of :data:`GROUP` rows walks all the trees together, one level of the
    group at a time: its steps are independent, so they overlap in the processor, and the
    group's features stay in the first-level cache (measured 2x faster than one level of
    256 rows at a time). A group without NaN skips the NaN test.
    ``out[i] = baseline + the sum over the trees``.
    """
    n, d = X.shape
    n_trees = roots.shape[0]
    n_blocks = (n + ROW_BLOCK - 1) // ROW_BLOCK
    for b in prange(n_blocks):
        rows = np.empty(GROUP, dtype=np.int64)
        node = np.empty(GROUP, dtype=np.int32)
        acc = np.empty(GROUP, dtype=np.float64)
        b1 = min(n, (b + 1) * ROW_BLOCK)
        for g0 in range(b * ROW_BLOCK, b1, GROUP):
            m = min(b1, g0 + GROUP) - g0
            has_nan = False
            for k in range(GROUP):
                rows[k] = g0 + min(k, m - 1)
            for k in range(m):
                for j in range(d):
                    v = X[g0 + k, j]
                    if v != v:
                        has_nan = True
            acc[:] = baseline
            for t in range(n_trees):
                node[:] = roots[t]
                if has_nan:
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
                            node[k] = child[nd] + np.int32(X[rows[k], feature[nd]] > threshold[nd])
                for k in range(GROUP):
                    acc[k] += value[node[k]]
            for k in range(m):
                out[g0 + k] = acc[k]
