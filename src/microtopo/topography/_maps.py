"""Topography maps and enhanced topography maps (ETM) from a point cloud."""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._jit import in_bands
from .._version import __version__
from ..errors import InputError
from ..geometry import Support, is_curved
from ..types import (
    Aggregate,
    GaussianMethod,
    GridSpec,
    HeightMap,
    MeshMode,
    Plane,
    PlaneMethod,
    PointCloud,
    Raster,
    SpacingMethod,
    as_cloud,
    crs_of,
)
from . import _kernels
from ._gaussian import filter_into
from ._options import (
    DEFAULT_WINDOW_PX,
    MIN_COVERAGE,
    WINDOW_SIGMAS,
    ExtractOptions,
    Parameters,
    resolve,
    spacing_source,
    split_support,
)

if TYPE_CHECKING:
    from ..outputs.maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["DEFAULT_WINDOW_PX", "MAP_NAMES", "TopographyMaps", "extract", "maps_from_raster"]

#: The median coverage is taken over every ``size // COVERAGE_SAMPLE``-th pixel (flat index)
#: that has data: a fixed sample of the grid, which tiled and streamed extractions
#: (:mod:`microtopo.scale`) collect tile by tile and so reproduce exactly.
COVERAGE_SAMPLE = 200_000

#: Storage type of the derived maps (computation is in float64).
MAP_DTYPE = np.float32
#: The maps an extraction derives from the depth map (stored as MAP_DTYPE); those that
#: depend on sigma, so also the stacks of a multi-scale extraction, the maps a patch
#: mosaic assembles and the maps an out-of-core tile computes.
DERIVED_MAPS: tuple[str, ...] = (
    "smoothed",
    "topography",
    "valleys",
    "peaks",
    "valleys_smoothed",
    "peaks_smoothed",
    "coverage",
)

#: The float maps of a :class:`TopographyMaps`, in the order they are written.
MAP_NAMES: tuple[str, ...] = (
    "depth",
    "smoothed",
    "topography",
    "valleys",
    "peaks",
    "valleys_raw",
    "peaks_raw",
    "valleys_smoothed",
    "peaks_smoothed",
    "coverage",
)


class RasterView:
    """Shortcuts to the grid, plane, depth and count of ``self.raster``, for maps built on one
    raster."""

    raster: Raster

    @property
    def grid(self) -> GridSpec:
        """The pixel grid."""
        return self.raster.grid

    @property
    def plane(self) -> Plane:
        """The support plane (``support.frame`` on a curved support)."""
        return self.raster.plane

    @property
    def resolution(self) -> float:
        """Pixel size in the cloud's unit."""
        return self.raster.grid.resolution

    @property
    def depth(self) -> NDArray[np.float64]:
        """Depth map D (the raster's; the same at every scale)."""
        return self.raster.depth

    @property
    def count(self) -> NDArray[np.int32]:
        """Number of points per pixel."""
        return self.raster.count

    @property
    def n_points(self) -> int:
        """Number of input points."""
        return int(self.raster.pixel_of_point.shape[0])


