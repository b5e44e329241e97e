"""Quadric support: a quadratic height field over a plane, unrolled along its principal axes.

The support is ``w = q(s, t) = w0 + g1 s + g2 t + k1 s^2 / 2 + k2 t^2 / 2`` in a frame
``(e1, e2, normal)`` of the base plane whose in-plane axes are the principal directions of
the quadratic part (no ``s t`` term). That makes the slope along ``e1`` depend on ``s``
only, and along ``e2`` on ``t`` only, so the unrolling is two arc lengths in closed form::

    u(s) = integral_0^s sqrt(1 + (g1 + k1 x)^2) dx,   v(t) likewise with k2, g2

and ``h`` is the signed distance to the surface along its true normal (the foot point is
found by a fixed-point iteration, converged to 1e-12 of the extent).

**Distortion.** Along the two principal axes lengths are exact; elsewhere the map's axes
are not orthogonal on the surface. With ``sin(bs)``, ``sin(bt)`` the sines of the slope
angles along ``e1`` and ``e2`` at a point and ``c = sin(bs) sin(bt)``, the metric of the
surface in map coordinates is ``[[1, c], [c, 1]]``: ``area_scale = sqrt(1 - c^2)`` and
``length_scale = 1 / sqrt(1 - |c|)`` (the largest length error over directions). Where the
support's slope against its base plane is at most ``beta`` (``T = tan(beta)^2``),
``|c| <= T / (2 + T)``, so::

    length_scale <= sqrt(1 + tan(beta)^2 / 2),  area_scale >= sqrt(1 - (T / (2 + T))^2)

e.g. 1.043 and 0.997 at 22.7 degrees (the quadric fitted to a cap 40 mm across on a 50 mm
sphere; an orthographic plane map of that cap stretches lengths by up to 1.091 and areas by
1.091), 1.080 and 0.990 at 30 degrees, 1.225 and 0.943 at 45 degrees. A developable
quadric (``k1 k2 = 0`` with the slope of the flat direction zero: a parabolic cylinder) is
unrolled exactly.
"""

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
from ._support import unit

log = logging.getLogger("microtopo")

__all__ = ["Quadric", "distortion_bound", "fit_quadric"]

Array = NDArray[np.float64]

#: Points used by the least-squares fit (a seeded sample of larger clouds).
FIT_SAMPLE = 200_000
_SERIES = 1e-3  # |k s| below which the arc length uses its Taylor series
_CHUNK = 1 << 19


def distortion_bound(max_slope_deg: float) -> tuple[float, float]:
    """``(largest length_scale, smallest area_scale)`` of a quadric whose slope against its
    base plane is at most ``max_slope_deg`` (see the module docstring).

    Examples
    --------
    >>> [round(x, 3) for x in distortion_bound(30.0)]
    [1.08, 0.99]
    """
    t = math.tan(math.radians(max_slope_deg)) ** 2
    c = t / (2.0 + t)
    return math.sqrt(1.0 + t / 2.0), math.sqrt(1.0 - c * c)


def _arc(s: Array, k: float, g: float) -> Array:
    """``integral_0^s sqrt(1 + (g + k x)^2) dx``."""
    s = np.asarray(s, dtype=np.float64)
    g0 = math.sqrt(1.0 + g * g)
    ks = k * s
    small = np.abs(ks) < _SERIES
    # Taylor series in k s about the origin (relative error < 1e-14 where used)
    out = s * (g0 + ks * (g / g0 / 2.0 + ks * (1.0 / g0**3 / 6.0 - ks * g / g0**5 / 8.0)))
    if not small.all():
        x = g + ks[~small]
        big = 0.5 * (x * np.sqrt(1.0 + x * x) + np.arcsinh(x))
        out[~small] = (big - 0.5 * (g * g0 + math.asinh(g))) / k
    return out


def _arc_inverse(u: Array, k: float, g: float) -> Array:
    """The ``s`` with ``_arc(s) = u`` (Newton; the arc length is monotonic, slope >= 1)."""
    u = np.asarray(u, dtype=np.float64)
    s = u / math.sqrt(1.0 + g * g)
    tol = 1e-13 * (1.0 + float(np.abs(u).max(initial=0.0)))
    for _ in range(60):
        step = (_arc(s, k, g) - u) / np.sqrt(1.0 + (g + k * s) ** 2)
        s = s - step
        if float(np.abs(step).max(initial=0.0)) <= tol:
            break
    return s


