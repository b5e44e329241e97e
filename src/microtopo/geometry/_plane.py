"""Support-plane fitting: least squares (principal axes) and a robust variant."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import in_bands
from ..errors import InputError
from ..types import PLANE_METHODS, Plane, PlaneMethod, PointCloud, as_cloud
from . import _kernels

log = logging.getLogger("microtopo")

__all__ = ["fit_plane", "resolve_up"]


#: Smallest accepted |cos| between the plane normal and ``up`` (about 87 degrees).
MIN_UP_COSINE = 0.05
#: In-plane variance ratio above which the extent has no clear longest direction.
ISOTROPIC_RATIO = 0.9
_TUKEY_C = 4.685  # 95 % efficiency under Gaussian noise
_ROBUST_SAMPLE = 20_000
_ROBUST_TRIALS = 300


#: A mean normal is trusted as ``up`` when it is at least this long relative to the mean
#: length of the normals it averages (they agree on a side).
COHERENT_NORMALS = 0.3


def _mean_normal(cloud: PointCloud) -> NDArray[np.float64] | None:
    """The mean of the per-point normals, else of the (area-weighted) face normals."""
    if cloud.normals is not None:
        total = cloud.normals.sum(axis=0)
        lengths = float(np.linalg.norm(cloud.normals, axis=1).sum())
    elif cloud.faces is not None and len(cloud.faces):
        tri = cloud.xyz[cloud.faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        total = cross.sum(axis=0)
        lengths = float(np.linalg.norm(cross, axis=1).sum())
    else:
        return None
    if lengths <= 0 or np.linalg.norm(total) < COHERENT_NORMALS * lengths:
        return None
    return np.asarray(total, dtype=np.float64)


def resolve_up(cloud: PointCloud, up: ArrayLike | None) -> NDArray[np.float64]:
    """The unit ``up`` vector (out of the surface, toward the scanner).

    In order: the given vector; the scanner position a reader recorded
    (``meta["scanner_position"]``); the mean of the cloud's normals or, for a mesh, of its
    area-weighted face normals, when they agree on a side (scanners and meshing tools orient
    them toward the sensor); else +z.
    """
    if up is None:
        scanner = cloud.meta.get("scanner_position")
        mean_normal = None if scanner is not None else _mean_normal(cloud)
        if scanner is not None:
            vec = np.asarray(scanner, float) - cloud.xyz.mean(axis=0)
        elif mean_normal is not None:
            vec = mean_normal
        else:
            vec = np.array([0.0, 0.0, 1.0])
    else:
        vec = np.asarray(up, dtype=float)
        if vec.shape != (3,):
            raise InputError(f"up must be a 3-vector such as (0, 0, 1), got shape {vec.shape}")
    with np.errstate(over="ignore", invalid="ignore"):  # refused below, with the reason
        norm = float(np.linalg.norm(vec))
    if not np.isfinite(norm) or norm == 0.0:
        raise InputError(
            f"up must be a finite non-zero 3-vector of moderate size, got {vec.tolist()}"
        )
    return vec / norm


class _EdgeOn(InputError):
    """The fitted plane is seen edge-on from ``up``."""


def plane_frame(
    centre: NDArray[np.float64], cov: NDArray[np.float64], up: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Eigen-decomposition of ``cov`` oriented per the conventions: (evals, e1, e2, normal)."""
    evals, evecs = np.linalg.eigh(cov)
    normal, e1 = evecs[:, 0], evecs[:, 2]
    cos = float(normal @ up)
    if abs(cos) < MIN_UP_COSINE:
        raise _EdgeOn(
            f"the fitted plane is seen edge-on from up={np.round(up, 4).tolist()} "
            f"(normal {np.round(normal, 4).tolist()}, angle {np.degrees(np.arccos(abs(cos))):.1f}"
            " degrees), so which side is 'up' is ambiguous; pass --up X,Y,Z (up=...) pointing "
            "out of the surface, toward the scanner"
        )
    if cos < 0:
        normal = -normal
    if evals[1] > ISOTROPIC_RATIO * evals[2]:
        # no clear longest direction (a square or round scan): take the world axis that
        # lies most in the plane, so the map is not turned by an arbitrary angle
        axis = np.eye(3)[int(np.argmin(np.abs(normal)))]
        e1 = axis - (axis @ normal) * normal
        e1 /= np.linalg.norm(e1)
    elif e1[np.argmax(np.abs(e1))] < 0:  # deterministic sign: largest component positive
        e1 = -e1
    e2 = np.cross(normal, e1)
    return evals, e1, e2 / np.linalg.norm(e2), normal


