"""Write a :class:`~microtopo.TopographyMaps` per the output contract.

``OUTDIR/`` receives (names are stable; new files may be added, none renamed):

- ``depth.tif smoothed.tif topography.tif valleys.tif peaks.tif count.tif coverage.tif``:
  single-band TIFF, float32 with NaN = no data (count: int32), row 0 at the top;
  ``labels.tif`` (int16, -1 = no labelled point) when the cloud has labels;
- ``*.png``: 8-bit renders of the same maps (colour maps in :mod:`microtopo.viz`), plus
  ``color.png`` (mean colour) when the cloud has colours;
- ``maps.npz``: every map by its name (depth float64, the others float32), plus ``count``,
  ``rgb``, ``labels``;
- ``metadata.json``: parameters, plane, grid, units, log floor, timings, file list;
- ``points.ply`` (when ``cloud`` is given): the input points (with the faces of a mesh)
  and per-point ``topography``, ``valleys`` and ``peaks``; ``points.las`` / ``points.laz``
  instead with ``points_format="las"`` / ``"laz"`` (the fields as extra-bytes dimensions,
  the header scales and CRS of a LAS input kept);
- with ``crs`` (the ``meta["crs"]`` of a georeferenced input): ``metadata.json`` gets a
  ``georeferencing`` entry (the plane-frame -> CRS 4x4 matrix) and, for a near-horizontal
  support plane, every TIFF is a GeoTIFF (see :mod:`microtopo.io.geotiff`);
- ``overview.png`` (with ``figure=True``): the paper's Fig. 2 panels;
- on a curved support (cylinder, quadric, patch mosaic): ``area_scale.tif`` and
  ``length_scale.tif``, the per-pixel distortion of the map against the support
  (:meth:`~microtopo.Raster.distortion`; also in ``maps.npz``); georeferencing is then
  not written (the grid is not a plane of the CRS);
- ``extra_maps`` (e.g. ``patch_id`` of a patch mosaic): one more TIFF, PNG and NPZ entry
  each.

Everything is written into a temporary folder that replaces ``OUTDIR`` only when complete.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._atomic import atomic_output_dir
from .numpy_formats import write_arrays
from .tiff import write_tiff

if TYPE_CHECKING:
    from ..topography import TopographyMaps
    from ..types import PointCloud

log = logging.getLogger("microtopo")

__all__ = ["TIFF_MAPS", "write_maps"]

#: Maps written as TIFF and PNG, in this order.
TIFF_MAPS = ("depth", "smoothed", "topography", "valleys", "peaks", "count", "coverage")
#: Formats of the optional per-point output (``points.<format>``).
POINTS_FORMATS = ("ply", "las", "laz")


def write_maps(
    maps: TopographyMaps,
    outdir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    cloud: PointCloud | None = None,
    figure: bool = False,
    extra_metadata: Mapping[str, Any] | None = None,
    points_format: str = "ply",
    crs: Mapping[str, Any] | None = None,
    extra_maps: Mapping[str, NDArray[Any]] | None = None,
) -> Path:
    """Write ``maps`` into ``outdir`` (see the module docstring); returns the folder.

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
    from ..viz import render_map, write_png
    from .geotiff import georeferencing

    check_points_format(points_format)
    geo: dict[str, Any] | None = None
    tags: list[Any] = []
    curved = maps.raster.support is not None
    if crs is not None and not curved:
        geo, tags = georeferencing(maps.plane, maps.grid, crs)
    grid_desc = grid_description(maps)
    with atomic_output_dir(outdir, overwrite=overwrite) as tmp:
        files: list[str] = []
        for name in TIFF_MAPS:
            values = maps.map(name)
            write_tiff(
                tmp / f"{name}.tif",
                values,
                description={"map": name, **grid_desc},
                extratags=tags,
            )
            write_png(tmp / f"{name}.png", render_map(name, values))
            files += [f"{name}.tif", f"{name}.png"]
        arrays: dict[str, NDArray[Any]] = {n: maps.map(n) for n in MAP_NAMES}
        arrays["count"] = maps.count
        files += write_colour_and_labels(tmp, maps.raster, arrays, grid_desc, tags)
        more = dict(extra_maps or {})
        if curved:
            more["area_scale"], more["length_scale"] = maps.raster.distortion()
        for name, values in more.items():
            write_tiff(tmp / f"{name}.tif", values, description={"map": name, **grid_desc})
            shown = np.where(values >= 0, values, np.nan) if name == "patch_id" else values
            write_png(tmp / f"{name}.png", render_map(name, np.asarray(shown, dtype=float)))
            arrays[name] = values
            files += [f"{name}.tif", f"{name}.png"]
        write_arrays(tmp / "maps.npz", arrays, compress=True)
        files.append("maps.npz")
        if cloud is not None:
            from . import write_points

            name = f"points.{points_format}"
            write_points(tmp / name, cloud, fields=maps.at_points())
            files.append(name)
        if figure:
            from ..viz import overview_figure

            fig = overview_figure(maps)
            fig.savefig(tmp / "overview.png", metadata={"Software": None})
            files.append("overview.png")
        meta = maps.metadata()
        meta["mesh_mode"] = maps.raster.mesh_mode
        if maps.raster.mesh_mode == "faces":
            meta["count_definition"] = "number of mesh triangles covering the pixel centre"
            meta["depth_definition"] = (
                "z-buffer: barycentric depth of the triangle nearest to the viewer"
                if maps.raster.aggregate != "farthest"
                else "z-buffer: barycentric depth of the farthest triangle"
            )
        if geo is not None:
            meta["georeferencing"] = geo
        if extra_metadata:
            meta.update(extra_metadata)
        meta["files"] = sorted([*files, "metadata.json"])
        (tmp / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
    log.info("wrote %d files to %s", len(files) + 1, outdir)
    return Path(outdir)


def check_points_format(points_format: str) -> None:
    """Refuse a ``points.<format>`` that :func:`write_maps` cannot write."""
    from ..errors import InputError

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


def write_colour_and_labels(
    tmp: Path,
    raster: Any,
    arrays: dict[str, NDArray[Any]],
    grid_desc: Mapping[str, Any],
    tags: list[Any],
) -> list[str]:
    """``color.png`` (mean colour, transparent without data) and ``labels.tif`` /
    ``labels.png`` of ``raster`` where it has them, adding ``rgb`` / ``labels`` to
    ``arrays`` (``maps.npz``); returns the files written."""
    from ..viz import render, write_png

    files: list[str] = []
    if raster.rgb is not None:
        arrays["rgb"] = raster.rgb
        alpha = np.where(raster.count > 0, 255, 0).astype(np.uint8)
        write_png(tmp / "color.png", np.dstack([raster.rgb, alpha]))
        files.append("color.png")
    if raster.labels is not None:
        labels = raster.labels
        arrays["labels"] = labels
        write_tiff(
            tmp / "labels.tif", labels, description={"map": "labels", **grid_desc}, extratags=tags
        )
        shown = np.where(labels >= 0, labels.astype(float), np.nan)
        write_png(tmp / "labels.png", render(shown, cmap="viridis", limits=(0, 1)))
        files += ["labels.tif", "labels.png"]
    return files
