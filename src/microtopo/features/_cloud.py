"""The ``3d`` representation and the dense 3D descriptors as block features.

The paper's central comparison is against dense local 3D descriptors. microtopo computes
them on **the same blocks** as the 2D features: :func:`cloud_representation` keeps the
scan's points, expressed in the coordinates of the extraction's support (u, v along the
map, h along the support's normal; for a plane, its frame), in the raster order of their
pixels, with the grid, data mask and labels of the extraction. :func:`block_features`
then places the blocks exactly as for a map (same grid, same validity rule ``count > 0``,
same labels) and describes each with :class:`PFH`, :class:`FPFH`, :class:`SHOT` or
:class:`ShapeContext3D` (:mod:`microtopo.descriptors3d`):

- ``pooling="centre"`` (default): the descriptor of the point nearest to the block's
  centre in the map (u, v): one descriptor per block, so the cost grows with the number of
  blocks, not of points;
- ``pooling="mean"``: the mean of the descriptors of every point whose pixel lies in the
  block, accumulated chunk by chunk (memory bounded whatever the number of points).

A block whose descriptor is not finite (SHOT with fewer than 5 neighbours, a point
without normal) is skipped, like a block without data.

**Radii** are lengths in the cloud's unit. Defaults follow the grid's resolution (by
default the mean point spacing s, about one point per pixel): the feature radius holds
about :data:`FEATURE_NEIGHBOURS` = 50 points, ``sqrt(50 / pi) s`` = 3.99 s (0.28 mm on
the synthetic scans), the normal radius about :data:`NORMAL_NEIGHBOURS` = 20 points,
``sqrt(20 / 50)`` = 0.63 times the feature radius (PCL requires the normal radius to be
the smaller). Normals are estimated by local PCA and oriented toward the support's normal
(+h); the 3DSC azimuth is measured from the support's first axis e1 (+u) projected onto
each tangent plane (e2 where e1 is within 6 degrees of the normal). The radii used, in
cloud units and pixels, the expected and the measured neighbour counts are stored in
``BlockFeatures.params["descriptors3d"]``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..types import GridSpec, as_cloud
from ._base import ChannelBlocks, Feature, check_float

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

    from ..descriptors3d import PointSet
    from ..topography import TopographyMaps
    from ..types import PointCloud

log = logging.getLogger("microtopo")

__all__ = [
    "CLOUD_REPRESENTATION",
    "FEATURE_NEIGHBOURS",
    "FPFH",
    "NORMAL_NEIGHBOURS",
    "PFH",
    "POOLINGS",
    "SHOT",
    "CloudRepresentation",
    "Descriptor3D",
    "ShapeContext3D",
    "cloud_columns",
    "cloud_representation",
]

#: Name of the representation of the points themselves.
CLOUD_REPRESENTATION = "3d"
#: Its one channel (the prefix of the feature names).
CLOUD_CHANNEL = "cloud"
#: Points the default feature radius holds at one point per pixel.
FEATURE_NEIGHBOURS = 50
#: Points the default normal radius holds at one point per pixel.
NORMAL_NEIGHBOURS = 20
#: How a block's descriptor is formed (see the module docstring).
POOLINGS = ("centre", "mean")


@dataclass(frozen=True, eq=False)
class CloudRepresentation:
    """The ``3d`` representation: the points of a scan on the grid of its extraction.

    Parameters
    ----------
    points : ndarray of shape (P, 3)
        Support coordinates (u, v, h) of the points, in the raster order of their pixels.
    pixel : ndarray of shape (P,), int64
        Flat pixel index of every point (ascending).
    grid : GridSpec
    data : ndarray of bool, shape (rows, cols)
        Pixels with data (``count > 0``): the block validity mask of every representation.
    labels : ndarray of int16, shape (rows, cols), optional
    units : str, optional

    Build it with :func:`cloud_representation`.
    """

    points: NDArray[np.float64]
    pixel: NDArray[np.int64]
    grid: GridSpec
    data: NDArray[np.bool_]
    labels: NDArray[np.int16] | None = None
    units: str | None = None
    _pointsets: dict[float, PointSet] = field(default_factory=dict, init=False, repr=False)

    name: ClassVar[str] = CLOUD_REPRESENTATION
    channel_names: ClassVar[tuple[str, ...]] = (CLOUD_CHANNEL,)

    def __post_init__(self) -> None:
        if self.points.ndim != 2 or self.points.shape[1] != 3 or not len(self.points):
            raise InputError(f"points must have shape (P, 3), P > 0, got {self.points.shape}")
        if self.pixel.shape != (self.points.shape[0],):
            raise InputError("give one pixel per point")
        if self.data.shape != self.grid.shape:
            raise InputError(f"data mask has shape {self.data.shape}, the grid {self.grid.shape}")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return self.grid.shape

    @property
    def data_mask(self) -> NDArray[np.bool_]:
        """Pixels with data."""
        return self.data

    @cached_property
    def map_tree(self) -> cKDTree:
        """k-d tree of the points' map coordinates (u, v)."""
        from scipy.spatial import cKDTree

        return cKDTree(self.points[:, :2])

    def pointset(self, normal_radius: float) -> PointSet:
        """The points as a :class:`~microtopo.descriptors3d.PointSet` whose normals (radius
        ``normal_radius``) face +h; one per normal radius, kept with their normals."""
        from ..descriptors3d import PointSet

        if normal_radius not in self._pointsets:
            self._pointsets[normal_radius] = PointSet(self.points, normal_radius=normal_radius)
        return self._pointsets[normal_radius]

    def nearest(self, centres: NDArray[np.float64]) -> NDArray[np.int64]:
        """Index of the point nearest (in the map) to every (u, v) of ``centres``."""
        if not len(centres):
            return np.empty(0, dtype=np.int64)
        _, idx = self.map_tree.query(centres, k=1, workers=-1)
        return np.asarray(idx, dtype=np.int64)


