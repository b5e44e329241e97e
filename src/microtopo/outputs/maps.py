"""Write a :class:`~microtopo.TopographyMaps` per the output contract.

``OUTDIR/`` receives (names are stable; new files may be added, none renamed):

- ``depth.tif smoothed.tif topography.tif valleys.tif peaks.tif count.tif coverage.tif``:
  single-band tiled TIFF (:mod:`microtopo.io.tiff`: zstd by default), float32 with NaN =
  no data (count: int32), row 0 at the top; ``labels.tif`` (int16, -1 = no labelled
  point) when the cloud has labels, ``color.tif`` (RGB uint8, the mean colour) when it
  has colours;
- ``height.tif`` (float32, the height above the support = -depth: the sign DEM tools
  expect) and ``hillshade.tif`` (uint8, 1-255, 0 = no data: the multi-directional shaded
  relief of the height, :func:`microtopo.viz.hillshade`), each with its PNG; with
  ``fill`` (``--fill R``) the scattered empty pixels of depth, height, topography and
  the hillshade are filled within R pixels (:func:`microtopo.topography.fill_gaps`);
- ``*.png``: 8-bit palette renders of the same maps (colour maps in :mod:`microtopo.viz`)
  at preview size (at most ``preview_size`` pixels on the long side, every k-th row and
  column; full size for smaller maps or ``preview_size=None``), plus ``color.png``;
- ``maps.npz`` (only with ``npz=True``, ``--npz``): every map by its name (depth float64,
  the others float32), plus ``count``, ``rgb``, ``labels``;
- ``metadata.json``: parameters, plane, grid, units, log floor, timings, file list;
- ``points.ply`` (when ``cloud`` is given): the input points (with the faces of a mesh)
  and per-point ``topography``, ``valleys`` and ``peaks``, and ``quality`` (= the
  topography, the property MeshLab shows); ``points.las`` / ``points.laz``
  instead with ``points_format="las"`` / ``"laz"`` (the fields as extra-bytes dimensions,
  the header scales and CRS of a LAS input kept);
- for a georeferenced input (``maps.crs``, from LAS/LAZ): ``metadata.json`` gets a
  ``georeferencing`` entry (the plane-frame -> CRS 4x4 matrix) and, for a near-horizontal
  support plane, every TIFF is a GeoTIFF (see :mod:`microtopo.io.geotiff`; north-up
  with ``plane_method="horizontal"``); where it cannot be (a tilted plane, a curved
  support) the entry and one warning say why;
- ``overview.png`` (with ``figure=True``): the paper's Fig. 2 panels;
- on a curved support (cylinder, quadric, patch mosaic): ``area_scale.tif`` and
  ``length_scale.tif``, the per-pixel distortion of the map against the support
  (:meth:`~microtopo.Raster.distortion`; also in ``maps.npz``);
- ``extra_maps`` (e.g. ``patch_id`` of a patch mosaic): one more TIFF, PNG and NPZ entry
  each.

:class:`OutputOptions` chooses the maps (``--outputs``), the codec, the preview size and
``maps.npz``; the files are written on all cores (:class:`~microtopo.outputs._writer.FileJobs`).
Everything is written into a temporary folder that replaces ``OUTDIR`` only when complete.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import atomic_output_dir
from ..errors import InputError
from ..io.numpy_formats import write_arrays
from ..io.tiff import DEFAULT_COMPRESSION, TILE, check_compression, write_tiff
from ..viz import PREVIEW_MAX_SIDE, preview_step
from ._writer import FileJobs

if TYPE_CHECKING:
    from ..topography import TopographyMaps
    from ..types import PointCloud

log = logging.getLogger("microtopo")

__all__ = ["OUTPUT_NAMES", "TERRAIN_MAPS", "TIFF_MAPS", "OutputOptions", "write_maps"]

#: Maps written as TIFF and PNG, in this order.
TIFF_MAPS = ("depth", "smoothed", "topography", "valleys", "peaks", "count", "coverage")
#: DEM-shaped maps made at writing time: the height above the support and its hillshade.
TERRAIN_MAPS = ("height", "hillshade")
#: What ``--outputs`` can name: the maps, and the scan's colour and labels where it has them.
OUTPUT_NAMES = (*TIFF_MAPS, *TERRAIN_MAPS, "color", "labels")
#: Formats of the optional per-point output (``points.<format>``).
POINTS_FORMATS = ("ply", "las", "laz")
#: Smallest ``preview_size`` accepted (a PNG smaller than this shows nothing useful).
MIN_PREVIEW_SIZE = 16
#: Largest ``fill`` radius, pixels: gaps wider than this are holes, not speckle.
MAX_FILL_RADIUS = 64
#: ``hillshade.tif``'s description of its values.
HILLSHADE_DEFINITION = (
    "multi-directional shaded relief of the height (azimuths 225, 270, 315, 360 degrees, "
    "altitude 45, Horn's gradient): 1 + 254 x shade, 0 = no data"
)
#: GDAL_NODATA of the integer maps that have a no-data value (float maps: NaN).
NODATA = {"hillshade": 0, "labels": -1}
#: What a map's TIFF description says besides its name, grid and plane.
MAP_NOTES: dict[str, dict[str, str]] = {"hillshade": {"hillshade": HILLSHADE_DEFINITION}}


@dataclass(frozen=True)
class OutputOptions:
    """Which files an extraction writes, and how.

    Parameters
    ----------
    maps : tuple of str
        The maps written (TIFF and PNG), from :data:`OUTPUT_NAMES` (default: all; ``color``
        and ``labels`` only where the scan has them). ``--outputs depth,topography``.
    npz : bool
        Also write ``maps.npz`` (every map again, in one NumPy file; ``--npz``).
    compression : str
        TIFF codec (:data:`microtopo.io.tiff.COMPRESSIONS`; ``--compression``).
    preview_size : int or None
        Longest side of the PNG renders in pixels; None = full size (``--preview-size``).
    png : bool
        Write the PNG renders at all.
    fill : int or None
        Fill the scattered empty pixels of the depth, height, topography and hillshade
        within this many pixels (``--fill R``; :func:`microtopo.topography.fill_gaps`);
        None (the default) leaves them empty.
    x3p : bool
        Also write ``topography.x3p`` and ``height.x3p`` (ISO 25178-72, in metres;
        :mod:`microtopo.io.x3p`; ``--x3p``).

    Examples
    --------
    >>> OutputOptions(maps=("topography", "valleys")).wants("depth")
    False
    >>> OutputOptions(compression="gzip")
    Traceback (most recent call last):
    ...
    microtopo.errors.InputError: compression must be one of zstd, deflate, lzw, none, got 'gzip'
    """

    maps: tuple[str, ...] = OUTPUT_NAMES
    npz: bool = False
    compression: str = DEFAULT_COMPRESSION
    preview_size: int | None = PREVIEW_MAX_SIDE
    png: bool = True
    fill: int | None = None
    x3p: bool = False

    def __post_init__(self) -> None:
        unknown = [m for m in self.maps if m not in OUTPUT_NAMES]
        if unknown or not self.maps:
            got = ", ".join(map(repr, unknown)) if unknown else "nothing"
            raise InputError(
                f"the outputs must name maps among {', '.join(OUTPUT_NAMES)}; got {got}"
            )
        check_compression(self.compression)
        if self.preview_size is not None and not (
            isinstance(self.preview_size, int) and self.preview_size >= MIN_PREVIEW_SIZE
        ):
            raise InputError(
                f"preview_size must be an integer >= {MIN_PREVIEW_SIZE} (pixels on the long "
                f"side) or None for full size, got {self.preview_size!r}"
            )
        if self.fill is not None and not (
            isinstance(self.fill, int)
            and not isinstance(self.fill, bool)
            and 1 <= self.fill <= MAX_FILL_RADIUS
        ):
            raise InputError(
                f"fill must be a radius of 1 to {MAX_FILL_RADIUS} pixels (or None: no "
                f"filling), got {self.fill!r}"
            )

    def wants(self, name: str) -> bool:
        """Whether the map ``name`` is written."""
        return name in self.maps

    def describe(self, shape: tuple[int, ...]) -> dict[str, Any]:
        """The ``outputs`` entry of ``metadata.json`` for maps of ``shape``."""
        step = preview_step(shape, self.preview_size)
        return {
            "maps": list(self.maps),
            "tiff": {"compression": self.compression, "tile": TILE},
            "png": (
                "none"
                if not self.png
                else "full resolution"
                if step == 1
                else f"preview: every {step}th row and column (the TIFFs are full resolution)"
            ),
            "png_step": step,
            "npz": self.npz,
            "x3p": self.x3p,
        }

    def wants_depth(self) -> bool:
        """Whether any file is made from the depth map (so ``fill`` has work to do)."""
        return any(self.wants(n) for n in ("depth", "topography", *TERRAIN_MAPS))


def add_map(
    jobs: FileJobs,
    name: str,
    values: NDArray[Any],
    grid_desc: Mapping[str, Any],
    outputs: OutputOptions,
    *,
    tags: list[Any] | tuple[Any, ...] = (),
    shown: NDArray[Any] | None = None,
    bands: Mapping[str, Any] | None = None,
) -> None:
    """Add ``name.tif`` (and ``name.png``, of ``shown`` if given) to ``jobs``: the one
    place a map becomes files. A (bands, rows, cols) stack gets one PNG per band,
    ``name_s{k}.png``, and ``bands`` in the TIFF's description."""
    desc = map_description(name, grid_desc, bands)
    sigmas = (bands or {}).get("bands_sigma")
    names = None if sigmas is None else [f"{name} sigma={s:g}" for s in sigmas]
    jobs.add(
        f"{name}.tif",
        lambda p: write_tiff(
            p,
            values,
            description=desc,
            extratags=list(tags),
            compression=outputs.compression,
            band_names=names,
            workers=1,  # the files are written in parallel (FileJobs): 10 % faster
            nodata=NODATA.get(name),
        ),
    )
    if not outputs.png:
        return
    from ..viz import write_map_png

    png = values if shown is None else shown
    size = outputs.preview_size

    def one_png(band: NDArray[Any]) -> Callable[[Path], None]:
        return lambda path: write_map_png(path, name, band, max_side=size)

    if np.ndim(png) == 3:
        for k in range(len(png)):
            jobs.add(f"{name}_s{k}.png", one_png(png[k]), "preview")
    else:
        jobs.add(f"{name}.png", one_png(png), "preview")