@dataclass(frozen=True, eq=False)
class TopographyMaps(RasterView):
    """The maps of one extraction, on the grid of ``raster``.

    Every map is an ndarray of shape (rows, cols), NaN where there is no data; ``depth`` is
    float64, the derived maps are float32 (computed in float64, stored as the TIFFs are);
    row 0 is the top of the image (see :class:`~microtopo.GridSpec`). With D the depth
    map, G the Gaussian and M the mask of pixels with points:

    - ``depth`` D, ``count`` (points per pixel), ``rgb`` and ``labels`` come from ``raster``;
    - ``smoothed`` D^ = G*(D M) / G*M, the global shape (normalised convolution);
    - ``topography`` T = D - D^ (positive = below the smoothed surface, a valley);
    - ``valleys_raw`` Tv = max(T, 0), ``peaks_raw`` Tp = max(-T, 0);
    - ``valleys_smoothed`` = G*(Tv M) / G*M, likewise ``peaks_smoothed``;
    - ``valleys`` Ev = log(max(valleys_smoothed, log_floor)), ``peaks`` Ep likewise: the
      enhanced topography maps;
    - ``coverage`` G*M: the fraction of the Gaussian's mass that fell on pixels with data.

    D, T, Tv and Tp exist where points fell; the smoothed maps (D^, Ev, Ep, ...) also exist
    in empty pixels whose coverage is at least ``min_coverage`` times the median coverage
    of the pixels with data (small holes inside the data: the typical coverage is below 1
    wherever the sampling leaves empty pixels between points).
    """

    raster: Raster
    smoothed: NDArray[np.float32]
    topography: NDArray[np.float32]
    valleys_smoothed: NDArray[np.float32]
    peaks_smoothed: NDArray[np.float32]
    valleys: NDArray[np.float32]
    peaks: NDArray[np.float32]
    coverage: NDArray[np.float32]
    sigma: float
    log_floor: float
    gaussian_method: str
    min_coverage: float
    resolution_source: str = "given"
    units: str | None = None
    source: str | None = None
    timings: dict[str, float] = field(default_factory=dict)
    #: The input's coordinate reference system (:func:`~microtopo.types.crs_of`), or None.
    crs: dict[str, Any] | None = None
    #: For a height map: its pixel size, reader details and levelling plane (else None).
    height_map: dict[str, Any] | None = None

    @property
    def sigma_px(self) -> float:
        """Gaussian standard deviation in pixels."""
        return self.sigma / self.resolution

    def __repr__(self) -> str:
        unit = self.units or "units"
        rows, cols = self.depth.shape
        filled = float((self.count > 0).mean()) if self.count.size else 0.0
        return (
            f"TopographyMaps({rows} x {cols} px at {self.resolution:.4g} {unit}, sigma "
            f"{self.sigma:.4g} {unit} ({self.sigma_px:.3g} px, W = {self.window_px:.3g} px), "
            f"{self.n_points:,} points, {100 * filled:.0f}% of pixels with data)"
        )

    def _repr_html_(self) -> str:
        """A notebook's view: the summary and a thumbnail of the enhanced valleys."""
        import base64
        import html
        import io

        from ..viz import write_map_png

        buf = io.BytesIO()
        write_map_png(buf, "valleys", self.valleys, max_side=256)
        data = base64.b64encode(buf.getvalue()).decode("ascii")
        return (
            f"<div><code>{html.escape(repr(self))}</code><br>"
            f'<img src="data:image/png;base64,{data}" alt="enhanced valleys Ev"></div>'
        )

    def to_xarray(self) -> Any:
        """The maps as an ``xarray.Dataset`` (``pip install xarray``).

        Dims ``("y", "x")`` with coordinates at the pixel centres in the map's own frame
        (the plane's u, v, in the cloud's unit; y decreasing down the rows, as the TIFFs),
        one variable per map (and ``count``, ``labels``), ``attrs`` the metadata of
        ``metadata.json`` (nested entries as JSON text, so the dataset writes to netCDF).
        rioxarray reads the transform from the coordinates. A georeferenced extraction
        whose grid is north-up in its CRS (``plane_method="horizontal"``) has CRS
        easting/northing coordinates instead and a CF ``spatial_ref`` variable (WKT and
        GeoTransform) that rioxarray reads as its CRS.

        Examples
        --------
        >>> import numpy as np, microtopo
        >>> g = np.mgrid[0:40, 0:30].reshape(2, -1).T * 0.1
        >>> maps = microtopo.extract(np.c_[g, np.zeros(len(g))], resolution=0.1, sigma=0.4)
        >>> ds = maps.to_xarray()  # doctest: +SKIP
        >>> ds["valleys"].dims, ds.sizes["x"]  # doctest: +SKIP
        (('y', 'x'), 40)
        """
        import json

        from .._optional import import_optional

        xr = import_optional("xarray", "pip install xarray", needed_by="TopographyMaps.to_xarray")
        grid = self.grid
        rows, cols = self.depth.shape
        # pixel corners -> (x, y): the plane frame, or the CRS for a north-up grid
        a, c, e, f = grid.resolution, grid.u0, -grid.resolution, grid.v0
        spatial_ref = self._spatial_ref()
        if spatial_ref is not None:
            (a, _, c), (_, e, f) = spatial_ref.pop("pixel_to_crs")
        x = c + (np.arange(cols) + 0.5) * a
        y = f + (np.arange(rows) + 0.5) * e
        layers: dict[str, Any] = {name: (("y", "x"), self.map(name)) for name in MAP_NAMES}
        layers["count"] = (("y", "x"), self.count)
        if self.raster.labels is not None:
            layers["labels"] = (("y", "x"), self.raster.labels)
        meta = self.metadata()
        attrs = {
            k: (json.dumps(v) if isinstance(v, dict | list) else v)
            for k, v in meta.items()
            if v is not None
        }
        coords: dict[str, Any] = {"y": y, "x": x}
        if spatial_ref is not None:
            coords["spatial_ref"] = ((), 0, spatial_ref)
        ds = xr.Dataset(layers, coords=coords, attrs=attrs)
        if spatial_ref is not None:
            for var in ds.data_vars.values():
                var.attrs["grid_mapping"] = "spatial_ref"
        return ds

    def _spatial_ref(self) -> dict[str, Any] | None:
        """CF ``spatial_ref`` attributes (and the ``pixel_to_crs`` affine) of a grid that is
        north-up in the input's CRS with a WKT to name it; None otherwise."""
        if self.crs is None or self.raster.support is not None:
            return None
        from ..io.geotiff import georeferencing, is_north_up

        geo, _ = georeferencing(self.plane, self.grid, self.crs)
        wkt = self.crs.get("wkt") or (f"EPSG:{self.crs['epsg']}" if self.crs.get("epsg") else None)
        affine = geo.get("pixel_to_crs")
        if wkt is None or affine is None or not is_north_up(affine, self.resolution):
            return None  # rotated in the CRS (or not georeferenced): no 1D coordinates
        (a, b, c), (d, e, f) = affine
        return {
            "crs_wkt": wkt,
            "spatial_ref": wkt,
            "GeoTransform": f"{c!r} {a!r} {b!r} {f!r} {d!r} {e!r}",
            "pixel_to_crs": affine,
        }

    @property
    def window_px(self) -> float:
        """The paper's window W in pixels (``6 * sigma_px``)."""
        return WINDOW_SIGMAS * self.sigma_px

    @property
    def cutoff(self) -> float:
        """The ISO 16610-61 cutoff wavelength lambda_c of this Gaussian (``sigma / 0.18739``)."""
        from .._units import cutoff_from_sigma

        return cutoff_from_sigma(self.sigma)

    @property
    def sl_surface(self) -> NDArray[np.float32]:
        """The ISO 25178 scale-limited (S-L) surface: heights upward, ``-topography``
        (the L-filter is the Gaussian D^; no S-filter beyond the pixel)."""
        return np.negative(self.topography)

    def parameters(self, **options: Any) -> dict[str, Any]:
        """ISO 25178-2 areal parameters of the S-L surface (see
        :func:`microtopo.metrology.areal_parameters`; ``options`` are passed on).

        Examples
        --------
        >>> import numpy as np
        >>> import microtopo
        >>> x = np.arange(200) * 0.01
        >>> hm = microtopo.HeightMap(np.tile(0.1 * np.sin(2 * np.pi * x / 0.2), (200, 1)),
        ...                          pixel_size=0.01)
        >>> p = microtopo.extract(hm, cutoff=1.0).parameters()
        >>> round(float(p["Sq"] / (0.1 / np.sqrt(2))), 1)
        1.0
        """
        from ..metrology import areal_parameters

        return areal_parameters(
            self.sl_surface, pixel_size=self.resolution, units=self.units, **options
        )

    @property
    def valleys_raw(self) -> NDArray[np.float32]:
        """Tv = max(T, 0) (computed on access: it is one cheap pass over T)."""
        return np.maximum(self.topography, 0.0)

    @property
    def peaks_raw(self) -> NDArray[np.float32]:
        """Tp = max(-T, 0) (computed on access)."""
        return np.maximum(-self.topography, 0.0)

    def map(self, name: str) -> NDArray[Any]:
        """The map called ``name`` (one of :data:`MAP_NAMES` or ``"count"``)."""
        if name == "count":
            return self.count
        if name not in MAP_NAMES:
            raise InputError(f"unknown map {name!r}; choose from {', '.join(MAP_NAMES)}, count")
        return self.depth if name == "depth" else getattr(self, name)

    def at_points(
        self, names: Sequence[str] = ("topography", "valleys", "peaks")
    ) -> dict[str, NDArray[Any]]:
        """Per-point values of maps: each point takes the value of its pixel.

        Examples
        --------
        >>> import numpy as np
        >>> import microtopo
        >>> g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
        >>> maps = microtopo.extract(np.c_[g, np.zeros(len(g))], resolution=0.1, sigma=0.5)
        >>> maps.at_points()["topography"].shape
        (3600,)
        """
        pix = self.raster.pixel_of_point
        return {n: np.asarray(self.map(n)).ravel()[pix] for n in names}

    @property
    def params(self) -> Parameters:
        """The resolved parameters (:func:`~microtopo.topography.resolve`) of these maps."""
        return Parameters(
            resolution=self.resolution,
            resolution_source=self.resolution_source,
            sigmas_px=(self.sigma_px,),
            methods=(self.gaussian_method,),
            log_floor=self.log_floor,
            min_coverage=self.min_coverage,
        )

    def metadata(self) -> dict[str, Any]:
        """The ``metadata.json`` content (see the output contract in ``DESIGN.md``)."""
        valid = self.count > 0
        extra: dict[str, Any] = {} if self.height_map is None else {"height_map": self.height_map}
        return {
            **maps_metadata(
                self.params,
                source=self.source,
                n_points=self.n_points,
                units=self.units,
                plane=self.plane,
                grid=self.grid,
                aggregate=self.raster.aggregate,
                pixels_with_data=int(valid.sum()),
                has_rgb=self.raster.rgb is not None,
                has_labels=self.raster.labels is not None,
            ),
            **support_metadata(self.raster),
            **extra,
            "timings": dict(self.timings),
        }

    def save(
        self,
        outdir: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        cloud: PointCloud | None = None,
        figure: bool = False,
        outputs: OutputOptions | None = None,
        quiet: bool = True,
    ) -> Path:
        """Write the maps per the output contract (see :func:`microtopo.outputs.write_maps`)."""
        from ..outputs.maps import write_maps

        return write_maps(
            self,
            outdir,
            overwrite=overwrite,
            cloud=cloud,
            figure=figure,
            outputs=outputs,
            quiet=quiet,
        )


