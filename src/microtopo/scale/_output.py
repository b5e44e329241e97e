"""Outputs of an out-of-core extraction, written tile by tile from the scratch grids.

The output contract of ``microtopo extract`` holds, with these differences (recorded in
``metadata.json`` under ``scale``):

- the TIFFs (tiled and compressed as every TIFF, :mod:`microtopo.io.tiff`) are written
  from an iterator of tiles, so no map is ever held whole;
- the PNGs are the in-memory ones (the same preview rule, read as every k-th row and
  column from the scratch grids);
- ``maps.npz`` (when asked for) is written when the grid has at most ``npz_max_pixels``
  pixels and its maps, held whole, fit in the available memory; otherwise it is left out
  and ``scale.npz`` says why;
- ``points.ply`` (``--points``) is not produced;
- ``height.tif`` and ``hillshade.tif`` are computed a band of rows at a time from the
  depth grid (:class:`~microtopo.scale._store.DerivedGrid`); with ``--fill R`` the filled
  depth and topography are made once into scratch grids, a band at a time with R rows
  of context (equal to the in-memory fill);
- with ``zarr=True`` (``--zarr``): ``maps.zarr``, a Zarr group with every grid (depth,
  count, the maps, rgb and labels when present) chunked by tile.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..types import GridSpec, Plane
from ._store import DerivedGrid, RawGrid

if TYPE_CHECKING:
    from ..outputs.maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["NPZ_MAX_PIXELS", "write_outputs"]

#: Largest grid (pixels) whose maps are also written whole to ``maps.npz``.
NPZ_MAX_PIXELS = 25_000_000


def _zarr(path: Path, raws: Mapping[str, RawGrid], tile: int, attrs: Mapping[str, Any]) -> None:
    """Every grid as a chunked array of a Zarr group, written a tile row at a time."""
    from .._optional import import_optional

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


class _Previewed:
    """A grid's tiles in TIFF order, read a band of rows at a time, keeping every
    ``step``-th row and column of each band as they pass (``step`` 0: none): the PNG's
    preview, equal to ``grid.read_strided(step)``, without reading the grid (or making a
    :class:`DerivedGrid`'s rows) a second time."""

    def __init__(self, grid: Any, step: int) -> None:
        self.grid, self.step = grid, int(step)
        self.rows, self.cols, self.channels = grid.rows, grid.cols, grid.channels
        self.dtype = grid.dtype
        self._parts: list[NDArray[Any]] = []

    def tiles(self, size: int) -> Iterator[NDArray[Any]]:
        for r0 in range(0, self.rows, size):
            band = self.grid.read(r0, r0 + size)
            if self.step:
                self._parts.append(band[(-r0) % self.step :: self.step, :: self.step].copy())
            for c0 in range(0, self.cols, size):
                yield band[:, c0 : c0 + size]

    def preview(self) -> NDArray[Any]:
        """The preview of the tiles read so far (all of them once the TIFF is written)."""
        return np.concatenate(self._parts)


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
    outputs: OutputOptions | None = None,
) -> dict[str, Any]:
    """Write TIFFs, PNGs, (maps.npz, maps.zarr) and metadata.json into ``tmp``; returns the
    metadata."""
    from .._memory import available_memory, human_bytes
    from ..io.numpy_formats import write_arrays
    from ..io.tiff import write_tiff
    from ..outputs.maps import (
        NODATA,
        TERRAIN_MAPS,
        TIFF_MAPS,
        OutputOptions,
        map_description,
        tiff_tags,
        write_metadata,
    )
    from ..topography import MAP_NAMES
    from ..viz import preview_step, write_hillshade_png, write_map_png, write_png

    outputs = OutputOptions() if outputs is None else outputs
    geo, tags = tiff_tags(plane, grid, crs)
    grid_desc = {"grid": grid.to_dict(), "plane": plane.to_dict(), "units": metadata["units"]}
    step = preview_step((grid.rows, grid.cols), outputs.preview_size)
    files: list[str] = []
    sources: dict[str, Any] = dict(raws)
    if outputs.fill is not None and outputs.wants_depth():
        metadata["fill"] = _fill_grids(sources, outputs.fill, float(grid.resolution))
    sources.update(_terrain_grids(sources["depth"], float(grid.resolution), outputs))
    names = [n for n in (*TIFF_MAPS, *TERRAIN_MAPS, "labels") if n in sources and outputs.wants(n)]
    for name in names:
        log.info("writing %s.tif (tiled)%s", name, f" and {name}.png" if outputs.png else "")
        source = _Previewed(sources[name], step if outputs.png else 0)
        write_tiff(
            tmp / f"{name}.tif",
            source,
            description=map_description(name, grid_desc),
            extratags=tags,
            compression=outputs.compression,
            nodata=NODATA.get(name),
        )
        files.append(f"{name}.tif")
        if not outputs.png:
            continue
        values = source.preview()
        if name == "hillshade":
            write_hillshade_png(tmp / "hillshade.png", values, max_side=None)
        else:
            if name == "labels":
                values = np.where(values >= 0, values.astype(np.float32), np.nan)
            write_map_png(tmp / f"{name}.png", name, values, max_side=None)
        files.append(f"{name}.png")
        del values
    if "rgb" in raws and outputs.wants("color"):
        desc = {"map": "color", **grid_desc}
        color = _Previewed(raws["rgb"], step if outputs.png else 0)
        write_tiff(
            tmp / "color.tif",
            color,
            description=desc,
            extratags=tags,
            compression=outputs.compression,
        )
        files.append("color.tif")
    if "rgb" in raws and outputs.png and outputs.wants("color"):
        rgb = color.preview()
        alpha = np.where(raws["count"].read_strided(step) > 0, 255, 0).astype(np.uint8)
        write_png(tmp / "color.png", np.dstack([rgb, alpha]))
        files.append("color.png")
    scale = metadata.setdefault("scale", {})
    scale["png_step"] = step
    # every map whole, plus valleys_raw and peaks_raw (float32) derived from topography
    npz_bytes = grid.size * (sum(r.dtype.itemsize * r.channels for r in raws.values()) + 8)
    have = available_memory()
    if not outputs.npz:
        scale["npz"] = "not asked for (--npz)"
    elif grid.size <= npz_max_pixels and npz_bytes > 0.8 * have:
        scale["npz"] = (
            f"not written: holding the maps whole needs about {human_bytes(npz_bytes)} of memory "
            f"but {human_bytes(have)} were available; the tiled TIFFs hold the same maps"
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
        write_arrays(tmp / "maps.npz", arrays, compress=False)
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
    metadata["outputs"] = outputs.describe((grid.rows, grid.cols))
    scale["png"] = metadata["outputs"]["png"]
    write_metadata(tmp, metadata, files, georeferencing=geo)
    return metadata


def _terrain_grids(depth: Any, resolution: float, outputs: OutputOptions) -> dict[str, Any]:
    """``height`` and ``hillshade`` as :class:`DerivedGrid` of the depth grid, where asked
    (:func:`~microtopo.outputs.maps.terrain_layer`)."""
    from functools import partial

    from ..outputs.maps import TERRAIN_HALO, terrain_layer

    dtypes = {"height": np.float32, "hillshade": np.uint8}
    return {
        name: DerivedGrid(
            partial(terrain_layer, name, resolution=resolution), [depth], dtype, TERRAIN_HALO
        )
        for name, dtype in dtypes.items()
        if outputs.wants(name)
    }


def _fill_grids(sources: dict[str, Any], radius: int, resolution: float) -> dict[str, Any]:
    """Fill the depth and topography grids of ``sources`` (replaced by scratch grids next to
    them), a band of rows at a time with ``radius`` rows of context: the same values as
    :func:`~microtopo.topography.fill_depth` of the whole maps. Returns the ``fill`` entry
    of ``metadata.json``."""
    from ..outputs.maps import fill_metadata
    from ..topography import fill_depth

    depth, smoothed, topo = sources["depth"], sources["smoothed"], sources["topography"]
    scratch = Path(depth.path).parent
    filled_depth = RawGrid(scratch / "depth_filled.raw", depth.rows, depth.cols, depth.dtype)
    filled_topo = RawGrid(scratch / "topography_filled.f32", depth.rows, depth.cols, np.float32)
    band = max(256, 4 * radius)
    n = 0
    for r0 in range(0, depth.rows, band):
        r1 = min(depth.rows, r0 + band)
        a, b = max(0, r0 - radius), min(depth.rows, r1 + radius)
        raw = depth.read(a, b)
        d, t, _ = fill_depth(raw, smoothed.read(a, b), topo.read(a, b), radius)
        core = slice(r0 - a, r1 - a)
        n += int(np.isnan(raw[core]).sum() - np.isnan(d[core]).sum())
        filled_depth.write(r0, d[core])
        filled_topo.write(r0, t[core])
    sources["depth"], sources["topography"] = filled_depth, filled_topo
    return fill_metadata(radius, resolution, n)
