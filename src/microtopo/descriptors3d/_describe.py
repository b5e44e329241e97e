"""The public descriptor functions and :func:`describe`, the chunked driver behind them."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from . import _kernels
from ._cloud import PointSet, check_radius

log = logging.getLogger("microtopo")

__all__ = [
    "DESCRIPTORS",
    "describe",
    "estimate_normals",
    "fpfh",
    "pfh",
    "sc_bin_edges",
    "shape_context",
    "shot",
    "shot_lrf",
    "spfh",
]

#: The descriptors :func:`describe` computes, and their lengths.
DESCRIPTORS: dict[str, int] = {
    "pfh": 125,
    "fpfh": 33,
    "spfh": 33,
    "shot": _kernels.SHOT_SIZE,
    "3dsc": _kernels.SC_SIZE,
}
#: 3DSC defaults, as fractions of the radius (see :func:`shape_context`).
SC_MIN_RADIUS_FRACTION = 0.1
SC_DENSITY_RADIUS_FRACTION = 0.5


def _indices(indices: ArrayLike | None, n: int) -> NDArray[np.int64]:
    if indices is None:
        return np.arange(n, dtype=np.int64)
    idx = np.asarray(indices)
    if idx.ndim != 1 or not (np.issubdtype(idx.dtype, np.integer) or idx.size == 0):
        raise InputError(
            f"indices must be a 1D array of point indices, got {idx.dtype} {idx.shape}"
        )
    idx = idx.astype(np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise InputError(
            f"indices must lie in [0, {n - 1}] (the points), got {idx.min()}..{idx.max()}"
        )
    return idx


def _axes(name: str, value: ArrayLike, n: int) -> NDArray[np.float64]:
    """A 3-vector or one per query, as an (m, 3) array with m = 1 or n."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape == (3,):
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] not in (1, n) or not np.isfinite(a).all():
        raise InputError(
            f"{name} must be a finite 3-vector or one per query ({n}, 3), got {a.shape}"
        )
    return np.ascontiguousarray(a)


def sc_bin_edges(radius: float, min_radius: float) -> NDArray[np.float64]:
    """The 16 radial edges of 3DSC: log-spaced from ``min_radius`` to ``radius``.

    Examples
    --------
    >>> e = sc_bin_edges(2.0, 0.2)
    >>> e.shape, float(e[0]), float(e[-1])
    ((16,), 0.2, 2.0)
    """
    j = np.arange(_kernels.SC_RADIAL + 1) / _kernels.SC_RADIAL
    edges = np.exp(np.log(min_radius) + j * np.log(radius / min_radius))
    edges[0], edges[-1] = min_radius, radius
    return edges


def _sc_lut(edges: NDArray[np.float64]) -> NDArray[np.float64]:
    """1 / cbrt(V) of every 3DSC bin, in descriptor order (azimuth, elevation, radial)."""
    dphi = 2.0 * math.pi / _kernels.SC_AZIMUTH
    theta = np.deg2rad(np.arange(_kernels.SC_ELEVATION + 1) * 180.0 / _kernels.SC_ELEVATION)
    dcos = np.cos(theta[:-1]) - np.cos(theta[1:])
    dr3 = (edges[1:] ** 3 - edges[:-1] ** 3) / 3.0
    vol = dphi * dcos[:, None] * dr3[None, :]  # (elevation, radial)
    lut = np.broadcast_to(1.0 / np.cbrt(vol), (_kernels.SC_AZIMUTH, *vol.shape))
    return np.ascontiguousarray(lut.reshape(-1))


