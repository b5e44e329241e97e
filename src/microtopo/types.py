"""Data types passed between the stages: point cloud, plane, grid, raster.

All lengths are in the cloud's own unit (``PointCloud.units``, e.g. ``"mm"``). Arrays are
never modified in place by microtopo; constructors convert dtypes (copying only when they
have to) and validate shapes, so a :class:`PointCloud` is always consistent.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

if TYPE_CHECKING:
    from .geometry import Support

__all__ = ["GridSpec", "HeightMap", "Plane", "PointCloud", "Raster", "as_cloud", "crs_of"]

LABEL_NONE = -1
"""Value of a pixel of the label image that no labelled point fell into."""


def crs_of(meta: Mapping[str, Any]) -> dict[str, Any] | None:
    """The coordinate reference system a reader recorded in ``meta["crs"]`` (see
    :func:`microtopo.io.las.las_crs`), or None: the one place maps learn their CRS.

    Examples
    --------
    >>> crs_of({"crs": {"epsg": 32632}}), crs_of({})
    ({'epsg': 32632}, None)
    """
    crs = meta.get("crs")
    return dict(crs) if isinstance(crs, Mapping) else None


# The choices of the options (:class:`microtopo.topography.ExtractOptions`), each named
# once: the type for the checker and the tuple for the checks and the command line.
#: How a support plane is obtained (``fit_plane(method=...)``, ``--plane-method``).
PlaneMethod = Literal["lstsq", "robust", "horizontal"]
PLANE_METHODS: tuple[str, ...] = get_args(PlaneMethod)
#: Per-pixel aggregation of the depths (``rasterize(aggregate=...)``, ``--aggregate``).
Aggregate = Literal["mean", "min", "max", "median", "count"]
AGGREGATES: tuple[str, ...] = get_args(Aggregate)
#: How a mesh is rasterized: its triangles or its vertices as points (``--mesh-mode``).
MeshMode = Literal["faces", "vertices"]
MESH_MODES: tuple[str, ...] = get_args(MeshMode)
#: How the resolution is estimated from the points (``--resolution mean|nn``).
SpacingMethod = Literal["mean", "nn"]
SPACING_METHODS: tuple[str, ...] = get_args(SpacingMethod)
#: The Gaussian filter (``--gaussian``): ``"auto"`` chooses per sigma.
GaussianMethod = Literal["auto", "recursive", "exact"]
GAUSSIAN_METHODS: tuple[str, ...] = get_args(GaussianMethod)
#: The support surface the relief is measured from (``--support``).
SupportKind = Literal["plane", "cylinder", "quadric"]
SUPPORTS: tuple[str, ...] = get_args(SupportKind)


def _coerce_rgb(rgb: ArrayLike, n: int) -> NDArray[np.uint8]:
    arr = np.asarray(rgb)
    if arr.ndim != 2 or arr.shape != (n, 3):
        raise InputError(
            f"rgb must have shape ({n}, 3) to match the {n} points, got {arr.shape}; "
            "pass one red, green, blue triple per point"
        )
    if arr.dtype == np.uint8:
        return arr
    if np.issubdtype(arr.dtype, np.floating):
        if not np.isfinite(arr).all():
            raise InputError("rgb contains NaN or inf; colours must be finite")
        top = float(arr.max(initial=0.0))
        scale = 255.0 if top <= 1.0 else (255.0 / 65535.0 if top > 255.0 else 1.0)
        return np.clip(np.rint(arr * scale), 0, 255).astype(np.uint8)
    if np.issubdtype(arr.dtype, np.integer):
        top = int(arr.max(initial=0))
        if int(arr.min(initial=0)) < 0:
            raise InputError("rgb contains negative values; colours must be 0-255 or 0-65535")
        if top > 255:  # 16-bit colour (LAS, some PLY exporters)
            return (arr.astype(np.uint32) >> 8).astype(np.uint8)
        return arr.astype(np.uint8)
    raise InputError(f"rgb must be numeric, got dtype {arr.dtype}")


def _per_point(name: str, values: ArrayLike, n: int) -> NDArray[Any]:
    arr = np.asarray(values)
    if arr.shape[:1] != (n,):
        raise InputError(
            f"per-point field {name!r} must have {n} rows (one per point), got shape {arr.shape}"
        )
    return arr


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A set of 3D points with optional per-point attributes.

    Parameters
    ----------
    xyz : ndarray of shape (P, 3)
        Coordinates, converted to float64. Must be finite.
    rgb : ndarray of shape (P, 3), optional
        Colours; uint8, or integers up to 65535 (scaled to 8 bits), or floats in [0, 1].
    labels : ndarray of shape (P,), optional
        Integer class per point (0 natural surface, 1 engraving; negative = unlabelled).
    normals : ndarray of shape (P, 3), optional
        Per-point normals, converted to float64.
    fields : mapping of str to ndarray of shape (P,), optional
        Any other per-point scalar attributes (intensity, confidence, ...).
    units : str, optional
        Length unit of the coordinates (``"mm"``, ``"m"``, ``"um"``); ``None`` if unknown.
    meta : mapping, optional
        Format-specific information from the reader (source path, format, comments). A
        georeferenced input (LAS/LAZ) puts its coordinate reference system under
        ``meta["crs"]``: a dict with ``epsg`` (int or None), ``wkt`` (str or None),
        ``name`` and the raw GeoTIFF keys, in the frame of ``xyz`` (the cloud's coordinates
        are the CRS coordinates).
    faces : ndarray of shape (F, 3), optional
        Triangles of a mesh, as indices into the points (converted to int64). Every index
        must lie in ``[0, P)``; polygons are triangulated by the readers. ``None`` for a
        point cloud.
    texcoords : ndarray of shape (F, 6), optional
        Per-corner texture coordinates of each triangle (``u0 v0 u1 v1 u2 v2``, float32), as
        MeshLab's ``texcoord`` face list holds them; the texture image is named by the
        reader's ``meta["comments"]`` (``TextureFile``). Needs ``faces``.

    Examples
    --------
    >>> import numpy as np
    >>> cloud = PointCloud(np.random.default_rng(0).random((100, 3)), units="mm")
    >>> len(cloud), cloud.units
    (100, 'mm')
    >>> mesh = PointCloud(np.eye(3), faces=[[0, 1, 2]])
    >>> mesh.n_faces
    1
    """

    xyz: NDArray[np.float64]
    rgb: NDArray[np.uint8] | None = None
    labels: NDArray[np.int32] | None = None
    normals: NDArray[np.float64] | None = None
    fields: Mapping[str, NDArray[Any]] = field(default_factory=dict)
    units: str | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    faces: NDArray[np.int64] | None = None
    texcoords: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        try:
            raw = np.asarray(self.xyz)
            if np.iscomplexobj(raw):
                raise TypeError("got complex numbers")
            xyz = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"xyz must be a numeric (P, 3) array: {exc}") from None
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise InputError(
                f"xyz must have shape (P, 3), got {xyz.shape}; pass one x, y, z row per point"
            )
        n = xyz.shape[0]
        if not np.isfinite(xyz).all():
            bad = int((~np.isfinite(xyz)).any(axis=1).sum())
            raise InputError(
                f"{bad} of {n} points have NaN or infinite coordinates; remove them first, "
                "e.g. xyz[np.isfinite(xyz).all(axis=1)]"
            )
        set_ = object.__setattr__
        set_(self, "xyz", np.ascontiguousarray(xyz))
        if self.rgb is not None:
            set_(self, "rgb", _coerce_rgb(self.rgb, n))
        if self.labels is not None:
            labels = _per_point("labels", self.labels, n)
            integral = np.issubdtype(labels.dtype, np.integer) or labels.dtype == bool
            if labels.ndim == 1 and np.issubdtype(labels.dtype, np.floating):
                integral = bool(np.all(np.isfinite(labels) & (labels == np.round(labels))))
            if labels.ndim != 1 or not integral:
                raise InputError(
                    f"labels must be one integer per point, got dtype {labels.dtype} "
                    f"and shape {labels.shape}"
                )
            set_(self, "labels", labels.astype(np.int32, copy=False))
        if self.normals is not None:
            normals = np.asarray(self.normals, dtype=np.float64)
            if normals.shape != (n, 3):
                raise InputError(f"normals must have shape ({n}, 3), got {normals.shape}")
            set_(self, "normals", normals)
        set_(self, "fields", {k: _per_point(k, v, n) for k, v in dict(self.fields).items()})
        set_(self, "meta", dict(self.meta))
        if self.faces is not None:
            set_(self, "faces", _coerce_faces(self.faces, n))
        if self.texcoords is not None:
            uv = np.asarray(self.texcoords, dtype=np.float32)
            if uv.shape != (self.n_faces, 6):
                raise InputError(
                    f"texcoords must have shape ({self.n_faces}, 6), one u, v pair per "
                    f"corner of each triangle, got {uv.shape}"
                )
            set_(self, "texcoords", uv)

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def n_points(self) -> int:
        """Number of points."""
        return len(self)

    @property
    def n_faces(self) -> int:
        """Number of triangles (0 for a point cloud)."""
        return 0 if self.faces is None else int(self.faces.shape[0])

    def with_units(self, units: str | None) -> PointCloud:
        """The same cloud (arrays shared, not copied) with another length unit recorded.

        Examples
        --------
        >>> import numpy as np
        >>> PointCloud(np.zeros((3, 3))).with_units("mm").units
        'mm'
        """
        return dataclasses.replace(self, units=units)

    def subset(self, index: ArrayLike) -> PointCloud:
        """Return a new cloud with the points selected by a boolean mask or index array.

        The result is a point cloud: ``faces`` are dropped (the selected points are not, in
        general, a closed set of triangles; select triangles yourself and re-index them if
        you need a sub-mesh).
        """
        idx = np.asarray(index)

        def pick(a: NDArray[Any] | None) -> NDArray[Any] | None:
            return None if a is None else a[idx]

        return PointCloud(
            self.xyz[idx],
            rgb=pick(self.rgb),
            labels=pick(self.labels),
            normals=pick(self.normals),
            fields={k: v[idx] for k, v in self.fields.items()},
            units=self.units,
            meta=self.meta,
        )

    def attribute_names(self) -> list[str]:
        """Names of the attributes this cloud carries besides xyz."""
        names = [n for n in ("rgb", "labels", "normals") if getattr(self, n) is not None]
        return names + list(self.fields)


