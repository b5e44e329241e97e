"""Scratch storage of an out-of-core extraction: raw grids on disk and point buckets.

Grids are plain row-major binary files read and written a band of rows at a time with
ordinary file I/O (no memory map: mapped pages would count as resident memory), so the
memory used is that of one band, whatever the size of the grid.

Points are bucketed by **row band** of the final grid: pass 3 appends every chunk's
``(pixel within the band, depth[, rgb][, label])`` records to the band's file, in input
order. All points of a pixel therefore land in one band file, in the order the in-memory
path sees them, so every aggregate, the median included, is computed per band exactly as
:func:`microtopo.rasterize` computes it for the whole cloud.
"""

from __future__ import annotations

import ctypes
import functools
import mmap
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from ..types import GridSpec

__all__ = ["Bands", "BucketWriter", "DerivedGrid", "RawGrid", "aggregate_band", "record_dtype"]

#: Name stem of the scratch folders (see :func:`scratch_folder`).
SCRATCH_STEM = ".microtopo-scratch-"


class RawGrid:
    """A ``rows x cols`` (x ``channels``) array in a raw file, accessed by row bands."""

    def __init__(
        self, path: Path, rows: int, cols: int, dtype: Any, channels: int = 1, fill: Any = None
    ) -> None:
        self.path = Path(path)
        self.rows, self.cols, self.channels = int(rows), int(cols), int(channels)
        self.dtype = np.dtype(dtype)
        self.row_bytes = self.cols * self.channels * self.dtype.itemsize
        with open(self.path, "wb") as f:
            f.truncate(self.rows * self.row_bytes)
        if fill is not None and fill != 0:
            block = max(1, (64 << 20) // max(self.row_bytes, 1))
            for r0 in range(0, self.rows, block):
                r1 = min(self.rows, r0 + block)
                self.write(r0, np.full(self._shape(r1 - r0), fill, dtype=self.dtype))

    def _shape(self, nrows: int) -> tuple[int, ...]:
        if self.channels == 1:
            return (nrows, self.cols)
        return (nrows, self.cols, self.channels)

    def write(self, r0: int, values: NDArray[Any]) -> None:
        """Write full-width rows starting at ``r0``."""
        arr = np.ascontiguousarray(values, dtype=self.dtype)
        with open(self.path, "r+b") as f:
            f.seek(r0 * self.row_bytes)
            f.write(memoryview(cast(Any, arr)).cast("B"))

    def read(self, r0: int, r1: int) -> NDArray[Any]:
        """Rows ``r0:r1`` (full width)."""
        r0, r1 = max(0, r0), min(self.rows, r1)
        out = np.empty(self._shape(max(0, r1 - r0)), dtype=self.dtype)
        if out.size:
            with open(self.path, "rb") as f:
                f.seek(r0 * self.row_bytes)
                f.readinto(memoryview(cast(Any, out)).cast("B"))
        return out

    def read_strided(self, step: int) -> NDArray[Any]:
        """Every ``step``-th row and column (a preview), reading one row at a time."""
        rows = range(0, self.rows, step)
        ncols = len(range(0, self.cols, step))
        shape = (len(rows), ncols) if self.channels == 1 else (len(rows), ncols, self.channels)
        out = np.empty(shape, dtype=self.dtype)
        for i, r in enumerate(rows):
            out[i] = self.read(r, r + 1)[0, ::step]
        return out

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


class BandedGrid(RawGrid):
    """A grid stored as one raw file per band of rows (``starts[k] <= row < starts[k + 1]``),
    each written whole by one :meth:`write` (of rows ``starts[k]:starts[k + 1]``): Dask tasks
    on several machines then never write the same file. Read like a :class:`RawGrid`; a
    band not written yet reads as ``fill``."""

    def __init__(
        self,
        path: Path,
        starts: Sequence[int],
        cols: int,
        dtype: Any,
        channels: int = 1,
        fill: Any = 0,
    ) -> None:
        self.path = Path(path)
        self.starts = [int(s) for s in starts]
        self.rows, self.cols, self.channels = self.starts[-1], int(cols), int(channels)
        self.dtype = np.dtype(dtype)
        self.row_bytes = self.cols * self.channels * self.dtype.itemsize
        self.fill = fill

    def part(self, k: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{k:05d}")

    def write(self, r0: int, values: NDArray[Any]) -> None:
        """Write band ``k`` whole: ``r0 = starts[k]`` and ``starts[k + 1] - r0`` rows."""
        k = self.starts.index(int(r0))
        arr = np.ascontiguousarray(values, dtype=self.dtype)
        if arr.shape != self._shape(self.starts[k + 1] - r0):
            raise ValueError(f"band {k} of {self.path.name} has other rows than {arr.shape}")
        tmp = self.part(k).with_name(self.part(k).name + ".partial")
        with open(tmp, "wb") as f:
            f.write(memoryview(cast(Any, arr)).cast("B"))
        os.replace(tmp, self.part(k))

    def read(self, r0: int, r1: int) -> NDArray[Any]:
        r0, r1 = max(0, r0), min(self.rows, r1)
        out = np.empty(self._shape(max(0, r1 - r0)), dtype=self.dtype)
        for k in range(len(self.starts) - 1):
            a, b = max(r0, self.starts[k]), min(r1, self.starts[k + 1])
            if a >= b:
                continue
            rows = out[a - r0 : b - r0]
            try:
                with open(self.part(k), "rb") as f:
                    f.seek((a - self.starts[k]) * self.row_bytes)
                    f.readinto(memoryview(cast(Any, rows)).cast("B"))
            except FileNotFoundError:
                rows[...] = self.fill
        return out

    def remove(self) -> None:
        for k in range(len(self.starts) - 1):
            self.part(k).unlink(missing_ok=True)


class DerivedGrid:
    """A map made a band of rows at a time from grids of the same shape: ``make(*bands)`` of
    their rows ``r0 - halo : r1 + halo`` (clipped at the edges), cropped to ``r0:r1``.
    Read like a :class:`RawGrid` (``read``); nothing is held
    beyond one band, and a band's values equal those of ``make`` on the whole grids when
    ``make`` looks at most ``halo`` rows away."""

    def __init__(
        self,
        make: Callable[..., NDArray[Any]],
        sources: Sequence[Any],
        dtype: Any,
        halo: int = 0,
    ) -> None:
        self.make, self.sources, self.halo = make, list(sources), int(halo)
        self.rows, self.cols, self.channels = sources[0].rows, sources[0].cols, 1
        self.dtype = np.dtype(dtype)

    def read(self, r0: int, r1: int) -> NDArray[Any]:
        """Rows ``r0:r1`` (full width)."""
        r0, r1 = max(0, r0), min(self.rows, r1)
        a, b = max(0, r0 - self.halo), min(self.rows, r1 + self.halo)
        out = self.make(*(src.read(a, b) for src in self.sources))
        return np.asarray(out[r0 - a : r1 - a], dtype=self.dtype)


class Bands:
    """Row bands of the grid: ``starts[b] <= row < starts[b + 1]``."""

    def __init__(self, starts: list[int]) -> None:
        self.starts = np.asarray(starts, dtype=np.int64)

    @property
    def count(self) -> int:
        return int(self.starts.size - 1)

    def __iter__(self) -> Iterator[tuple[int, int, int]]:
        for b in range(self.count):
            yield b, int(self.starts[b]), int(self.starts[b + 1])

    @classmethod
    def plan(
        cls,
        grid: GridSpec,
        row_points: NDArray[np.float64],
        *,
        budget: int,
        bytes_per_point: int,
        bytes_per_pixel: int,
    ) -> Bands:
        """Bands of rows whose estimated points and pixels fit ``budget`` bytes (a band is
        at least one row).

        ``row_points``: the estimated points per grid row (from the pass-1 sample). Bands
        used to be whole tile rows: a billion points on an 18 k-row grid put 55 M points
        in each, 3.3 GB of peak memory against a 512 MB budget.
        """
        costs = np.asarray(row_points, dtype=np.float64) * bytes_per_point
        costs += grid.cols * bytes_per_pixel
        starts = [0]
        cost = 0.0
        for r, step in enumerate(costs.tolist()):
            if cost > 0 and cost + step > budget:
                starts.append(r)
                cost = 0.0
            cost += step
        starts.append(grid.rows)
        return cls(starts)


def record_dtype(*, rgb: bool, labels: bool) -> np.dtype[Any]:
    """The packed record of a bucketed point: pixel within its band, depth, rgb, label."""
    fields: list[tuple[str, Any] | tuple[str, Any, tuple[int]]] = [("pix", "<i4"), ("depth", "<f8")]
    if rgb:
        fields.append(("rgb", "u1", (3,)))
    if labels:
        fields.append(("label", "<i4"))
    return np.dtype(fields)


def split_by_band(
    pix: NDArray[np.int64],
    depth: NDArray[np.float64],
    rgb: NDArray[np.uint8] | None,
    labels: NDArray[np.int32] | None,
    grid: GridSpec,
    bands: Bands,
    dtype: np.dtype[Any],
) -> Iterator[tuple[int, NDArray[Any]]]:
    """The records of one chunk grouped by band, input order kept within each band: views
    of one record array, band after band (a counting sort, :func:`_kernels.band_order`)."""
    from . import _kernels

    n = pix.shape[0]
    order = np.empty(n, dtype=np.int64)
    local = np.empty(n, dtype=np.int32)
    edges = np.empty(bands.count + 1, dtype=np.int64)
    _kernels.band_order(pix, bands.starts * grid.cols, order, local, edges)
    rec = np.empty(n, dtype=dtype)
    rec["pix"] = local
    del local
    rec["depth"] = depth[order]
    if rgb is not None:
        rec["rgb"] = rgb[order]
    if labels is not None:
        rec["label"] = labels[order]
    del order
    for b in range(bands.count):
        lo, hi = int(edges[b]), int(edges[b + 1])
        if lo < hi:
            yield b, rec[lo:hi]


class BucketWriter:
    """Appends point records to one file per band (kept open while a pass writes them)."""

    def __init__(self, folder: Path, bands: Bands, dtype: np.dtype[Any]) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.bands = bands
        self.dtype = dtype
        self.counts = np.zeros(bands.count, dtype=np.int64)
        self._files: dict[int, Any] = {}
        for band in range(bands.count):
            self.path(band).write_bytes(b"")

    def path(self, band: int) -> Path:
        return self.folder / f"band{band:05d}.bin"

    def append(self, band: int, records: NDArray[Any]) -> None:
        f = self._files.get(band)
        if f is None:
            if len(self._files) >= MAX_OPEN_BANDS:  # close the band opened first
                self._files.pop(next(iter(self._files))).close()
            buffering = max(64 << 10, min(BUCKET_BUFFER, BUCKET_BUFFERS // self.bands.count))
            f = self._files[band] = open(self.path(band), "ab", buffering=buffering)  # noqa: SIM115
        f.write(memoryview(cast(Any, np.ascontiguousarray(records))).cast("B"))
        self.counts[band] += len(records)

    def close(self) -> None:
        """Flush and close the band files (before they are read)."""
        files, self._files = self._files, {}
        for f in files.values():
            f.close()

    def read(self, band: int) -> NDArray[Any]:
        self.close()
        return np.fromfile(self.path(band), dtype=self.dtype)

    def remove(self, band: int) -> None:
        self.path(band).unlink(missing_ok=True)

    def bytes_written(self) -> int:
        return int(self.counts.sum()) * self.dtype.itemsize


#: Write buffer of one band file: appends reach the disk in blocks of up to this size...
BUCKET_BUFFER = 4 << 20
#: ... within this total for all bands.
BUCKET_BUFFERS = 128 << 20
#: Band files open at a time.
MAX_OPEN_BANDS = 256


def aggregate_band(
    records: NDArray[Any], nrows: int, cols: int, aggregate: str
) -> dict[str, NDArray[Any]]:
    """Depth, count (and rgb, labels) of one band from its records, exactly as
    :func:`microtopo.rasterize` aggregates (same kernels, same order of the points)."""
    from ..raster import aggregate_layers

    size = nrows * cols
    pix = records["pix"].astype(np.int64)
    names = records.dtype.names or ()
    layers = aggregate_layers(
        pix,
        np.ascontiguousarray(records["depth"]),
        size,
        aggregate,
        rgb=records["rgb"] if "rgb" in names else None,
        labels=np.ascontiguousarray(records["label"]) if "label" in names else None,
    )
    out: dict[str, NDArray[Any]] = {
        "depth": layers.depth.reshape(nrows, cols),
        "count": layers.count.reshape(nrows, cols),
    }
    if layers.rgb is not None:
        out["rgb"] = layers.rgb.reshape(nrows, cols, 3)
    if layers.labels is not None:
        out["labels"] = layers.labels.reshape(nrows, cols)
    return out


#: ``fallocate`` modes (linux/falloc.h).
_KEEP_SIZE, _PUNCH_HOLE = 0x01, 0x02


def release(path: str | os.PathLike[str], offset: int, length: int) -> bool:
    """Give the disk blocks, and the cached pages, of bytes ``offset : offset + length`` of
    the scratch file ``path`` back now (``fallocate`` punching a hole, whole pages only),
    so that the next writes take those pages instead of fresh ones; False where the system
    or the file system cannot (nothing changed: the pages go when the file does).

    On a virtual machine that reports free pages to its host, a page of memory touched
    for the first time costs a fault in the host: writing 1.9 GB into fresh page-cache
    pages took 8.8 s there, into pages just given back 1.0-1.3 s (DESIGN.md, "Dask")."""
    page = mmap.PAGESIZE
    first = -(-int(offset) // page) * page
    stop = (int(offset) + int(length)) // page * page
    if stop <= first or not sys.platform.startswith("linux"):
        return False
    fallocate = _fallocate()
    if fallocate is None:
        return False
    try:
        fd = os.open(path, os.O_WRONLY)
    except OSError:
        return False
    try:
        return fallocate(fd, _PUNCH_HOLE | _KEEP_SIZE, first, stop - first) == 0
    finally:
        os.close(fd)


@functools.cache
def _fallocate() -> Any:
    """libc's ``fallocate``, looked up once (None where there is none)."""
    try:
        fallocate = ctypes.CDLL(None, use_errno=True).fallocate
    except (OSError, AttributeError):
        return None
    fallocate.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
    return fallocate


def scratch_folder(parent: Path) -> Path:
    """A new hidden scratch folder in ``parent`` (``.microtopo-scratch-HOST-PID-XXXX``);
    those of killed jobs (their process no longer runs) are removed first."""
    import tempfile

    from .._atomic import io_error, remove_stale, temp_prefix

    remove_stale(parent, SCRATCH_STEM)
    try:
        return Path(tempfile.mkdtemp(prefix=temp_prefix(SCRATCH_STEM), dir=parent))
    except OSError as exc:
        raise io_error("create a scratch folder in", parent, exc) from None


def disk_free(path: Path) -> int:
    st = os.statvfs(path)
    return int(st.f_bavail * st.f_frsize)


class Spill:
    """The points of pass 1 kept in a raw file for the later passes, so that an input that
    is slow to decode (LAZ, text) is decoded once: ``xyz`` (float64), ``rgb`` and ``label``
    as the reader gave them (rgb already 8-bit, labels int32)."""

    def __init__(self, path: Path, *, rgb: bool, labels: bool) -> None:
        fields: list[tuple[str, Any, tuple[int]] | tuple[str, Any]] = [("xyz", "<f8", (3,))]
        if rgb:
            fields.append(("rgb", "u1", (3,)))
        if labels:
            fields.append(("label", "<i4"))
        self.path = Path(path)
        self.dtype = np.dtype(fields)
        self.n = 0
        self.units: str | None = None
        self._file: Any = open(self.path, "wb", buffering=BUCKET_BUFFER)  # noqa: SIM115

    def append(self, chunk: Any) -> None:
        """Write a chunk (a :class:`~microtopo.PointCloud`); refuses to fill the disk."""
        from .._memory import human_bytes
        from ..errors import ResourceError

        rec = np.empty(len(chunk), dtype=self.dtype)
        rec["xyz"] = chunk.xyz
        names = self.dtype.names or ()
        if "rgb" in names:
            rec["rgb"] = chunk.rgb
        if "label" in names:
            rec["label"] = chunk.labels
        have = disk_free(self.path.parent)
        if rec.nbytes + SPILL_MARGIN > have:
            raise ResourceError(
                f"the out-of-core extraction keeps the decoded points in {self.path.parent} "
                f"({human_bytes(self.n * self.dtype.itemsize)} so far) and the disk is nearly "
                f"full ({human_bytes(have)} free); free space there or pass --scratch-dir "
                "(scratch_dir=...) on another disk"
            )
        self._file.write(memoryview(cast(Any, rec)).cast("B"))
        self.n += len(rec)
        self.units = chunk.units

    def finish(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def chunks(self, size: int) -> Iterator[Any]:
        """The points again, ``size`` at a time, as clouds of xyz (rgb, labels)."""
        self.finish()
        for start in range(0, self.n, size):
            yield read_spill(self.path, self.dtype, start, start + size, self.units)


#: Free bytes a spill leaves on its disk (for the buckets and grids that follow).
SPILL_MARGIN = 256 << 20


def read_spill(path: Path, dtype: np.dtype[Any], start: int, stop: int, units: str | None) -> Any:
    """Points ``start:stop`` of a spill file (a partition read by a Dask worker)."""
    from ..types import PointCloud
    from ._source import read_into

    total = path.stat().st_size // dtype.itemsize
    rec = np.empty(max(0, min(stop, total) - start), dtype=dtype)
    with open(path, "rb", buffering=0) as f:
        f.seek(start * dtype.itemsize)
        read_into(f, memoryview(cast(Any, rec)).cast("B"))
    names = rec.dtype.names or ()
    return PointCloud(
        rec["xyz"],
        rgb=rec["rgb"] if "rgb" in names else None,
        labels=rec["label"] if "label" in names else None,
        units=units,
    )