def map_description(
    name: str, grid_desc: Mapping[str, Any], bands: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The ImageDescription of ``name.tif``: the map's name and notes, its bands, the grid,
    plane and unit (in memory and out of core alike)."""
    return {"map": name, **MAP_NOTES.get(name, {}), **(bands or {}), **grid_desc}


def write_maps(
    maps: TopographyMaps,
    outdir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    cloud: PointCloud | None = None,
    figure: bool = False,
    extra_metadata: Mapping[str, Any] | None = None,
    points_format: str = "ply",
    extra_maps: Mapping[str, NDArray[Any]] | None = None,
    outputs: OutputOptions | None = None,
    quiet: bool = True,
) -> Path:
    """Write ``maps`` into ``outdir`` (see the module docstring); returns the folder.

    ``outputs`` chooses the files (default :class:`OutputOptions`: every map as TIFF and
    PNG, no ``maps.npz``); ``quiet=False`` shows a progress bar, one step per file.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> import microtopo
    >>> g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    >>> maps = microtopo.extract(np.c_[g, np.zeros(len(g))], resolution=0.1, sigma=0.4)
    >>> out = write_maps(maps, pathlib.Path(tempfile.mkdtemp()) / "maps")
    >>> sorted(p.name for p in out.glob("*.tif"))[:3]
    ['count.tif', 'coverage.tif', 'depth.tif']
    """
    from ..topography import MAP_NAMES

    outputs = OutputOptions() if outputs is None else outputs
    check_points_format(points_format)
    curved = maps.raster.support is not None
    geo, tags = georeference(maps)
    grid_desc = grid_description(maps)
    t0 = time.perf_counter()
    with atomic_output_dir(outdir, overwrite=overwrite) as tmp:
        jobs = FileJobs(tmp)
        layers, fill = depth_layers(maps, outputs)
        for name in TIFF_MAPS:
            if outputs.wants(name):
                values = layers.get(name, maps.map(name))
                add_map(jobs, name, values, grid_desc, outputs, tags=tags)
        add_terrain(jobs, layers["depth"], maps.resolution, grid_desc, outputs, tags)
        add_colour_and_labels(jobs, maps.raster, grid_desc, outputs, tags)
        more = dict(extra_maps or {})
        if curved:
            more["area_scale"], more["length_scale"] = maps.raster.distortion()
        for name, values in more.items():
            shown = np.where(values >= 0, values, np.nan) if name == "patch_id" else None
            add_map(jobs, name, values, grid_desc, outputs, tags=tags, shown=shown)
        if outputs.npz:
            arrays: dict[str, NDArray[Any]] = {n: maps.map(n) for n in MAP_NAMES}
            arrays["count"] = maps.count
            arrays.update(raster_layers(maps.raster))
            arrays.update(more)
            jobs.add("maps.npz", lambda p: write_arrays(p, arrays, compress=False))
        if outputs.x3p:
            from ._x3p import add_x3p

            add_x3p(jobs, maps)
        if cloud is not None:
            from ..io import write_points

            fields = with_quality(maps.at_points(), "topography", points_format)
            jobs.add(f"points.{points_format}", lambda p: write_points(p, cloud, fields=fields))
        if figure:
            from ..viz import overview_figure, save_figure

            # an object-oriented matplotlib figure (no pyplot state): drawn beside the files
            jobs.add("overview.png", lambda p: save_figure(overview_figure(maps), p), "figure")
        files = jobs.run(quiet=quiet)
        meta = maps.metadata()
        meta["mesh_mode"] = maps.raster.mesh_mode
        if maps.raster.mesh_mode == "faces":
            meta["count_definition"] = "number of mesh triangles covering the pixel centre"
            meta["depth_definition"] = (
                "z-buffer: barycentric depth of the triangle nearest to the viewer"
                if maps.raster.aggregate != "farthest"
                else "z-buffer: barycentric depth of the farthest triangle"
            )
        meta["outputs"] = outputs.describe(maps.depth.shape)
        meta.setdefault("timings", {})["write"] = time.perf_counter() - t0
        write_metadata(tmp, meta, files, georeferencing=geo, fill=fill, extra=extra_metadata)
    log.info("wrote %d files to %s", len(files) + 1, outdir)
    return Path(outdir)


def write_metadata(
    tmp: Path,
    meta: dict[str, Any],
    files: list[str],
    *,
    georeferencing: Mapping[str, Any] | None = None,
    fill: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> None:
    """Complete ``meta`` (the georeferencing, the fill, the caller's ``extra`` entries, the
    list of ``files`` written) and write it as ``tmp/metadata.json``: the last file of every
    extraction's outputs (in memory, multi-scale, streamed)."""
    if georeferencing is not None:
        meta["georeferencing"] = georeferencing
    if fill is not None:
        meta["fill"] = fill
    if extra:
        meta.update(extra)
    meta["files"] = sorted([*files, "metadata.json"])
    (tmp / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")


def with_quality(
    fields: dict[str, NDArray[Any]], name: str, points_format: str
) -> dict[str, NDArray[Any]]:
    """``fields`` plus ``quality`` = ``fields[name]`` for a PLY: MeshLab colours and
    filters by the per-vertex ``quality`` property, and reads no other scalar field."""
    return {**fields, "quality": fields[name]} if points_format == "ply" else fields


def check_points_format(points_format: str) -> None:
    """Refuse a ``points.<format>`` that :func:`write_maps` cannot write."""
    if points_format not in POINTS_FORMATS:
        raise InputError(
            f"points_format must be one of {', '.join(POINTS_FORMATS)}, got {points_format!r}"
        )


def grid_description(maps: Any) -> dict[str, Any]:
    """The grid, plane and unit every TIFF's description carries."""
    return {
        "grid": maps.grid.to_dict(),
        "plane": maps.plane.to_dict(),
        "units": maps.units or "unknown",
    }


def tiff_tags(
    plane: Any, grid: Any, crs: Mapping[str, Any] | None
) -> tuple[dict[str, Any] | None, list[Any]]:
    """The ``georeferencing`` metadata entry (None without a CRS) and the tags every TIFF
    of an output carries: GeoTIFF tags for a CRS and a near-level plane
    (:func:`~microtopo.io.geotiff.georeferencing`), else the pixel size and corner in the
    map's own frame (:func:`~microtopo.io.geotiff.frame_tags`)."""
    from ..io.geotiff import frame_tags, georeferencing

    if crs is None:
        return None, frame_tags(grid)
    geo, tags = georeferencing(plane, grid, crs)
    if not tags:
        log.warning("not georeferenced: %s (or --plane-method horizontal)", geo["reason"])
    return geo, tags or frame_tags(grid)


def georeference(maps: Any) -> tuple[dict[str, Any] | None, list[Any]]:
    """:func:`tiff_tags` of the maps (a single- or multi-scale result) in the CRS of their
    input: on a curved support no GeoTIFF tags (its grid is not a plane of the CRS), the
    ``georeferencing`` entry and one warning saying so."""
    from ..io.geotiff import frame_tags

    crs = maps.crs
    support = maps.raster.support
    if crs is None or support is None:
        return tiff_tags(maps.plane, maps.grid, crs)
    reason = (
        f"the maps lie on a curved support ({support.kind}), whose unrolled grid is not a "
        "plane of the CRS: no GeoTIFF tags (use --support plane, or --plane-method "
        "horizontal, for GeoTIFFs)"
    )
    log.warning("not georeferenced: %s", reason)
    geo = {
        "crs": {k: crs.get(k) for k in ("epsg", "name", "wkt", "units")},
        "geotiff": False,
        "reason": reason,
    }
    return geo, frame_tags(maps.grid)


def depth_layers(
    maps: Any, outputs: OutputOptions
) -> tuple[dict[str, NDArray[Any]], dict[str, Any] | None]:
    """The depth map the outputs are made of (``fill`` applied, with the topography of the
    filled pixels) and the ``fill`` entry of ``metadata.json`` (None without filling)."""
    if outputs.fill is None or not outputs.wants_depth():
        return {"depth": maps.depth}, None
    from ..topography import fill_depth

    depth, topography, n = fill_depth(maps.depth, maps.smoothed, maps.topography, outputs.fill)
    log.info("filled %d empty pixels (within %d px)", n, outputs.fill)
    info = fill_metadata(outputs.fill, float(maps.resolution), n)
    return {"depth": depth, "topography": topography}, info


#: Rows of context each side a terrain map needs of the depth (Horn's 3 x 3 gradient).
TERRAIN_HALO = 1


def terrain_layer(name: str, depth: NDArray[Any], resolution: float) -> NDArray[Any]:
    """``height`` (-depth, float32) or ``hillshade`` (the multi-directional shaded relief of
    the height, stored as gdaldem stores it: uint8 1-255, 0 = no data) of a depth map or
    of a band of its rows (:data:`TERRAIN_HALO` rows of context each side): the one place
    both are made, in memory and out of core."""
    if name == "height":
        return np.negative(depth, dtype=np.float32)
    from ..viz import hillshade

    return hillshade(depth, resolution, z_factor=-1.0, as_bytes=True)


def fill_metadata(radius: int, resolution: float, n_filled: int) -> dict[str, Any]:
    """The ``fill`` entry of ``metadata.json``."""
    return {
        "radius_px": radius,
        "radius": radius * resolution,
        "pixels_filled": n_filled,
        "maps": ["depth", "height", "topography", "hillshade"],
        "definition": "empty pixels take the Gaussian-weighted mean (sigma = radius / 2, "
        "truncated at the radius) of the pixels with data around them, where those hold "
        "more of the weight than a pixel on the straight edge of a large hole (which stays "
        "empty); count and coverage are those of the points",
    }


def add_terrain(
    jobs: FileJobs,
    depth: NDArray[Any],
    resolution: float,
    grid_desc: Mapping[str, Any],
    outputs: OutputOptions,
    tags: list[Any],
) -> None:
    """``height.tif`` and ``hillshade.tif`` (:func:`terrain_layer`) with their PNGs, where
    ``outputs`` asks."""
    if outputs.wants("height"):
        add_map(
            jobs,
            "height",
            terrain_layer("height", depth, resolution),
            grid_desc,
            outputs,
            tags=tags,
        )
    if not outputs.wants("hillshade"):
        return
    shade = _Once(lambda: terrain_layer("hillshade", depth, resolution))
    desc = map_description("hillshade", grid_desc)
    jobs.add(
        "hillshade.tif",
        lambda p: write_tiff(
            p,
            shade(),
            description=desc,
            extratags=tags,
            compression=outputs.compression,
            workers=1,
            nodata=NODATA["hillshade"],
        ),
    )
    if outputs.png:
        from ..viz import write_hillshade_png

        size = outputs.preview_size
        jobs.add(
            "hillshade.png", lambda p: write_hillshade_png(p, shade(), max_side=size), "preview"
        )


class _Once:
    """A value computed once, by whichever writing thread asks first."""

    def __init__(self, make: Callable[[], NDArray[Any]]) -> None:
        self._make: Callable[[], NDArray[Any]] | None = make
        self._value: NDArray[Any] | None = None
        self._lock = threading.Lock()

    def __call__(self) -> NDArray[Any]:
        with self._lock:
            if self._make is not None:
                self._value, self._make = self._make(), None
        assert self._value is not None
        return self._value


def raster_layers(raster: Any) -> dict[str, NDArray[Any]]:
    """``rgb`` and ``labels`` of ``raster`` where it has them (for ``maps.npz``)."""
    layers = {"rgb": raster.rgb, "labels": raster.labels}
    return {k: v for k, v in layers.items() if v is not None}


def add_colour_and_labels(
    jobs: FileJobs,
    raster: Any,
    grid_desc: Mapping[str, Any],
    outputs: OutputOptions,
    tags: list[Any],
) -> None:
    """``color.tif`` / ``color.png`` (mean colour, the PNG transparent without data) and
    ``labels.tif`` / ``labels.png`` of ``raster`` where it has them and ``outputs`` asks."""
    if raster.rgb is not None and outputs.wants("color"):
        rgb = raster.rgb
        desc = {"map": "color", **grid_desc}
        jobs.add(
            "color.tif",
            lambda p: write_tiff(
                p,
                rgb,
                description=desc,
                extratags=tags,
                compression=outputs.compression,
                workers=1,
            ),
        )
        if outputs.png:
            from ..viz import preview, write_png

            def colour_png(path: Path) -> None:
                shown = preview(rgb, outputs.preview_size)
                alpha = np.where(preview(raster.count, outputs.preview_size) > 0, 255, 0)
                write_png(path, np.dstack([shown, alpha.astype(np.uint8)]))

            jobs.add("color.png", colour_png, "preview")
    if raster.labels is not None and outputs.wants("labels"):
        labels = raster.labels
        shown = np.where(labels >= 0, labels.astype(np.float32), np.nan)
        add_map(jobs, "labels", labels, grid_desc, outputs, tags=tags, shown=shown)