def _coerce_faces(faces: ArrayLike, n: int) -> NDArray[np.int64]:
    arr = np.asarray(faces)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(
            f"faces must have shape (F, 3), one row of three vertex indices per triangle, got "
            f"{arr.shape}; triangulate polygons first"
        )
    integral = np.issubdtype(arr.dtype, np.integer) or arr.dtype == bool
    if arr.size and not integral:
        whole = np.issubdtype(arr.dtype, np.floating) and bool(
            np.all(np.isfinite(arr) & (arr == np.round(arr)))
        )
        if not whole:
            raise InputError(f"faces must hold integer vertex indices, got dtype {arr.dtype}")
    out = np.ascontiguousarray(arr, dtype=np.int64)
    if out.size:
        bad = (out < 0) | (out >= n)
        if bad.any():
            first = int(np.flatnonzero(bad.any(axis=1))[0])
            raise InputError(
                f"face {first} refers to vertex {out[first].tolist()} but the mesh has only "
                f"{n} vertices (valid indices 0 to {n - 1}); check the face indices"
            )
    return out


def as_cloud(data: PointCloud | ArrayLike) -> PointCloud:
    """Return ``data`` as a :class:`PointCloud`; a plain (P, 3) array is wrapped (not copied).

    Also takes the objects of the libraries users hold their scans in: an Open3D point
    cloud or triangle mesh, a trimesh mesh or point cloud, a ``laspy.LasData`` (see
    :func:`_from_library_object`), so ``microtopo.extract(o3d_cloud)`` works in a notebook.

    Examples
    --------
    >>> import numpy as np
    >>> as_cloud(np.zeros((4, 3))).n_points
    4
    """
    if isinstance(data, PointCloud):
        return data
    converted = _from_library_object(data)
    if converted is not None:
        return converted
    return PointCloud(np.asarray(data))


