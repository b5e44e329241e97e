"""Maps of a curved surface patch by patch, and their mosaic.

:func:`extract_patches` splits a cloud into quasi-planar patches
(:func:`~microtopo.geometry.split_patches`), orients them consistently
(:func:`~microtopo.geometry.orient_patches`), runs :func:`~microtopo.extract` on each with
its own support (a plane by default; a cylinder or quadric per patch on request) at one
common resolution, sigma and log floor, and places the maps side by side in one mosaic
(:func:`~microtopo.geometry.mosaic_layout`). The mosaic is an ordinary
:class:`~microtopo.TopographyMaps` -- written per the output contract, with per-point
values covering every point -- whose raster's support is the
:class:`~microtopo.geometry.PatchMosaic`, so each mosaic pixel still knows its 3D position
(``mosaic.raster.pixel_to_world``). The per-patch maps are views into the mosaic.

Each patch is smoothed on its own: the Gaussian does not reach across patch borders, so
within about 3 sigma of a border the smoothed surface is estimated from one side only,
as at the border of any scan.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..types import (
    LABEL_NONE,
    Aggregate,
    GaussianMethod,
    GridSpec,
    MeshMode,
    PlaneMethod,
    PointCloud,
    Raster,
    SpacingMethod,
    SupportKind,
    as_cloud,
    crs_of,
)
from ._maps import DERIVED_MAPS, MAP_DTYPE, TopographyMaps, extract_with
from ._options import MIN_COVERAGE, ExtractOptions, spacing_source

if TYPE_CHECKING:
    from ..geometry import PatchMosaic, Support
    from ..outputs.maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["PatchMaps", "extract_patches"]


@dataclass(frozen=True, eq=False)
class PatchMaps:
    """The maps of every patch and their mosaic (see the module docstring).

    Attributes
    ----------
    mosaic : TopographyMaps
        Every patch's maps in one layout; ``mosaic.raster.support`` is the
        :class:`~microtopo.geometry.PatchMosaic` and ``mosaic.raster.pixel_of_point`` the
        mosaic pixel of every input point.
    patches : tuple of TopographyMaps
        The maps of each patch on its own grid and support (views into the mosaic).
    indices : tuple of ndarray of int64
        The input points of each patch (a partition of the points).
    split : dict
        How the patches were made (the split parameters, or ``"given"``).
    """

    mosaic: TopographyMaps
    patches: tuple[TopographyMaps, ...]
    indices: tuple[NDArray[np.int64], ...]
    split: dict[str, Any]

    @property
    def n_patches(self) -> int:
        """Number of patches."""
        return len(self.patches)

    @property
    def layout(self) -> PatchMosaic:
        """The mosaic layout (the mosaic raster's support)."""
        return self.mosaic.raster.support  # type: ignore[return-value]

    @property
    def n_points(self) -> int:
        """Number of input points."""
        return self.mosaic.n_points

    def patch_of_point(self) -> NDArray[np.int32]:
        """The patch of every input point, shape (P,)."""
        out = np.empty(self.n_points, dtype=np.int32)
        for p, idx in enumerate(self.indices):
            out[idx] = p
        return out

    def at_points(
        self, names: Sequence[str] = ("topography", "valleys", "peaks")
    ) -> dict[str, NDArray[Any]]:
        """Per-point values of maps for every input point (each from its patch).

        Examples
        --------
        >>> import numpy as np
        >>> t, x = np.meshgrid(np.linspace(-1.2, 1.2, 160), np.linspace(0, 40, 100))
        >>> xyz = np.c_[x.ravel(), 50 * np.sin(t.ravel()), 50 * np.cos(t.ravel())]
        >>> pm = extract_patches(xyz, min_points=3000, resolution=0.5, sigma=2.0)
        >>> pm.n_patches, pm.at_points()["valleys"].shape
        (4, (16000,))
        """
        return self.mosaic.at_points(names)

    def metadata(self) -> dict[str, Any]:
        """``metadata.json``: the mosaic's, with ``patches`` (the split) added."""
        meta = self.mosaic.metadata()
        meta["patches"] = {"n_patches": self.n_patches, **self.split}
        return meta

    def save(
        self,
        outdir: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        cloud: PointCloud | None = None,
        figure: bool = False,
        points_format: str = "ply",
        extra_metadata: Mapping[str, Any] | None = None,
        outputs: OutputOptions | None = None,
        quiet: bool = True,
    ) -> Path:
        """Write the mosaic per the output contract, plus ``patch_id.tif`` and, per point,
        the ``patch`` field (see :func:`microtopo.outputs.write_maps`)."""
        from ..outputs.maps import write_maps

        if cloud is not None:
            cloud = PointCloud(
                cloud.xyz,
                rgb=cloud.rgb,
                labels=cloud.labels,
                normals=cloud.normals,
                fields={**cloud.fields, "patch": self.patch_of_point()},
                units=cloud.units,
                meta=cloud.meta,
                faces=cloud.faces,
                texcoords=cloud.texcoords,
            )
        return write_maps(
            self.mosaic,
            outdir,
            overwrite=overwrite,
            cloud=cloud,
            figure=figure,
            points_format=points_format,
            extra_metadata={
                **(extra_metadata or {}),
                "patches": {"n_patches": self.n_patches, **self.split},
            },
            extra_maps={"patch_id": self.layout.patch_id},
            outputs=outputs,
            quiet=quiet,
        )


def _partition(patches: Sequence[ArrayLike], n: int) -> list[NDArray[np.int64]]:
    parts = [np.sort(np.asarray(p, dtype=np.int64).ravel()) for p in patches]
    seen = np.zeros(n, dtype=np.int64)
    for p in parts:
        if p.size and (p[0] < 0 or p[-1] >= n):
            raise InputError(f"patch indices must lie in [0, {n}); got {p[0]}..{p[-1]}")
        np.add.at(seen, p, 1)
    if not (seen == 1).all():
        raise InputError(
            f"patches must partition the points: {int((seen == 0).sum())} points are in no "
            f"patch and {int((seen > 1).sum())} in several"
        )
    return parts


def extract_patches(
    cloud: PointCloud | ArrayLike,
    *,
    patches: str | Sequence[ArrayLike] = "auto",
    max_rms: float | None = None,
    max_normal_spread_deg: float | None = None,
    min_points: int | None = None,
    support: str | Support | None = "plane",
    resolution: float | SpacingMethod | None = None,
    sigma: float | None = None,
    window: float | None = None,
    aggregate: Aggregate = "mean",
    up: ArrayLike | None = None,
    plane_method: PlaneMethod = "lstsq",
    gaussian_method: GaussianMethod = "auto",
    log_floor: float | None = None,
    min_coverage: float = MIN_COVERAGE,
    progress: Callable[[str], None] | None = None,
    mesh_mode: MeshMode | None = None,
    gap: int = 4,
) -> PatchMaps:
    """Topography maps of a curved surface, patch by patch, mosaicked.

    Parameters
    ----------
    cloud : PointCloud or ndarray of shape (P, 3)
    patches : "auto" or sequence of index arrays
        ``"auto"``: :func:`~microtopo.geometry.split_patches` with ``max_rms``,
        ``max_normal_spread_deg`` (default 15 degrees) and ``min_points`` (default 2000);
        else the point indices of each patch (a partition of the points).
    support : {"plane", "cylinder", "quadric"}
        The support of every patch (default: its own plane).
    resolution, sigma, window, aggregate, plane_method, gaussian_method, log_floor, \
min_coverage, progress, mesh_mode
        As for :func:`~microtopo.extract`, the same for every patch. A resolution left to
        be estimated is the median of the patches' estimates.
    up : 3-vector, optional
        Orients the patches (see :func:`~microtopo.geometry.orient_patches`).
    gap : int
        Empty pixels between patches in the mosaic.

    Returns
    -------
    PatchMaps
    """
    options = ExtractOptions(
        resolution=resolution,
        sigma=sigma,
        window=window,
        aggregate=aggregate,
        up=cast(Any, up),
        plane_method=plane_method,
        gaussian_method=gaussian_method,
        log_floor=log_floor,
        min_coverage=min_coverage,
        mesh_mode=mesh_mode,
        support=cast(SupportKind, support or "plane"),
    )
    return patches_with(
        cloud,
        options,
        patches=patches,
        max_rms=max_rms,
        max_normal_spread_deg=max_normal_spread_deg,
        min_points=min_points,
        progress=progress,
        gap=gap,
    )


def patches_with(
    cloud: PointCloud | ArrayLike,
    options: ExtractOptions,
    *,
    patches: str | Sequence[ArrayLike] = "auto",
    max_rms: float | None = None,
    max_normal_spread_deg: float | None = None,
    min_points: int | None = None,
    progress: Callable[[str], None] | None = None,
    gap: int = 4,
) -> PatchMaps:
    """:func:`extract_patches` with the extraction's options as an :class:`ExtractOptions`
    (``options.support`` is every patch's support, ``options.up`` orients the patches)."""
    from ..geometry import (
        DEFAULT_MAX_NORMAL_SPREAD_DEG,
        DEFAULT_MIN_POINTS,
        PatchMosaic,
        fit_plane,
        mosaic_layout,
        orient_patches,
        split_patches,
        sub_cloud,
    )
    from ..raster import estimate_spacing

    t0 = time.perf_counter()
    cloud = as_cloud(cloud)
    n = len(cloud)
    step = progress or (lambda _stage: None)
    if isinstance(patches, str):
        if patches != "auto":
            raise InputError(f"patches must be 'auto' or a list of index arrays, got {patches!r}")
        spread = (
            DEFAULT_MAX_NORMAL_SPREAD_DEG
            if max_normal_spread_deg is None
            else (max_normal_spread_deg)
        )
        smallest = DEFAULT_MIN_POINTS if min_points is None else int(min_points)
        step("splitting into patches")
        parts = split_patches(
            cloud, max_rms=max_rms, max_normal_spread_deg=spread, min_points=smallest
        )
        split: dict[str, Any] = {
            "method": "recursive bisection along the largest extent",
            "max_rms": max_rms,
            "max_normal_spread_deg": spread,
            "min_points": smallest,
        }
    else:
        parts = _partition(patches, n)
        split = {"method": "given"}
    log.info("%d patches", len(parts))
    up = None if options.up is None else np.asarray(options.up)
    normals = orient_patches(cloud, parts, up=up)
    clouds = [sub_cloud(cloud, idx) for idx in parts]
    resolution_source = "given"
    if not isinstance(options.resolution, float):
        how = options.resolution or "mean"
        step("estimating the point spacing")
        estimates = [
            estimate_spacing(c, plane=fit_plane(c, up=nrm), method=how)
            for c, nrm in zip(clouds, normals, strict=True)
        ]
        options = replace(options, resolution=float(np.median(estimates)))
        resolution_source = f"median over the patches of the {spacing_source(how)}"
    assert isinstance(options.resolution, float)
    res = options.resolution
    maps: list[TopographyMaps] = []
    for p, (sub, nrm) in enumerate(zip(clouds, normals, strict=True)):
        step(f"patch {p + 1} of {len(parts)}")
        try:
            maps.append(extract_with(sub, replace(options, up=cast(Any, tuple(map(float, nrm))))))
        except InputError as exc:
            raise InputError(f"patch {p} ({len(sub)} points): {exc}") from None
    (rows, cols), offsets = mosaic_layout([m.grid.shape for m in maps], gap=gap)
    grid = GridSpec(u0=0.0, v0=0.0, resolution=res, rows=rows, cols=cols)
    mosaic = _mosaic(maps, parts, offsets, grid, n)
    layout = PatchMosaic(
        grid=grid,
        patch_id=mosaic.pop("patch_id"),
        offsets=tuple(offsets),
        grids=tuple(m.grid for m in maps),
        supports=tuple(m.raster.surface for m in maps),
        n_points=tuple(len(idx) for idx in parts),
    )
    first = maps[0]
    raster = Raster(
        grid=grid,
        plane=layout.frame,
        depth=mosaic.pop("depth"),
        count=mosaic.pop("count"),
        pixel_of_point=mosaic.pop("pixel_of_point"),
        aggregate=first.raster.aggregate,
        rgb=mosaic.pop("rgb", None),
        labels=mosaic.pop("labels", None),
        mesh_mode=first.raster.mesh_mode,
        support=layout,
    )
    timings = {"total": time.perf_counter() - t0}
    whole = TopographyMaps(
        raster=raster,
        sigma=first.sigma,
        log_floor=first.log_floor,
        gaussian_method=first.gaussian_method,
        min_coverage=options.min_coverage,
        resolution_source=resolution_source,
        units=cloud.units,
        source=cloud.meta.get("source"),
        timings=timings,
        crs=crs_of(cloud.meta),
        **mosaic,
    )
    views = tuple(_view(whole, m, off) for m, off in zip(maps, offsets, strict=True))
    return PatchMaps(mosaic=whole, patches=views, indices=tuple(parts), split=split)


def _mosaic(
    maps: list[TopographyMaps],
    parts: list[NDArray[np.int64]],
    offsets: list[tuple[int, int]],
    grid: GridSpec,
    n: int,
) -> dict[str, Any]:
    """The mosaic arrays (maps, depth, count, rgb, labels, patch_id, pixel_of_point)."""
    shape = grid.shape
    out: dict[str, Any] = {name: np.full(shape, np.nan, dtype=MAP_DTYPE) for name in DERIVED_MAPS}
    out["depth"] = np.full(shape, np.nan)
    out["count"] = np.zeros(shape, dtype=np.int32)
    out["patch_id"] = np.full(shape, -1, dtype=np.int32)
    if maps[0].raster.rgb is not None:
        out["rgb"] = np.zeros((*shape, 3), dtype=np.uint8)
    if maps[0].raster.labels is not None:
        out["labels"] = np.full(shape, LABEL_NONE, dtype=np.int16)
    pix = np.empty(n, dtype=np.int64)
    for p, (m, idx, (r0, c0)) in enumerate(zip(maps, parts, offsets, strict=True)):
        r, c = m.grid.shape
        win = (slice(r0, r0 + r), slice(c0, c0 + c))
        for name in DERIVED_MAPS:
            out[name][win] = getattr(m, name)
        out["depth"][win] = m.depth
        out["count"][win] = m.count
        out["patch_id"][win] = p
        if "rgb" in out and m.raster.rgb is not None:
            out["rgb"][win] = m.raster.rgb
        if "labels" in out and m.raster.labels is not None:
            out["labels"][win] = m.raster.labels
        row, col = np.divmod(m.raster.pixel_of_point, c)
        pix[idx] = (row + r0) * grid.cols + (col + c0)
    out["pixel_of_point"] = pix
    return out


def _view(whole: TopographyMaps, m: TopographyMaps, offset: tuple[int, int]) -> TopographyMaps:
    """Patch maps whose arrays are views of the mosaic (so memory is not held twice)."""
    import dataclasses

    r0, c0 = offset
    r, c = m.grid.shape
    win = (slice(r0, r0 + r), slice(c0, c0 + c))
    big = whole.raster
    raster = dataclasses.replace(
        m.raster,
        depth=big.depth[win],
        count=big.count[win],
        rgb=None if big.rgb is None else big.rgb[win],
        labels=None if big.labels is None else big.labels[win],
    )
    arrays = {name: getattr(whole, name)[win] for name in DERIVED_MAPS}
    return dataclasses.replace(m, raster=raster, **arrays)
