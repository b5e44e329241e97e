"""Estimate the point spacing of a cloud in its support plane: mean spacing or NN distance."""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError
from ..types import Plane, PointCloud, SpacingMethod, as_cloud
from . import _kernels

log = logging.getLogger("microtopo")

__all__ = ["estimate_spacing"]

_BOXES = 12  # windows of the cloud in which the spacing is measured
_POINTS_PER_BOX = 4000
_POINTS_PER_CELL = 40  # sample points per cell of the density grid
_DENSITY_SAMPLE = 100_000


def estimate_spacing(
    cloud: PointCloud | ArrayLike,
    *,
    method: SpacingMethod = "mean",
    plane: Plane | None = None,
    sample: int = 50_000,
    seed: int = 0,
) -> float:
    """Estimate the point spacing of a cloud, in its support plane.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
    method : {"mean", "nn"}
        ``"mean"`` (the default resolution of the maps): ``1 / sqrt(density)``, the side of
        the square each point has to itself, so a grid at this resolution holds about one
        point per pixel. The density is the median, over the cells of a coarse grid that
        lie inside the data (the cell and its four neighbours hold points), of points per
        unit area, measured on a random (seeded) sample of 100 000 points.
        ``"nn"``: the median distance from a point to its nearest distinct neighbour. Equal
        to ``"mean"`` on a regular grid, but smaller on irregular sampling (about 0.7x on
        a jittered grid, 0.5x on random points), so maps at that resolution are mostly
        empty pixels. Small clouds (at most ``sample`` points) are measured whole; for
        larger ones every point inside a dozen windows of a few thousand points, placed at
        random (seeded) in densely sampled parts, takes part, leaving out points closer to
        a window's edge than to their neighbour.
    plane : Plane, optional
        Support plane (fitted if not given).
    sample : int
        Clouds up to this size are measured whole.
    seed : int
        Seed of the sample and the windows (the result is deterministic).

    Returns
    -------
    float
        The spacing, in the cloud's unit.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:50, 0:50].reshape(2, -1).T * 0.1
    >>> xyz = np.c_[g, np.zeros(len(g))]
    >>> round(estimate_spacing(xyz), 3), round(estimate_spacing(xyz, method="nn"), 6)
    (0.1, 0.1)
    """
    from ..geometry import fit_plane

    cloud = as_cloud(cloud)
    if method not in ("mean", "nn"):
        raise InputError(f"method must be 'mean' or 'nn', got {method!r}")
    plane = fit_plane(cloud) if plane is None else plane
    n = len(cloud)
    if n < 2:
        raise InputError(f"the spacing needs at least 2 points, got {n}")
    if method == "mean":
        rng = np.random.default_rng(seed)
        sub = cloud.xyz if n <= _DENSITY_SAMPLE else cloud.xyz[_sample(rng, n, _DENSITY_SAMPLE)]
        u, v, _ = plane.project(sub)
        spacing = mean_spacing(u, v, n)
        if spacing is not None:
            return spacing
        log.debug("too few points for a density estimate; using the nearest-neighbour spacing")
    if n <= sample:
        u, v, _ = plane.project(cloud.xyz)
        d = nn_distances(np.c_[u, v], None)
    else:
        d = _windowed_distances(cloud, plane, seed)
    d = d[d > 0]
    if d.size == 0:
        raise InputError(
            "cannot estimate the point spacing: all sampled points coincide with a neighbour; "
            "pass resolution=... explicitly"
        )
    return float(np.median(d))


def _sample(rng: np.random.Generator, n: int, size: int) -> np.ndarray:
    """``size`` random indices below ``n`` (with replacement), in increasing order: the
    points are then read in the order they lie in memory (a histogram of them does not
    depend on the order; 12.3 M points: the read 2-4x faster, measured)."""
    return np.sort(rng.integers(0, n, size))


def mean_spacing(u: np.ndarray, v: np.ndarray, n_total: int) -> float | None:
    """``1 / sqrt(median density)`` over the interior cells of a coarse grid, or None."""
    bins = int(np.clip(np.sqrt(len(u) / _POINTS_PER_CELL), 3, 1024))
    hist, ue, ve = np.histogram2d(u, v, bins=bins)
    occupied = hist > 0
    interior = occupied.copy()
    interior[[0, -1], :] = False
    interior[:, [0, -1]] = False
    interior[1:-1, 1:-1] &= (
        occupied[:-2, 1:-1] & occupied[2:, 1:-1] & occupied[1:-1, :-2] & occupied[1:-1, 2:]
    )
    if interior.sum() < 4:
        return None
    cell_area = (ue[1] - ue[0]) * (ve[1] - ve[0])
    density = float(np.median(hist[interior])) * (n_total / len(u)) / cell_area
    return float(1.0 / np.sqrt(density))


def nn_distances(uv: np.ndarray, box: tuple[float, float, float, float] | None) -> np.ndarray:
    if len(uv) < 2:
        return np.empty(0)
    from scipy.spatial import cKDTree  # 0.45 s to import: only where it is used

    tree = cKDTree(uv)
    dist, _ = tree.query(uv, k=min(len(uv), 4))
    pos = np.where(dist[:, 1:] > 0, dist[:, 1:], np.inf).min(axis=1)
    pos = pos[np.isfinite(pos)] if box is None else pos
    if box is None:
        return pos
    umin, umax, vmin, vmax = box
    edge = np.minimum.reduce([uv[:, 0] - umin, umax - uv[:, 0], uv[:, 1] - vmin, vmax - uv[:, 1]])
    keep = np.isfinite(pos) & (pos < edge)
    return pos[keep]


def _windowed_distances(cloud: PointCloud, plane: Plane, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = len(cloud)
    sub = cloud.xyz[_sample(rng, n, 100_000)]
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
        cloud.xyz,
        plane.origin,
        plane.e1,
        plane.e2,
        ue[0],
        ve[0],
        cell_u,
        cell_v,
        bins,
        bins,
        chosen,
    )
    idx = np.flatnonzero(mask)
    bu, bv, _ = plane.project(cloud.xyz[idx])
    ci = np.floor((bu - ue[0]) / cell_u).astype(np.int64)
    cj = np.floor((bv - ve[0]) / cell_v).astype(np.int64)
    out = []
    for i, j in zip(*np.nonzero(chosen), strict=True):
        inside = (ci == i) & (cj == j)
        box = (
            ue[0] + i * cell_u,
            ue[0] + (i + 1) * cell_u,
            ve[0] + j * cell_v,
            ve[0] + (j + 1) * cell_v,
        )
        out.append(nn_distances(np.c_[bu[inside], bv[inside]], box))
    return np.concatenate(out) if out else np.empty(0)
