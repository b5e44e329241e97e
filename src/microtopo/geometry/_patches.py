"""Quasi-planar patches of a curved surface, their orientation, and the mosaic of their maps.

The paper proposes, for curved non-developable surfaces, to split the surface into
quasi-linear patches, each with its own support plane. :func:`split_patches` does it by
recursive bisection: a set of points is split in two at the median of its largest extent
(the first principal axis) while its plane-fit RMS exceeds ``max_rms`` or its *normal
spread* exceeds ``max_normal_spread_deg``, as long as both halves keep ``min_points``.

The normal spread of a patch is the largest angle, over its points, between the patch
plane's normal and the normal of the smooth surface through the patch (a quadratic height
field fitted over the plane, so the micro-relief does not count). It bounds the distortion
of the patch's orthographic map: a length on the surface is at most ``1 / cos(spread)``
times its length on the map (1.035 at 15 degrees, 1.064 at 20).

:func:`orient_patches` gives the patch normals one consistent side: from the point normals
when the cloud has them, else by propagation between neighbouring patches (neighbouring
normals agree), starting from the highest patch (along ``up``) of those facing ``up``
within 60 degrees, oriented toward ``up`` (the top of a boulder, the floor of a bowl seen
from above, any part of a panel); when none does, as for a column standing along ``up``,
from a patch oriented away from the cloud's centroid. A
thin object scanned on both faces can defeat the propagation (its two faces are
neighbours with opposite normals): pass normals with the cloud.

:class:`PatchMosaic` places the patches' grids side by side in one layout and maps a
mosaic pixel back to its patch and to 3D, so that a mosaic raster behaves as any other.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..types import GridSpec, Plane, PointCloud, as_cloud
from ._plane import MIN_UP_COSINE, check_degenerate, resolve_up
from ._support import Support

__all__ = [
    "DEFAULT_MAX_NORMAL_SPREAD_DEG",
    "DEFAULT_MIN_POINTS",
    "MOSAIC_FRAME",
    "PatchMosaic",
    "mosaic_layout",
    "orient_patches",
    "patch_planes",
    "split_patches",
    "sub_cloud",
]

Array = NDArray[np.float64]

#: Default bound on the normal spread of a patch (orthographic length error <= 3.5 %).
DEFAULT_MAX_NORMAL_SPREAD_DEG = 15.0
#: Default smallest number of points of a patch.
DEFAULT_MIN_POINTS = 2000
#: Deepest bisection (at most 2^MAX_DEPTH patches).
MAX_DEPTH = 12
#: A patch whose normal makes at least this cosine with ``up`` is taken to face it.
FACING_COSINE = 0.5
_SPREAD_SAMPLE = 20_000
_CELLS = 4
_NEIGHBOUR_SAMPLE = 50_000
_NEIGHBOURS = 8

#: The placeholder plane of a mosaic (each patch's plane is in the mosaic's support).
MOSAIC_FRAME = Plane(
    origin=np.zeros(3),
    e1=np.eye(3)[0],
    e2=np.eye(3)[1],
    normal=np.eye(3)[2],
    method="patch mosaic: each patch's plane is in support.patches",
)


def _principal(
    xyz: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Centroid, eigenvalues (increasing) and eigenvectors (columns) of the covariance."""
    centre = xyz.mean(axis=0)
    d = xyz - centre
    evals, evecs = np.linalg.eigh(d.T @ d / max(len(xyz), 1))
    return centre, evals, evecs