def kernels_cached() -> bool:
    """Whether the map chain's kernels are in the on-disk cache (else the first
    extraction compiles them)."""
    from .._jit import is_cached

    return is_cached(_kernels.enhance)


def maps_metadata(
    params: Parameters,
    *,
    source: Any,
    n_points: int,
    units: str | None,
    plane: Plane,
    grid: GridSpec,
    aggregate: str,
    pixels_with_data: int,
    has_rgb: bool,
    has_labels: bool,
) -> dict[str, Any]:
    """The ``metadata.json`` entries every extraction writes (in memory, streamed, Dask),
    in this order; each path adds its own (support, timings, ``scale``...)."""
    return {
        "microtopo_version": __version__,
        "input": None if source is None else str(source),
        "n_points": int(n_points),
        "units": units or "unknown",
        "plane": plane.to_dict(),
        **params.metadata(),
        "iso_names": {
            "S-L surface": "-topography: heights upward (ISO 25178 convention), the "
            "scale-limited surface after the L-filter",
            "form": "smoothed (D^, as depth): the L-filter's output, a Gaussian of this "
            "sigma (normalised convolution over the pixels with data)",
        },
        "grid": grid.to_dict(),
        "aggregate": aggregate,
        "sign": "depth = -(height above the plane); topography > 0 is a valley",
        "pixels_with_data": int(pixels_with_data),
        "pixels_total": int(grid.size),
        "has_rgb": bool(has_rgb),
        "has_labels": bool(has_labels),
    }


