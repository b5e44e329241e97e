"""A point set with its k-d tree: fixed-width neighbour arrays, normals and densities on demand."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from . import _kernels

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

log = logging.getLogger("microtopo")

__all__ = ["CHUNK_ENTRIES", "PointSet"]

#: Neighbour entries (queries x width) per chunk: bounds the neighbour arrays to ~64 MB.
CHUNK_ENTRIES = 1 << 22


def _vector(name: str, value: ArrayLike) -> NDArray[np.float64]:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.isfinite(v).all() or not np.any(v):
        raise InputError(f"{name} must be a finite non-zero 3-vector, got {value!r}")
    return v / float(np.linalg.norm(v))


def check_radius(name: str, value: object) -> float:
    """``value`` as a finite length > 0, else an :class:`InputError`."""
    try:
        r = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a length in the cloud's unit, got {value!r}") from None
    if not (math.isfinite(r) and r > 0):
        raise InputError(f"{name} must be a finite length > 0 (cloud units), got {value!r}")
    return r


class PointSet:
    """Points with their k-d tree, for the dense 3D descriptors.

    Neighbourhoods are fixed-width arrays from ``cKDTree.query(k, distance_upper_bound)``
    (strictly within the radius, sorted by distance, both cores), found in chunks of at
    most :data:`CHUNK_ENTRIES` entries; the width grows until no neighbourhood is cut.
    Normals (given, or estimated by PCA within ``normal_radius`` and oriented toward
    ``up``) and point densities are computed for the points that need them and kept.
    Keep the points in spatial order (scan or raster order): the neighbour search and
    the kernels are then much more cache-friendly.

    Parameters
    ----------
    points : ndarray of shape (P, 3)
        Finite coordinates (not copied when already float64 and C-contiguous; never
        modified).
    normals : ndarray of shape (P, 3), optional
        Unit normals (NaN: none). Without them they are estimated on demand.
    normal_radius : float, optional
        Radius of the normal estimation (cloud units); needed when ``normals`` is None.
    up : 3-vector
        The side the estimated normals face (default +z).

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:10, 0:10].reshape(2, -1).T.astype(float)
    >>> ps = PointSet(np.c_[g, np.zeros(100)], normal_radius=1.5)
    >>> nbr, cnt = ps.neighbours(np.array([55]), 1.01)
    >>> int(cnt[0]), sorted(nbr[0, : cnt[0]].tolist())
    (5, [45, 54, 55, 56, 65])
    >>> ps.normals_at(np.array([55])).tolist()
    [[0.0, 0.0, 1.0]]
    """

    def __init__(
        self,
        points: ArrayLike,
        *,
        normals: ArrayLike | None = None,
        normal_radius: float | None = None,
        up: ArrayLike = (0.0, 0.0, 1.0),
    ) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError(f"points must have shape (P, 3), got {pts.shape}")
        if pts.shape[0] == 0:
            raise InputError("points is empty; give at least one point")
        if not np.isfinite(pts).all():
            raise InputError(
                f"points holds {int((~np.isfinite(pts)).any(axis=1).sum())} non-finite "
                "point(s); remove them first"
            )
        self.points = pts
        self.up = _vector("up", up)
        self.normal_radius = (
            None if normal_radius is None else check_radius("normal_radius", normal_radius)
        )
        n = pts.shape[0]
        if normals is not None:
            nrm = np.ascontiguousarray(normals, dtype=np.float64)
            if nrm.shape != pts.shape:
                raise InputError(
                    f"normals must have the shape of points {pts.shape}, got {nrm.shape}"
                )
            self._normals = nrm
            self._has_normal = np.ones(n, dtype=bool)
        else:
            if self.normal_radius is None:
                raise InputError("give normals, or normal_radius to estimate them")
            self._normals = np.full((n, 3), np.nan)
            self._has_normal = np.zeros(n, dtype=bool)
        self._density: dict[float, NDArray[np.float64]] = {}
        self._width: dict[float, int] = {}
        #: Neighbours found and queries made, per radius (for reports).
        self.neighbour_stats: dict[float, list[int]] = {}

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @cached_property
    def tree(self) -> cKDTree:
        """The k-d tree of the points (built on first use)."""
        from scipy.spatial import cKDTree

        return cKDTree(self.points)

    def _first_width(self, radius: float) -> int:
        """A first guess of the neighbourhood width: the largest count in a sample."""
        step = max(1, len(self) // 2000)
        sample = self.points[::step]
        counts = self.tree.query_ball_point(sample, radius, workers=-1, return_length=True)
        return int(np.max(counts)) + 8

    def neighbours(
        self, indices: NDArray[np.int64], radius: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Fixed-width neighbours of the points ``indices`` strictly within ``radius``.

        Returns ``(nbr, cnt)``: ``nbr`` of shape (n, K) sorted by distance (missing
        entries hold ``len(self)``), ``cnt`` the number of valid entries of each row.
        Rows that fill the first width are searched again, wider, on their own.
        """
        n_all = len(self)
        k = max(2, min(self._width.get(radius) or self._first_width(radius), n_all))
        query = self.points[indices]
        dist, idx = self.tree.query(query, k=k, distance_upper_bound=radius, workers=-1)
        cnt = np.isfinite(dist).sum(axis=1).astype(np.int64)
        full = np.flatnonzero(cnt == k) if k < n_all else np.empty(0, dtype=np.int64)
        while full.size:
            wider = min(2 * k, n_all)
            d2, i2 = self.tree.query(query[full], k=wider, distance_upper_bound=radius, workers=-1)
            grown = np.full((idx.shape[0], wider), n_all, dtype=np.int64)
            grown[:, :k] = idx
            grown[full] = i2
            idx, k = grown, wider
            cnt[full] = np.isfinite(d2).sum(axis=1)
            full = full[cnt[full] == k] if k < n_all else np.empty(0, dtype=np.int64)
        top = int(cnt.max(initial=0))
        self._width[radius] = max(top + 8, self._width.get(radius, 0))
        stats = self.neighbour_stats.setdefault(radius, [0, 0])
        stats[0] += int(cnt.sum())
        stats[1] += int(cnt.shape[0])
        return np.ascontiguousarray(idx[:, : max(top, 1)], dtype=np.int64), cnt

    def chunks(
        self, indices: NDArray[np.int64], radius: float, row_size: int = 0
    ) -> Iterator[slice]:
        """Slices of ``indices`` whose neighbour arrays (and output rows of ``row_size``
        values) hold about :data:`CHUNK_ENTRIES` entries."""
        width = self._width.get(radius) or self._first_width(radius)
        self._width.setdefault(radius, width)
        step = max(256, CHUNK_ENTRIES // max(width, row_size, 1))
        for start in range(0, indices.shape[0], step):
            yield slice(start, min(indices.shape[0], start + step))

    def mean_neighbours(self, radius: float) -> float:
        """Mean neighbour count (the point itself included) of the queries so far."""
        total, n = self.neighbour_stats.get(radius, [0, 0])
        return total / n if n else math.nan

    def union(
        self, indices: NDArray[np.int64], without: NDArray[np.bool_] | None = None
    ) -> NDArray[np.int64]:
        """The distinct point indices among ``indices`` (any shape; entries ``len(self)``,
        the padding of neighbour arrays, are ignored), ascending; with ``without``, only
        those where it is False."""
        mark = np.zeros(len(self) + 1, dtype=bool)
        mark[indices] = True
        mark = mark[:-1]
        if without is not None:
            mark &= ~without
        return np.flatnonzero(mark)

    def normals_at(self, indices: NDArray[np.int64]) -> NDArray[np.float64]:
        """The normals of ``indices`` (estimated where missing), shape (n, 3)."""
        self.ensure_normals(indices)
        return self._normals[indices]

    def ensure_normals(self, indices: NDArray[np.int64]) -> NDArray[np.float64]:
        """Estimate the missing normals of ``indices`` (any shape, padding ignored);
        returns the (P, 3) normal array."""
        if self._has_normal.all():
            return self._normals
        need = self.union(indices, without=self._has_normal)
        if need.size:
            assert self.normal_radius is not None
            r = self.normal_radius
            for part in self.chunks(need, r):
                q = need[part]
                nbr, cnt = self.neighbours(q, r)
                out = np.empty((q.shape[0], 3))
                ux, uy, uz = (float(c) for c in self.up)
                _kernels.normals(self.points, q, nbr, cnt, ux, uy, uz, out)
                self._normals[q] = out
            self._has_normal[need] = True
        return self._normals

    def density(self, indices: NDArray[np.int64], radius: float) -> NDArray[np.float64]:
        """Points strictly within ``radius`` of every point (itself included), for the
        points ``indices`` (any shape, padding ignored; computed where missing); returns
        the (P,) array (NaN: not computed)."""
        rho = self._density.get(radius)
        if rho is None:
            rho = self._density[radius] = np.full(len(self), np.nan)
        need = self.union(indices, without=~np.isnan(rho))
        if need.size:
            strict = float(np.nextafter(radius, 0.0))
            rho[need] = self.tree.query_ball_point(
                self.points[need], strict, workers=-1, return_length=True
            )
        return rho