def cloud_representation(
    cloud: PointCloud | ArrayLike, maps: TopographyMaps
) -> CloudRepresentation:
    """The ``3d`` representation of ``cloud``, on the grid of its extraction ``maps``.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
        The points ``maps`` was extracted from (the same points, in the same order).
    maps : TopographyMaps
        Its extraction (:func:`microtopo.extract`); any support but a patch mosaic.

    Returns
    -------
    CloudRepresentation
        The points in support coordinates (a copy; the input is not modified).

    Examples
    --------
    >>> import numpy as np
    >>> import microtopo
    >>> g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
    >>> pts = np.c_[g, 0.01 * np.sin(g[:, 0] * 3)]
    >>> maps = microtopo.extract(pts, resolution=0.1, sigma=0.6)
    >>> rep = cloud_representation(pts, maps)
    >>> rep.name, len(rep), bool(np.all(np.diff(rep.pixel) >= 0))
    ('3d', 3600, True)
    """
    from ..geometry import PatchMosaic

    c = as_cloud(cloud)
    raster = maps.raster
    pix = raster.pixel_of_point
    if len(c) != pix.shape[0]:
        raise InputError(
            f"the cloud has {len(c)} points but the maps were extracted from {pix.shape[0]}; "
            "give the cloud the maps come from"
        )
    surface = raster.surface
    if isinstance(surface, PatchMosaic):
        raise InputError(
            "the 3d representation needs one support surface (plane, cylinder or quadric), "
            "not a patch mosaic; extract without --patches"
        )
    u, v, h = surface.project(c.xyz)
    order = np.argsort(pix, kind="stable")
    points = np.ascontiguousarray(np.column_stack([u, v, h])[order])
    return CloudRepresentation(
        points=points,
        pixel=np.ascontiguousarray(pix[order]),
        grid=maps.grid,
        data=np.asarray(maps.count) > 0,
        labels=raster.labels,
        units=maps.units,
    )


def _optional_length(name: str, value: float | None) -> float | None:
    return None if value is None else check_float(name, value)