def _from_library_object(data: Any) -> PointCloud | None:
    """An Open3D point cloud or triangle mesh, a trimesh mesh or point cloud, or a
    ``laspy.LasData`` as a PointCloud (duck-typed: no import of those libraries); None
    for anything else. Colours go through the cloud's own 8-bit rule (Open3D's floats in
    [0, 1], LAS's 16 bits); a LasData keeps its classification as labels and its other
    dimensions as fields."""
    library = type(data).__module__.split(".")[0]
    name = type(data).__name__
    meta: dict[str, Any] = {"source": f"{library}.{name}"}
    if library == "open3d" and hasattr(data, "vertices") and hasattr(data, "triangles"):

        def has(what: str) -> bool:
            return bool(getattr(data, f"has_{what}")())

        return PointCloud(
            np.asarray(data.vertices, dtype=np.float64),
            rgb=np.asarray(data.vertex_colors) if has("vertex_colors") else None,
            normals=np.asarray(data.vertex_normals) if has("vertex_normals") else None,
            faces=np.asarray(data.triangles, dtype=np.int64),
            meta=meta,
        )
    if library == "open3d" and hasattr(data, "points"):
        return PointCloud(
            np.asarray(data.points, dtype=np.float64),
            rgb=np.asarray(data.colors) if data.has_colors() else None,
            normals=np.asarray(data.normals) if data.has_normals() else None,
            meta=meta,
        )
    if library == "trimesh" and hasattr(data, "vertices"):
        xyz = np.asarray(data.vertices, dtype=np.float64)
        faces = getattr(data, "faces", None)
        visual: Any = getattr(data, "visual", None)
        candidates = [
            getattr(data, "colors", None),  # a trimesh.PointCloud
            visual.vertex_colors if getattr(visual, "kind", None) == "vertex" else None,
        ]
        colours = next(
            (
                np.asarray(c)[:, :3]
                for c in candidates
                if c is not None and np.ndim(c) == 2 and len(c) == len(xyz)
            ),
            None,
        )
        return PointCloud(
            xyz,
            rgb=colours,
            faces=None if faces is None or not len(faces) else np.asarray(faces, np.int64),
            meta=meta,
        )
    if library == "laspy" and hasattr(data, "header") and hasattr(data, "point_format"):
        dims = list(data.point_format.dimension_names)
        rgb = None
        if {"red", "green", "blue"} <= set(dims):
            rgb = np.c_[data.red, data.green, data.blue]
        skip = {"X", "Y", "Z", "red", "green", "blue", "classification"}
        fields = {d: np.asarray(data[d]) for d in dims if d not in skip and np.ndim(data[d]) == 1}
        return PointCloud(
            np.c_[np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)],
            rgb=rgb,
            labels=np.asarray(data.classification, dtype=np.int64),
            fields=fields,
            meta=meta,
        )
    return None