class _Options:
    """Validated options of one :func:`describe` call (radii resolved)."""

    def __init__(
        self,
        name: str,
        n: int,
        *,
        radius: float,
        lrf_radius: float | None,
        lrf: ArrayLike | None,
        min_radius: float | None,
        density_radius: float | None,
        reference: ArrayLike,
        fallback: ArrayLike,
    ) -> None:
        self.name = name
        self.radius = check_radius("radius", radius)
        self.lrf_radius = self.radius
        self.lrf: NDArray[np.float64] | None = None
        if name != "shot" and (lrf_radius is not None or lrf is not None):
            raise InputError(f"lrf_radius and lrf are SHOT options, not {name!r} ones")
        if lrf_radius is not None:
            self.lrf_radius = check_radius("lrf_radius", lrf_radius)
        if lrf is not None:
            frames = np.ascontiguousarray(lrf, dtype=np.float64)
            if frames.shape != (n, 3, 3):
                raise InputError(
                    f"lrf must hold one 3x3 frame per query ({n}, 3, 3), got {frames.shape}"
                )
            self.lrf = frames
        is_sc = name == "3dsc"
        if not is_sc and (min_radius is not None or density_radius is not None):
            raise InputError(f"min_radius and density_radius are 3DSC options, not {name!r} ones")
        self.min_radius = (
            self.radius * SC_MIN_RADIUS_FRACTION
            if min_radius is None
            else check_radius("min_radius", min_radius)
        )
        self.density_radius = (
            self.radius * SC_DENSITY_RADIUS_FRACTION
            if density_radius is None
            else check_radius("density_radius", density_radius)
        )
        if is_sc and not self.min_radius < self.radius:
            raise InputError(
                f"min_radius ({self.min_radius:g}) must be smaller than radius ({self.radius:g})"
            )
        self.reference = _axes("reference", reference, n)
        self.fallback = _axes("fallback", fallback, n)
        if is_sc:
            self.edges = sc_bin_edges(self.radius, self.min_radius)
            self.lut = _sc_lut(self.edges)

    def rows(self, a: NDArray[np.float64], part: slice) -> NDArray[np.float64]:
        """The rows of a per-query array for a chunk (one row repeated when it has one)."""
        if a.shape[0] == 1:
            return np.repeat(a, part.stop - part.start, axis=0)
        return np.ascontiguousarray(a[part])


def _spfh_rows(ps: PointSet, idx: NDArray[np.int64], radius: float) -> NDArray[np.float64]:
    out = np.empty((idx.shape[0], DESCRIPTORS["spfh"]))
    for part in ps.chunks(idx, radius):
        q = idx[part]
        nbr, cnt = ps.neighbours(q, radius)
        _kernels.spfh(ps.points, ps.ensure_normals(nbr), q, nbr, cnt, out[part])
    return out


def _compute(ps: PointSet, q: NDArray[np.int64], opt: _Options, part: slice) -> NDArray[np.float64]:
    """The descriptor of the queries ``q`` (chunk ``part`` of the call's queries)."""
    pts = ps.points
    r = opt.radius
    out = np.empty((q.shape[0], DESCRIPTORS[opt.name]))
    if opt.name == "spfh":
        return _spfh_rows(ps, q, r)
    nbr, cnt = ps.neighbours(q, r)
    if opt.name == "pfh":
        _kernels.pfh(pts, ps.ensure_normals(nbr), q, nbr, cnt, out)
    elif opt.name == "fpfh":
        # SPFH of every neighbour of the queries: of the queries themselves from the
        # neighbours already found, of the others (about 2r around) from a new search
        support = ps.union(nbr)
        at_q = np.searchsorted(support, q)
        own = np.empty((q.shape[0], DESCRIPTORS["spfh"]))
        _kernels.spfh(pts, ps.ensure_normals(nbr), q, nbr, cnt, own)
        table = np.empty((support.shape[0], DESCRIPTORS["spfh"]))
        table[at_q] = own
        rest = np.ones(support.shape[0], dtype=bool)
        rest[at_q] = False
        table[rest] = _spfh_rows(ps, support[rest], r)
        row_of = np.full(len(ps) + 1, -1, dtype=np.int64)
        row_of[support] = np.arange(support.shape[0])
        _kernels.fpfh(pts, q, nbr, cnt, row_of, table, out)
    elif opt.name == "shot":
        if opt.lrf is not None:
            frames = opt.rows(opt.lrf, part)
        else:
            frames = _lrf(ps, q, opt.lrf_radius, (nbr, cnt) if opt.lrf_radius == r else None)
        _kernels.shot(pts, ps.ensure_normals(nbr), q, nbr, cnt, frames, r, out)
    else:  # 3dsc
        normals = ps.ensure_normals(nbr[:, 0])  # the nearest neighbour's normal is used
        rho = ps.density(nbr, opt.density_radius)
        _kernels.shape_context(
            pts,
            normals,
            q,
            nbr,
            cnt,
            rho,
            opt.rows(opt.reference, part),
            opt.rows(opt.fallback, part),
            opt.edges,
            opt.lut,
            out,
        )
    return out


