"""TIFF maps: tiled, compressed, float32 with NaN = no data (the one TIFF writer).

Every TIFF microtopo writes -- single maps, multi-band stacks, RGB colour, and the tiles
of an out-of-core extraction -- goes through :func:`write_tiff`, so the layout and the
codecs are decided here once (``DESIGN.md``, "Outputs"):

- **tiled** ``TILE`` x ``TILE`` (the layout of a Cloud-Optimized GeoTIFF; GDAL, QGIS and
  rasterio read a window without decoding the whole file);
- compression ``"zstd"`` (default: level 1, with the floating-point predictor for float
  maps and the horizontal one for integers), ``"deflate"`` (zlib level 1, the same
  predictors: the most widely readable), ``"lzw"`` or ``"none"``; the tiles are encoded
  on all cores (the codecs release the GIL);
- row 0 at the top; the bytes are deterministic (no time stamp).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["COMPRESSIONS", "DEFAULT_COMPRESSION", "TILE", "read_tiff", "write_tiff"]

#: Codecs ``--compression`` accepts.
COMPRESSIONS = ("zstd", "deflate", "lzw", "none")
#: The default codec (measured in ``benchmarks/bench_cli.py``; see ``DESIGN.md``).
DEFAULT_COMPRESSION = "zstd"
#: Tile side in pixels (a multiple of 16, as the TIFF specification asks).
TILE = 512
#: Bytes of tiles tifffile encodes at a time on its threads (its default, 512 MB, held
#: that much of an out-of-core map's tiles in memory at once: ~450 MB of a streamed run's
#: peak, measured; 64 tiles of 1 MB keep both cores busy).
ENCODE_BUFFER = 64 << 20


class TileSource(Protocol):
    """A map too large to hold: its shape, dtype and tiles in TIFF order (``channels`` 3
    with uint8: an RGB image)."""

    rows: int
    cols: int
    channels: int
    dtype: np.dtype[Any]

    def tiles(self, size: int) -> Iterator[NDArray[Any]]: ...


def check_compression(compression: str) -> str:
    """The codec name, or an :class:`~microtopo.errors.InputError` naming the choices."""
    from ..errors import InputError

    if compression not in COMPRESSIONS:
        raise InputError(
            f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
        )
    return compression


def _codec(compression: str, dtype: np.dtype[Any]) -> dict[str, Any]:
    """tifffile's keyword arguments for ``compression`` of maps of ``dtype``."""
    check_compression(compression)
    if compression == "none":
        return {"compression": None}
    predictor = 3 if np.issubdtype(dtype, np.floating) else 2
    if compression == "lzw":
        return {"compression": "lzw", "predictor": predictor}
    codec = "zstd" if compression == "zstd" else "zlib"
    return {"compression": codec, "compressionargs": {"level": 1}, "predictor": predictor}


def write_tiff(
    path: str | os.PathLike[str],
    values: NDArray[Any] | TileSource,
    *,
    description: Mapping[str, Any] | None = None,
    extratags: Sequence[tuple[int, str, int, Any, bool]] = (),
    compression: str = DEFAULT_COMPRESSION,
    workers: int | None = None,
    band_names: Sequence[str] | None = None,
    nodata: int | None = None,
) -> None:
    """Write a map as a tiled, compressed TIFF.

    ``values``: a 2D map; a (bands, rows, cols) float stack (one page, one sample per band,
    planar configuration "separate", which GDAL reads as bands); a (rows, cols, 3) uint8
    colour image; or a :class:`TileSource` (an out-of-core grid, written a tile at a
    time). Floating maps are stored as float32 with NaN for no data, integer maps as they
    are. ``description`` (JSON-serialisable) goes into the ImageDescription tag, so a TIFF
    alone says where its pixels are. ``extratags`` are written as given (tifffile's
    ``(code, dtype, count, value, writeonce)``), e.g. the GeoTIFF tags of
    :func:`microtopo.io.geotiff.georeferencing`; float maps then also get
    ``GDAL_NODATA = nan``, integer maps ``GDAL_NODATA = nodata`` when it is given (the
    hillshade's 0, the labels' -1). ``workers``: threads encoding the tiles (default: all cores).
    ``band_names`` (one per band of a stack) become GDAL's band descriptions (the
    ``GDAL_METADATA`` tag), which QGIS and rasterio show.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     write_tiff(pathlib.Path(tmp) / "m.tif", np.eye(3), description={"map": "demo"})
    ...     arr, meta = read_tiff(pathlib.Path(tmp) / "m.tif")
    >>> arr.dtype, meta
    (dtype('float32'), {'map': 'demo'})
    """
    import tifffile

    tags = list(extratags)
    kwargs: dict[str, Any] = {"photometric": "minisblack"}
    data: Any
    if isinstance(values, np.ndarray) or not hasattr(values, "tiles"):
        arr = np.asarray(values)
        if np.issubdtype(arr.dtype, np.floating):
            arr = arr.astype(np.float32, copy=False)
        if arr.ndim == 3 and arr.shape[-1] == 3 and arr.dtype == np.uint8:
            kwargs["photometric"] = "rgb"
        elif arr.ndim == 3:
            if arr.shape[0] == 1:  # tifffile refuses a "separate" page of one sample
                arr = arr[0]
            else:
                kwargs["planarconfig"] = "separate"
        data, dtype = arr, arr.dtype
    else:
        source = values
        dtype = np.dtype(np.float32) if np.issubdtype(source.dtype, np.floating) else source.dtype

        def tiles() -> Iterator[NDArray[Any]]:
            for t in source.tiles(TILE):
                yield t.astype(dtype, copy=False)

        data = tiles()
        channels = int(getattr(source, "channels", 1))
        if channels == 3 and dtype == np.uint8:
            kwargs.update(shape=(source.rows, source.cols, 3), photometric="rgb")
        else:
            kwargs["shape"] = (source.rows, source.cols)
        kwargs["dtype"] = dtype
    if tags and (np.issubdtype(dtype, np.floating) or nodata is not None):
        value = "nan" if np.issubdtype(dtype, np.floating) else str(int(nodata or 0))
        tags.append((42113, "s", 0, value, True))  # GDAL_NODATA
    if band_names:
        tags.append((42112, "s", 0, _gdal_metadata(band_names), True))
    tifffile.imwrite(
        path,
        data,
        tile=(TILE, TILE),
        description=json.dumps(dict(description or {}), sort_keys=True),
        metadata=None,
        software="microtopo",
        extratags=tags,
        maxworkers=workers or os.cpu_count() or 1,
        buffersize=ENCODE_BUFFER,
        **_codec(compression, dtype),
        **kwargs,
    )


def _gdal_metadata(band_names: Sequence[str]) -> str:
    """The ``GDAL_METADATA`` XML giving each band its description."""
    from xml.sax.saxutils import escape

    items = "".join(
        f'<Item name="DESCRIPTION" sample="{k}" role="description">{escape(name)}</Item>'
        for k, name in enumerate(band_names)
    )
    return f"<GDALMetadata>{items}</GDALMetadata>"


def read_tiff(path: str | os.PathLike[str]) -> tuple[NDArray[Any], dict[str, Any]]:
    """Read a map written by :func:`write_tiff`: ``(array, description)``."""
    import tifffile

    with tifffile.TiffFile(path) as tif:
        page = tif.pages.first
        arr = page.asarray()
        desc = str(getattr(page, "description", ""))
    try:
        meta = json.loads(desc) if desc else {}
    except json.JSONDecodeError:
        meta = {"description": desc}
    return arr, meta