def _spread_deg(
    xyz: NDArray[np.float64], centre: NDArray[np.float64], evecs: NDArray[np.float64]
) -> float:
    """Normal spread of a patch, degrees: the largest tilt against the patch plane of the
    smooth surface through it -- of a quadratic height field fitted over the plane, and of
    the planes of the cells of a 4 x 4 grid over it (the cells catch surfaces that are no
    height field over the plane, such as a closed boulder, where the quadratic fit is
    flat). Both are smooth at the patch's scale, so the micro-relief does not count."""
    stride = max(1, len(xyz) // _SPREAD_SAMPLE)
    local = (xyz[::stride] - centre) @ evecs[:, ::-1]  # (e1, e2, normal) columns
    s, t, w = local[:, 0], local[:, 1], local[:, 2]
    scale = max(float(np.std(s)), float(np.std(t)), 1e-300)
    a, b = s / scale, t / scale
    design = np.column_stack([np.ones_like(a), a, b, a * a, a * b, b * b])
    coef = np.linalg.lstsq(design, w, rcond=None)[0]
    gs = (coef[1] + 2 * coef[3] * a + coef[4] * b) / scale
    gt = (coef[2] + coef[4] * a + 2 * coef[5] * b) / scale
    tilt = float(np.arctan(np.hypot(gs, gt).max(initial=0.0)))
    cells = _CELLS
    i = np.minimum((cells * (s - s.min()) / max(float(np.ptp(s)), 1e-300)).astype(int), cells - 1)
    j = np.minimum((cells * (t - t.min()) / max(float(np.ptp(t)), 1e-300)).astype(int), cells - 1)
    cell = i * cells + j
    n = np.bincount(cell, minlength=cells * cells).astype(float)
    total = np.stack([np.bincount(cell, local[:, k], cells * cells) for k in range(3)], axis=1)
    # two passes: the second moments about each cell's own mean, not E[d d^T] - E[d] E[d]^T
    d = local - (total / np.maximum(n, 1.0)[:, None])[cell]
    second = np.einsum("pi,pj->pij", d, d).reshape(-1, 9)
    moments = np.stack([np.bincount(cell, second[:, k], cells * cells) for k in range(9)], axis=1)
    full = n >= 10
    if full.any():
        cov = moments[full].reshape(-1, 3, 3) / n[full, None, None]
        normals = np.linalg.eigh(cov)[1][:, :, 0]
        tilt = max(tilt, float(np.arccos(np.clip(np.abs(normals[:, 2]), 0.0, 1.0)).max()))
    return float(np.degrees(tilt))


def split_patches(
    cloud: PointCloud | ArrayLike,
    *,
    max_rms: float | None = None,
    max_normal_spread_deg: float | None = DEFAULT_MAX_NORMAL_SPREAD_DEG,
    min_points: int = DEFAULT_MIN_POINTS,
) -> list[NDArray[np.int64]]:
    """Split a cloud into quasi-planar patches by recursive bisection (module docstring).

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
    max_rms : float, optional
        Split while the RMS distance of the points to the patch's plane exceeds this (cloud
        units; it includes the micro-relief, so set it above the relief's amplitude).
    max_normal_spread_deg : float, optional
        Split while the patch's normal spread exceeds this (degrees; default 15).
    min_points : int
        Never make a patch of fewer points (a patch must hold several Gaussian windows).

    Returns
    -------
    list of ndarray of int64
        Sorted point indices of each patch, in the order of the bisection (depth first,
        lower half first). Every point belongs to exactly one patch.

    Examples
    --------
    >>> import numpy as np
    >>> t, x = np.meshgrid(np.linspace(-1.5, 1.5, 120), np.linspace(0, 60, 60))
    >>> xyz = np.c_[x.ravel(), 50 * np.sin(t.ravel()), 50 * np.cos(t.ravel())]
    >>> parts = split_patches(xyz, min_points=500)
    >>> len(parts), sum(len(p) for p in parts) == len(xyz)
    (8, True)
    """
    cloud = as_cloud(cloud)
    n = len(cloud)
    if max_rms is None and max_normal_spread_deg is None:
        raise InputError("give max_rms or max_normal_spread_deg (or both) to split patches")
    if max_rms is not None and not (math.isfinite(max_rms) and max_rms > 0):
        raise InputError(f"max_rms must be a finite length > 0, got {max_rms}")
    if max_normal_spread_deg is not None and not 0 < max_normal_spread_deg < 90:
        raise InputError(
            f"max_normal_spread_deg must be within (0, 90) degrees, got {max_normal_spread_deg}"
        )
    if int(min_points) < 3:
        raise InputError(f"min_points must be at least 3, got {min_points}")
    if n < 3:
        raise InputError(f"splitting into patches needs at least 3 points, got {n}")
    xyz = cloud.xyz
    out: list[NDArray[np.int64]] = []
    stack: list[tuple[NDArray[np.int64], int]] = [(np.arange(n, dtype=np.int64), 0)]
    while stack:
        idx, depth = stack.pop()
        pts = xyz[idx]
        centre, evals, evecs = _principal(pts)
        if depth == 0:
            check_degenerate(evals, centre, n)  # identical or collinear: say so first
        split = len(idx) >= 2 * min_points and depth < MAX_DEPTH
        if split:
            too_rough = max_rms is not None and math.sqrt(max(evals[0], 0.0)) > max_rms
            too_bent = (
                max_normal_spread_deg is not None
                and not too_rough
                and _spread_deg(pts, centre, evecs) > max_normal_spread_deg
            )
            split = too_rough or too_bent
        if split:
            along = (pts - centre) @ evecs[:, 2]
            cut = float(np.median(along))
            lower = along < cut
            if min(int(lower.sum()), int((~lower).sum())) >= min_points:
                stack.append((idx[~lower], depth + 1))  # popped second: lower half first
                stack.append((idx[lower], depth + 1))
                continue
        out.append(idx)
    return out


def patch_planes(cloud: PointCloud, patches: Sequence[NDArray[np.int64]]) -> list[Plane]:
    """The least-squares plane of each patch, not yet oriented (see :func:`orient_patches`)."""
    planes = []
    for idx in patches:
        centre, evals, evecs = _principal(cloud.xyz[idx])
        normal, e1 = evecs[:, 0], evecs[:, 2]
        planes.append(
            Plane(
                centre,
                e1,
                np.cross(normal, e1),
                normal,
                rms=math.sqrt(max(evals[0], 0.0)),
                method="lstsq",
                n_points=len(idx),
            )
        )
    return planes


def _adjacency(cloud: PointCloud, labels: NDArray[np.int64]) -> dict[tuple[int, int], int]:
    """Counts of neighbouring sample points in two different patches, per patch pair."""
    from scipy.spatial import cKDTree

    stride = max(1, len(cloud) // _NEIGHBOUR_SAMPLE)
    pts = cloud.xyz[::stride]
    lab = labels[::stride]
    k = min(_NEIGHBOURS + 1, len(pts))
    _, nb = cKDTree(pts).query(pts, k=k)
    a = np.repeat(lab, k)
    b = lab[nb.ravel()]
    cross = a != b
    pairs = np.stack([np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])], axis=1)
    keys, counts = np.unique(pairs, axis=0, return_counts=True)
    return {(int(i), int(j)): int(c) for (i, j), c in zip(keys, counts, strict=True)}