def _lrf(
    ps: PointSet,
    q: NDArray[np.int64],
    radius: float,
    found: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
) -> NDArray[np.float64]:
    nbr, cnt = ps.neighbours(q, radius) if found is None else found
    frames = np.empty((q.shape[0], 3, 3))
    _kernels.shot_lrf(ps.points, q, nbr, cnt, radius, frames)
    return frames


def describe(
    cloud: PointSet,
    descriptor: str,
    *,
    radius: float,
    indices: ArrayLike | None = None,
    groups: ArrayLike | None = None,
    n_groups: int | None = None,
    lrf_radius: float | None = None,
    lrf: ArrayLike | None = None,
    min_radius: float | None = None,
    density_radius: float | None = None,
    reference: ArrayLike = (1.0, 0.0, 0.0),
    fallback: ArrayLike = (0.0, 1.0, 0.0),
    progress: Callable[[str], None] | None = None,
) -> NDArray[np.float64]:
    """One dense 3D descriptor at some points of a :class:`PointSet`, or pooled by group.

    The queries are processed in chunks (their neighbour arrays and output rows bounded
    by :data:`~microtopo.descriptors3d.CHUNK_ENTRIES` entries), so the memory does not
    grow with the number of queries when the descriptors are pooled.

    Parameters
    ----------
    cloud : PointSet
        The points (the search surface), with normals or a normal radius.
    descriptor : {"pfh", "fpfh", "spfh", "shot", "3dsc"}
    radius : float
        Support radius, cloud units.
    indices : array of int, optional
        The query points (default: all).
    groups : array of int of shape (n,) or (n, m), optional
        The group(s) of every query (-1: none). Given, the result is the **mean** of the
        finite descriptors of every group (NaN for a group without one), accumulated
        chunk by chunk: one row per group instead of one per query.
    n_groups : int, optional
        The number of groups (default: the largest group + 1).
    lrf_radius, lrf
        SHOT only: the radius of its local reference frame (default ``radius``), or the
        frames themselves, one (3, 3) per query (rows x, y, z).
    min_radius, density_radius, reference, fallback
        3DSC only, see :func:`shape_context`.
    progress : callable, optional
        Called with a label after every chunk.

    Returns
    -------
    ndarray of shape (n, d) or (n_groups, d), float64

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:30, 0:30].reshape(2, -1).T.astype(float)
    >>> ps = PointSet(np.c_[g, np.zeros(900)], normal_radius=2.0)
    >>> d = describe(ps, "fpfh", radius=3.0, indices=[465])
    >>> d.shape, float(d[0, 5]), float(d[0, 16]), float(d[0, 27])
    ((1, 33), 100.0, 100.0, 100.0)
    >>> pooled = describe(ps, "pfh", radius=3.0, indices=np.arange(900),
    ...                   groups=np.arange(900) // 450)
    >>> pooled.shape, bool(np.allclose(pooled.sum(axis=1), 100.0))
    ((2, 125), True)
    """
    if not isinstance(cloud, PointSet):
        raise InputError(f"describe needs a PointSet, got {type(cloud).__name__}")
    name = str(descriptor).strip().lower()
    if name not in DESCRIPTORS:
        raise InputError(
            f"unknown 3D descriptor {descriptor!r}; choose from {', '.join(DESCRIPTORS)}"
        )
    q_all = _indices(indices, len(cloud))
    n = int(q_all.shape[0])
    opt = _Options(
        name,
        n,
        radius=radius,
        lrf_radius=lrf_radius,
        lrf=lrf,
        min_radius=min_radius,
        density_radius=density_radius,
        reference=reference,
        fallback=fallback,
    )
    size = DESCRIPTORS[name]
    grp: NDArray[np.int64] | None = None
    if groups is not None:
        grp = np.asarray(groups)
        if grp.ndim == 1:
            grp = grp[:, None]
        if grp.ndim != 2 or grp.shape[0] != n or not np.issubdtype(grp.dtype, np.integer):
            raise InputError(
                f"groups must hold integer group ids, one row per query ({n}), got "
                f"{grp.dtype} {grp.shape}"
            )
        grp = np.ascontiguousarray(grp, dtype=np.int64)
        top = int(grp.max(initial=-1)) + 1
        n_out = top if n_groups is None else int(n_groups)
        if n_out < top or grp.min(initial=-1) < -1:
            raise InputError(f"group ids must lie in [-1, {n_out - 1}], got {grp.min()}..{top - 1}")
        sums = np.zeros((n_out, size))
        counts = np.zeros(n_out, dtype=np.int64)
    else:
        out = np.empty((n, size))
    done = 0
    for part in cloud.chunks(q_all, opt.radius, size):
        d = _compute(cloud, q_all[part], opt, part)
        if grp is None:
            out[part] = d
        else:
            _kernels.pool_add(d, grp[part], sums, counts)
        done += part.stop - part.start
        if progress is not None:
            progress(f"{name}: {done} of {n} points")
    if grp is None:
        return out
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums / counts[:, None]


