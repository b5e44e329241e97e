"""Outputs of an out-of-core extraction, written tile by tile from the scratch grids.

The output contract of ``microtopo extract`` holds, with these differences (recorded in
``metadata.json`` under ``scale``):

- the TIFFs are **tiled** (``tile_size`` x ``tile_size``), written from an iterator of
  tiles, so no map is ever held whole; same dtype, NaN and description, zlib at level
  ``ZLIB_LEVEL``;
- the PNGs are renders of the map at full resolution when it has at most
  ``PREVIEW_MAX_SIDE`` pixels on its long side (then identical to the in-memory PNGs),
  otherwise of every k-th row and column (a preview, ``png_step`` in the metadata);
- ``maps.npz`` is written when the grid has at most ``npz_max_pixels`` pixels and its
  maps, held whole, fit in the available memory; otherwise it is left out and
  ``scale.npz`` says why;
- ``points.ply`` (``--points``) is not produced;
- with ``zarr=True`` (``--zarr``): ``maps.zarr``, a Zarr group with every grid (depth,
  count, the maps, rgb and labels when present) chunked by tile.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..types import GridSpec, Plane
from ._store import RawGrid

log = logging.getLogger("microtopo")

__all__ = ["NPZ_MAX_PIXELS", "PREVIEW_MAX_SIDE", "write_outputs"]

#: Largest grid (pixels) whose maps are also written whole to ``maps.npz``.
NPZ_MAX_PIXELS = 25_000_000
#: zlib level of the tiled TIFFs: 1 writes about twice as fast as the default 6 for a
#: file a few percent larger (float maps barely compress); the values are the same.
ZLIB_LEVEL = 1
#: PNG renders are decimated to at most this many pixels on the long side.
PREVIEW_MAX_SIDE = 4096


def _tiff(
    path: Path,
    grid: RawGrid,
    tile: int,
    description: Mapping[str, Any],
    tags: list[Any],
) -> None:
    import tifffile

    tags = list(tags)
    out_dtype = grid.dtype
    if np.issubdtype(grid.dtype, np.floating):
        out_dtype = np.dtype(np.float32)
        if tags:
            tags.append((42113, "s", 0, "nan", True))  # GDAL_NODATA

    def tiles() -> Any:
        for t in grid.tiles(tile):
            yield t.astype(out_dtype, copy=False)

    tifffile.imwrite(
        path,
        tiles(),
        shape=(grid.rows, grid.cols),
        dtype=out_dtype,
        tile=(tile, tile),
        photometric="minisblack",
        compression="zlib",
        compressionargs={"level": ZLIB_LEVEL},
        description=json.dumps(dict(description), sort_keys=True),
        metadata=None,
        software="microtopo",
        extratags=tags,
        maxworkers=2,
    )


def _zarr(path: Path, raws: Mapping[str, RawGrid], tile: int, attrs: Mapping[str, Any]) -> None:
    """Every grid as a chunked array of a Zarr group, written a tile row at a time."""
    from ._dask import import_optional

    zarr = import_optional("zarr", "pip install 'microtopo[scale]'  (or: pip install zarr)")
    group = zarr.open_group(str(path), mode="w")
    group.attrs.update(dict(attrs))
    for name, grid in raws.items():
        shape: tuple[int, ...] = (grid.rows, grid.cols)
        chunks: tuple[int, ...] = (tile, tile)
        if grid.channels > 1:
            shape, chunks = (*shape, grid.channels), (*chunks, grid.channels)
        fill = np.nan if np.issubdtype(grid.dtype, np.floating) else 0
        arr = group.create_array(
            name, shape=shape, chunks=chunks, dtype=grid.dtype, fill_value=fill
        )
        for r0 in range(0, grid.rows, tile):
            arr[r0 : r0 + tile] = grid.read(r0, r0 + tile)


def write_outputs(
    tmp: Path,
    raws: Mapping[str, RawGrid],
    *,
    plane: Plane,
    grid: GridSpec,
    tile_size: int,
    metadata: dict[str, Any],
    crs: Mapping[str, Any] | None,
    npz_max_pixels: int = NPZ_MAX_PIXELS,
    zarr: bool = False,
) -> dict[str, Any]:
    """Write TIFFs, PNGs, (maps.npz, maps.zarr) and metadata.json into ``tmp``; returns the
    metadata."""
    from ..io.geotiff import georeferencing
    from ..io.maps import TIFF_MAPS
    from ..io.numpy_formats import write_arrays
    from ..raster import available_memory
    from ..raster._rasterize import _human
    from ..topography import MAP_NAMES
    from ..viz import render, render_map, write_png

    geo: dict[str, Any] | None = None
    tags: list[Any] = []
    if crs is not None:
        geo, tags = georeferencing(plane, grid, crs)
    grid_desc = {"grid": grid.to_dict(), "plane": plane.to_dict(), "units": metadata["units"]}
    step = max(1, math.ceil(max(grid.rows, grid.cols) / PREVIEW_MAX_SIDE))
    files: list[str] = []
    count_preview = raws["count"].read_strided(step)
    names = list(TIFF_MAPS) + (["labels"] if "labels" in raws else [])
    for name in names:
        log.info("writing %s.tif (tiled) and %s.png", name, name)
        _tiff(tmp / f"{name}.tif", raws[name], tile_size, {"map": name, **grid_desc}, tags)
        files.append(f"{name}.tif")
        values = raws[name].read_strided(step)
        if name == "labels":
            shown = np.where(values >= 0, values.astype(float), np.nan)
            write_png(tmp / "labels.png", render(shown, cmap="viridis", limits=(0, 1)))
        else:
            write_png(tmp / f"{name}.png", render_map(name, values))
        files.append(f"{name}.png")
        del values
    if "rgb" in raws:
        rgb = raws["rgb"].read_strided(step)
        alpha = np.where(count_preview > 0, 255, 0).astype(np.uint8)
        write_png(tmp / "color.png", np.dstack([rgb, alpha]))
        files.append("color.png")
    scale = metadata.setdefault("scale", {})
    scale["png_step"] = step
    # every map whole, plus valleys_raw and peaks_raw (float32) derived from topography
    npz_bytes = grid.size * (sum(r.dtype.itemsize * r.channels for r in raws.values()) + 8)
    have = available_memory()
    if grid.size <= npz_max_pixels and npz_bytes > 0.8 * have:
        scale["npz"] = (
            f"not written: holding the maps whole needs about {_human(npz_bytes)} of memory "
            f"but {_human(have)} were available; the tiled TIFFs hold the same maps"
        )
        log.warning("maps.npz %s", scale["npz"])
    elif grid.size <= npz_max_pixels:
        arrays: dict[str, NDArray[Any]] = {}
        for name in MAP_NAMES:
            if name in ("valleys_raw", "peaks_raw"):
                topo = arrays["topography"]
                arrays[name] = np.maximum(topo if name == "valleys_raw" else -topo, 0.0)
            else:
                arrays[name] = raws[name].read(0, grid.rows)
        arrays["count"] = raws["count"].read(0, grid.rows)
        for extra in ("rgb", "labels"):
            if extra in raws:
                arrays[extra] = raws[extra].read(0, grid.rows)
        write_arrays(tmp / "maps.npz", arrays, compress=True)
        del arrays
        files.append("maps.npz")
        scale["npz"] = "written"
    else:
        scale["npz"] = (
            f"not written: the grid has {grid.size} pixels, more than npz_max_pixels = "
            f"{npz_max_pixels}; the tiled TIFFs hold the same maps"
        )
    if zarr:
        _zarr(tmp / "maps.zarr", raws, tile_size, grid_desc)
        files.append("maps.zarr")
    scale["png"] = (
        "full resolution"
        if step == 1
        else f"preview: every {step}th row and column (the TIFFs are full resolution)"
    )
    if geo is not None:
        metadata["georeferencing"] = geo
    metadata["microtopo_version"] = __version__
    metadata["files"] = sorted([*files, "metadata.json"])
    (tmp / "metadata.json").write_text(json.dumps(metadata, indent=2) + "\n")
    return metadata
