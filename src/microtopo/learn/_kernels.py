"""Numba kernels of :mod:`microtopo.learn`: plain loops over plain arrays, no checks."""

from __future__ import annotations

import numpy as np

from .._jit import jit, prange

#: Rows per block of :func:`forest_raw` (their scores and features stay in cache).
ROW_BLOCK = 256


@jit(parallel=True)
def forest_raw(X, feature, threshold, nan_right, child, value, roots, depths, baseline, out):
    """Raw score (log-odds) of every row of ``X`` under a forest of binary trees.

    Node ``n`` sends a row to ``child[n] + 1`` where ``X[i, feature[n]] > threshold[n]``
    (or the value is NaN and ``nan_right[n]``), else to ``child[n]``; a leaf is its own
    child with an infinite threshold, so every row walks exactly ``depths[t]`` steps in
    tree ``t`` (from ``roots[t]``), without branches, and adds ``value`` of the leaf it
    reaches. Trees are walked one after the other over a block of rows, one level of all
    rows at a time: the tree stays in the first-level cache and consecutive steps are
    independent, so they overlap in the processor. ``out[i] = baseline + the sum over the trees``.
    """
    n = X.shape[0]
    n_trees = roots.shape[0]
    n_blocks = (n + ROW_BLOCK - 1) // ROW_BLOCK
    for b in prange(n_blocks):
        i0 = b * ROW_BLOCK
        m = min(n, i0 + ROW_BLOCK) - i0
        acc = np.full(m, baseline)
        node = np.empty(m, dtype=np.int32)
        for t in range(n_trees):
            node[:] = roots[t]
            for _ in range(depths[t]):  # one level of every row: independent steps
                for k in range(m):
                    nd = node[k]
                    x = np.float64(X[i0 + k, feature[nd]])
                    go = (x > threshold[nd]) | ((x != x) & (nan_right[nd] != 0))
                    node[k] = child[nd] + np.int32(go)
            for k in range(m):
                acc[k] += value[node[k]]
        for k in range(m):
            out[i0 + k] = acc[k]
