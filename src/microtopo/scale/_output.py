"""Outputs of an out-of-core extraction, written tile by tile from the scratch grids.

The output contract of ``microtopo extract`` holds, with these differences (recorded in
``metadata.json`` under ``scale``):

- the TIFFs (tiled and compressed as every TIFF, :mod:`microtopo.io.tiff`) are written
  from an iterator of tiles, so no map is ever held whole; the chain's maps are encoded
  as each window of a tile row is made (:class:`ChainEncoding`), unless something reads
  their grids again (``maps.npz``, ``maps.zarr``, ``--fill``);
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
import os
import queue
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import MicrotopoError
from ..types import GridSpec, Plane
from ._store import DerivedGrid, RawGrid
from ._tiles import CHAIN_MAPS

if TYPE_CHECKING:
    from ..outputs.maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["NPZ_MAX_PIXELS", "StreamedOutputs"]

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


def _preview_rows(band: NDArray[Any], r0: int, step: int, c0: int = 0) -> NDArray[Any]:
    """Every ``step``-th row and column of the grid among those of ``band``, which starts
    at row ``r0`` and column ``c0``."""
    return band[(-r0) % step :: step, (-c0) % step :: step].copy()


def _stopped() -> MicrotopoError:
    return MicrotopoError("stopped: the job failed while its outputs were written")


class _Previewed:
    """A grid's tiles in TIFF order, read a band of rows at a time, keeping every
    ``step``-th row and column of each band as they pass (``step`` 0: none): the PNG's
    preview, equal to ``grid.read_strided(step)``, without reading the grid (or making a
    :class:`DerivedGrid`'s rows) a second time."""

    encoded = False

    def __init__(self, grid: Any, step: int, stop: threading.Event | None = None) -> None:
        self.grid, self.step, self.stop = grid, int(step), stop
        self.rows, self.cols, self.channels = grid.rows, grid.cols, grid.channels
        self.dtype = grid.dtype
        self._parts: list[NDArray[Any]] = []

    def _check_stop(self) -> None:
        if self.stop is not None and self.stop.is_set():
            raise _stopped()

    def tiles(self, size: int) -> Iterator[Any]:
        for r0 in range(0, self.rows, size):
            self._check_stop()
            band = self.grid.read(r0, r0 + size)
            if self.step:
                self._parts.append(_preview_rows(band, r0, self.step))
            for c0 in range(0, self.cols, size):
                yield band[:, c0 : c0 + size]

    def preview(self) -> NDArray[Any]:
        """The preview of the tiles read so far (all of them once the TIFF is written)."""
        return np.concatenate(self._parts)

    def close(self) -> None:
        """Nothing to give back (see :class:`_Encoded`)."""


#: What an :data:`Encoder` gives for each TIFF row of tiles of a grid, top to bottom: the
#: file holding the row's encoded tiles one after the other, their sizes in bytes, and
#: the row's part of the preview (None without one).
EncodedRow = tuple[str, list[int], NDArray[Any] | None]
#: ``encoder(name, grid, compression, step)``: the grid's tiles encoded elsewhere (the Dask
#: workers, :func:`encode_rows`), as :data:`EncodedRow` in TIFF order.
Encoder = Callable[[str, Any, str, int], Iterator[EncodedRow]]


def encode_rows(grid: Any, r0: int, compression: str, step: int, path: str) -> EncodedRow:
    """Encode the TIFF row of tiles of ``grid`` that starts at row ``r0`` into the file
    ``path`` (:func:`~microtopo.io.tiff.encode_tiles`); returns :data:`EncodedRow`."""
    from ..io.tiff import TILE, encode_tiles

    band = grid.read(r0, r0 + TILE)
    tiles = encode_tiles(band, compression)
    tmp = f"{path}.partial"
    with open(tmp, "wb") as f:
        for tile in tiles:
            f.write(tile)
    os.replace(tmp, path)
    return path, [len(t) for t in tiles], _preview_rows(band, r0, step) if step else None


class RowMaps:
    """Where :func:`~microtopo.scale._stream.chain_rows` puts the maps of one tile row: full
    width float32 rows, one array per map (:meth:`finish`), for the scratch grids."""

    def __init__(self, names: Sequence[str], r0: int, r1: int, cols: int) -> None:
        self.maps = {n: np.empty((r1 - r0, cols), dtype=np.float32) for n in names}

    def add(self, name: str, c0: int, values: NDArray[Any]) -> None:
        """Columns ``c0 : c0 + width`` of the tile row of map ``name``."""
        self.maps[name][:, c0 : c0 + values.shape[1]] = values

    def finish(self) -> dict[str, NDArray[np.float32]]:
        return self.maps

    def close(self) -> None:
        """Nothing to give back (see :class:`RowTiles`)."""


@dataclass(frozen=True)
class ChainEncoding:
    """The chain's maps encoded as TIFF tiles as they are made
    (:meth:`StreamedOutputs.chain_encoding`): no scratch grid, no second read. ``names``:
    the maps wanted; ``step``: the PNG previews' (0: none); ``folder``: where each TIFF
    row of tiles goes, one file a map; ``threads``: encoding threads (the codecs release
    the GIL)."""

    names: tuple[str, ...]
    compression: str
    step: int
    folder: str
    threads: int = 1

    def rows(self, r0: int, r1: int, cols: int) -> RowTiles:
        """The sink of tile row ``r0:r1`` (whole TIFF rows of tiles)."""
        return RowTiles(self, r0, r1, cols)


class RowTiles:
    """The other sink of :func:`~microtopo.scale._stream.chain_rows`: each block of columns
    (a whole number of TIFF tiles wide, or up to the grid's edge) is encoded as it comes,
    tile by tile (:func:`~microtopo.io.tiff.encode_tiles`, the bytes :func:`write_tiff`
    would make), and appended to the file of its map and TIFF row of tiles, with the
    preview's rows and columns; :meth:`finish` gives each map's :data:`EncodedRow` list,
    top to bottom."""

    def __init__(self, spec: ChainEncoding, r0: int, r1: int, cols: int) -> None:
        from concurrent.futures import ThreadPoolExecutor

        from ..io.tiff import TILE

        self.spec, self.r0, self.cols = spec, int(r0), int(cols)
        self.starts = list(range(r0, r1, TILE))
        self.pool = ThreadPoolExecutor(spec.threads) if spec.threads > 1 else None
        self.sizes: dict[tuple[str, int], list[int]] = {}
        self.parts: dict[tuple[str, int], list[NDArray[Any]]] = {}

    def _path(self, name: str, start: int) -> str:
        from ..io.tiff import TILE

        return os.path.join(self.spec.folder, f"{name}.c{start // TILE:06d}")

    def add(self, name: str, c0: int, values: NDArray[Any]) -> None:
        """Columns ``c0 : c0 + width`` of the tile row of map ``name``."""
        from ..io.tiff import TILE, encode_tiles

        spec, step = self.spec, self.spec.step
        width = values.shape[1]
        if width % TILE and c0 + width != self.cols:
            raise ValueError(f"columns {c0}:{c0 + width} are not whole TIFF tiles")
        for start in self.starts:
            band = values[start - self.r0 : start - self.r0 + TILE]
            cuts = [band[:, a : a + TILE] for a in range(0, width, TILE)]
            codecs = [spec.compression] * len(cuts)
            run = self.pool.map if self.pool is not None and len(cuts) > 1 else map
            tiles = [t[0] for t in run(encode_tiles, cuts, codecs)]
            key = (name, start)
            if key not in self.sizes:
                self.sizes[key], self.parts[key] = [], []
            with open(self._path(name, start) + ".partial", "ab" if self.sizes[key] else "wb") as f:
                for tile in tiles:
                    f.write(tile)
            self.sizes[key] += [len(t) for t in tiles]
            if step:
                self.parts[key].append(_preview_rows(band, start, step, c0))

    def finish(self) -> dict[str, list[EncodedRow]]:
        out: dict[str, list[EncodedRow]] = {}
        for (name, start), sizes in self.sizes.items():
            path = self._path(name, start)
            os.replace(path + ".partial", path)
            part = np.concatenate(self.parts[(name, start)], axis=1) if self.spec.step else None
            out.setdefault(name, []).append((path, sizes, part))
        self.close()
        return out

    def close(self) -> None:
        """Stop the threads (a tile row that failed leaves its files to the scratch
        folder's removal)."""
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None


class EncodedGrid:
    """A chain map held as its encoded TIFF rows of tiles (:class:`RowTiles`) in place of
    a scratch grid: the tile rows of the chain :meth:`add` them top to bottom, and its
    TIFF's writer takes each as it comes (:meth:`made`), on its own thread while the chain
    goes on; the files go as the TIFF is written."""

    channels = 1

    def __init__(self, rows: int, cols: int) -> None:
        from ..io.tiff import TILE

        self.rows, self.cols, self.dtype = int(rows), int(cols), np.dtype(np.float32)
        self.count = -(-self.rows // TILE)  # TIFF rows of tiles
        self._rows: queue.Queue[EncodedRow] = queue.Queue()

    def add(self, rows: Sequence[EncodedRow]) -> None:
        """The next TIFF rows of tiles, in order."""
        for row in rows:
            self._rows.put(row)

    def made(self, stop: threading.Event) -> Iterator[EncodedRow]:
        """Every TIFF row of tiles, top to bottom, each as soon as it is added; gives up
        when ``stop`` is set (the job failed)."""
        for _ in range(self.count):
            while True:
                try:
                    yield self._rows.get(timeout=WAIT_POLL_SECONDS)
                    break
                except queue.Empty:
                    if stop.is_set():
                        raise _stopped() from None

    def remove(self) -> None:
        """Nothing left: :class:`_Encoded` removed each file once copied."""


#: Seconds between two looks at the stop event while a TIFF waits for its next row.
WAIT_POLL_SECONDS = 0.2


class _Encoded(_Previewed):
    """A grid's tiles already encoded (:data:`Encoder`), read back one at a time from the
    files of :func:`encode_rows`, each file removed once read; the preview is made of the
    rows' parts."""

    encoded = True

    def __init__(self, grid: Any, rows: Iterator[EncodedRow], stop: threading.Event) -> None:
        super().__init__(grid, 0, stop)
        self._rows = rows

    def tiles(self, size: int) -> Iterator[Any]:
        from ..io.tiff import TILE

        if size != TILE:
            raise ValueError(f"the tiles were encoded {TILE} pixels wide, not {size}")
        for path, sizes, part in self._rows:
            self._check_stop()
            if part is not None:
                self._parts.append(part)
            with open(path, "rb") as f:
                for n in sizes:
                    tile = f.read(n)
                    if len(tile) != n:
                        raise MicrotopoError(
                            f"{path} holds fewer bytes than its encoded tiles (a worker's "
                            "file was truncated on the scratch disk); rerun the job"
                        )
                    yield tile
            os.unlink(path)

    def close(self) -> None:
        """Give back the rows not read (the encoder cancels their work)."""
        close = getattr(self._rows, "close", None)
        if close is not None:
            close()


class StreamedOutputs:
    """The files of an out-of-core extraction, written into ``tmp`` in two parts:
    :meth:`write_early`, the maps that need only the grids of pass 3 (depth, count,
    height, hillshade, labels; count and labels alone with ``--fill``, which changes the
    depth), which can run on a thread while the grid passes make the rest; then
    :meth:`write_rest`, the chain's maps, colour, (maps.npz, maps.zarr) and
    metadata.json. ``raws`` gains the chain's grids between the two."""

    def __init__(
        self,
        tmp: Path,
        raws: Mapping[str, RawGrid],
        *,
        plane: Plane,
        grid: GridSpec,
        tile_size: int,
        units: str | None,
        crs: Mapping[str, Any] | None,
        npz_max_pixels: int = NPZ_MAX_PIXELS,
        zarr: bool = False,
        outputs: OutputOptions | None = None,
        encoder: Encoder | None = None,
    ) -> None:
        from ..outputs.maps import OutputOptions, tiff_tags
        from ..viz import preview_step

        self.tmp, self.raws, self.grid, self.tile_size = tmp, raws, grid, int(tile_size)
        self.outputs = OutputOptions() if outputs is None else outputs
        self.npz_max_pixels, self.zarr = int(npz_max_pixels), bool(zarr)
        self.geo, self.tags = tiff_tags(plane, grid, crs)
        self.grid_desc = {"grid": grid.to_dict(), "plane": plane.to_dict(), "units": units}
        self.step = preview_step((grid.rows, grid.cols), self.outputs.preview_size)
        self.files: list[str] = []
        self.early: tuple[str, ...] = ("count", "labels")
        if self.outputs.fill is None:
            self.early = ("depth", "count", "height", "hillshade", "labels")
        self._done: set[str] = set()
        self._stop = threading.Event()
        self.encoder = encoder

    def _tiles(self, name: str, grid: Any, step: int) -> _Previewed:
        """The tiles of ``grid`` for its TIFF: encoded by the :data:`Encoder` when there is
        one, else read here (and encoded by :func:`~microtopo.io.tiff.write_tiff`)."""
        if isinstance(grid, EncodedGrid):
            return _Encoded(grid, grid.made(self._stop), self._stop)
        if self.encoder is None:
            return _Previewed(grid, step, self._stop)
        rows = self.encoder(name, grid, self.outputs.compression, step)
        return _Encoded(grid, rows, self._stop)

    def stop(self) -> None:
        """Make a :meth:`write_early` running on another thread give up at its next band
        of rows (the job failed; the folder is being removed)."""
        self._stop.set()

    def _names(self, sources: Mapping[str, Any]) -> list[str]:
        from ..outputs.maps import TERRAIN_MAPS, TIFF_MAPS

        every = (*TIFF_MAPS, *TERRAIN_MAPS, "labels")
        return [n for n in every if n in sources and self.outputs.wants(n) and n not in self._done]

    def write_early(self) -> None:
        """The TIFFs and PNGs of the maps in ``self.early``, and those of the chain's maps
        encoded as they are made (an :class:`EncodedGrid` in ``raws``): each of these on a
        thread of its own, copying every row of tiles as the chain makes it, so that no
        copy is left for the end of the job."""
        sources: dict[str, Any] = dict(self.raws)
        if self.outputs.fill is None:
            resolution = float(self.grid.resolution)
            sources.update(_terrain_grids(sources["depth"], resolution, self.outputs))
        names = self._names(sources)
        chain = [n for n in names if isinstance(sources[n], EncodedGrid)]
        written: dict[str, list[str]] = {}
        errors: list[BaseException] = []

        def write(name: str) -> None:
            try:
                written[name] = self._write_maps(sources, [name])
            except BaseException as exc:  # re-raised below, in this thread
                errors.append(exc)

        threads = [
            threading.Thread(target=write, args=(n,), name=f"microtopo-{n}", daemon=True)
            for n in chain
        ]
        for thread in threads:
            thread.start()
        try:
            self.files += self._write_maps(sources, [n for n in names if n in self.early])
        finally:
            for thread in threads:  # each ends with the chain's last row, or at a stop
                thread.join()
        if errors:
            raise errors[0]
        for name in chain:
            self.files += written[name]

    def write_rest(self, metadata: dict[str, Any]) -> dict[str, Any]:
        """Every other file, then metadata.json; returns the metadata."""
        from .._memory import available_memory, human_bytes
        from ..io.numpy_formats import write_arrays
        from ..outputs.maps import write_metadata
        from ..topography import MAP_NAMES

        raws, grid, outputs = self.raws, self.grid, self.outputs
        sources: dict[str, Any] = dict(raws)
        if outputs.fill is not None and outputs.wants_depth():
            metadata["fill"] = _fill_grids(sources, outputs.fill, float(grid.resolution))
        sources.update(_terrain_grids(sources["depth"], float(grid.resolution), outputs))
        self.files += self._write_maps(sources, self._names(sources))
        self._write_color()
        files = self.files
        scale = metadata.setdefault("scale", {})
        scale["png_step"] = self.step
        # every map whole, plus valleys_raw and peaks_raw (float32) derived from topography
        npz_bytes = grid.size * (sum(r.dtype.itemsize * r.channels for r in raws.values()) + 8)
        have = available_memory()
        if not outputs.npz:
            scale["npz"] = "not asked for (--npz)"
        elif grid.size <= self.npz_max_pixels and npz_bytes > 0.8 * have:
            scale["npz"] = (
                f"not written: holding the maps whole needs about {human_bytes(npz_bytes)} of "
                f"memory but {human_bytes(have)} were available; the tiled TIFFs hold the same "
                "maps"
            )
            log.warning("maps.npz %s", scale["npz"])
        elif grid.size <= self.npz_max_pixels:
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
            write_arrays(self.tmp / "maps.npz", arrays, compress=False)
            del arrays
            files.append("maps.npz")
            scale["npz"] = "written"
        else:
            scale["npz"] = (
                f"not written: the grid has {grid.size} pixels, more than npz_max_pixels = "
                f"{self.npz_max_pixels}; the tiled TIFFs hold the same maps"
            )
        if self.zarr:
            _zarr(self.tmp / "maps.zarr", raws, self.tile_size, self.grid_desc)
            files.append("maps.zarr")
        metadata["outputs"] = outputs.describe((grid.rows, grid.cols))
        scale["png"] = metadata["outputs"]["png"]
        write_metadata(self.tmp, metadata, files, georeferencing=self.geo)
        return metadata

    def _write_maps(self, sources: Mapping[str, Any], names: list[str]) -> list[str]:
        """The TIFFs and PNGs of ``names``, one after the other; returns their files."""
        png = self.outputs.png
        # every map's tiles asked for at once: an encoder's workers go on with the next
        # maps while a TIFF is written here
        tiles = {name: self._tiles(name, sources[name], self.step if png else 0) for name in names}
        files: list[str] = []
        try:
            for name in names:
                files += self._write_map(name, tiles[name])
                if name in CHAIN_MAPS and not self._read_again():
                    sources[name].remove()  # its scratch, gone as soon as its TIFF is made
        finally:
            for source in tiles.values():
                source.close()
        return files

    def _read_again(self) -> bool:
        """Whether the chain's grids are read again once their TIFFs are written (by
        ``maps.npz`` or ``maps.zarr``)."""
        return reads_chain_again(self.outputs, self.grid, self.npz_max_pixels, self.zarr)

    def chain_encoding(self, scratch: Path, threads: int) -> ChainEncoding | None:
        """How the chain's maps are encoded as they are made, or None where they go to
        scratch grids first (:func:`encodes_chain`)."""
        outputs = self.outputs
        if not encodes_chain(outputs, self.grid, self.npz_max_pixels, self.zarr, self.tile_size):
            return None
        folder = scratch / "chain-tiles"
        folder.mkdir(exist_ok=True)
        names = tuple(n for n in CHAIN_MAPS if outputs.wants(n))
        step = self.step if outputs.png else 0
        return ChainEncoding(names, outputs.compression, step, str(folder), int(threads))

    def _write_map(self, name: str, source: _Previewed) -> list[str]:
        from ..io.tiff import write_tiff
        from ..outputs.maps import NODATA, map_description
        from ..viz import write_hillshade_png, write_map_png

        tmp, png = self.tmp, self.outputs.png
        log.info("writing %s.tif (tiled)%s", name, f" and {name}.png" if png else "")
        write_tiff(
            tmp / f"{name}.tif",
            source,
            description=map_description(name, self.grid_desc),
            extratags=self.tags,
            compression=self.outputs.compression,
            nodata=NODATA.get(name),
        )
        self._done.add(name)
        if not png:
            return [f"{name}.tif"]
        values = source.preview()
        if name == "hillshade":
            write_hillshade_png(tmp / "hillshade.png", values, max_side=None)
        else:
            if name == "labels":
                values = np.where(values >= 0, values.astype(np.float32), np.nan)
            write_map_png(tmp / f"{name}.png", name, values, max_side=None)
        del values
        return [f"{name}.tif", f"{name}.png"]

    def _write_color(self) -> None:
        from ..io.tiff import write_tiff
        from ..viz import write_png

        raws, outputs = self.raws, self.outputs
        if "rgb" not in raws or not outputs.wants("color"):
            return
        color = self._tiles("color", raws["rgb"], self.step if outputs.png else 0)
        try:
            write_tiff(
                self.tmp / "color.tif",
                color,
                description={"map": "color", **self.grid_desc},
                extratags=self.tags,
                compression=outputs.compression,
            )
        finally:
            color.close()
        self.files.append("color.tif")
        if outputs.png:
            alpha = np.where(raws["count"].read_strided(self.step) > 0, 255, 0).astype(np.uint8)
            write_png(self.tmp / "color.png", np.dstack([color.preview(), alpha]))
            self.files.append("color.png")


def reads_chain_again(
    outputs: OutputOptions, grid: GridSpec, npz_max_pixels: int, zarr: bool
) -> bool:
    """Whether the chain's grids are read again once their TIFFs are written: by
    ``maps.npz`` (on grids small enough for it) or ``maps.zarr``."""
    npz = outputs.npz and grid.size <= npz_max_pixels
    return bool(npz or zarr)


def encodes_chain(
    outputs: OutputOptions, grid: GridSpec, npz_max_pixels: int, zarr: bool, tile_size: int
) -> bool:
    """Whether the chain's maps are encoded as TIFF tiles as they are made
    (:class:`ChainEncoding`) rather than written to scratch grids first: when nothing
    reads them again (:func:`reads_chain_again`), ``--fill`` does not change them before
    writing, and each tile row holds whole TIFF rows of tiles (``tile_size`` a multiple
    of 512). It saves the scratch disk of the seven float32 maps (28 B a pixel) and a
    write and a read of them."""
    from ..io.tiff import TILE

    again = reads_chain_again(outputs, grid, npz_max_pixels, zarr)
    return not again and outputs.fill is None and tile_size % TILE == 0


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
