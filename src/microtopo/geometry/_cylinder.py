"""Cylindrical support: fit (axis, radius) and unroll it (arc length x axial length)."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..types import Plane, PointCloud, as_cloud
from ._plane import MIN_UP_COSINE, resolve_up
from ._support import perpendicular, unit

log = logging.getLogger("microtopo")

__all__ = ["Cylinder", "fit_cylinder"]

Array = NDArray[np.float64]

#: Points used by the fit (a seeded sample of larger clouds).
FIT_SAMPLE = 50_000
#: Points whose local normals give the first guess of the axis, and their neighbours.
NORMAL_SAMPLE = 20_000
NORMAL_NEIGHBOURS = 16
#: Mean resultant length of the radial directions below which the data is taken to go
#: (almost) all the way round the axis.
FULL_TURN = 0.2


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A circular cylinder used as the support surface, unrolled onto the map.

    Support coordinates: ``u = r * theta`` (arc length on the cylinder, ``theta`` the angle
    about the axis from ``ref``), ``v`` the axial coordinate from ``centre``, ``h`` the
    radial distance minus ``r``, signed so that ``h > 0`` is out of the surface (toward the
    scanner): away from the axis for a ``convex`` surface (a column, a boulder, a pot seen
    from outside), toward it otherwise (a vault, the inside of a vessel). The frame
    ``(du, dv, normal)`` is right-handed, as for the plane, so the map is not mirrored.
    The unrolling is an isometry of the cylinder: ``distortion`` is exactly 1 on the
    support surface. A relief at height ``h`` is mapped with a circumferential scale of
    ``r / (r + h)`` for a convex surface (``r / (r - h)`` for a concave one): 0.4 % for
    0.2 mm of relief on a 50 mm radius.

    Parameters
    ----------
    centre : 3-vector
        A point on the axis (the fit puts it at the axial middle of the data).
    axis : 3-vector
        Direction of the axis (normalised).
    radius : float
    ref : 3-vector
        Direction, perpendicular to the axis, from the axis to the map origin ``u = 0``
        (the fit points it at the middle of the data, so the cut of the unrolling lies
        opposite, away from the data). Made perpendicular to ``axis``.
    convex : bool
        See above.
    rms, method, n_points, arc_degrees
        Quality of the fit: RMS radial residual, how the cylinder was obtained, number of
        points, angular extent of the data about the axis.

    Examples
    --------
    >>> import numpy as np
    >>> cyl = Cylinder(centre=[0, 0, 0], axis=[1, 0, 0], radius=50.0, ref=[0, 0, 1])
    >>> u, v, h = cyl.project([[10.0, 0.0, 51.0]])
    >>> float(u[0]), float(v[0]), float(h[0])
    (0.0, 10.0, 1.0)
    >>> cyl.to_world(u, v, h).round(6).tolist()
    [[10.0, 0.0, 51.0]]
    """

    centre: Array
    axis: Array
    radius: float
    ref: Array
    convex: bool = True
    rms: float = math.nan
    method: str = "given"
    n_points: int = 0
    arc_degrees: float = math.nan

    kind: ClassVar[str] = "cylinder"

    def __post_init__(self) -> None:
        centre = np.asarray(self.centre, dtype=np.float64).reshape(3)
        axis = unit(self.axis)
        ref = np.asarray(self.ref, dtype=np.float64).reshape(3)
        ref = ref - (ref @ axis) * axis
        if not np.linalg.norm(ref) > 1e-9:
            raise InputError("the cylinder's ref direction must not be parallel to its axis")
        radius = float(self.radius)
        if not (math.isfinite(radius) and radius > 0) or not np.isfinite(centre).all():
            raise InputError(f"a cylinder needs a finite centre and a radius > 0, got {radius}")
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "ref", unit(ref))
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "convex", bool(self.convex))

    @property
    def sign(self) -> float:
        """+1 for a convex surface (``h`` grows away from the axis), -1 otherwise."""
        return 1.0 if self.convex else -1.0

    @property
    def tangent(self) -> Array:
        """``axis x ref``: the direction of increasing angle at the map origin."""
        return np.cross(self.axis, self.ref)

    @property
    def period_u(self) -> float:
        """The circumference: ``u`` jumps by this across the cut of the unrolling."""
        return 2.0 * math.pi * self.radius

    @property
    def frame(self) -> Plane:
        """The tangent plane at the map origin, ``(du, dv, normal)`` right-handed."""
        s = self.sign
        return Plane(
            self.centre + self.radius * self.ref,
            s * self.tangent,
            self.axis,
            s * self.ref,
            rms=self.rms,
            method="cylinder tangent plane at u = v = 0",
            n_points=self.n_points,
        )

    def project(self, xyz: ArrayLike) -> tuple[Array, Array, Array]:
        """Support coordinates ``(u, v, h)`` of world points of shape (P, 3)."""
        d = np.asarray(xyz, dtype=np.float64).reshape(-1, 3) - self.centre
        v = d @ self.axis
        p = d @ self.ref
        q = d @ self.tangent
        rho = np.hypot(p, q)
        s = self.sign
        return s * self.radius * np.arctan2(q, p), v, s * (rho - self.radius)

    def to_world(self, u: ArrayLike, v: ArrayLike, height: ArrayLike = 0.0) -> NDArray[Any]:
        """World coordinates, shape (..., 3), of support coordinates ``(u, v, h)``."""
        u_, v_, h_ = np.broadcast_arrays(
            np.asarray(u, float), np.asarray(v, float), np.asarray(height, float)
        )
        s = self.sign
        theta = s * u_ / self.radius
        rho = self.radius + s * h_
        radial = np.cos(theta)[..., None] * self.ref + np.sin(theta)[..., None] * self.tangent
        return self.centre + v_[..., None] * self.axis + rho[..., None] * radial

    def distortion(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
        """``(area_scale, length_scale)``: both exactly 1 (the unrolling is an isometry)."""
        u_, _ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return np.ones(u_.shape), np.ones(u_.shape)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (as stored in ``metadata.json`` under ``support``)."""
        return {
            "kind": self.kind,
            "centre": self.centre.tolist(),
            "axis": self.axis.tolist(),
            "radius": self.radius,
            "ref": self.ref.tolist(),
            "convex": self.convex,
            "rms": None if math.isnan(self.rms) else self.rms,
            "method": self.method,
            "n_points": self.n_points,
            "arc_degrees": None if math.isnan(self.arc_degrees) else self.arc_degrees,
            "coordinates": (
                "u = arc length radius * theta about the axis from ref (u = 0 at the middle "
                "of the data), v = axial coordinate from centre, h = signed radial distance "
                "minus radius, > 0 out of the surface"
            ),
            "distortion": "none on the cylinder (the unrolling is an isometry)",
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Cylinder:
        """Inverse of :meth:`to_dict`."""
        rms, arc = d.get("rms"), d.get("arc_degrees")
        return cls(
            d["centre"],
            d["axis"],
            float(d["radius"]),
            d["ref"],
            convex=bool(d.get("convex", True)),
            rms=math.nan if rms is None else float(rms),
            method=str(d.get("method", "given")),
            n_points=int(d.get("n_points", 0)),
            arc_degrees=math.nan if arc is None else float(arc),
        )


def fit_cylinder(
    cloud: PointCloud | ArrayLike,
    *,
    up: ArrayLike | None = None,
    convex: bool | None = None,
    sample: int = FIT_SAMPLE,
    seed: int = 0,
) -> Cylinder:
    """Fit a circular cylinder (axis, radius) to a point cloud, by least squares.

    1. **Axis direction.** Local normals (principal axes of the 16 nearest neighbours, on a
       seeded sample of 20 000 points) are all perpendicular to a cylinder's axis: the axis
       is the eigenvector of the smallest eigenvalue of their scatter matrix. Refused when
       the normals barely turn (a nearly flat surface: use the plane) or turn about two
       axes alike (a sphere or saddle: use the quadric).
    2. **Circle.** The points projected on the plane perpendicular to the axis give an
       algebraic (Kasa) circle fit: centre and radius.
    3. **Refinement.** Levenberg-Marquardt on the geometric residuals ``|x - c|_perp - r``
       over axis direction (2), axis position (2) and radius, on a seeded sample of
       ``sample`` points (the RMS is then measured on all points).

    Tested on partial cylinders of 60 degrees and more with noise and a micro-relief of
    several tenths of a millimetre on a 50 mm radius (``tests/geometry``); below about 30
    degrees the radius is poorly determined (the arc is nearly flat) and a plane or a
    quadric support is the better model.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
    up : 3-vector, optional
        Toward the scanner (default: as for :func:`~microtopo.fit_plane`). Decides whether
        the surface is seen from outside (``convex``: ``up`` points away from the axis at
        the middle of the data) or from inside.
    convex : bool, optional
        Override that decision. Data going (almost) all the way round the axis (a column)
        is taken as convex unless told otherwise.
    sample : int
        Points used by the refinement.
    seed : int
        Seed of the samples (the result is deterministic).

    Returns
    -------
    Cylinder
        With ``centre`` on the axis at the middle of the data, ``ref`` toward the middle of
        the data, the axis' largest component positive.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> t, x = rng.uniform(-0.6, 0.6, 4000), rng.uniform(0, 40, 4000)
    >>> xyz = np.c_[x, 50 * np.sin(t), 50 * np.cos(t) - 20]
    >>> cyl = fit_cylinder(xyz)
    >>> round(cyl.radius, 6), (np.round(cyl.axis, 6) + 0.0).tolist(), cyl.convex
    (50.0, [1.0, 0.0, 0.0], True)
    """
    from scipy.spatial import cKDTree

    cloud = as_cloud(cloud)
    n = len(cloud)
    if n < 10:
        raise InputError(f"fitting a cylinder needs at least 10 points, got {n}")
    up_vec = resolve_up(cloud, up)
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(n, size=sample, replace=False)) if n > sample else np.arange(n)
    shift = cloud.xyz[idx].mean(axis=0)
    pts = cloud.xyz[idx] - shift

    # 1. axis: the direction perpendicular to every local normal
    stride = max(1, len(pts) // NORMAL_SAMPLE)
    sub = pts[::stride]
    k = min(NORMAL_NEIGHBOURS, len(sub))
    _, nb = cKDTree(sub).query(sub, k=k)
    nbr = sub[nb]
    nbr = nbr - nbr.mean(axis=1, keepdims=True)
    normals = np.linalg.eigh(np.einsum("mki,mkj->mij", nbr, nbr))[1][:, :, 0]
    evals, evecs = np.linalg.eigh(normals.T @ normals)
    if evals[1] < 1e-3 * evals[2]:
        raise InputError(
            "the surface is nearly flat (its normals barely turn), so no cylinder axis is "
            "defined; use support='plane' (or 'quadric')"
        )
    if evals[0] > 0.5 * evals[1]:
        raise InputError(
            "the surface turns about more than one axis (its normals spread in every "
            "direction, as on a sphere or a saddle), so it is not a cylinder; use "
            "support='quadric' or patches"
        )
    axis = evecs[:, 0]

    # 2. circle in the plane perpendicular to the axis (Kasa's algebraic fit)
    b1 = perpendicular(axis)
    b2 = np.cross(axis, b1)
    p, q = pts @ b1, pts @ b2
    sol = np.linalg.lstsq(np.c_[p, q, np.ones_like(p)], -(p * p + q * q), rcond=None)[0]
    cp, cq = -0.5 * sol[0], -0.5 * sol[1]
    r2 = cp * cp + cq * cq - sol[2]
    if not r2 > 0:
        raise InputError("no circle fits the points around the axis; is the surface a cylinder?")
    centre, axis, radius = _refine(pts, cp * b1 + cq * b2, axis, math.sqrt(r2))
    extent = float(np.ptp(pts, axis=0).max())
    if not (math.isfinite(radius) and radius < 1e3 * extent):
        raise InputError(
            f"the fitted radius ({radius:.4g}) is far larger than the data ({extent:.4g}): the "
            "surface is nearly flat; use support='plane'"
        )

    # orientation: ref toward the middle of the data, convex or concave from `up`
    d = pts - centre
    perp = d - np.outer(d @ axis, axis)
    radial = perp / np.linalg.norm(perp, axis=1, keepdims=True)
    mean_radial = radial.mean(axis=0)
    full_turn = float(np.linalg.norm(mean_radial)) < FULL_TURN
    if full_turn:
        ref = up_vec - (up_vec @ axis) * axis
        ref = ref / np.linalg.norm(ref) if np.linalg.norm(ref) > 0.1 else perpendicular(axis)
        seen_from_outside = True if convex is None else convex
    else:
        ref = mean_radial / np.linalg.norm(mean_radial)
        cos = float(ref @ up_vec)
        if convex is None and abs(cos) < MIN_UP_COSINE:
            raise InputError(
                f"the cylinder is seen edge-on from up={np.round(up_vec, 4).tolist()}, so "
                "whether it is seen from outside or inside is ambiguous; pass --up X,Y,Z (up=...)"
                " pointing toward the scanner, or convex=True/False"
            )
        seen_from_outside = cos > 0 if convex is None else convex
    if axis[int(np.argmax(np.abs(axis)))] < 0:
        axis = -axis
    theta = np.arctan2(radial @ np.cross(axis, ref), radial @ ref)
    arc = 360.0 if full_turn else float(np.degrees(theta.max() - theta.min()))
    world_centre = shift + centre
    resid = _radial_residuals(cloud.xyz, world_centre, axis, radius)
    rms = float(np.sqrt(np.mean(resid * resid)))
    log.debug("cylinder: radius %.6g, axis %s, arc %.0f deg, rms %.4g", radius, axis, arc, rms)
    return Cylinder(
        world_centre,
        axis,
        radius,
        ref,
        convex=bool(seen_from_outside),
        rms=rms,
        method="lstsq",
        n_points=n,
        arc_degrees=arc,
    )


def _radial_residuals(xyz: Array, centre: Array, axis: Array, radius: float) -> Array:
    out = np.empty(len(xyz))
    step = 1 << 20
    for lo in range(0, len(xyz), step):  # in chunks: no (P, 3) temporaries of a big cloud
        d = xyz[lo : lo + step] - centre
        along = d @ axis
        out[lo : lo + step] = np.sqrt(np.maximum((d * d).sum(axis=1) - along * along, 0.0))
    return out - radius


def _refine(
    pts: Array, centre: Array, axis: Array, radius: float, iterations: int = 100
) -> tuple[Array, Array, float]:
    """Levenberg-Marquardt on (axis direction, axis position, radius)."""

    def residuals(c: Array, a: Array, r: float) -> tuple[Array, Array, Array]:
        d = pts - c
        along = d @ a
        perp = d - np.outer(along, a)
        rho = np.linalg.norm(perp, axis=1)
        return rho - r, perp / np.maximum(rho, 1e-300)[:, None], along

    def recentre(c: Array, a: Array) -> Array:
        return c + float(np.mean((pts - c) @ a)) * a  # the axial middle of the data

    centre = recentre(centre, axis)
    e, m, along = residuals(centre, axis, radius)
    cost = float(e @ e)
    damping = 1e-3
    for _ in range(iterations):
        b1 = perpendicular(axis)
        b2 = np.cross(axis, b1)
        m1, m2 = m @ b1, m @ b2
        jac = np.column_stack([-m1 * along, -m2 * along, -m1, -m2, -np.ones_like(m1)])
        jtj = jac.T @ jac
        grad = jac.T @ e
        improved = False
        while damping < 1e12:
            try:
                step = np.linalg.solve(jtj + damping * np.diag(np.diag(jtj)), -grad)
            except np.linalg.LinAlgError:  # the points leave a parameter free
                raise InputError(
                    "the points do not determine a cylinder (too few distinct positions, or "
                    "their normals do not pin down an axis); use support='plane'"
                ) from None
            a_new = axis + step[0] * b1 + step[1] * b2
            a_new /= np.linalg.norm(a_new)
            c_new = recentre(centre + step[2] * b1 + step[3] * b2, a_new)
            r_new = radius + step[4]
            if r_new > 0:
                e_new, m_new, along_new = residuals(c_new, a_new, r_new)
                cost_new = float(e_new @ e_new)
                if cost_new <= cost:
                    improved = True
                    break
            damping *= 4.0
        if not improved:
            break
        small = cost - cost_new <= 1e-14 * cost + 1e-300
        centre, axis, radius = c_new, a_new, r_new
        e, m, along, cost = e_new, m_new, along_new, cost_new
        damping = max(damping / 3.0, 1e-12)
        if small:
            break
    return centre, axis, float(radius)