def support_metadata(raster: Raster) -> dict[str, Any]:
    """``support`` and ``distortion`` entries of ``metadata.json`` (statistics of
    :meth:`~microtopo.Raster.distortion` over the pixels with data)."""
    definition = (
        "area_scale = surface area of the support per unit map area; length_scale = the "
        "largest factor by which a length on the support differs from its length on the map "
        "(>= 1); both 1 for an isometric unrolling (plane, cylinder)"
    )
    if raster.support is None:
        one = {"min": 1.0, "max": 1.0, "mean": 1.0}
        return {
            "support": {"kind": "plane"},
            "distortion": {"area_scale": one, "length_scale": dict(one), "definition": definition},
        }
    area, length = raster.distortion()
    valid = raster.count > 0

    def stats(values: NDArray[np.float32]) -> dict[str, float | None]:
        vals = values[valid & np.isfinite(values)].astype(np.float64)
        if vals.size == 0:
            return {"min": None, "max": None, "mean": None}
        return {"min": float(vals.min()), "max": float(vals.max()), "mean": float(vals.mean())}

    return {
        "support": raster.support.to_dict(),
        "distortion": {
            "area_scale": stats(area),
            "length_scale": stats(length),
            "definition": definition,
        },
    }


def maps_from_raster(
    depth: NDArray[np.floating],
    count: NDArray[np.integer],
    sigma_px: float,
    method: str,
    floor: float,
    *,
    min_coverage: float = MIN_COVERAGE,
    threshold: float | None = None,
    out: dict[str, NDArray[np.float32]] | None = None,
) -> tuple[dict[str, NDArray[np.float32]], float]:
    """The derived maps (:data:`DERIVED_MAPS`) of a depth map and its point counts at one
    sigma: the one map chain of every path (in memory, each scale of a multi-scale
    extraction, each tile of a streamed or Dask extraction).

    G*M and G*(D M) with the Gaussian ``method``, then :func:`finish_maps`. ``out`` holds
    float32 buffers of the maps by name (allocated when None: fresh memory is slow to
    touch, so a caller that has them passes them). ``threshold`` is the coverage below
    which an empty pixel stays NaN; None computes it as ``extract`` does, from
    ``min_coverage`` and the median coverage (a tile passes the whole grid's). Returns the
    maps and the threshold.
    """
    if out is None:
        out = {name: np.empty(depth.shape, dtype=MAP_DTYPE) for name in DERIVED_MAPS}
    # the valley maps serve as the temporaries until they are computed: G * (D M) goes
    # into valleys_smoothed, the filters' scratch is valleys (see finish_maps)
    coverage_map(count, sigma_px, method, out=out["coverage"], scratch=out["valleys"])
    filter_into(depth, sigma_px, method, out["valleys_smoothed"], out["valleys"])  # NaN = 0
    threshold = finish_maps(
        depth, count, sigma_px, method, floor, out, min_coverage=min_coverage, threshold=threshold
    )
    return out, threshold


