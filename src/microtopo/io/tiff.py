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
- row 0 at the top; the bytes are deterministic (no time stamp);
- the tiles may be encoded elsewhere (:func:`encode_tiles`, e.g. by the Dask workers of an
  out-of-core extraction) and handed over as bytes: the file is byte for byte the one
  :func:`write_tiff` makes from the values.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "COMPRESSIONS",
    "DEFAULT_COMPRESSION",
    "TILE",
    "encode_tiles",
    "read_tiff",
    "write_tiff",
]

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
    with uint8: an RGB image). With ``encoded`` true, ``tiles`` yields each tile already
    encoded by :func:`encode_tiles` with the ``compression`` given to :func:`write_tiff`."""

    rows: int
    cols: int
    channels: int
    dtype: np.dtype[Any]

    def tiles(self, size: int) -> Iterator[NDArray[Any]] | Iterator[bytes]: ...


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


def _stored_dtype(dtype: Any) -> np.dtype[Any]:
    """The dtype a map is stored as: float32 for floating maps, else its own."""
    dtype = np.dtype(dtype)
    return np.dtype(np.float32) if np.issubdtype(dtype, np.floating) else dtype


def encode_tiles(band: NDArray[Any], compression: str = DEFAULT_COMPRESSION) -> list[bytes]:
    """The TIFF tiles of a band of rows, encoded exactly as :func:`write_tiff` encodes them.

    ``band``: rows ``k * TILE`` to ``(k + 1) * TILE`` of a map (fewer at its bottom), full
    width; 2D, or (rows, cols, 3) uint8 for colour. Returns the encoded tiles, left to
    right: each tile zero-padded to ``TILE`` x ``TILE``, the predictor (along its rows)
    then the codec of ``compression`` applied by tifffile's own functions, so the
    bytes handed to :func:`write_tiff` (a :class:`TileSource` with ``encoded`` true) give
    the file it writes from the values (tested byte for byte). The codecs release the GIL.

    Examples
    --------
    >>> import numpy as np
    >>> tiles = encode_tiles(np.zeros((10, TILE + 1)))
    >>> len(tiles), all(isinstance(t, bytes) for t in tiles)
    (2, True)
    """
    import tifffile

    arr = np.asarray(band)
    arr = arr.astype(_stored_dtype(arr.dtype), copy=False)
    codec = _codec(compression, arr.dtype)
    if arr.ndim == 2:
        arr = arr[..., None]  # one sample per pixel: tiles of TILE x TILE x 1, as tifffile
    predict = tifffile.TIFF.PREDICTORS[codec["predictor"]] if "predictor" in codec else None
    if codec.get("predictor") == 3 and arr.shape[2] == 1 and sys.byteorder == "little":
        from .._jit import compiled

        if compiled():  # else imagecodecs' C beats the kernel run as Python
            predict = _float_predictor  # the same bytes, about ten times faster
    name = codec["compression"]
    compress = None
    if name is not None:
        tag = tifffile.COMPRESSION.ADOBE_DEFLATE if name == "zlib" else name
        compress = tifffile.TIFF.COMPRESSORS[tifffile.enumarg(tifffile.COMPRESSION, tag).value]
    args = codec.get("compressionargs", {})
    shape = (TILE, TILE, arr.shape[2])
    out = []
    for c0 in range(0, arr.shape[1], TILE):
        tile = np.ascontiguousarray(arr[:TILE, c0 : c0 + TILE])
        if tile.shape != shape:
            tile = np.pad(tile, [(0, s - t) for s, t in zip(shape, tile.shape, strict=True)])
        if compress is None:
            out.append(tile.tobytes())
            continue
        data = predict(tile, axis=-2) if predict is not None else tile
        out.append(bytes(compress(data, **args)))
    return out


def _float_predictor(tile: NDArray[Any], axis: int = -2) -> NDArray[np.uint8]:
    """tifffile's floating-point predictor (``TIFF.PREDICTORS[3]``) of a (rows, cols, 1)
    float32 tile, by :func:`~microtopo.io._kernels.float_predictor` (``axis``: tifffile's
    argument, always along the rows here)."""
    from ._kernels import float_predictor

    values = np.ascontiguousarray(tile).reshape(tile.shape[0], -1).view(np.uint8)
    out = np.empty_like(values)
    float_predictor(values, out)
    return out


class _EncodedMap:
    """A 2D float map as a :class:`TileSource` of tiles encoded by :func:`encode_tiles`,
    ``workers`` bands of rows at a time (the codecs and the predictor release the GIL)."""

    encoded = True
    channels = 1

    def __init__(self, values: NDArray[Any], compression: str, workers: int) -> None:
        self.values, self.compression, self.workers = values, compression, int(workers)
        self.rows, self.cols = values.shape
        self.dtype = np.dtype(np.float32)

    def tiles(self, size: int) -> Iterator[bytes]:
        from concurrent.futures import ThreadPoolExecutor
        from itertools import repeat

        bands = (self.values[r0 : r0 + TILE] for r0 in range(0, self.rows, TILE))
        if self.workers <= 1:
            for band in bands:
                yield from encode_tiles(band, self.compression)
            return
        with ThreadPoolExecutor(self.workers) as pool:
            for tiles in pool.map(encode_tiles, bands, repeat(self.compression)):
                yield from tiles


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
    time; its tiles may come encoded by :func:`encode_tiles`). Floating maps are stored
    as float32 with NaN for no data, integer maps as they are. ``description``
    (JSON-serialisable) goes into the ImageDescription tag, so a TIFF alone says where its
    pixels are. ``extratags`` are written as given (tifffile's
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

    if (
        isinstance(values, np.ndarray)
        and values.ndim == 2
        and np.issubdtype(values.dtype, np.floating)
        and check_compression(compression) != "none"
    ):  # the tiles encoded here: the same bytes, with the faster float predictor
        values = _EncodedMap(values, compression, workers or os.cpu_count() or 1)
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
        dtype = _stored_dtype(source.dtype)

        channels = int(getattr(source, "channels", 1))

        def tiles() -> Iterator[NDArray[Any]]:
            for t in source.tiles(TILE):
                t = cast(NDArray[Any], t).astype(dtype, copy=False)
                # a samples axis, as the whole-map path has: tifffile then applies the
                # predictor along the rows of every tile (without it, along the columns
                # of a one-column map: its issue 185, a file that read back wrong)
                yield t[..., None] if channels == 1 else t

        data = source.tiles(TILE) if getattr(source, "encoded", False) else tiles()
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