@dataclass(frozen=True, eq=False)
class Quadric:
    """A quadratic height field over a plane, as a support surface (module docstring).

    Parameters
    ----------
    origin, e1, e2, normal : 3-vectors
        The base plane's origin and right-handed frame; ``e1``, ``e2`` along the principal
        directions of the quadratic part, ``normal`` toward ``up``.
    k1, k2 : float
        Second derivatives of the height along ``e1`` and ``e2``.
    g1, g2 : float
        Slopes of the height at the origin along ``e1`` and ``e2``.
    w0 : float
        Height of the surface above the origin.
    rms, method, n_points, max_slope_deg
        Quality of the fit: RMS distance of the points to the surface (along its normal),
        how it was obtained, number of points, largest slope of the surface against the
        base plane over the data (which bounds the distortion, see
        :func:`distortion_bound`).

    Examples
    --------
    >>> q = Quadric([0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], k1=0.02, k2=0.0)
    >>> u, v, h = q.project([[10.0, 5.0, 1.0]])  # on the surface (k1 s^2 / 2 = 1)
    >>> round(float(h[0]), 9), round(float(v[0]), 9)
    (0.0, 5.0)
    >>> q.to_world(u, v, 0.5).round(4).tolist()  # 0.5 along the normal there
    [[9.9019, 5.0, 1.4903]]
    """

    origin: Array
    e1: Array
    e2: Array
    normal: Array
    k1: float
    k2: float
    g1: float = 0.0
    g2: float = 0.0
    w0: float = 0.0
    rms: float = math.nan
    method: str = "given"
    n_points: int = 0
    max_slope_deg: float = math.nan

    kind: ClassVar[str] = "quadric"

    def __post_init__(self) -> None:
        base = Plane(self.origin, self.e1, self.e2, self.normal)  # validates the frame
        for name in ("origin", "e1", "e2", "normal"):
            object.__setattr__(self, name, getattr(base, name))
        for name in ("k1", "k2", "g1", "g2", "w0"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise InputError(f"quadric coefficient {name} must be finite, got {value}")
            object.__setattr__(self, name, value)

    @property
    def frame(self) -> Plane:
        """The base plane (principal axes)."""
        return Plane(
            self.origin,
            self.e1,
            self.e2,
            self.normal,
            rms=self.rms,
            method="quadric base plane",
            n_points=self.n_points,
        )

    @property
    def rotation(self) -> Array:
        """Rows ``e1, e2, normal`` (world -> base-plane frame)."""
        return np.stack([self.e1, self.e2, self.normal])

    def height(self, s: ArrayLike, t: ArrayLike) -> Array:
        """Height of the surface above the base plane at plane coordinates ``(s, t)``."""
        s_, t_ = np.asarray(s, float), np.asarray(t, float)
        return self.w0 + self.g1 * s_ + self.g2 * t_ + 0.5 * (self.k1 * s_ * s_ + self.k2 * t_ * t_)

    def _foot(self, sp: Array, tp: Array, wp: Array) -> tuple[Array, Array, Array]:
        """Foot point ``(s, t)`` on the surface and signed normal distance ``h`` of points."""
        s, t = sp.copy(), tp.copy()
        tol = 1e-12 * (1.0 + float(max(np.abs(sp).max(initial=0), np.abs(tp).max(initial=0))))
        h = np.zeros_like(sp)
        for _ in range(100):
            qs = self.g1 + self.k1 * s
            qt = self.g2 + self.k2 * t
            norm = np.sqrt(1.0 + qs * qs + qt * qt)
            h = (wp - self.height(s, t) - qs * (sp - s) - qt * (tp - t)) / norm
            s_new = sp + h * qs / norm
            t_new = tp + h * qt / norm
            moved = max(
                float(np.abs(s_new - s).max(initial=0)), float(np.abs(t_new - t).max(initial=0))
            )
            s, t = s_new, t_new
            if moved <= tol:
                break
        return s, t, h

    def project(self, xyz: ArrayLike) -> tuple[Array, Array, Array]:
        """Support coordinates ``(u, v, h)`` of world points of shape (P, 3)."""
        pts = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        u, v, h = np.empty(len(pts)), np.empty(len(pts)), np.empty(len(pts))
        for lo in range(0, len(pts), _CHUNK):
            local = (pts[lo : lo + _CHUNK] - self.origin) @ self.rotation.T
            s, t, hh = self._foot(local[:, 0], local[:, 1], local[:, 2])
            u[lo : lo + _CHUNK] = _arc(s, self.k1, self.g1)
            v[lo : lo + _CHUNK] = _arc(t, self.k2, self.g2)
            h[lo : lo + _CHUNK] = hh
        return u, v, h

    def to_world(self, u: ArrayLike, v: ArrayLike, height: ArrayLike = 0.0) -> NDArray[Any]:
        """World coordinates, shape (..., 3), of support coordinates ``(u, v, h)``."""
        u_, v_, h_ = np.broadcast_arrays(
            np.asarray(u, float), np.asarray(v, float), np.asarray(height, float)
        )
        s = _arc_inverse(u_, self.k1, self.g1)
        t = _arc_inverse(v_, self.k2, self.g2)
        qs = self.g1 + self.k1 * s
        qt = self.g2 + self.k2 * t
        norm = np.sqrt(1.0 + qs * qs + qt * qt)
        a = s - h_ * qs / norm
        b = t - h_ * qt / norm
        w = self.height(s, t) + h_ / norm
        return (
            self.origin
            + a[..., None] * self.e1
            + b[..., None] * self.e2
            + w[..., None] * self.normal
        )

    def slope_deg(self, u: ArrayLike, v: ArrayLike) -> Array:
        """Slope of the surface against the base plane at map coordinates, in degrees."""
        u_, v_ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        qs = self.g1 + self.k1 * _arc_inverse(u_, self.k1, self.g1)
        qt = self.g2 + self.k2 * _arc_inverse(v_, self.k2, self.g2)
        return np.asarray(np.degrees(np.arctan(np.hypot(qs, qt))))

    def distortion(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
        """``(area_scale, length_scale)`` of the map against the surface (module docstring)."""
        u_, v_ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        qs = self.g1 + self.k1 * _arc_inverse(u_, self.k1, self.g1)
        qt = self.g2 + self.k2 * _arc_inverse(v_, self.k2, self.g2)
        c = np.abs(qs * qt) / np.sqrt((1.0 + qs * qs) * (1.0 + qt * qt))
        return np.sqrt(1.0 - c * c), 1.0 / np.sqrt(1.0 - c)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (as stored in ``metadata.json`` under ``support``)."""
        bound = None
        if math.isfinite(self.max_slope_deg):
            length, area = distortion_bound(self.max_slope_deg)
            bound = {"length_scale_max": length, "area_scale_min": area}
        return {
            "kind": self.kind,
            "origin": self.origin.tolist(),
            "e1": self.e1.tolist(),
            "e2": self.e2.tolist(),
            "normal": self.normal.tolist(),
            "k1": self.k1,
            "k2": self.k2,
            "g1": self.g1,
            "g2": self.g2,
            "w0": self.w0,
            "rms": None if math.isnan(self.rms) else self.rms,
            "method": self.method,
            "n_points": self.n_points,
            "max_slope_deg": None if math.isnan(self.max_slope_deg) else self.max_slope_deg,
            "distortion_bound": bound,
            "coordinates": (
                "height w = w0 + g1 s + g2 t + k1 s^2/2 + k2 t^2/2 over the base plane "
                "(s along e1, t along e2); u, v = arc lengths of the surface along e1 and e2 "
                "from the origin; h = signed distance along the surface normal, > 0 toward up"
            ),
            "distortion": (
                "c = sin(slope along e1) * sin(slope along e2); area_scale = sqrt(1 - c^2), "
                "length_scale = 1/sqrt(1 - |c|); bounded by sqrt(1 + tan(max_slope)^2 / 2)"
            ),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Quadric:
        """Inverse of :meth:`to_dict`."""
        rms, slope = d.get("rms"), d.get("max_slope_deg")
        return cls(
            d["origin"],
            d["e1"],
            d["e2"],
            d["normal"],
            k1=float(d["k1"]),
            k2=float(d["k2"]),
            g1=float(d.get("g1", 0.0)),
            g2=float(d.get("g2", 0.0)),
            w0=float(d.get("w0", 0.0)),
            rms=math.nan if rms is None else float(rms),
            method=str(d.get("method", "given")),
            n_points=int(d.get("n_points", 0)),
            max_slope_deg=math.nan if slope is None else float(slope),
        )


def fit_quadric(
    cloud: PointCloud | ArrayLike,
    *,
    plane: Plane | None = None,
    up: ArrayLike | None = None,
    sample: int = FIT_SAMPLE,
    seed: int = 0,
) -> Quadric:
    """Fit a quadratic height field over the support plane, by least squares.

    The heights of the points above ``plane`` (fitted by :func:`~microtopo.fit_plane` if
    not given) are fitted with ``1, s, t, s^2, s t, t^2`` (coordinates scaled for
    conditioning) on a seeded sample of ``sample`` points; the frame is then turned about
    the normal to the principal directions of the quadratic part, ``e1`` being the one
    nearer the plane's ``e1`` (so the map keeps the plane's orientation). The surface must
    be a height field over the plane (seen from one side): for closed or strongly curved
    objects use patches.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[-20:21, -20:21].reshape(2, -1).T * 1.0
    >>> q = fit_quadric(np.c_[g, 0.01 * g[:, 0] ** 2 - 0.02 * g[:, 1] ** 2])
    >>> round(q.k1, 6), round(q.k2, 6), round(q.rms, 9)
    (0.02, -0.04, 0.0)
    """
    from ._plane import fit_plane

    cloud = as_cloud(cloud)
    n = len(cloud)
    if n < 6:
        raise InputError(f"fitting a quadric needs at least 6 points, got {n}")
    if plane is None:
        plane = fit_plane(cloud, up=up)
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(n, size=sample, replace=False)) if n > sample else np.arange(n)
    s, t, w = plane.project(cloud.xyz[idx])
    scale = max(float(np.std(s)), float(np.std(t)), 1e-300)
    a, b = s / scale, t / scale
    design = np.column_stack([np.ones_like(a), a, b, a * a, a * b, b * b])
    coef, _, rank, _ = np.linalg.lstsq(design, w, rcond=None)
    if rank < 6:
        raise InputError(
            "the points do not determine a quadric over the plane (they lie on a line or "
            "too few distinct places); use support='plane'"
        )
    c0, c1, c2 = coef[0], coef[1] / scale, coef[2] / scale
    hess = np.array([[2 * coef[3], coef[4]], [coef[4], 2 * coef[5]]]) / scale**2
    vecs = np.linalg.eigh(hess)[1]
    first = vecs[:, int(np.argmax(np.abs(vecs[0])))]  # nearest to the plane's e1
    if first[0] < 0:
        first = -first
    second = np.array([-first[1], first[0]])  # right-handed with the normal
    e1 = first[0] * plane.e1 + first[1] * plane.e2
    e2 = second[0] * plane.e1 + second[1] * plane.e2
    quad = Quadric(
        plane.origin,
        unit(e1),
        unit(e2),
        plane.normal,
        k1=float(first @ hess @ first),
        k2=float(second @ hess @ second),
        g1=float(first @ [c1, c2]),
        g2=float(second @ [c1, c2]),
        w0=float(c0),
    )
    local = (cloud.xyz[idx] - quad.origin) @ quad.rotation.T
    fs, ft, h = quad._foot(local[:, 0], local[:, 1], local[:, 2])
    slope = np.hypot(quad.g1 + quad.k1 * fs, quad.g2 + quad.k2 * ft)
    max_slope = float(np.degrees(np.arctan(slope.max())))
    rms = float(np.sqrt(np.mean(h * h)))
    log.debug(
        "quadric: k1 %.4g, k2 %.4g, max slope %.1f deg, rms %.4g", quad.k1, quad.k2, max_slope, rms
    )
    return Quadric(
        quad.origin,
        quad.e1,
        quad.e2,
        quad.normal,
        k1=quad.k1,
        k2=quad.k2,
        g1=quad.g1,
        g2=quad.g2,
        w0=quad.w0,
        rms=rms,
        method="lstsq",
        n_points=n,
        max_slope_deg=max_slope,
    )
