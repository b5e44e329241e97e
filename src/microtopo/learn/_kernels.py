"""Numba kernels of :mod:`microtopo.learn`: plain loops over plain arrays, no checks."""

from __future__ import annotations

import math

import numpy as np

from .._jit import jit, prange


@jit(parallel=True)
def forest_raw(X, feature, threshold, missing_left, left, right, value, roots, baseline, out):
    """Raw score (log-odds) of every row of ``X`` under a forest of binary trees.

    The trees' nodes are concatenated: node ``n`` splits on ``X[:, feature[n]] <=
    threshold[n]`` (to ``left[n]``, else ``right[n]``; NaN goes left where
    ``missing_left[n]``); a leaf has ``feature[n] < 0`` and adds ``value[n]``. Tree ``t``
    starts at node ``roots[t]``. ``out[i] = baseline + sum of the leaves reached``.
    """
    n = X.shape[0]
    n_trees = roots.shape[0]
    for i in prange(n):
        total = baseline
        for t in range(n_trees):
            node = roots[t]
            while feature[node] >= 0:
                x = X[i, feature[node]]
                if math.isnan(x):
                    node = left[node] if missing_left[node] else right[node]
                elif np.float64(x) <= threshold[node]:
                    node = left[node]
                else:
                    node = right[node]
            total += value[node]
        out[i] = total