def orient_patches(
    cloud: PointCloud | ArrayLike,
    patches: Sequence[NDArray[np.int64]],
    *,
    up: ArrayLike | None = None,
) -> list[NDArray[np.float64]]:
    """One consistently oriented unit normal per patch (module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> t, x = np.meshgrid(np.linspace(-1.5, 1.5, 120), np.linspace(0, 60, 60))
    >>> xyz = np.c_[x.ravel(), 50 * np.sin(t.ravel()), 50 * np.cos(t.ravel())]
    >>> parts = split_patches(xyz, min_points=500)
    >>> normals = orient_patches(xyz, parts)
    >>> all(n @ xyz[p].mean(axis=0) > 0 for n, p in zip(normals, parts))  # all outward
    True
    """
    cloud = as_cloud(cloud)
    planes = patch_planes(cloud, patches)
    normals = [p.normal.copy() for p in planes]
    m = len(patches)
    if cloud.normals is not None:
        out = []
        for idx, nrm in zip(patches, normals, strict=True):
            mean = cloud.normals[idx].mean(axis=0)
            out.append(nrm if nrm @ mean >= 0 else -nrm)
        return out
    labels = np.empty(len(cloud), dtype=np.int64)
    for i, idx in enumerate(patches):
        labels[idx] = i
    edges: dict[int, list[tuple[int, int]]] = {i: [] for i in range(m)}
    for (i, j), c in _adjacency(cloud, labels).items() if m > 1 else ():
        edges[i].append((c, j))
        edges[j].append((c, i))
    up_vec = resolve_up(cloud, up)
    centroid = cloud.xyz.mean(axis=0)
    sign = np.zeros(m)
    while not sign.all():
        todo = np.flatnonzero(sign == 0)
        cos = np.array([normals[i] @ up_vec for i in todo])
        facing = np.abs(cos) >= FACING_COSINE
        if facing.any():  # the highest patch facing up (or down) is seen from up
            height = np.array([planes[i].origin @ up_vec for i in todo])
            k = int(np.argmax(np.where(facing, height, -np.inf)))
            seed = int(todo[k])
            sign[seed] = 1.0 if cos[k] > 0 else -1.0
        else:  # seen edge-on from up (a column along up): away from the centroid
            k = int(np.argmax(np.abs(cos)))
            seed = int(todo[k])
            away = planes[seed].origin - centroid
            away_cos = float(normals[seed] @ away) / max(float(np.linalg.norm(away)), 1e-300)
            if abs(away_cos) >= MIN_UP_COSINE:
                sign[seed] = 1.0 if away_cos > 0 else -1.0
            elif abs(cos[k]) >= MIN_UP_COSINE:
                sign[seed] = 1.0 if cos[k] > 0 else -1.0
            else:
                raise InputError(
                    f"the patches are seen edge-on from up={np.round(up_vec, 4).tolist()}, so "
                    "which side is 'up' is ambiguous; pass --up X,Y,Z (up=...) pointing out "
                    "of the surface, toward the scanner"
                )
        heap = [(-c, seed, j) for c, j in edges[seed]]
        heapq.heapify(heap)
        while heap:  # strongest links first (a maximum spanning tree)
            _, i, j = heapq.heappop(heap)
            if sign[j]:
                continue
            sign[j] = 1.0 if (sign[i] * normals[i]) @ normals[j] >= 0 else -1.0
            for c, k in edges[j]:
                if not sign[k]:
                    heapq.heappush(heap, (-c, j, k))
    return [s * nrm for s, nrm in zip(sign, normals, strict=True)]