def _ps(points: ArrayLike, normals: ArrayLike) -> PointSet:
    return PointSet(points, normals=normals)


def estimate_normals(
    points: ArrayLike,
    *,
    radius: float,
    up: ArrayLike = (0.0, 0.0, 1.0),
    indices: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Unit normals by local PCA, oriented toward ``up``.

    The normal of a point is the eigenvector of the smallest eigenvalue of the covariance
    of its neighbours strictly within ``radius`` (the point itself included) about their
    centroid, as PCL's ``NormalEstimation``; it is flipped to face ``up`` (PCL flips it
    toward a viewpoint; for a height field seen from above both agree). NaN where fewer
    than 3 points are within the radius. The radius must be smaller than the descriptors'
    (PCL's rule).

    Parameters
    ----------
    points : ndarray of shape (P, 3)
    radius : float
        Cloud units.
    up : 3-vector
        The side the normals face (for microtopo's clouds in support coordinates: +z, the
        support's normal).
    indices : array of int, optional
        Where (default: every point).

    Returns
    -------
    ndarray of shape (n, 3), float64

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:8, 0:8].reshape(2, -1).T.astype(float)
    >>> pts = np.c_[g, 0.5 * g[:, 0]]                    # a plane tilted along x
    >>> n = estimate_normals(pts, radius=1.5, indices=[27])
    >>> (n * np.sqrt(1.25)).round(6).tolist()
    [[-0.5, 0.0, 1.0]]
    """
    ps = PointSet(points, normal_radius=radius, up=up)
    return ps.normals_at(_indices(indices, len(ps))).copy()


def pfh(
    points: ArrayLike,
    normals: ArrayLike,
    *,
    radius: float,
    indices: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Point Feature Histograms (Rusu et al. 2008, as PCL's ``PFHEstimation``).

    For every pair of points of the neighbourhood (strictly within ``radius``, the query
    included; k(k-1)/2 pairs), the pair features of PCL's ``computePairFeatures``: with
    d = p2 - p1, the source is the point whose normal makes the larger angle with d
    (|n1 . d| >= |n2 . d| keeps p1), u its normal, v = d x u / |d x u|, w = u x v and
    f1 = atan2(w . n_t, u . n_t), f2 = v . n_t, f3 = u . d / |d| (n_t the other normal).
    Binned 5 x 5 x 5, index b1 + 5 b2 + 25 b3 with b = floor(5 (f1 + pi) / 2pi) and
    floor(5 (f + 1) / 2); each pair adds 100 / (k(k-1)/2), so a histogram sums to 100.
    Degenerate pairs (coincident points, or u along d) count as f = (0, 0, 0), i.e. in
    bin 62, as PCL counts them; pairs with a missing normal are not counted.

    Parameters
    ----------
    points, normals : ndarray of shape (P, 3)
        The search surface and its unit normals (consistently oriented).
    radius : float
        Cloud units.
    indices : array of int, optional
        The query points (default: all).

    Returns
    -------
    ndarray of shape (n, 125), float64

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:9, 0:9].reshape(2, -1).T.astype(float)
    >>> h = pfh(np.c_[g, np.zeros(81)], np.tile([0.0, 0.0, 1.0], (81, 1)), radius=2.5,
    ...         indices=[40])
    >>> round(float(h.sum()), 9), int(h.argmax())         # a plane: every pair in bin 62
    (100.0, 62)
    """
    return describe(_ps(points, normals), "pfh", radius=radius, indices=indices)


def spfh(
    points: ArrayLike,
    normals: ArrayLike,
    *,
    radius: float,
    indices: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Simplified Point Feature Histograms, the first stage of FPFH.

    The pair features (see :func:`pfh`) of the query (source) and each neighbour strictly
    within ``radius`` other than the query itself (by index: a duplicate point counts, as
    a degenerate pair in the centre bins), binned into three 11-bin histograms
    ``[f1 | f2 | f3]`` with the bin formulas of :func:`pfh` (11 in place of 5); each pair
    adds 100 / (k - 1), k counting the query, so each block sums to 100.

    Returns
    -------
    ndarray of shape (n, 33), float64

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:9, 0:9].reshape(2, -1).T.astype(float)
    >>> s = spfh(np.c_[g, np.zeros(81)], np.tile([0.0, 0.0, 1.0], (81, 1)), radius=2.5,
    ...          indices=[40])
    >>> np.flatnonzero(s[0]).tolist(), float(s[0, 5])
    ([5, 16, 27], 100.0)
    """
    return describe(_ps(points, normals), "spfh", radius=radius, indices=indices)


def fpfh(
    points: ArrayLike,
    normals: ArrayLike,
    *,
    radius: float,
    indices: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Fast Point Feature Histograms (Rusu et al. 2009) with PCL's semantics.

    FPFH(p) = sum over the neighbours q of p strictly within ``radius`` with
    d(p, q) > 0 of SPFH(q) / d(p, q)**2 (see :func:`spfh`), each 11-bin block rescaled
    to sum to 100 (a block that stays zero stays zero). As in PCL's ``FPFHEstimation``
    (and unlike the paper's formula and Open3D's ``compute_fpfh_feature``, which adds
    SPFH(p) itself, so that its blocks sum to 200) the query's own SPFH is not added.
    SPFH is computed only for the neighbours of the queries (support about 2 r).

    Returns
    -------
    ndarray of shape (n, 33), float64
        Bins 0-10: f1 (theta), 11-21: f2 (alpha), 22-32: f3 (phi).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> pts = np.c_[rng.uniform(0, 10, (2000, 2)), rng.normal(0, 0.2, 2000)]
    >>> nrm = estimate_normals(pts, radius=0.8)
    >>> f = fpfh(pts, nrm, radius=1.2, indices=[0, 1, 2])
    >>> f.shape, np.allclose(f.reshape(3, 3, 11).sum(axis=2), 100.0)
    ((3, 33), True)
    """
    return describe(_ps(points, normals), "fpfh", radius=radius, indices=indices)


def shot_lrf(
    points: ArrayLike, *, radius: float, indices: ArrayLike | None = None
) -> NDArray[np.float64]:
    """SHOT's local reference frame (Tombari et al. 2010, PCL's
    ``SHOTLocalReferenceFrameEstimation``).

    M = sum w_i (p_i - p)(p_i - p)^T / sum w_i over the neighbours strictly within
    ``radius`` that differ from p, w_i = radius - |p_i - p|, centred on the point itself;
    x is the eigenvector of the largest eigenvalue, z of the smallest, each pointed to the
    side holding most neighbours (a tie: the 5 neighbours around the median distance
    decide), y = z x x. NaN when fewer than 5 neighbours differ from the point.

    Returns
    -------
    ndarray of shape (n, 3, 3), float64
        Rows x, y, z of every frame.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> pts = rng.normal(size=(500, 3)) * [3.0, 1.0, 0.1]   # elongated along x, flat in z
    >>> f = shot_lrf(pts, radius=4.0, indices=[0])[0]
    >>> np.abs(f).round().tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    ps = PointSet(points, normals=np.zeros_like(np.asarray(points, dtype=np.float64)))
    r = check_radius("radius", radius)
    q = _indices(indices, len(ps))
    out = np.empty((q.shape[0], 3, 3))
    for part in ps.chunks(q, r, 9):
        out[part] = _lrf(ps, q[part], r)
    return out


def shot(
    points: ArrayLike,
    normals: ArrayLike,
    *,
    radius: float,
    indices: ArrayLike | None = None,
    lrf_radius: float | None = None,
    lrf: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Signature of Histograms of OrienTations (SHOT 352, PCL's ``SHOTEstimation``).

    In the local reference frame (:func:`shot_lrf`, radius ``lrf_radius``, default
    ``radius``; or the frames given as ``lrf``), the sphere of ``radius`` is split into
    32 volumes: 8 azimuth sectors of 45 degrees from -pi (sector s centred at
    -7pi/8 + s pi/4), 2 shells (beyond radius / 2) and 2 hemispheres (z > 0); volume
    4 sector + 2 shell + hemisphere holds 11 slots of cos(theta_i) = n_i . z, slot
    round(5 (1 + cos)). Every neighbour at a distance > 0 votes in its slot, shared
    linearly with the next slot (indices taken modulo 10, as in PCL: what slot 9 would
    give slot 10 goes to slot 0), the other shell between the shell centres radius/4 and
    3 radius/4, the other hemisphere between the elevations 45 and 135 degrees, and the
    adjacent sector (circularly); what lies beyond the outer centres is dropped. It is a
    sum of these four 1D interpolations, not their product. The descriptor has unit L2
    norm; NaN with fewer than 5 neighbours or an invalid frame.

    Returns
    -------
    ndarray of shape (n, 352), float64
        Index (4 sector + 2 shell + hemisphere) * 11 + slot.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> pts = np.c_[rng.uniform(0, 10, (2000, 2)), rng.normal(0, 0.2, 2000)]
    >>> nrm = estimate_normals(pts, radius=0.8)
    >>> s = shot(pts, nrm, radius=1.5, indices=[0, 1])
    >>> s.shape, np.allclose(np.linalg.norm(s, axis=1), 1.0)
    ((2, 352), True)
    """
    return describe(
        _ps(points, normals),
        "shot",
        radius=radius,
        indices=indices,
        lrf_radius=lrf_radius,
        lrf=lrf,
    )


def shape_context(
    points: ArrayLike,
    normals: ArrayLike,
    *,
    radius: float,
    min_radius: float | None = None,
    density_radius: float | None = None,
    reference: ArrayLike = (1.0, 0.0, 0.0),
    fallback: ArrayLike = (0.0, 1.0, 0.0),
    indices: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """3D Shape Context (Frome et al. 2004, PCL's ``ShapeContext3DEstimation``), 1980 bins.

    The frame: z = the normal of the query's nearest neighbour (itself); the azimuth
    origin x = ``reference`` projected onto the tangent plane and normalised, or
    ``fallback`` projected where that projection is shorter than 0.1 (the reference within
    6 degrees of the normal); y = z x x. **Deterministic** where PCL's x-axis is random
    (released PCL draws it from a seeded generator, in query order): for microtopo's
    clouds in support coordinates the reference is the support plane's first axis e1
    and the fallback e2, so the azimuth is measured from e1. Every neighbour i strictly
    within ``radius`` at a distance r > 0 falls in radial bin j (15, log-spaced from
    ``min_radius`` to ``radius``; r below ``min_radius`` in bin 0), elevation bin k (11,
    equal in the angle from the normal, 0-180 degrees) and azimuth bin l (12, from x
    toward y), each bin (edge, next edge]; it adds 1 / (rho_i cbrt(V_jkl)), rho_i the
    number of points strictly within ``density_radius`` of neighbour i (itself included;
    counted once per point, not once per query as in PCL, with the same values) and
    V the bin's volume. No normalisation (magnitudes scale with 1 / length). NaN where
    the query has no normal.

    Parameters
    ----------
    points, normals : ndarray of shape (P, 3)
    radius : float
        Cloud units.
    min_radius : float, optional
        Default radius / 10 (PCL's test setting).
    density_radius : float, optional
        Default radius / 2: with microtopo's default radius of about 4 point spacings it
        counts about 12 points (PCL's test takes radius / 5 of a radius of 20 spacings,
        about 50 points; radius / 5 here would count 1-3, too few for a density).
    reference, fallback : 3-vector or ndarray of shape (n, 3)
        The azimuth origin before projection, and its fallback (one per query allowed).
    indices : array of int, optional

    Returns
    -------
    ndarray of shape (n, 1980), float64
        Index l * 165 + k * 15 + j (azimuth, elevation, radial); reshape to (12, 11, 15)
        and sum over axis 0 for an azimuth-invariant (11, 15) histogram.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> pts = np.c_[rng.uniform(0, 10, (2000, 2)), rng.normal(0, 0.05, 2000)]
    >>> nrm = estimate_normals(pts, radius=0.8)
    >>> sc = shape_context(pts, nrm, radius=1.5, indices=[0])
    >>> sc.shape, bool((sc >= 0).all()), int(sc.reshape(12, 11, 15).sum(axis=(0, 2)).argmax())
    ((1, 1980), True, 5)
    """
    return describe(
        _ps(points, normals),
        "3dsc",
        radius=radius,
        indices=indices,
        min_radius=min_radius,
        density_radius=density_radius,
        reference=reference,
        fallback=fallback,
    )