def _moments(
    xyz: NDArray[np.float64], centre: NDArray[np.float64], normal: NDArray[np.float64], scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, int]:
    """Weighted mean and covariance about ``centre``; returns (mean, cov, rms, n_used).

    ``rms`` is summed from the residuals ``(x - mean) . normal`` themselves (a sum of small
    positive terms), not read off the smallest eigenvalue of ``cov``: that eigenvalue is a
    difference of entries of the order of the extent squared, so its last bits (and the
    machine's summation order) would decide a thin plane's rms.
    """
    # contiguous float64 vectors and a float scale: one compiled specialisation
    centre = np.ascontiguousarray(centre, dtype=np.float64)
    normal = np.ascontiguousarray(normal, dtype=np.float64)
    chunks = -(-xyz.shape[0] // _kernels.CHUNK)
    parts = np.empty((chunks, _kernels.MOMENTS))
    in_bands(_kernels.chunk_moments, chunks, xyz, centre, normal, float(scale), parts)
    # the chunks' sums added in chunk order (accumulate is sequential): the same bits
    # whatever the number of threads
    tot = np.add.accumulate(parts, axis=0)[-1] if chunks else np.zeros(_kernels.MOMENTS)
    w, wr2, n_used = float(tot[0]), float(tot[10]), int(tot[11])
    m1 = tot[1:4]
    m2 = tot[[4, 5, 6, 5, 7, 8, 6, 8, 9]].reshape(3, 3)
    if w <= 0:
        raise InputError("no point is close to the plane; the cloud is too scattered to fit")
    mean_d = m1 / w
    cov = m2 / w - np.outer(mean_d, mean_d)
    mean_r = float(mean_d @ normal)
    rms = float(np.sqrt(max(wr2 / w - mean_r * mean_r, 0.0)))
    return centre + mean_d, cov, rms, int(n_used)


#: Points of the strided sample whose mean is the centre the moments are summed about.
_CENTRE_SAMPLE = 4096


def centroid_covariance(
    xyz: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centroid and covariance of ``xyz`` (P >= 1) in one pass over the points.

    The moments are summed about the mean of a strided sample (a few thousand points), which
    lies within a few per cent of the extent from the centroid: the cancellation in
    ``E[d d^T] - E[d] E[d]^T`` is then negligible and that of the distance from the origin
    never arises (georeferenced clouds, coordinates of 1e7, keep 1e-6 detail).
    """
    step = max(1, xyz.shape[0] // _CENTRE_SAMPLE)
    with np.errstate(over="ignore", invalid="ignore"):  # refused below, with the reason
        centre = np.ascontiguousarray(xyz[::step].mean(axis=0), dtype=np.float64)
        mean, cov, _, _ = _moments(xyz, centre, np.array([0.0, 0.0, 1.0]), 0.0)
    if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(mean))):
        raise InputError(
            f"the coordinates reach {float(np.abs(xyz).max()):.3g}: their squares overflow "
            "double precision, so no plane can be fitted; check the file's units and scale "
            "factors (a LAS scale of 1e300?) or rescale the coordinates"
        )
    return mean, cov


def check_plane_method(method: str) -> None:
    """Refuse a plane method that is not one of :data:`PLANE_METHODS`."""
    if method not in PLANE_METHODS:
        raise InputError(f"plane method must be one of {', '.join(PLANE_METHODS)}, got {method!r}")


def horizontal_plane(
    centre: NDArray[np.float64], cov: NDArray[np.float64], up: NDArray[np.float64], n: int
) -> Plane:
    """The level plane through ``centre`` (normal +z, ``e1`` = +x east, ``e2`` = +y north),
    for points of covariance ``cov`` seen from ``up``: the support of
    ``method="horizontal"`` (in memory and streamed).

    Its maps are north-up: columns run east, rows south, so a georeferenced input gets a
    GeoTIFF with a plain pixel scale and tie point, as GIS tools expect of a DEM. The
    relief is measured along z; a tilted scan keeps its slope in the depth map, which the
    Gaussian's global shape removes from the topography.

    Examples
    --------
    >>> p = horizontal_plane(np.zeros(3), np.diag([4.0, 1.0, 0.01]), np.array([0, 0, 1.0]), 10)
    >>> p.e1.tolist(), p.normal.tolist(), p.method
    ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 'horizontal')
    """
    if float(up[2]) < MIN_UP_COSINE:
        raise InputError(
            "--plane-method horizontal (terrain mode) views the surface from above (+z), but "
            f"its up side is {np.round(up, 4).tolist()}: pass --up 0,0,1 if the surface faces "
            "up, or use --plane-method lstsq for a surface that faces sideways or down"
        )
    evals = np.linalg.eigvalsh(cov[:2, :2])
    if not evals[1] > 0 or evals[0] <= 1e-10 * evals[1]:
        raise InputError(
            f"seen from above, the {n} points lie on a line (a vertical wall or profile?): "
            "the horizontal plane cannot map them; use --plane-method lstsq"
        )
    x, y, z = np.eye(3)
    return Plane(centre, x, y, z, method="horizontal", n_points=n)


def check_degenerate(evals: NDArray[np.floating], centre: NDArray[np.float64], n: int) -> None:
    span = float(np.sqrt(max(evals[2], 0.0)))
    far = float(np.abs(centre).max())
    if span <= 1e-12 * (1.0 + far):
        if span > 0.0 and far > 1e6:
            raise InputError(
                f"the {n} points span only {span:.3g} but lie {far:.3g} from the origin, where "
                f"double precision resolves {float(np.spacing(far)):.3g}: subtract an offset "
                "from the coordinates (e.g. their first point) before extracting"
            )
        raise InputError(
            f"all {n} points are (nearly) identical; a plane needs points spread in two directions"
        )
    if evals[1] <= 1e-10 * evals[2]:
        raise InputError(
            f"the {n} points are collinear (they lie on a line), so no support plane is defined; "
            "check the input, or pass plane=... explicitly"
        )


def fit_plane(
    cloud: PointCloud | ArrayLike,
    *,
    method: PlaneMethod = "lstsq",
    up: ArrayLike | None = None,
) -> Plane:
    """Fit the support plane of a point cloud.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
        The points.
    method : {"lstsq", "robust", "horizontal"}
        ``"lstsq"``: least squares, i.e. the principal axes of the centred covariance,
        computed in one pass about the mean of a sample of the points, the rms in a
        second pass from the residuals themselves, so clouds far from the origin
        (coordinates of 1e7 with 1e-6 detail) keep their precision on every machine. ``"robust"``: a
        least-median-of-squares start on a subsample, refined by iteratively reweighted
        least squares with Tukey's biweight on every point, so outliers and isolated
        clutter do not pull the plane. ``"horizontal"``: the level plane of the coordinate
        system through the centroid (normal +z, ``e1`` = +x, ``e2`` = +y), whatever the
        tilt of the points: terrain mode, whose maps are north-up in the cloud's CRS (a
        GeoTIFF with a plain pixel scale for GIS tools); see :func:`horizontal_plane`.
    up : 3-vector, optional
        The side the normal points to (out of the surface). Default: see
        :func:`resolve_up` (scanner position, else the mean of the point or face normals,
        else +z).

    Returns
    -------
    Plane
        Origin at the (weighted) centroid, ``e1`` along the largest extent (when the two
        in-plane variances differ by less than 10 %, as for a square or round scan, ``e1``
        is instead the world axis that lies most in the plane), right-handed
        ``(e1, e2, normal)``, ``rms`` the RMS distance of the (inlying) points to the plane.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> xy = rng.uniform(-1, 1, (1000, 2))
    >>> plane = fit_plane(np.c_[xy, 0.1 * xy[:, 0]])
    >>> bool(plane.normal[2] > 0), round(plane.rms, 6)
    (True, 0.0)
    """
    cloud = as_cloud(cloud)
    n = len(cloud)
    if n < 3:
        raise InputError(f"a support plane needs at least 3 points, got {n}")
    check_plane_method(method)
    up_vec = resolve_up(cloud, up)
    xyz = cloud.xyz
    centre, cov = centroid_covariance(xyz)
    evals = np.linalg.eigvalsh(cov)
    check_degenerate(evals, centre, n)
    if method == "horizontal":
        plane = horizontal_plane(centre, cov, up_vec, n)
        _, _, rms, _ = _moments(xyz, centre, plane.normal, 0.0)
        return dataclasses.replace(plane, rms=rms)
    if method == "robust":
        centre, cov = _robust_start(xyz, centre, cov)
        centre, cov, rms, n_used = _irls(xyz, centre, cov)
    else:
        # the frame from the one-pass moments (as the streamed Moments), the rms from a
        # second pass over the residuals about the centroid (see _moments)
        _, _, rms, n_used = _moments(xyz, centre, np.linalg.eigh(cov)[1][:, 0], 0.0)
    try:
        evals, e1, e2, normal = plane_frame(centre, cov, up_vec)
    except _EdgeOn:
        if method == "robust" or not _robust_is_level(xyz, up_vec):
            raise
        raise InputError(
            "a few outlying points pull the least-squares plane edge-on (seen from "
            f"up={np.round(up_vec, 4).tolist()}), while most of the points lie on a plane that "
            "faces it: pass --plane-method robust (method='robust'), or remove the outliers"
        ) from None
    log.debug("plane (%s): normal %s, rms %.4g, %d points", method, normal, rms, n_used)
    return Plane(centre, e1, e2, normal, rms=rms, method=method, n_points=n_used)


def _robust_is_level(xyz: NDArray[np.float64], up: NDArray[np.float64]) -> bool:
    """Whether a robust fit of a subsample of ``xyz`` faces ``up`` (the diagnosis of an
    edge-on least-squares plane: outliers, or a surface that really is seen edge-on)."""
    try:
        fit_plane(xyz[:: max(1, len(xyz) // _ROBUST_SAMPLE)], method="robust", up=up)
    except InputError:  # edge-on (or degenerate) for the robust fit too
        return False
    return True


def _robust_start(
    xyz: NDArray[np.float64], centre: NDArray[np.float64], cov: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Least median of squares over random triplets of a subsample (deterministic)."""
    rng = np.random.default_rng(0)
    n = xyz.shape[0]
    sample = xyz[rng.integers(0, n, size=min(n, _ROBUST_SAMPLE))] - centre
    tri = sample[rng.integers(0, len(sample), size=(_ROBUST_TRIALS, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12 * max(float(np.abs(sample).max()), 1e-300) ** 2
    if not ok.any():
        return centre, cov
    normals, tri = normals[ok] / norms[ok, None], tri[ok]
    resid = np.abs((sample[None, :, :] - tri[:, None, 0, :]) @ normals[:, :, None])[..., 0]
    best = int(np.argmin(np.median(resid, axis=1)))
    normal = normals[best]
    # a covariance whose smallest axis is the LMedS normal, to seed the refinement
    start_cov = np.eye(3) - np.outer(normal, normal)
    return centre + normal * float(np.median(sample @ normal)), start_cov


def _irls(
    xyz: NDArray[np.float64], centre: NDArray[np.float64], cov: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, int]:
    rng = np.random.default_rng(1)
    sample = xyz[rng.integers(0, len(xyz), size=min(len(xyz), _ROBUST_SAMPLE))]
    normal = np.linalg.eigh(cov)[1][:, 0]
    n_used, rms = len(xyz), 0.0
    # the scale's floor and the convergence test are relative to the cloud's extent, plus
    # the rounding of the centre's own coordinates (not to the distance from the origin,
    # which would make a georeferenced cloud's fit plain least squares)
    floor = 1e-12 * (1.0 + float(np.ptp(sample, axis=0).max()))
    rounding = 4.0 * float(np.spacing(np.abs(centre).max()))
    for _ in range(50):
        resid = (sample - centre) @ normal
        mad = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
        scale = _TUKEY_C * max(mad, floor)
        new_centre, cov, rms, n_used = _moments(xyz, centre, normal, scale)
        new_normal = np.linalg.eigh(cov)[1][:, 0]
        if new_normal @ normal < 0:
            new_normal = -new_normal
        moved = float(np.linalg.norm(new_centre - centre))
        turned = float(np.linalg.norm(new_normal - normal))
        centre, normal = new_centre, new_normal
        if turned < 1e-10 and moved <= 1e-10 * mad + rounding + 1e-15:
            break
    return centre, cov, rms, n_used
