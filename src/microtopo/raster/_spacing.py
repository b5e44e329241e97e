"""Estimate the point spacing of a cloud: the median nearest-neighbour distance in the plane."""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from ..errors import InputError
from ..types import Plane, PointCloud, as_cloud
from . import _kernels

log = logging.getLogger("microtopo")

__all__ = ["estimate_spacing"]

_BOXES = 12  # windows of the cloud in which the spacing is measured
_POINTS_PER_BOX = 4000


def estimate_spacing(
    cloud: PointCloud | ArrayLike,
    *,
    plane: Plane | None = None,
    sample: int = 50_000,
    seed: int = 0,
) -> float:
    """Median distance from a point to its nearest neighbour, measured in the support plane.

    Small clouds (at most ``sample`` points) are measured whole. For larger ones the
    distances are measured inside about a dozen small windows placed at random (seeded) in
    densely sampled parts of the cloud, each holding a few thousand points, with every
    point of the cloud in a window taking part; points closer to a window's edge than to
    their neighbour are left out so the edge does not inflate the estimate. The cost is one
    pass over the points plus a few k-d trees of a few thousand points. Exact duplicates
    (distance 0) are ignored.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
    plane : Plane, optional
        Support plane (fitted if not given).
    sample : int
        Clouds up to this size are measured whole.
    seed : int
        Seed of the window placement (the result is deterministic).

    Returns
    -------
    float
        The spacing, in the cloud's unit.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:50, 0:50].reshape(2, -1).T * 0.1
    >>> round(estimate_spacing(np.c_[g, np.zeros(len(g))]), 6)
    0.1
    """
    from ..geometry import fit_plane

    cloud = as_cloud(cloud)
    plane = fit_plane(cloud) if plane is None else plane
    n = len(cloud)
    if n < 2:
        raise InputError(f"the spacing needs at least 2 points, got {n}")
    if n <= sample:
        u, v, _ = plane.project(cloud.xyz)
        d = _nn_distances(np.c_[u, v], None)
    else:
        d = _windowed_distances(cloud, plane, seed)
    d = d[d > 0]
    if d.size == 0:
        raise InputError(
            "cannot estimate the point spacing: all sampled points coincide with a neighbour; "
            "pass resolution=... explicitly"
        )
    return float(np.median(d))


def _nn_distances(uv: np.ndarray, box: tuple[float, float, float, float] | None) -> np.ndarray:
    if len(uv) < 2:
        return np.empty(0)
    tree = cKDTree(uv)
    dist, _ = tree.query(uv, k=min(len(uv), 4))
    pos = np.where(dist[:, 1:] > 0, dist[:, 1:], np.inf).min(axis=1)
    pos = pos[np.isfinite(pos)] if box is None else pos
    if box is None:
        return pos
    umin, umax, vmin, vmax = box
    edge = np.minimum.reduce(
        [uv[:, 0] - umin, umax - uv[:, 0], uv[:, 1] - vmin, vmax - uv[:, 1]]
    )
    keep = np.isfinite(pos) & (pos < edge)
    return pos[keep]


def _windowed_distances(cloud: PointCloud, plane: Plane, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = len(cloud)
    sub = cloud.xyz[rng.integers(0, n, size=100_000)]
    u, v, _ = plane.project(sub)
    bins = int(np.clip(np.sqrt(n / _POINTS_PER_BOX), 8, 1024))
    hist, ue, ve = np.histogram2d(u, v, bins=bins)
    flat = hist.ravel()
    occupied = np.flatnonzero(flat > 0)
    dense = occupied[flat[occupied] >= np.percentile(flat[occupied], 75)]
    chosen = np.zeros(flat.size, dtype=bool)
    chosen[rng.choice(dense, size=min(_BOXES, dense.size), replace=False)] = True
    chosen = chosen.reshape(hist.shape)
    cell_u, cell_v = ue[1] - ue[0], ve[1] - ve[0]
    mask = _kernels.in_cells(
        cloud.xyz, plane.origin, plane.e1, plane.e2,
        ue[0], ve[0], cell_u, cell_v, bins, bins, chosen,
    )
    idx = np.flatnonzero(mask)
    bu, bv, _ = plane.project(cloud.xyz[idx])
    ci = np.floor((bu - ue[0]) / cell_u).astype(np.int64)
    cj = np.floor((bv - ve[0]) / cell_v).astype(np.int64)
    out = []
    for i, j in zip(*np.nonzero(chosen), strict=True):
        inside = (ci == i) & (cj == j)
        box = (ue[0] + i * cell_u, ue[0] + (i + 1) * cell_u,
               ve[0] + j * cell_v, ve[0] + (j + 1) * cell_v)
        out.append(_nn_distances(np.c_[bu[inside], bv[inside]], box))
    return np.concatenate(out) if out else np.empty(0)