def coverage_map(
    count: NDArray[np.integer],
    sigma_px: float,
    method: str,
    *,
    out: NDArray[np.float32] | None = None,
    scratch: NDArray[np.float32] | None = None,
) -> NDArray[np.float32]:
    """The coverage G*M of a count map (float32, as the maps are stored): the first filter
    of :func:`maps_from_raster`, alone for the coverage sample of a tiled extraction."""
    if out is None:
        out = np.empty(count.shape, dtype=MAP_DTYPE)
    filter_into(count, sigma_px, method, out, scratch, _kernels.INDICATOR)
    return out


def coverage_threshold(sample: NDArray[np.floating], min_coverage: float) -> float:
    """``min_coverage`` x the median of a coverage sample (float32; 0 without data): the
    coverage below which an empty pixel keeps no smoothed value."""
    if sample.size == 0:
        return 0.0
    return min_coverage * float(np.median(sample.astype(MAP_DTYPE, copy=False)))


def finish_maps(
    depth: NDArray[np.floating],
    count: NDArray[np.integer],
    sigma_px: float,
    method: str,
    floor: float,
    out: dict[str, NDArray[np.float32]],
    *,
    min_coverage: float = MIN_COVERAGE,
    threshold: float | None = None,
) -> float:
    """The rest of the chain from G*M in ``out["coverage"]`` and G*(D M) in
    ``out["valleys_smoothed"]``: D^ = G*(D M) / G*M and T = D - D^, then the smoothed and
    log valley and peak maps of T (two more filters). Each filter writes into its smoothed
    map and uses the log map as its scratch buffer; the log is taken in place. Returns the
    coverage threshold (see :func:`maps_from_raster`).
    """
    coverage, smoothed, topography = out["coverage"], out["smoothed"], out["topography"]
    if threshold is None:
        stride = max(1, coverage.size // COVERAGE_SAMPLE)
        sample = coverage.ravel()[::stride][count.ravel()[::stride] > 0]
        threshold = coverage_threshold(sample, min_coverage)
    rows = depth.shape[0]
    num = out["valleys_smoothed"]
    in_bands(_kernels.topography, rows, depth, coverage, num, threshold, smoothed, topography)
    for part, side in ((_kernels.POSITIVE, "valleys"), (_kernels.NEGATIVE, "peaks")):
        sm, logmap = out[f"{side}_smoothed"], out[side]
        filter_into(topography, sigma_px, method, sm, logmap, part)  # G * Tv, G * Tp
        in_bands(_kernels.enhance, rows, sm, coverage, smoothed, floor, sm, logmap)
    return threshold


def _extract_on_support(
    cloud: PointCloud,
    support: Any,
    options: ExtractOptions,
    plane: Plane | None,
    step: Callable[[str], None],
) -> TopographyMaps:
    """:func:`extract` on a curved support: the same stages on the unrolled cloud."""
    import dataclasses

    from ..geometry import UNROLLED_FRAME, resolve_support, unroll

    t0 = time.perf_counter()
    step(f"fitting the support surface ({support if isinstance(support, str) else 'given'})")
    up = None if options.up is None else np.asarray(options.up)
    surface = resolve_support(cloud, support, up=up, plane=plane, plane_method=options.plane_method)
    log.info("support: %s, rms %.4g", surface.kind, getattr(surface, "rms", math.nan))
    fit_s = time.perf_counter() - t0
    flat = dataclasses.replace(options, support="plane", up=None)
    maps = extract_with(unroll(cloud, surface), flat, plane=UNROLLED_FRAME, progress=step)
    timings = {"support": fit_s, **maps.timings}
    timings["total"] = time.perf_counter() - t0
    raster = dataclasses.replace(maps.raster, plane=surface.frame, support=surface)
    return dataclasses.replace(maps, raster=raster, timings=timings)


def extract(
    cloud: PointCloud | HeightMap | ArrayLike,
    *,
    resolution: float | SpacingMethod | None = None,
    sigma: float | None = None,
    window: float | None = None,
    cutoff: float | str | None = None,
    aggregate: Aggregate = "mean",
    up: ArrayLike | None = None,
    plane: Plane | None = None,
    plane_method: PlaneMethod = "lstsq",
    gaussian_method: GaussianMethod = "auto",
    log_floor: float | None = None,
    min_coverage: float = MIN_COVERAGE,
    progress: Callable[[str], None] | None = None,
    mesh_mode: MeshMode | None = None,
    support: str | Support | None = None,
) -> TopographyMaps:
    """Extract the topography maps and enhanced topography maps of a point cloud.

    Steps 1-4 of the method: support plane, orthographic depth map D, Gaussian-smoothed
    global shape D^, topography T = D - D^, valley and peak maps and their enhanced
    (smoothed, logarithmic) forms.

    A :class:`~microtopo.HeightMap` skips the projection: its grid is the raster, its
    support plane the least-squares level plane of its heights
    (:func:`~microtopo.raster.height_map_raster`), and every later stage is the same. With
    a curved ``support`` its measured pixels are taken as points.

    Parameters
    ----------
    cloud : PointCloud, HeightMap or ndarray of shape (P, 3)
    resolution : float or {"mean", "nn"}, optional
        Pixel size (cloud units), or how to estimate it from the points (see
        :func:`~microtopo.estimate_spacing`): ``"mean"`` (the default), the mean point
        spacing, about one point per pixel; ``"nn"``, the median nearest-neighbour
        distance (finer, with many empty pixels on irregular sampling).
    sigma : float, optional
        Standard deviation of the Gaussian, in cloud units.
    window : float, optional
        Alternatively, the paper's support W in pixels; ``sigma = W / 6 * resolution``.
        Default when neither is given: W = 62 px, the paper's value.
    cutoff : float or str, optional
        Alternatively, the ISO 16610-61 cutoff wavelength lambda_c, in the data's unit or
        with a unit (``"250um"``, ``"0.8mm"``): ``sigma = 0.18739 lambda_c``
        (:func:`microtopo.metrology.sigma_from_cutoff`).
    aggregate : {"mean", "min", "max", "median", "count"}
        Per-pixel aggregation of the depths (see :func:`~microtopo.rasterize`).
    up : 3-vector, optional
        The side of the surface the scanner saw (default +z or the scanner position).
    plane : Plane, optional
        Use this support plane instead of fitting one.
    plane_method : {"lstsq", "robust", "horizontal"}
        How the plane is fitted (see :func:`~microtopo.fit_plane`); ``"horizontal"`` is
        terrain mode: the level plane of the coordinates, maps north-up (a GeoTIFF with a
        plain pixel scale for a georeferenced input).
    gaussian_method : {"auto", "recursive", "exact"}
        See :func:`~microtopo.topography.gaussian`; ``"auto"`` also filters height maps of
        up to 2**22 pixels exactly (:func:`~microtopo.topography.auto_method`).
    log_floor : float, optional
        Smallest value taken by the log in Ev and Ep (cloud units); default 1e-3 x the
        resolution.
    min_coverage : float
        Empty pixels get smoothed values where the coverage (the Gaussian's mass on pixels
        with data) is at least this fraction of its median over the pixels with data.
    progress : callable, optional
        Called with the name of each stage as it starts (plane, spacing, rasterize,
        smooth, enhance).
    mesh_mode : {"faces", "vertices"}, optional
        For a mesh (a cloud with ``faces``): rasterize its triangles (``"faces"``, the
        default for meshes: no holes inside the mesh) or treat its vertices as points
        (see :func:`~microtopo.rasterize`).
    support : {"plane", "cylinder", "quadric"} or Support, optional
        The surface the relief is measured from (default: the plane). ``"cylinder"`` fits
        a cylinder (:func:`~microtopo.geometry.fit_cylinder`) and unrolls it (arc length x
        axial length, exact for a cylinder); ``"quadric"`` fits a quadratic height field
        over the plane (:func:`~microtopo.geometry.fit_quadric`, unrolled along its
        principal axes with a bounded distortion). The maps then lie on the unrolled
        support and the depth is measured along its normal; ``raster.support`` holds the
        surface and ``raster.distortion()`` its per-pixel distortion. ``plane`` and
        ``plane_method`` give the quadric's base plane.

    Returns
    -------
    TopographyMaps

    Examples
    --------
    >>> import numpy as np
    >>> import microtopo
    >>> g = np.mgrid[0:100, 0:100].reshape(2, -1).T * 0.1
    >>> z = 0.05 * np.sin(2 * np.pi * g[:, 0] / 1.0)
    >>> maps = microtopo.extract(np.c_[g, z], resolution=0.1, sigma=1.0)
    >>> maps.topography.shape, round(maps.window_px, 1)
    ((100, 100), 60.0)
    """
    kind, given_plane, surface = split_support(support)
    options = ExtractOptions(
        resolution=resolution,
        sigma=sigma,
        window=window,
        cutoff=cutoff,
        aggregate=aggregate,
        up=cast(Any, up),
        plane_method=plane_method,
        gaussian_method=gaussian_method,
        log_floor=log_floor,
        min_coverage=min_coverage,
        mesh_mode=mesh_mode,
        support=kind,
    )
    plane = given_plane or plane
    return extract_with(cloud, options, plane=plane, surface=surface, progress=progress)


def extract_with(
    cloud: PointCloud | HeightMap | ArrayLike,
    options: ExtractOptions,
    *,
    plane: Plane | None = None,
    surface: Support | None = None,
    progress: Callable[[str], None] | None = None,
) -> TopographyMaps:
    """:func:`extract` with its options as an :class:`ExtractOptions` (the command line's
    and ``train``'s way in); ``plane`` and ``surface`` (a fitted curved support) are the
    objects no option names."""
    from ..geometry import fit_plane
    from ..raster import estimate_spacing, rasterize

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    step = progress or (lambda _stage: None)
    height_map: HeightMap | None = None
    resolution = options.resolution
    if isinstance(cloud, HeightMap):
        height_map = cloud
        if resolution is not None and resolution != height_map.pixel_size:
            raise InputError(
                f"a height map's grid is its raster (pixel size {height_map.pixel_size:g}); "
                f"resolution={resolution!r} would resample it: leave the resolution out"
            )
        if is_curved(surface or options.support):  # the measured pixels as points, unrolled
            resolution = height_map.pixel_size
            cloud, height_map = height_map.to_cloud(), None
            options = replace(options, resolution=resolution)
    if height_map is not None:
        if plane is not None:
            raise InputError("a height map's support plane is its level plane; drop plane=")
        units, meta = height_map.units, height_map.meta
    else:
        points = as_cloud(cast(Any, cloud))
        units, meta = points.units, points.meta
        if len(points) == 0:
            raise InputError("the point cloud is empty; check the input file")
        if len(points) < 3:
            raise InputError(f"extracting topography needs at least 3 points, got {len(points)}")
        if is_curved(surface or options.support):
            return _extract_on_support(points, surface or options.support, options, plane, step)
    level: dict[str, Any] | None = None
    pixels: int | None = None
    if height_map is not None:
        from ..raster import height_map_raster

        step("levelling the height map")
        raster, level = height_map_raster(height_map)
        plane, resolution = raster.plane, height_map.pixel_size
        pixels = raster.grid.size
        timings["plane"] = time.perf_counter() - t0
        log.info("height map %d x %d, pixel %.6g", *raster.grid.shape, resolution)
    if plane is None:
        step("fitting the support plane")
        up = None if options.up is None else np.asarray(options.up)
        plane = fit_plane(points, method=options.plane_method, up=up)
        timings["plane"] = time.perf_counter() - t0
        log.info("support plane: normal %s, rms %.4g", np.round(plane.normal, 5), plane.rms)
    t = time.perf_counter()
    source = "given" if height_map is None else "the height map's pixel size"
    if not isinstance(resolution, float | int):
        how = resolution or "mean"
        step("estimating the point spacing")
        resolution = estimate_spacing(points, plane=plane, method=how)
        timings["spacing"] = time.perf_counter() - t
        source = spacing_source(how)
        log.info("resolution: %.6g (%s)", resolution, source)
    params = resolve(
        options,
        resolution=float(resolution),
        resolution_source=source,
        units=units,
        height_map_pixels=pixels,
    )
    sigma_px, method = params.sigma_px, params.method
    t = time.perf_counter()
    if height_map is None:
        step("rasterizing")
        raster = rasterize(
            points,
            plane=plane,
            resolution=params.resolution,
            aggregate=options.aggregate,
            mesh_mode=options.mesh_mode,
        )
        timings["rasterize"] = time.perf_counter() - t
    params.check_grid(*raster.grid.shape)
    log.info(
        "grid %d x %d, sigma %.4g (%.3g px, W = %.3g px), %s Gaussian",
        *raster.grid.shape,
        params.sigma,
        sigma_px,
        WINDOW_SIGMAS * sigma_px,
        method,
    )
    t = time.perf_counter()
    step("smoothing and enhancing")
    maps, _ = maps_from_raster(
        raster.depth,
        raster.count,
        sigma_px,
        method,
        params.log_floor,
        min_coverage=params.min_coverage,
    )
    timings["maps"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return TopographyMaps(
        raster=raster,
        **maps,
        sigma=params.sigma,
        log_floor=params.log_floor,
        gaussian_method=method,
        min_coverage=params.min_coverage,
        resolution_source=params.resolution_source,
        units=units,
        source=meta.get("source"),
        timings=timings,
        crs=crs_of(meta),
        height_map=None if height_map is None else _height_map_metadata(height_map, level),
    )


def _height_map_metadata(height_map: HeightMap, level: dict[str, Any] | None) -> dict[str, Any]:
    """``metadata.json`` ``height_map``: the input grid, the reader's details, the levelling."""
    keep = ("format", "channel", "instrument", "reader", "physical_size", "resampled")
    out: dict[str, Any] = {
        "pixel_size": height_map.pixel_size,
        "shape": list(height_map.shape),
        "measured_pixels": height_map.n_measured,
        **{k: height_map.meta[k] for k in keep if k in height_map.meta},
    }
    if level is not None:
        out["level"] = level
    return out