@dataclass(frozen=True)
class Descriptor3D(Feature):
    """A dense 3D descriptor as a block feature of the ``3d`` representation.

    Parameters
    ----------
    radius : float, optional
        Support radius, cloud units (default: about :data:`FEATURE_NEIGHBOURS` points at
        one point per pixel, ``sqrt(50 / pi)`` pixels).
    normal_radius : float, optional
        Radius of the normal estimation, cloud units (default ``sqrt(20 / 50)`` x the
        radius); smaller than the radius.
    pooling : {"centre", "mean"}
        The descriptor of the point nearest to the block centre, or the mean over the
        block's points.
    """

    radius: float | None = None
    normal_radius: float | None = None
    pooling: str = "centre"

    #: The :mod:`microtopo.descriptors3d` name.
    descriptor: ClassVar[str] = ""

    def __post_init__(self) -> None:
        r = _optional_length("radius", self.radius)
        rn = _optional_length("normal_radius", self.normal_radius)
        if r is not None and rn is not None and not rn < r:
            raise InputError(
                f"normal_radius ({rn:g}) must be smaller than radius ({r:g}): the normals "
                "describe the surface below the scale of the descriptor"
            )
        if self.pooling not in POOLINGS:
            raise InputError(f"pooling must be one of {', '.join(POOLINGS)}, got {self.pooling!r}")

    def check(self, block_px: int, representation: str) -> None:
        if representation != CLOUD_REPRESENTATION:
            raise InputError(
                f"{self.name} is a dense 3D descriptor of the points: use it on representation "
                f"'{CLOUD_REPRESENTATION}' (method {CLOUD_REPRESENTATION}:{self.name}), not "
                f"{representation!r}"
            )

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        raise InputError(f"{self.name} describes points, not map blocks")  # check() refuses

    def radii(self, resolution: float) -> tuple[float, float]:
        """The (feature, normal) radii used on a grid of ``resolution``."""
        r = (
            math.sqrt(FEATURE_NEIGHBOURS / math.pi) * resolution
            if self.radius is None
            else float(self.radius)
        )
        rn = (
            math.sqrt(NORMAL_NEIGHBOURS / FEATURE_NEIGHBOURS) * r
            if self.normal_radius is None
            else float(self.normal_radius)
        )
        if not rn < r:
            raise InputError(
                f"normal_radius ({rn:g}) must be smaller than radius ({r:g}); give a larger "
                "radius or a smaller normal_radius"
            )
        return r, rn

    def options(self, radius: float) -> dict[str, Any]:
        """Extra arguments of :func:`~microtopo.descriptors3d.describe`."""
        return {}

    def value_names(self) -> list[str]:
        raise NotImplementedError


@dataclass(frozen=True)
class PFH(Descriptor3D):
    """Point Feature Histogram, 125 values (:func:`microtopo.descriptors3d.pfh`).

    Examples
    --------
    >>> PFH().n_values, PFH().value_names()[62]
    (125, 'pfh[62]')
    """

    name: ClassVar[str] = "pfh"
    descriptor: ClassVar[str] = "pfh"

    def value_names(self) -> list[str]:
        return [f"pfh[{i}]" for i in range(125)]


@dataclass(frozen=True)
class FPFH(Descriptor3D):
    """Fast Point Feature Histogram, 33 values, PCL's semantics
    (:func:`microtopo.descriptors3d.fpfh`).

    Examples
    --------
    >>> names = FPFH().value_names()
    >>> len(names), names[5], names[16]
    (33, 'fpfh[f1,5]', 'fpfh[f2,5]')
    """

    name: ClassVar[str] = "fpfh"
    descriptor: ClassVar[str] = "fpfh"

    def value_names(self) -> list[str]:
        return [f"fpfh[f{k + 1},{b}]" for k in range(3) for b in range(11)]


@dataclass(frozen=True)
class SHOT(Descriptor3D):
    """SHOT, 352 values (:func:`microtopo.descriptors3d.shot`), frame radius = radius.

    Examples
    --------
    >>> SHOT().n_values, SHOT().value_names()[-1]
    (352, 'shot[31,10]')
    """

    name: ClassVar[str] = "shot"
    descriptor: ClassVar[str] = "shot"

    def value_names(self) -> list[str]:
        return [f"shot[{v},{s}]" for v in range(32) for s in range(11)]