def sub_cloud(cloud: PointCloud, idx: NDArray[np.int64]) -> PointCloud:
    """The points ``idx`` of ``cloud``, with the mesh faces whose three vertices are in it."""
    sub = cloud.subset(idx)
    if cloud.faces is None or not len(cloud.faces):
        return sub
    lookup = np.full(len(cloud), -1, dtype=np.int64)
    lookup[idx] = np.arange(len(idx))
    faces = lookup[cloud.faces]
    faces = faces[(faces >= 0).all(axis=1)]
    return PointCloud(
        sub.xyz,
        rgb=sub.rgb,
        labels=sub.labels,
        normals=sub.normals,
        fields=sub.fields,
        units=sub.units,
        meta=sub.meta,
        faces=faces,
    )


def mosaic_layout(
    shapes: Sequence[tuple[int, int]], *, gap: int = 4
) -> tuple[tuple[int, int], list[tuple[int, int]]]:
    """Place grids of the given (rows, cols) side by side: ``((rows, cols), offsets)``.

    Shelves left to right, tallest first, about as wide as the square root of the total
    area; ``gap`` empty pixels between neighbours.

    Examples
    --------
    >>> mosaic_layout([(10, 20), (10, 20), (5, 5)], gap=2)
    ((29, 20), [(0, 0), (12, 0), (24, 0)])
    """
    if not shapes:
        raise InputError("a mosaic needs at least one patch")
    area = sum((r + gap) * (c + gap) for r, c in shapes)
    width = max(max(c for _, c in shapes), math.ceil(math.sqrt(area)))
    order = sorted(range(len(shapes)), key=lambda i: (-shapes[i][0], i))
    offsets: list[tuple[int, int]] = [(0, 0)] * len(shapes)
    row = col = shelf = 0
    total_cols = 0
    for i in order:
        r, c = shapes[i]
        if col > 0 and col + c > width:
            row += shelf + gap
            col = shelf = 0
        offsets[i] = (row, col)
        col += c + gap
        shelf = max(shelf, r)
        total_cols = max(total_cols, col - gap)
    return (row + shelf, total_cols), offsets


