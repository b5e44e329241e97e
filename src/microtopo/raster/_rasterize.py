"""Orthographic projection of a point cloud onto its support plane, aggregated per pixel."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import in_bands
from .._memory import available_memory, human_bytes
from ..errors import InputError, ResourceError
from ..types import (
    AGGREGATES,
    LABEL_NONE,
    MESH_MODES,
    Aggregate,
    GridSpec,
    HeightMap,
    MeshMode,
    Plane,
    PointCloud,
    Raster,
    as_cloud,
)
from . import _kernels
from ._spacing import estimate_spacing

if TYPE_CHECKING:
    from ..geometry import Support

log = logging.getLogger("microtopo")

__all__ = [
    "AGGREGATES",
    "MESH_MODES",
    "available_memory",
    "grid_for",
    "height_map_raster",
    "rasterize",
]


#: Bytes per pixel that a whole extraction needs (about 14 float64 maps and temporaries).
BYTES_PER_PIXEL = 128
#: Largest grid accepted whatever the memory (pixel indices stay exact and files stay sane).
MAX_PIXELS = 2**31 - 1


def grid_for(
    bounds: tuple[float, float, float, float], resolution: float, *, in_memory: bool = True
) -> GridSpec:
    """The grid covering ``(umin, umax, vmin, vmax)`` at ``resolution``.

    Pixel edges sit on integer multiples of the resolution in the plane frame, so grids of
    the same plane and resolution line up whatever part of the cloud they cover. A grid
    that would not fit in memory is refused here, before anything is allocated (unless
    ``in_memory`` is false: the out-of-core paths never hold it whole).
    """
    umin, umax, vmin, vmax = bounds
    if not (math.isfinite(resolution) and resolution > 0):
        raise InputError(f"resolution must be a finite number > 0, got {resolution}")
    extent = f"{umax - umin:.6g} x {vmax - vmin:.6g}"
    if not max(umax - umin, vmax - vmin) / resolution < MAX_PIXELS:
        raise ResourceError(
            f"resolution {resolution:g} gives more than {MAX_PIXELS} pixels across a cloud "
            f"spanning {extent}; use a coarser resolution or crop the cloud"
        )
    u0 = math.floor(umin / resolution) * resolution
    v0 = math.ceil(vmax / resolution) * resolution
    cols = math.floor((umax - u0) / resolution) + 1
    rows = math.floor((v0 - vmin) / resolution) + 1
    if max(rows, cols) < 3:
        raise InputError(
            f"resolution {resolution:g} gives a grid of only {rows} x {cols} pixels for a cloud "
            f"spanning {extent}; choose a resolution well below the cloud's extent "
            "(omit it to use the estimated point spacing)"
        )
    pixels = rows * cols
    need = pixels * BYTES_PER_PIXEL
    have = available_memory() if in_memory else math.inf
    if in_memory and (pixels > MAX_PIXELS or need > 0.8 * have):
        limit = min(MAX_PIXELS, 0.8 * have / BYTES_PER_PIXEL)
        fix = resolution * math.sqrt(pixels / limit) * 1.05
        raise ResourceError(
            f"a grid of {rows} x {cols} pixels ({pixels / 1e6:.1f} M pixels, about "
            f"{human_bytes(need)} for the maps) at resolution {resolution:g} does not fit in the "
            f"{human_bytes(have)} of memory available; use a coarser resolution (>= {fix:.3g}) "
            "or crop the cloud"
        )
    return GridSpec(u0=u0, v0=v0, resolution=float(resolution), rows=rows, cols=cols)


def uv_bounds(xyz: ArrayLike, plane: Plane) -> tuple[float, float, float, float]:
    """``(umin, umax, vmin, vmax)`` of points in the plane frame (as ``rasterize``)."""
    pts = np.ascontiguousarray(xyz, dtype=np.float64)
    if pts.shape[0] == 0:
        return (math.inf, -math.inf, math.inf, -math.inf)
    chunks = -(-pts.shape[0] // _kernels.BOUNDS_CHUNK)
    parts = np.empty((chunks, 4))
    in_bands(_kernels.chunk_bounds_uv, chunks, pts, plane.origin, plane.e1, plane.e2, parts)
    lo, hi = parts.min(axis=0), parts.max(axis=0)
    return (float(lo[0]), float(hi[1]), float(lo[2]), float(hi[3]))


def point_pixels(
    xyz: NDArray[np.float64], plane: Plane, grid: GridSpec
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Flat pixel index (clamped into ``grid``) and depth of every point, (P, 3) C-ordered
    float64 ``xyz`` (one pass on all cores; also the kernel of the out-of-core paths)."""
    n = xyz.shape[0]
    pix = np.empty(n, dtype=np.int64)
    depth = np.empty(n, dtype=np.float64)
    in_bands(
        _kernels.pixel_depth,
        n,
        xyz,
        plane.origin,
        plane.e1,
        plane.e2,
        plane.normal,
        grid.u0,
        grid.v0,
        grid.resolution,
        grid.rows,
        grid.cols,
        pix,
        depth,
    )
    return pix, depth


