"""Support surfaces: the plane, a cylinder or a quadric, and the cloud in their coordinates.

A *support* is the smooth surface the micro-relief is measured from. Each support maps a
world point to support coordinates ``(u, v, h)``: ``(u, v)`` a position on the unrolled
support (the map), ``h`` the signed distance along the support's normal, positive out of
the surface (toward ``up``), so that the depth is ``D = -h`` as for the plane. Every support
has the same four members:

- ``project(xyz) -> (u, v, h)`` and ``to_world(u, v, h=0) -> xyz`` (inverse of each other);
- ``distortion(u, v) -> (area_scale, length_scale)``: how the map (u, v) differs from the
  support surface itself at that place. ``area_scale`` is the surface area per unit of map
  area; ``length_scale`` is the largest factor by which a length on the surface differs
  from its length on the map, over all directions (``max(s1, 1/s2) >= 1``, where
  ``s1 >= s2`` are the singular values of the map-to-surface Jacobian). Both are 1 for an
  isometry (the plane; an unrolled cylinder);
- ``frame``: a :class:`~microtopo.Plane` describing the support near the map origin (the
  plane itself; the tangent plane of a cylinder at ``u = v = 0``; the base plane of a
  quadric), written to ``metadata.json`` as ``plane``;
- ``kind`` (``"plane"``, ``"cylinder"``, ``"quadric"``) and ``to_dict()``.

:func:`unroll` expresses a cloud in support coordinates, i.e. as a cloud whose support is
the plane ``z = 0`` (:data:`UNROLLED_FRAME`): rasterization and every later stage then run
unchanged on it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..types import SUPPORTS, Plane, PlaneMethod, PointCloud, as_cloud

__all__ = [
    "SUPPORTS",
    "UNROLLED_FRAME",
    "Support",
    "is_curved",
    "resolve_support",
    "support_from_dict",
    "unroll",
]

#: Names accepted by ``support=`` (``extract``, ``multiscale``, ``--support``).

#: The frame of a cloud expressed in support coordinates: x = u, y = v, z = h.
UNROLLED_FRAME = Plane(
    origin=np.zeros(3),
    e1=np.eye(3)[0],
    e2=np.eye(3)[1],
    normal=np.eye(3)[2],
    method="unrolled",
)

Array = NDArray[np.float64]


@runtime_checkable
class Support(Protocol):
    """What a support surface provides (see the module docstring)."""

    @property
    def kind(self) -> str: ...

    @property
    def frame(self) -> Plane: ...

    def project(self, xyz: ArrayLike) -> tuple[Array, Array, Array]: ...

    def to_world(self, u: ArrayLike, v: ArrayLike, height: ArrayLike = 0.0) -> NDArray[Any]: ...

    def distortion(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array]: ...

    def to_dict(self) -> dict[str, Any]: ...


def is_curved(support: Any) -> bool:
    """True for a support other than a plane (``None`` and ``"plane"`` mean the plane)."""
    if support is None or isinstance(support, Plane):
        return False
    return not (isinstance(support, str) and support == "plane")


def resolve_support(
    cloud: PointCloud | ArrayLike,
    support: str | Support | None,
    *,
    up: ArrayLike | None = None,
    plane: Plane | None = None,
    plane_method: PlaneMethod = "lstsq",
) -> Support:
    """The support surface of ``cloud``: given, or fitted by name.

    ``"plane"`` (or ``None``): ``plane`` if given, else :func:`~microtopo.fit_plane`;
    ``"cylinder"``: :func:`~microtopo.geometry.fit_cylinder`; ``"quadric"``:
    :func:`~microtopo.geometry.fit_quadric` over ``plane`` (fitted if not given). A
    support object is returned as it is.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:10, 0:10].reshape(2, -1).T * 1.0
    >>> resolve_support(np.c_[g, np.zeros(100)], "plane").kind
    'plane'
    """
    from ._cylinder import fit_cylinder
    from ._plane import fit_plane
    from ._quadric import fit_quadric

    if support is not None and not isinstance(support, str):
        if not isinstance(support, Support):
            raise InputError(
                f"support must be one of {', '.join(SUPPORTS)} or a support object "
                f"(Plane, Cylinder, Quadric), got {type(support).__name__}"
            )
        return support
    name = "plane" if support is None else support.strip().lower()
    if name not in SUPPORTS:
        raise InputError(f"support must be one of {', '.join(SUPPORTS)}, got {support!r}")
    cloud = as_cloud(cloud)
    if name == "cylinder":
        if plane is not None:
            raise InputError("a cylinder support is fitted from the points; do not pass a plane")
        return fit_cylinder(cloud, up=up)
    if plane is None:
        plane = fit_plane(cloud, method=plane_method, up=up)
    return plane if name == "plane" else fit_quadric(cloud, plane=plane)


def unroll(cloud: PointCloud | ArrayLike, support: Support) -> PointCloud:
    """The cloud in support coordinates: ``xyz`` becomes ``(u, v, h)``.

    Colours, labels and the units are kept (normals and other fields are dropped: the
    stages after the support do not use them). A mesh keeps its faces, except, on a
    cylinder, the faces that straddle the cut of the unrolling (their vertices lie more
    than half a turn apart in ``u``): those would otherwise span the whole map.

    Examples
    --------
    >>> import numpy as np
    >>> from microtopo import Plane
    >>> p = Plane(origin=[0, 0, 1], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])
    >>> unroll(np.array([[2.0, 3.0, 1.5]]), p).xyz
    array([[2. , 3. , 0.5]])
    """
    cloud = as_cloud(cloud)
    u, v, h = support.project(cloud.xyz)
    faces = cloud.faces
    period = getattr(support, "period_u", None)
    if faces is not None and period is not None and len(faces):
        fu = u[faces]
        faces = faces[(fu.max(axis=1) - fu.min(axis=1)) < 0.5 * float(period)]
    return PointCloud(
        np.column_stack([u, v, h]),
        rgb=cloud.rgb,
        labels=cloud.labels,
        units=cloud.units,
        meta=cloud.meta,
        faces=faces,
    )


def support_from_dict(d: Mapping[str, Any]) -> Support:
    """Inverse of ``to_dict()`` of every support (as stored in ``metadata.json``)."""
    from ._cylinder import Cylinder
    from ._quadric import Quadric

    kind = d.get("kind", "plane")
    if kind == "cylinder":
        return Cylinder.from_dict(d)
    if kind == "quadric":
        return Quadric.from_dict(d)
    if kind == "plane":
        return Plane.from_dict(d)
    raise InputError(f"unknown support kind {kind!r}; expected one of {', '.join(SUPPORTS)}")


def unit(v: ArrayLike) -> Array:
    """``v`` scaled to length 1."""
    a = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if not (math.isfinite(n) and n > 0):
        raise InputError(f"expected a finite non-zero 3-vector, got {a.tolist()}")
    return a / n


def perpendicular(a: Array) -> Array:
    """A unit vector perpendicular to the unit vector ``a`` (from the world axis most so)."""
    axis = np.eye(3)[int(np.argmin(np.abs(a)))]
    p = axis - (axis @ a) * a
    return p / np.linalg.norm(p)