@dataclass(frozen=True)
class ShapeContext3D(Descriptor3D):
    """3D Shape Context, 1980 values (:func:`microtopo.descriptors3d.shape_context`).

    Parameters
    ----------
    min_radius, density_radius : float, optional
        Cloud units; default radius / 10 and radius / 2.

    Examples
    --------
    >>> sc = ShapeContext3D()
    >>> sc.n_values, sc.value_names()[0], sc.value_names()[-1]
    (1980, '3dsc[0,0,0]', '3dsc[11,10,14]')
    """

    min_radius: float | None = None
    density_radius: float | None = None

    name: ClassVar[str] = "3dsc"
    descriptor: ClassVar[str] = "3dsc"

    def __post_init__(self) -> None:
        super().__post_init__()
        _optional_length("min_radius", self.min_radius)
        _optional_length("density_radius", self.density_radius)

    def options(self, radius: float) -> dict[str, Any]:
        return {"min_radius": self.min_radius, "density_radius": self.density_radius}

    def value_names(self) -> list[str]:
        return [f"3dsc[{az},{el},{ra}]" for az in range(12) for el in range(11) for ra in range(15)]


def _block_members(
    rep: CloudRepresentation, origins: NDArray[np.int64], size: int, stride: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The points inside the blocks and the block(s) of each (-1: none), shape (n, m)."""
    cols = rep.grid.cols
    row, col = np.divmod(rep.pixel, cols)
    n_r = (rep.grid.rows - size) // stride + 1
    n_c = (cols - size) // stride + 1
    table = np.full((n_r, n_c), -1, dtype=np.int64)
    table[origins[:, 0] // stride, origins[:, 1] // stride] = np.arange(origins.shape[0])
    reach = -(-size // stride)  # blocks covering one pixel, per axis
    slots = []
    for dr in range(reach):
        br = row // stride - dr
        ok_r = (br >= 0) & (br < n_r) & (row < br * stride + size)
        for dc in range(reach):
            bc = col // stride - dc
            ok = ok_r & (bc >= 0) & (bc < n_c) & (col < bc * stride + size)
            slot = np.full(row.shape, -1, dtype=np.int64)
            slot[ok] = table[br[ok], bc[ok]]
            slots.append(slot)
    groups = np.column_stack(slots)
    inside = np.flatnonzero((groups >= 0).any(axis=1))
    return inside, np.ascontiguousarray(groups[inside])


def cloud_columns(
    rep: CloudRepresentation,
    features: Sequence[Descriptor3D],
    origins: NDArray[np.int64],
    size: int,
    stride: int,
    centres: NDArray[np.float64],
) -> tuple[NDArray[np.float64], list[str], dict[str, Any]]:
    """The descriptor columns of the blocks ``origins`` (rows may be NaN), their names, and
    the radii used and neighbour counts (for ``BlockFeatures.params``)."""
    from ..descriptors3d import describe

    res = rep.grid.resolution
    columns: list[NDArray[np.float64]] = []
    names: list[str] = []
    info: dict[str, Any] = {}
    n = origins.shape[0]
    query: NDArray[np.int64] | None = None
    members: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None
    for f in features:
        r, rn = f.radii(res)
        ps = rep.pointset(rn)
        described = 0
        if not n:
            columns.append(np.empty((0, f.n_values)))
        elif f.pooling == "centre":
            if query is None:
                query = rep.nearest(centres)
            described = n
            columns.append(describe(ps, f.descriptor, radius=r, indices=query, **f.options(r)))
        else:
            if members is None:
                members = _block_members(rep, origins, size, stride)
            idx, groups = members
            described = int(idx.shape[0])
            columns.append(
                describe(
                    ps,
                    f.descriptor,
                    radius=r,
                    indices=idx,
                    groups=groups,
                    n_groups=n,
                    **f.options(r),
                )
            )
        names += [f"{CLOUD_CHANNEL}:{v}" for v in f.value_names()]
        info[f.name] = {
            "radius": r,
            "normal_radius": rn,
            "radius_px": r / res,
            "normal_radius_px": rn / res,
            "expected_neighbours": math.pi * (r / res) ** 2,
            "mean_neighbours": ps.mean_neighbours(r),
            "pooling": f.pooling,
            "described_points": described,
        }
        log.info(
            "%s: radius %.4g (%.2f px, %.1f neighbours on average), normal radius %.4g, %s",
            f.name,
            r,
            r / res,
            info[f.name]["mean_neighbours"],
            rn,
            f.pooling,
        )
    X = np.concatenate(columns, axis=1) if columns else np.empty((n, 0))
    return np.ascontiguousarray(X), names, info