def rasterize(
    cloud: PointCloud | ArrayLike,
    *,
    plane: Plane | None = None,
    resolution: float | None = None,
    aggregate: Aggregate = "mean",
    up: ArrayLike | None = None,
    mesh_mode: MeshMode | None = None,
    support: Support | None = None,
) -> Raster:
    """Project points orthographically onto the support plane and aggregate them per pixel.

    A mesh (a cloud with ``faces``) is by default rasterized by its triangles: a z-buffer
    fills every pixel whose centre lies inside a projected triangle with the depth
    interpolated from the triangle's vertices, so the depth map has no holes inside the
    mesh at any resolution.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
    plane : Plane, optional
        Support plane; fitted by least squares (oriented toward ``up``) if not given.
    resolution : float, optional
        Pixel size in the cloud's unit; default :func:`estimate_spacing`.
    aggregate : {"mean", "min", "max", "median", "count"}
        How the depths of the points of a pixel combine into the depth map. ``"count"``
        makes the map the number of points per pixel (point density).
    up : 3-vector, optional
        Passed to :func:`~microtopo.fit_plane` when the plane is fitted here.
    mesh_mode : {"faces", "vertices"}, optional
        For a mesh: ``"faces"`` (the default when the cloud has faces) rasterizes the
        triangles; ``"vertices"`` treats the vertices as a point cloud.
    support : Support, optional
        A curved support surface (:class:`~microtopo.geometry.Cylinder`,
        :class:`~microtopo.geometry.Quadric`, see :func:`~microtopo.geometry.resolve_support`)
        instead of the plane: the points are expressed in its coordinates ``(u, v, h)``
        (:func:`~microtopo.geometry.unroll`) and aggregated as above, so the grid lies on
        the unrolled support and the depth is measured along its normal. The result's
        ``support`` is set and its ``plane`` is ``support.frame``. A plane given here is
        used as ``plane``.

    Returns
    -------
    Raster
        Depth map (NaN where empty), point count, mean colour and majority label (ties go to
        the smaller label) when the cloud has them, and the pixel of every point.

    Notes
    -----
    **Faces mode.** The triangles are projected to the plane frame (u, v, depth). A pixel
    belongs to a triangle when its centre lies inside it (a centre on an edge shared by
    two triangles belongs to one of them only, by the usual top-left rule); its depth is
    the barycentric interpolation of the vertex depths at the centre. Where several
    triangles cover a centre (the surface folds over itself, seen from the plane), the one
    nearest to the viewer (smallest depth, highest above the plane) is kept: that is the
    surface a camera looking down the normal sees; ``aggregate="max"`` keeps the farthest
    one instead, ``"count"`` makes the depth map the number of layers, and ``"mean"``
    (the default), ``"median"`` and ``"min"`` all keep the nearest. ``count`` is the number
    of triangles covering the pixel centre, so every covered pixel is valid data for the
    maps (``count > 0``). Colours are interpolated barycentrically from the vertices of
    the kept triangle; a pixel takes the label of that triangle's vertex nearest to the
    pixel centre. ``pixel_of_point`` is still the pixel of each vertex, and ``aggregate``
    of the result is ``"nearest"``, ``"farthest"`` or ``"count"``. Vertices used by no
    triangle only widen the grid. Triangles perpendicular to the plane (zero projected
    area) are skipped.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.mgrid[0:20, 0:10].reshape(2, -1).T * 1.0
    >>> r = rasterize(np.c_[g, np.zeros(len(g))], resolution=1.0)
    >>> r.depth.shape, int(r.count.sum())
    ((10, 20), 200)

    A square of two triangles, tilted (z = 0.1 x), rasterized at a resolution finer than
    its vertex spacing: every pixel is filled with the exact plane depth.

    >>> from microtopo import Plane, PointCloud
    >>> flat = Plane(origin=[0, 0, 0], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])
    >>> xyz = [[0, 0, 0], [4, 0, 0.4], [4, 4, 0.4], [0, 4, 0]]
    >>> mesh = PointCloud(xyz, faces=[[0, 1, 2], [0, 2, 3]])
    >>> r = rasterize(mesh, plane=flat, resolution=0.5)
    >>> r.mesh_mode, int((r.count > 0).sum()), int(r.count.max())
    ('faces', 64, 1)
    >>> float(r.depth[0, 0])  # centre u = 0.25: depth = -0.1 * 0.25
    -0.025
    """
    from ..geometry import fit_plane

    cloud = as_cloud(cloud)
    if len(cloud) < 3:
        raise InputError(f"rasterizing needs at least 3 points, got {len(cloud)}")
    if support is not None:
        if isinstance(support, Plane):
            plane = support
        else:
            return _rasterize_on_support(cloud, support, resolution, aggregate, mesh_mode, plane)
    if aggregate not in AGGREGATES:
        raise InputError(f"aggregate must be one of {', '.join(AGGREGATES)}; got {aggregate!r}")
    mode = _mesh_mode(cloud, mesh_mode)
    plane = fit_plane(cloud, up=up) if plane is None else plane
    if resolution is None:
        resolution = estimate_spacing(cloud, plane=plane)
        log.info("resolution: %.6g (estimated point spacing)", resolution)
    resolution = float(resolution)
    xyz = cloud.xyz
    bounds = uv_bounds(xyz, plane)
    grid = grid_for(bounds, resolution)
    pix, depth_pts = point_pixels(xyz, plane, grid)
    if mode == "faces":
        del depth_pts
        return _rasterize_faces(cloud, plane, grid, pix, aggregate)
    layers = aggregate_layers(
        pix, depth_pts, grid.size, aggregate, rgb=cloud.rgb, labels=cloud.labels
    )
    del depth_pts
    return Raster(
        grid=grid,
        plane=plane,
        depth=layers.depth.reshape(grid.shape),
        count=layers.count.reshape(grid.shape),
        pixel_of_point=pix,
        aggregate=aggregate,
        rgb=None if layers.rgb is None else layers.rgb.reshape(grid.rows, grid.cols, 3),
        labels=None if layers.labels is None else layers.labels.reshape(grid.shape),
    )