def _unit(v: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64).reshape(3)
    return a / np.linalg.norm(a)


@dataclass(frozen=True, eq=False)
class Plane:
    """A support plane with a right-handed orthonormal frame ``(e1, e2, normal)``.

    ``e1`` follows the largest extent of the fitted points, ``normal`` points toward the
    ``up`` side (out of the surface). Heights above the plane are ``(x - origin) . normal``;
    depth, as in the paper, is minus the height.

    Examples
    --------
    >>> p = Plane(origin=[0, 0, 1], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])
    >>> p.project([[2.0, 3.0, 0.5]])[2]
    array([-0.5])
    """

    origin: NDArray[np.float64]
    e1: NDArray[np.float64]
    e2: NDArray[np.float64]
    normal: NDArray[np.float64]
    rms: float = math.nan
    method: str = "given"
    n_points: int = 0

    #: The kind of support surface (see :mod:`microtopo.geometry`).
    kind: ClassVar[str] = "plane"

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        e1, e2, n = _unit(self.e1), _unit(self.e2), _unit(self.normal)
        if not (np.isfinite(origin).all() and np.isfinite(np.r_[e1, e2, n]).all()):
            raise InputError("plane origin and axes must be finite")
        if abs(e1 @ e2) > 1e-6 or abs(e1 @ n) > 1e-6 or np.dot(np.cross(e1, e2), n) < 1 - 1e-6:
            raise InputError(
                "plane axes must form a right-handed orthonormal frame (e1 x e2 = normal)"
            )
        for name, val in (("origin", origin), ("e1", e1), ("e2", e2), ("normal", n)):
            object.__setattr__(self, name, val)

    @property
    def rotation(self) -> NDArray[np.float64]:
        """The 3x3 matrix whose rows are ``e1, e2, normal`` (world -> plane frame)."""
        return np.stack([self.e1, self.e2, self.normal])

    def project(
        self, xyz: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Plane coordinates ``(u, v, height)`` of world points of shape (P, 3)."""
        local = (np.asarray(xyz, dtype=np.float64) - self.origin) @ self.rotation.T
        return local[:, 0], local[:, 1], local[:, 2]

    def to_world(self, u: ArrayLike, v: ArrayLike, height: ArrayLike = 0.0) -> NDArray[Any]:
        """World coordinates, shape (..., 3), of plane coordinates ``(u, v, height)``."""
        u_, v_, h_ = np.broadcast_arrays(
            np.asarray(u, float), np.asarray(v, float), np.asarray(height, float)
        )
        return (
            self.origin
            + u_[..., None] * self.e1
            + v_[..., None] * self.e2
            + h_[..., None] * self.normal
        )

    @property
    def frame(self) -> Plane:
        """The plane itself (every support surface has a ``frame``)."""
        return self

    def distortion(
        self, u: ArrayLike, v: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(area_scale, length_scale)`` of the map against the plane: both 1."""
        u_, _ = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return np.ones(u_.shape), np.ones(u_.shape)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (as stored in ``metadata.json``)."""
        return {
            "origin": self.origin.tolist(),
            "e1": self.e1.tolist(),
            "e2": self.e2.tolist(),
            "normal": self.normal.tolist(),
            "rms": None if math.isnan(self.rms) else self.rms,
            "method": self.method,
            "n_points": self.n_points,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Plane:
        """Inverse of :meth:`to_dict`."""
        rms = d.get("rms")
        return cls(
            d["origin"],
            d["e1"],
            d["e2"],
            d["normal"],
            rms=math.nan if rms is None else float(rms),
            method=str(d.get("method", "given")),
            n_points=int(d.get("n_points", 0)),
        )


@dataclass(frozen=True)
class GridSpec:
    """A raster grid in the plane frame.

    Pixel ``(row, col)`` covers ``u0 + col*res <= u < u0 + (col+1)*res`` and
    ``v0 - (row+1)*res < v <= v0 - row*res``: ``u0`` is the left edge, ``v0`` the top edge,
    and row 0 is at the top of the rendered image (``e2`` points up the image, ``e1`` right,
    the normal toward the viewer).
    """

    u0: float
    v0: float
    resolution: float
    rows: int
    cols: int

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (self.rows, self.cols)

    @property
    def size(self) -> int:
        """Number of pixels."""
        return self.rows * self.cols

    def pixel_of(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(row, col)`` of plane coordinates (may fall outside the grid)."""
        col = np.floor((np.asarray(u, float) - self.u0) / self.resolution).astype(np.int64)
        row = np.floor((self.v0 - np.asarray(v, float)) / self.resolution).astype(np.int64)
        return row, col

    def centre_of(
        self, row: ArrayLike, col: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Plane coordinates ``(u, v)`` of pixel centres."""
        u = self.u0 + (np.asarray(col, float) + 0.5) * self.resolution
        v = self.v0 - (np.asarray(row, float) + 0.5) * self.resolution
        return u, v

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (as stored in ``metadata.json``)."""
        return {
            "rows": self.rows,
            "cols": self.cols,
            "origin": [self.u0, self.v0],
            "origin_meaning": "plane (u, v) of the top-left corner of pixel (0, 0)",
            "resolution": self.resolution,
        }


@dataclass(frozen=True, eq=False)
class Raster:
    """Points aggregated onto a grid in the plane frame.

    Attributes
    ----------
    grid, plane
        Where the pixels are.
    depth : ndarray of shape (rows, cols)
        Aggregated depth (minus height above the plane); NaN where no point fell.
    count : ndarray of shape (rows, cols), int32
        Number of points per pixel; for a mesh rasterized by its faces
        (``mesh_mode="faces"``), the number of triangles covering the pixel centre (1 on a
        simple surface, more where the mesh folds over itself).
    rgb : ndarray of shape (rows, cols, 3), uint8, or None
        Mean colour per pixel (0 where empty).
    labels : ndarray of shape (rows, cols), int16, or None
        Majority label per pixel; ``-1`` where no labelled point fell.
    pixel_of_point : ndarray of shape (P,), int64
        Flat index ``row * cols + col`` of the pixel of every input point.
    aggregate : str
        How the depths of a pixel were combined (``"nearest"`` for faces: the z-buffer).
    mesh_mode : str
        ``"vertices"`` (points aggregated per pixel) or ``"faces"`` (triangles rasterized).
    support : Support or None
        The curved support surface the grid lies on (a
        :class:`~microtopo.geometry.Cylinder`, :class:`~microtopo.geometry.Quadric` or a
        patch mosaic); ``None`` for the plane. Grid coordinates ``(u, v)`` and the depth
        (minus ``h``) are then support coordinates and ``plane`` is ``support.frame``.
    """

    grid: GridSpec
    plane: Plane
    depth: NDArray[np.float64]
    count: NDArray[np.int32]
    pixel_of_point: NDArray[np.int64]
    aggregate: str = "mean"
    rgb: NDArray[np.uint8] | None = None
    labels: NDArray[np.int16] | None = None
    mesh_mode: str = "vertices"
    support: Support | None = None

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Pixels that received at least one point (or, for faces, one triangle)."""
        return self.count > 0

    @property
    def surface(self) -> Support:
        """The support surface: ``support``, else ``plane``."""
        return self.plane if self.support is None else self.support

    def pixel_to_world(
        self, row: ArrayLike, col: ArrayLike, depth: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """World coordinates, shape (..., 3), of pixel centres, on any support.

        With ``depth`` (e.g. ``self.depth[row, col]``), the point at that depth below the
        support (along its normal); without, the point on the support surface.

        Examples
        --------
        >>> import numpy as np
        >>> import microtopo
        >>> g = np.mgrid[0:10, 0:10].reshape(2, -1).T * 1.0
        >>> r = microtopo.rasterize(np.c_[g, np.full(100, 2.0)], resolution=1.0)
        >>> r.pixel_to_world(0, 0, r.depth[0, 0]).round(6).tolist()
        [0.0, 9.0, 2.0]
        """
        u, v = self.grid.centre_of(row, col)
        h = 0.0 if depth is None else -np.asarray(depth, dtype=np.float64)
        return np.asarray(self.surface.to_world(u, v, h), dtype=np.float64)

    def distortion(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Per-pixel ``(area_scale, length_scale)`` of the map against the support surface.

        Both are 1 for the plane and a cylinder (isometric unrollings); see
        :mod:`microtopo.geometry` for the definitions and the quadric's bound. NaN where the
        support has no surface (between the patches of a mosaic).
        """
        u, _ = self.grid.centre_of(0, np.arange(self.grid.cols))
        _, v = self.grid.centre_of(np.arange(self.grid.rows), 0)
        area = np.empty(self.grid.shape, dtype=np.float32)
        length = np.empty(self.grid.shape, dtype=np.float32)
        step = max(1, (1 << 20) // max(1, self.grid.cols))  # about a million pixels at once
        for r0 in range(0, self.grid.rows, step):
            a, s = self.surface.distortion(u[None, :], v[r0 : r0 + step, None])
            area[r0 : r0 + step], length[r0 : r0 + step] = a, s
        return area, length


@dataclass(frozen=True, eq=False)
class HeightMap:
    """A measured height map: one height per pixel of a regular grid (the instrument's).

    The form the metrology instruments write (confocal and focus-variation microscopes,
    interferometers, profilometers, AFMs; X3P, SUR, PLU, AL3D, DATX..., DEMs). Its grid is
    the raster: :func:`microtopo.extract` skips the projection and goes on from the depth
    map ``-heights`` (see ``DESIGN.md``, "Height maps").

    Parameters
    ----------
    heights : ndarray of shape (rows, cols)
        Heights, converted to float64, upward positive; row 0 is the top of the image
        (largest y), column 0 the left (smallest x). NaN = not measured.
    pixel_size : float
        Side of a (square) pixel, in ``units``.
    units : str, optional
        Length unit of the heights and the pixel size (``"um"``); ``None`` if unknown.
    meta : mapping, optional
        Reader details (``source``, ``format``, ``channel``, ``instrument``...).

    Examples
    --------
    >>> import numpy as np
    >>> hm = HeightMap(np.array([[0.0, 1.0], [np.nan, 2.0]]), pixel_size=0.5, units="um")
    >>> hm.shape, hm.n_measured
    ((2, 2), 3)
    >>> hm.to_cloud().xyz[:2].tolist()
    [[0.25, 0.75, 0.0], [0.75, 0.75, 1.0]]
    """

    heights: NDArray[np.float64]
    pixel_size: float
    units: str | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        raw = np.asarray(self.heights)
        if raw.dtype.kind not in "biuf":
            raise InputError(f"heights must be a numeric 2D array, got dtype {raw.dtype}")
        if raw.ndim != 2 or min(raw.shape) < 2:
            raise InputError(
                f"heights must be a 2D array of at least 2 x 2 pixels, got shape {raw.shape}"
            )
        heights = np.asarray(raw, dtype=np.float64)
        if np.isinf(heights).any():
            raise InputError(
                f"{int(np.isinf(heights).sum())} heights are infinite; mark non-measured "
                "pixels with NaN"
            )
        if not np.isfinite(heights).any():
            raise InputError("the height map has no measured pixel (all NaN)")
        size = float(self.pixel_size)
        if not (math.isfinite(size) and size > 0):
            raise InputError(f"pixel_size must be a finite length > 0, got {self.pixel_size!r}")
        object.__setattr__(self, "heights", heights)
        object.__setattr__(self, "pixel_size", size)
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.heights.shape[0]), int(self.heights.shape[1]))

    @property
    def measured(self) -> NDArray[np.bool_]:
        """Pixels that hold a measured height."""
        return np.isfinite(self.heights)

    @property
    def n_measured(self) -> int:
        """Number of measured pixels."""
        return int(self.measured.sum())

    def grid(self) -> GridSpec:
        """The grid of the pixels in the instrument's (x, y) frame: pixel ``(row, col)`` is
        centred on ``x = (col + 1/2) p``, ``y = (rows - row - 1/2) p``."""
        rows, cols = self.shape
        p = self.pixel_size
        return GridSpec(u0=0.0, v0=rows * p, resolution=p, rows=rows, cols=cols)

    def to_cloud(self) -> PointCloud:
        """The measured pixels as points at their centres (x, y, height), in raster order."""
        row, col = np.nonzero(self.measured)
        x, y = self.grid().centre_of(row, col)
        return PointCloud(np.c_[x, y, self.heights[row, col]], units=self.units, meta=self.meta)