@dataclass(frozen=True, eq=False)
class PatchMosaic:
    """The layout of patch maps in one mosaic, usable as a raster's support.

    Mosaic pixel ``(row, col)`` belongs to patch ``patch_id[row, col]`` (-1: none); the
    patch's own grid starts at ``offsets[p]`` in the mosaic. ``to_world`` and
    ``distortion`` take mosaic grid coordinates (``grid``: ``u0 = v0 = 0``) and defer to
    the patch's support; ``project`` is not defined (a point's patch is known from the
    split, not from its position: use ``pixel_of_point``).
    """

    grid: GridSpec
    patch_id: NDArray[np.int32]
    offsets: tuple[tuple[int, int], ...]
    grids: tuple[GridSpec, ...]
    supports: tuple[Support, ...]
    n_points: tuple[int, ...]

    kind: ClassVar[str] = "patches"

    @property
    def frame(self) -> Plane:
        """A placeholder plane (:data:`MOSAIC_FRAME`)."""
        return MOSAIC_FRAME

    def _locate(self, u: NDArray[Any], v: NDArray[Any]) -> tuple[NDArray[Any], ...]:
        """Patch id and patch-grid coordinates of mosaic coordinates (same shapes)."""
        res = self.grid.resolution
        row, col = self.grid.pixel_of(u, v)
        inside = (row >= 0) & (row < self.grid.rows) & (col >= 0) & (col < self.grid.cols)
        pid = np.full(u.shape, -1, dtype=np.int64)
        pid[inside] = self.patch_id[row[inside], col[inside]]
        pu = np.full(u.shape, np.nan)
        pv = np.full(u.shape, np.nan)
        for p, ((r0, c0), g) in enumerate(zip(self.offsets, self.grids, strict=True)):
            sel = pid == p
            if sel.any():
                pu[sel] = g.u0 + (u[sel] - self.grid.u0) - c0 * res
                pv[sel] = g.v0 + (v[sel] - self.grid.v0) + r0 * res
        return pid, pu, pv

    def project(self, xyz: ArrayLike) -> tuple[Array, Array, Array]:
        """Not defined for a mosaic (see the class docstring)."""
        raise InputError(
            "a patch mosaic cannot project arbitrary points (a point's patch comes from the "
            "split); use the mosaic raster's pixel_of_point, or the patch's own support"
        )

    def to_world(self, u: ArrayLike, v: ArrayLike, height: ArrayLike = 0.0) -> NDArray[Any]:
        """World coordinates, shape (..., 3), of mosaic coordinates; NaN between patches."""
        u_, v_, h_ = np.broadcast_arrays(
            np.asarray(u, float), np.asarray(v, float), np.asarray(height, float)
        )
        pid, pu, pv = self._locate(u_, v_)
        out = np.full((*u_.shape, 3), np.nan)
        for p, support in enumerate(self.supports):
            sel = pid == p
            if sel.any():
                out[sel] = support.to_world(pu[sel], pv[sel], h_[sel])
        return out

    def distortion(self, u: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
        """The patch's support distortion at mosaic coordinates; NaN between patches."""
        u_, v_ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        pid, pu, pv = self._locate(u_, v_)
        area = np.full(u_.shape, np.nan)
        length = np.full(u_.shape, np.nan)
        for p, support in enumerate(self.supports):
            sel = pid == p
            if sel.any():
                area[sel], length[sel] = support.distortion(pu[sel], pv[sel])
        return area, length

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: every patch's support, grid and place in the mosaic."""
        return {
            "kind": self.kind,
            "n_patches": len(self.supports),
            "patch_id": "patch_id.tif: the patch of each mosaic pixel (-1: none)",
            "patches": [
                {
                    "id": p,
                    "n_points": n,
                    "offset": {"row": r0, "col": c0},
                    "grid": g.to_dict(),
                    "support": s.to_dict() if s.kind != "plane" else {"kind": "plane"},
                    "plane": s.frame.to_dict(),
                }
                for p, ((r0, c0), g, s, n) in enumerate(
                    zip(self.offsets, self.grids, self.supports, self.n_points, strict=True)
                )
            ],
        }