#: ``Raster.aggregate`` of a height map's raster: one measured height per pixel.
HEIGHT_MAP = "height_map"
#: The frame of a height map: the instrument's x (right), y (up the image), z (up).
INSTRUMENT_FRAME = Plane(origin=np.zeros(3), e1=np.eye(3)[0], e2=np.eye(3)[1], normal=np.eye(3)[2])


def height_map_raster(height_map: HeightMap) -> tuple[Raster, dict[str, Any]]:
    """The raster of a height map, levelled: its grid is the raster (no projection).

    The support plane of a height map is its least-squares plane in the vertical sense,
    ``z = z0 + a (x - xc) + b (y - yc)`` over the measured pixels (ISO 25178's levelling
    F-operation, as metrology software levels): the depth is ``D = plane - z`` (positive
    below the plane, as for a cloud), the grid that of :meth:`HeightMap.grid` in the
    instrument's frame. Each measured pixel counts as one point (``count`` 1,
    ``pixel_of_point`` the flat indices of the measured pixels in raster order), so every
    later stage runs unchanged.

    Returns
    -------
    raster : Raster
        ``aggregate = "height_map"``; ``plane`` the instrument frame (z up), its ``rms``
        that of the levelled heights.
    level : dict
        The levelling plane (``z0``, ``dz_dx``, ``dz_dy``, ``centre``) and its definition.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.add.outer(np.arange(4.0)[::-1], 0.5 * np.arange(5.0))  # a tilt: y up the rows
    >>> raster, level = height_map_raster(HeightMap(z, pixel_size=1.0))
    >>> float(np.abs(raster.depth).max()) < 1e-12
    True
    >>> round(level["dz_dx"], 6), round(level["dz_dy"], 6)
    (0.5, 1.0)
    """

    h = height_map.heights
    grid = height_map.grid()
    rows, cols = h.shape
    x, _ = grid.centre_of(0, np.arange(cols))
    _, y = grid.centre_of(np.arange(rows), 0)
    x0, y0 = float(np.mean(x)), float(np.mean(y))  # moments about the map's centre
    x, y = np.asarray(x, dtype=np.float64) - x0, np.asarray(y, dtype=np.float64) - y0
    sample = h[:: max(1, rows // 64), :: max(1, cols // 64)]
    finite = sample[np.isfinite(sample)]
    zref = float(finite.mean()) if finite.size else 0.0  # heights about a typical one
    sums = np.empty((rows, 5))
    in_bands(_kernels.level_row_sums, rows, h, x, zref, sums)
    n_r, sx_r, sxx_r, sz_r, sxz_r = sums.T
    n = int(n_r.sum())
    if n == 0:
        raise InputError("the height map has no measured pixel (all NaN); check its no-data value")
    xc, yc = float(sx_r.sum()) / n, float(n_r @ y) / n
    mean = float(sz_r.sum()) / n
    # centred normal equations of z = mean + a (x - xc) + b (y - yc)
    sxx = float(sxx_r.sum()) - n * xc * xc
    syy = float(n_r @ (y * y)) - n * yc * yc
    sxy = float(sx_r @ y) - n * xc * yc
    sxz = float(sxz_r.sum()) - n * xc * mean
    syz = float(sz_r @ y) - n * yc * mean
    normal = np.array([[sxx, sxy], [sxy, syy]])
    rhs = np.array([sxz, syz])
    if abs(np.linalg.det(normal)) <= 1e-12 * float(np.trace(normal)) ** 2:
        raise InputError(
            "the measured pixels of the height map lie on one line: no plane can be levelled; "
            "check the map's no-data pixels"
        )
    slope_x, slope_y = (float(v) for v in np.linalg.solve(normal, rhs))
    depth = np.empty((rows, cols))
    count = np.empty((rows, cols), dtype=np.int32)
    squares = np.empty(rows)
    z0 = zref + mean - slope_x * xc - slope_y * yc
    in_bands(_kernels.level_apply, rows, h, x, y, z0, slope_x, slope_y, depth, count, squares)
    rms = math.sqrt(float(squares.sum()) / n)
    mean += zref
    xc, yc = xc + x0, yc + y0
    plane = dataclasses.replace(
        INSTRUMENT_FRAME, rms=rms, method="height map: least-squares level plane", n_points=n
    )
    raster = Raster(
        grid=grid,
        plane=plane,
        depth=depth,
        count=count,
        pixel_of_point=np.arange(n) if n == h.size else np.flatnonzero(count),
        aggregate=HEIGHT_MAP,
    )
    level = {
        "z0": mean,
        "dz_dx": float(slope_x),
        "dz_dy": float(slope_y),
        "centre": [xc, yc],
        "definition": "depth = z0 + dz_dx (x - xc) + dz_dy (y - yc) - height, the plane "
        "fitted by least squares to the measured heights (vertical residuals)",
    }
    return raster, level


def _rasterize_on_support(
    cloud: PointCloud,
    support: Support,
    resolution: float | None,
    aggregate: Aggregate,
    mesh_mode: MeshMode | None,
    plane: Plane | None,
) -> Raster:
    """Rasterize the cloud expressed in the coordinates of a curved support."""
    import dataclasses

    from ..geometry import UNROLLED_FRAME, unroll

    if plane is not None:
        raise InputError("give a plane or a curved support, not both")
    flat = unroll(cloud, support)
    raster = rasterize(
        flat, plane=UNROLLED_FRAME, resolution=resolution, aggregate=aggregate, mesh_mode=mesh_mode
    )
    return dataclasses.replace(raster, plane=support.frame, support=support)


def _mesh_mode(cloud: PointCloud, mesh_mode: str | None) -> str:
    has_faces = cloud.faces is not None and cloud.n_faces > 0
    if mesh_mode is None:
        return "faces" if has_faces else "vertices"
    if mesh_mode not in MESH_MODES:
        raise InputError(f"mesh_mode must be 'faces' or 'vertices', got {mesh_mode!r}")
    if mesh_mode == "faces" and not has_faces:
        raise InputError(
            "mesh_mode='faces' needs a mesh, but this cloud has no faces; read a mesh file "
            "(PLY with faces, OBJ, STL) or use mesh_mode='vertices'"
        )
    return mesh_mode


def _rasterize_faces(
    cloud: PointCloud, plane: Plane, grid: GridSpec, pix: np.ndarray, aggregate: str
) -> Raster:
    """Z-buffer rasterization of the cloud's triangles (see :func:`rasterize`, Notes)."""
    assert cloud.faces is not None
    n = len(cloud)
    u, v, d = np.empty(n), np.empty(n), np.empty(n)
    _kernels.plane_uvd(cloud.xyz, plane.origin, plane.e1, plane.e2, plane.normal, u, v, d)
    farthest = aggregate == "max"
    depth = np.full(grid.size, -np.inf if farthest else np.inf)
    count = np.zeros(grid.size, dtype=np.int32)
    winner = np.full(grid.size, -1, dtype=np.int64)
    nbands = max(1, min(numba.get_num_threads(), grid.rows))
    _kernels.rasterize_triangles(
        u,
        v,
        d,
        cloud.faces,
        grid.u0,
        grid.v0,
        grid.resolution,
        grid.rows,
        grid.cols,
        nbands,
        farthest,
        depth,
        count,
        winner,
    )
    valid = count > 0
    if not valid.any():
        raise InputError(
            f"none of the mesh's {len(cloud.faces):,} triangles covers a pixel centre: they "
            "have no area seen from the support plane (degenerate faces, or a mesh seen "
            "edge-on); check the file, or pass --mesh-mode vertices to use its points"
        )
    depth[~valid] = np.nan
    if aggregate == "count":
        depth[valid] = count[valid]
    label = "count" if aggregate == "count" else ("farthest" if farthest else "nearest")
    rgb = labels = None
    if cloud.rgb is not None or cloud.labels is not None:
        idx = np.flatnonzero(valid)
        tri = cloud.faces[winner[idx]]
        row, col = np.divmod(idx, grid.cols)
        pu, pv = grid.centre_of(row, col)
        weights = _barycentric(u[tri], v[tri], pu, pv)
        if cloud.rgb is not None:
            mixed = np.einsum("pk,pkc->pc", weights, cloud.rgb[tri].astype(np.float64))
            flat_rgb = np.zeros((grid.size, 3), dtype=np.uint8)
            flat_rgb[idx] = np.clip(np.rint(mixed), 0, 255).astype(np.uint8)
            rgb = flat_rgb.reshape(grid.rows, grid.cols, 3)
        if cloud.labels is not None:
            dist = (u[tri] - pu[:, None]) ** 2 + (v[tri] - pv[:, None]) ** 2
            nearest = tri[np.arange(len(idx)), np.argmin(dist, axis=1)]
            vals = cloud.labels[nearest]
            if vals.size and int(vals.max()) > np.iinfo(np.int16).max:
                raise InputError(f"labels must be below 32768, got {int(vals.max())}")
            flat = np.full(grid.size, LABEL_NONE, dtype=np.int16)
            flat[idx] = np.where(vals >= 0, vals, LABEL_NONE).astype(np.int16)
            labels = flat.reshape(grid.shape)
    return Raster(
        grid=grid,
        plane=plane,
        depth=depth.reshape(grid.shape),
        count=count.reshape(grid.shape),
        pixel_of_point=pix,
        aggregate=label,
        rgb=rgb,
        labels=labels,
        mesh_mode="faces",
    )


def _barycentric(tu: np.ndarray, tv: np.ndarray, pu: np.ndarray, pv: np.ndarray) -> np.ndarray:
    """Barycentric weights, shape (N, 3), of points (pu, pv) in triangles (tu, tv) (N, 3)."""
    x0, x1, x2 = tu[:, 0], tu[:, 1], tu[:, 2]
    y0, y1, y2 = tv[:, 0], tv[:, 1], tv[:, 2]
    den = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
    with np.errstate(divide="ignore", invalid="ignore"):
        w0 = ((y1 - y2) * (pu - x2) + (x2 - x1) * (pv - y2)) / den
        w1 = ((y2 - y0) * (pu - x2) + (x0 - x2) * (pv - y2)) / den
    w = np.stack([w0, w1, 1.0 - w0 - w1], axis=1)
    w = np.clip(np.nan_to_num(w, nan=1.0 / 3.0), 0.0, 1.0)
    return w / w.sum(axis=1, keepdims=True)


#: Label values up to which the majority is voted in the points' one pass (a vote table
#: per pixel); more classes are voted by one bincount each.
_SMALL_LABELS = 16


@dataclasses.dataclass(frozen=True)
class PixelLayers:
    """The per-pixel layers of :func:`aggregate_layers` (flat, one entry per pixel)."""

    depth: NDArray[np.float64]
    count: NDArray[np.int32]
    rgb: NDArray[np.uint8] | None
    labels: NDArray[np.int16] | None


def aggregate_layers(
    pix: NDArray[np.int64],
    values: NDArray[np.float64],
    size: int,
    aggregate: str,
    *,
    rgb: NDArray[Any] | None = None,
    labels: NDArray[Any] | None = None,
) -> PixelLayers:
    """Depth (``aggregate`` of the points' ``values``), count, mean colour and majority
    label of every pixel of a flat grid of ``size`` from the points' pixels ``pix``: the
    one aggregation of the in-memory and the out-of-core paths (the same kernel, the same
    order of the points, so the same bits). The mean, the count, the colour and labels of
    up to :data:`_SMALL_LABELS` classes take one pass over the points.

    Examples
    --------
    >>> import numpy as np
    >>> pix = np.array([0, 0, 2])
    >>> layers = aggregate_layers(pix, np.array([1.0, 3.0, 5.0]), 3, "mean",
    ...                           labels=np.array([1, 1, 0], dtype=np.int32))
    >>> layers.depth.tolist(), layers.count.tolist(), layers.labels.tolist()
    ([2.0, nan, 5.0], [2, 0, 1], [1, -1, 0])
    """
    empty = np.empty(0)
    count = np.zeros(size, dtype=np.int32)
    sums = aggregate in ("mean", "count")
    total = np.zeros(size, dtype=np.float64) if sums else empty
    rgb8 = np.empty((0, 3), dtype=np.uint8)
    rgb_total = np.empty((0, 3), dtype=np.uint32)
    rgb_out = None
    if rgb is not None:
        rgb8 = np.ascontiguousarray(rgb, dtype=np.uint8)
        rgb_total = np.zeros((size, 3), dtype=np.uint32)
        rgb_out = np.empty((size, 3), dtype=np.uint8)
    small = np.empty(0, dtype=np.int32)
    votes = np.empty((0, 1), dtype=np.int32)
    labels_out, top = None, -1
    if labels is not None:
        labels_out = np.full(size, LABEL_NONE, dtype=np.int16)
        top = int(labels.max()) if labels.size else -1
        if top > np.iinfo(np.int16).max:
            raise InputError(f"labels must be below 32768, got {top}")
        if 0 <= top < _SMALL_LABELS:  # the usual case (0/1): in the one pass
            # int32 (a cloud's own type: no copy); unlabelled values all count as -1
            small = labels if labels.dtype == np.int32 else np.maximum(labels, -1).astype(np.int32)
            small = np.ascontiguousarray(small)
            votes = np.zeros((size, top + 1), dtype=np.int32)
    in_bands(
        _kernels.accumulate_layers,
        size,
        pix,
        values if sums else empty,
        rgb8,
        small,
        aggregate == "count",
        total,
        count,
        rgb_total,
        votes,
        rgb_out if rgb_out is not None else rgb8,
        labels_out if labels_out is not None and small.size else np.empty(0, dtype=np.int16),
    )
    if labels is not None and top >= _SMALL_LABELS:
        assert labels_out is not None
        _vote_by_class(pix, labels, labels_out)
    if sums:
        depth = total
    else:
        depth = np.full(size, np.nan)
        if aggregate in ("min", "max"):
            _kernels.accumulate_extreme(pix, values, depth, aggregate == "max")
        else:  # median does not decompose: sort the points by (pixel, depth) once
            order = np.lexsort((values, pix))
            _kernels.sorted_group_median(pix[order], values[order], depth)
    return PixelLayers(depth, count, rgb_out, labels_out)


def _vote_by_class(pix: NDArray[np.int64], labels: NDArray[Any], out: NDArray[np.int16]) -> None:
    """The majority label of every pixel, many classes: one bincount per class."""
    size = out.size
    classes = np.unique(labels[labels >= 0])
    best = np.zeros(size, dtype=np.int64)
    for k in classes:
        votes = np.bincount(pix[labels == k], minlength=size)
        win = votes > best
        out[win] = k
        best[win] = votes[win]
