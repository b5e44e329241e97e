"""Streaming out-of-core extraction: bounded memory on one machine.

Three passes over the file, then two over the grid, all in bounded memory:

1. **survey** (pass 1): per chunk, the count, mean and centred covariance (merged with
   Chan's formula), sums of normals and the resolution sample -> plane, resolution;
2. **bounds** (pass 2): per chunk, the extent in the plane frame -> the grid, exactly the
   grid :func:`microtopo.rasterize` builds for the whole cloud;
3. **bucket** (pass 3): per chunk, pixel and depth of every point (the in-memory kernel),
   appended to the file of the point's row band; then each band is aggregated alone
   (every aggregate, the median included: a pixel's points are all in one band) into raw
   depth / count (rgb, labels) grids on disk;
4. **coverage** (grid pass 1): G*M tile by tile with a halo of the kernel radius, to
   collect the coverage sample whose median sets the hole threshold;
5. **maps** (grid pass 2): the whole chain tile by tile with a halo of twice the radius,
   into raw float32 grids; then the tiled TIFFs are written from them tile by tile.

Peak memory is set by ``chunk_size`` (points), ``tile_size`` and the grid's width (a band
of rows), and ``band_budget`` (points and pixels of one band): not by the number of
points.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from .._atomic import io_error
from .._progress import Progress
from ..errors import InputError, MicrotopoError
from ..outputs.maps import OutputOptions
from ..raster import grid_for, point_pixels
from ..topography import (
    ExtractOptions,
    Parameters,
    coverage_map,
    maps_from_raster,
    maps_metadata,
    method_for,
    resolve,
    spacing_source,
)
from ..types import GridSpec, Plane, PointCloud, crs_of
from . import _tiles
from ._output import (
    NPZ_MAX_PIXELS,
    ChainEncoding,
    EncodedGrid,
    RowMaps,
    StreamedOutputs,
    encodes_chain,
)
from ._store import (
    Bands,
    BucketWriter,
    RawGrid,
    Spill,
    aggregate_band,
    disk_free,
    record_dtype,
    scratch_folder,
    split_by_band,
)
from ._survey import Survey, merge_bounds, plane_of, resolution_of, uv_bounds

log = logging.getLogger("microtopo")

__all__ = ["ScaleOptions", "extract_streaming"]

#: Default points per chunk.
DEFAULT_CHUNK_SIZE = 2_000_000
#: Smallest chunk accepted (``--chunk-size 1`` took 86 s for 22 k points).
MIN_CHUNK_SIZE = 100
#: Default tile side in pixels (a multiple of 16: TIFF tiles).
DEFAULT_TILE_SIZE = 1024
#: Default bytes for one band of bucketed points and its grid.
DEFAULT_BAND_BUDGET = 512 * 2**20
#: Bytes per bucketed point during a band's aggregation (record, int64 pixel, sort order).
_BYTES_PER_POINT = 40
#: Bytes per pixel during a band's aggregation (sum, count, depth copy, rgb sums).
_BYTES_PER_PIXEL = 24


@dataclass(frozen=True)
class ScaleOptions(ExtractOptions):
    """Options of an out-of-core extraction: those of every extraction
    (:class:`~microtopo.topography.ExtractOptions`, checked when made) and the scale's.

    ``gaussian_method`` ``"auto"``, the default, is the in-memory default (recursive from
    3 pixels up), resolved once sigma is known; tiles take a halo of the filter's reach
    (:func:`~microtopo.scale.halo_pixels`).
    """

    plane: Plane | None = None
    chunk_size: int = DEFAULT_CHUNK_SIZE
    tile_size: int = DEFAULT_TILE_SIZE
    band_budget: int = DEFAULT_BAND_BUDGET
    #: Most pixels the chain filters at once (lowered by :func:`fit_memory` like the band
    #: budget); see :func:`~microtopo.scale._tiles.column_span`.
    window_pixels: int = _tiles.WINDOW_PIXELS
    npz_max_pixels: int = NPZ_MAX_PIXELS
    zarr: bool = False
    #: The files written (``--outputs``, ``--npz``, ``--compression``, ``--preview-size``).
    outputs: OutputOptions = field(default_factory=OutputOptions)
    scratch_dir: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def validated(self) -> ScaleOptions:
        """Check the options that the out-of-core path cannot honour, with the fix."""
        if self.plane_method not in ("lstsq", "horizontal"):
            raise InputError(
                f"plane_method={self.plane_method!r} needs many passes over every point; the "
                "out-of-core extraction fits the least-squares (or horizontal) plane from "
                "combinable moments. Fit a robust plane on a subsample and pass it as "
                "plane=..., or use lstsq"
            )
        if self.mesh_mode == "faces":
            raise InputError(
                "mesh_mode='faces' rasterizes whole triangles, which the out-of-core path does "
                "not do (it streams points); use mesh_mode='vertices' or the in-memory path"
            )
        if self.in_memory_only:
            raise InputError(
                "curved supports, patches and several scales need the in-memory extraction; "
                "they are not available out of core"
            )
        if isinstance(self.chunk_size, bool) or int(self.chunk_size) < MIN_CHUNK_SIZE:
            raise InputError(
                f"chunk_size must be a whole number >= {MIN_CHUNK_SIZE} points, got "
                f"{self.chunk_size!r}: a chunk has a fixed cost (a read, a pass of every "
                f"kernel), so tiny chunks take minutes for what one chunk of "
                f"{DEFAULT_CHUNK_SIZE} does at once"
            )
        _tiles.check_tile_size(self.tile_size)
        if isinstance(self.window_pixels, bool) or int(self.window_pixels) < 1:
            raise InputError(
                f"window_pixels must be a whole number >= 1, got {self.window_pixels!r}"
            )
        if self.zarr:
            from .._optional import import_optional

            import_optional("zarr", "pip install 'microtopo[scale]'  (or: pip install zarr)")
        return self


@dataclass
class Job:
    """State shared by the stages of one out-of-core extraction."""

    path: Path
    options: ScaleOptions
    input_format: str | None
    units: str | None
    quiet: bool
    n_expected: int | None = None
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    #: The decoded points of pass 1, read by the later passes (see :meth:`chunks`).
    spill: Spill | None = None

    def chunks(self) -> Iterator[PointCloud]:
        """The points, ``chunk_size`` at a time, read a chunk ahead by a thread: after pass 1
        from the spill where there is one, binary PLY and LAS/LAZ by ranges, else through
        the format's reader."""
        from ..io import iter_points
        from ._source import first_rgb_mode, prefetched, random_access, read_range

        size = int(self.options.chunk_size)
        if self.spill is not None and self.spill.n:
            return prefetched(self.spill.chunks(size))
        if self.n_expected is not None and random_access(self.path, self.input_format):
            mode = first_rgb_mode(self.path, size, self.input_format)
            return prefetched(
                read_range(self.path, s, s + size, format=self.input_format, rgb_mode=mode)
                for s in range(0, self.n_expected, size)
            )
        return prefetched(iter_points(self.path, chunk_size=size, format=self.input_format))

    @property
    def n_chunks(self) -> int:
        if self.n_expected is None:
            return 0
        return max(1, math.ceil(self.n_expected / int(self.options.chunk_size)))

    def bar(self, label: str) -> Callable[[int], None]:
        """Progress of one pass over the chunks: call it with the number of chunks done,
        then with 0 when the pass ends."""
        total = self.n_chunks
        progress = Progress(total or 1, quiet=self.quiet)
        every = max(1, total // 20) if total else 10

        def step(k: int) -> None:
            if k == 0:
                progress.done()
            elif k % every == 0 or k == total:
                progress.count = min(max(0, k - 1), progress.total - 1)
                progress.step(f"{label} {k}/{total or '?'}")

        return step


# ------------------------------------------------------------------------------ passes


def survey_stream(job: Job, scratch: Path | None = None) -> Survey:
    """Pass 1 over the chunks; with ``scratch``, the points are also kept there for the
    later passes (:class:`Spill`) when the input is slow to decode."""
    from ._source import spills

    step = job.bar("pass 1/3: plane moments and sample, chunk")
    survey = Survey()
    start = 0
    keep = scratch is not None and spills(job.path, job.input_format)
    spill: Spill | None = None
    try:
        for k, chunk in enumerate(job.chunks()):
            survey = survey.merge(Survey.of(chunk, start=start, n_expected=job.n_expected, order=k))
            if keep and scratch is not None:
                if spill is None:
                    rgb, labels = chunk.rgb is not None, chunk.labels is not None
                    spill = Spill(scratch / "points.raw", rgb=rgb, labels=labels)
                spill.append(chunk)
            start += len(chunk)
            step(k + 1)
    finally:
        if spill is not None:
            spill.finish()
    step(0)
    job.spill = spill
    if job.n_expected is not None and start != job.n_expected:
        raise InputError(
            f"{job.path} declares {job.n_expected} points but {start} were read; the file is "
            "truncated or its header is wrong"
        )
    return survey


def bounds_stream(job: Job, plane: Plane) -> tuple[float, float, float, float]:
    """Pass 2: the extent in the plane frame."""
    step = job.bar("pass 2/3: extent in the plane frame, chunk")
    bounds = (math.inf, -math.inf, math.inf, -math.inf)
    for k, chunk in enumerate(job.chunks()):
        bounds = merge_bounds(bounds, uv_bounds(chunk.xyz, plane))
        step(k + 1)
    step(0)
    return bounds


def aggregation_bytes(n_points: int, grid: GridSpec) -> int:
    """Bytes the aggregation of all the points and pixels would hold at once (the sum over
    the bands of what each holds)."""
    return int(n_points) * _BYTES_PER_POINT + grid.size * _BYTES_PER_PIXEL


def plan_bands(survey: Survey, plane: Plane, grid: GridSpec, options: ScaleOptions) -> Bands:
    """Row bands sized from the sample's distribution of points over the rows."""
    u, v, _ = plane.project(survey.sample)
    rows, _ = grid.pixel_of(u, v)
    rows = np.clip(rows, 0, grid.rows - 1)
    per_row = np.bincount(rows, minlength=grid.rows).astype(np.float64)
    if len(survey.sample):
        per_row *= survey.n_points / len(survey.sample)
    return Bands.plan(
        grid,
        per_row,
        budget=int(options.band_budget),
        bytes_per_point=_BYTES_PER_POINT,
        bytes_per_pixel=_BYTES_PER_PIXEL,
    )


def new_grids(scratch: Path, grid: GridSpec, rgb: bool, labels: bool) -> dict[str, RawGrid]:
    """The raw depth / count (rgb, labels) grids of a job."""
    from ..types import LABEL_NONE

    raws = {
        "depth": RawGrid(scratch / "depth.f64", grid.rows, grid.cols, np.float64),
        "count": RawGrid(scratch / "count.i32", grid.rows, grid.cols, np.int32),
    }
    if rgb:
        raws["rgb"] = RawGrid(scratch / "rgb.u8", grid.rows, grid.cols, np.uint8, channels=3)
    if labels:
        raws["labels"] = RawGrid(
            scratch / "labels.i16", grid.rows, grid.cols, np.int16, fill=LABEL_NONE
        )
    return raws


def store_band(raws: dict[str, RawGrid], r0: int, band: dict[str, np.ndarray]) -> int:
    """Write a band's aggregates; returns its pixels with data."""
    for name, values in band.items():
        raws[name].write(r0, values)
    return int((band["count"] > 0).sum())


def rasterize_stream(
    job: Job, survey: Survey, plane: Plane, grid: GridSpec, scratch: Path
) -> dict[str, RawGrid]:
    """Pass 3 (bucket the points by row band) and the aggregation of each band."""
    first = survey.first
    has_rgb = first is not None and first.rgb is not None
    has_labels = first is not None and first.labels is not None
    bands = plan_bands(survey, plane, grid, job.options)
    dtype = record_dtype(rgb=has_rgb, labels=has_labels)
    writer = BucketWriter(scratch / "buckets", bands, dtype)
    step = job.bar(f"pass 3/3: bucketing points into {bands.count} row bands, chunk")
    try:
        for k, chunk in enumerate(job.chunks()):
            xyz = np.ascontiguousarray(chunk.xyz, dtype=np.float64)
            pix, depth = point_pixels(xyz, plane, grid)
            for b, rec in split_by_band(pix, depth, chunk.rgb, chunk.labels, grid, bands, dtype):
                writer.append(b, rec)
            del pix, depth, chunk, xyz
            step(k + 1)
    finally:
        writer.close()
    step(0)
    if job.spill is not None:  # the points are all in the band files now
        job.spill.path.unlink(missing_ok=True)
        job.spill = None
    job.info["bands"] = bands.count
    job.info["bucket_bytes"] = writer.bytes_written()
    raws = new_grids(scratch, grid, has_rgb, has_labels)
    with_data = 0
    progress = Progress(bands.count, quiet=job.quiet)
    for b, r0, r1 in bands:
        progress.step(f"aggregating band {b + 1}/{bands.count}")
        band = aggregate_band(writer.read(b), r1 - r0, grid.cols, job.options.aggregate)
        writer.remove(b)
        with_data += store_band(raws, r0, band)
        del band
    progress.done()
    job.info["pixels_with_data"] = with_data
    return raws


def coverage_rows(
    count: Any, r0: int, r1: int, sigma_px: float, method: str, size: int, window_pixels: int
) -> list[np.ndarray]:
    """The coverage sample of the tiles of rows ``r0:r1`` (one tile row) of the ``count``
    grid, read with a halo of the kernel radius, filtered a window of
    :func:`~microtopo.scale._tiles.column_span` columns at a time."""
    rows, cols = count.rows, count.cols
    radius = _tiles.kernel_radius(sigma_px, method)
    stride = _tiles.coverage_stride(rows * cols)
    w0, w1 = max(0, r0 - radius), min(rows, r1 + radius)
    window = count.read(w0, w1)
    span = _tiles.column_span(w1 - w0, cols, radius, size, window_pixels)
    samples = []
    for c0 in range(0, cols, span):
        tile = _tiles.Tile(r0, r1, c0, min(cols, c0 + span))
        win = _tiles.window_of(tile, radius, rows, cols)
        cnt = window[:, win.c0 : win.c1]
        cov = coverage_map(np.ascontiguousarray(cnt), sigma_px, method)
        sl = (slice(tile.r0 - w0, tile.r1 - w0), slice(tile.c0 - win.c0, tile.c1 - win.c0))
        samples.append(_tiles.coverage_sample(cov[sl], cnt[sl], tile.r0, tile.c0, cols, stride))
    return samples


def chain_rows(
    depth: Any,
    count: Any,
    r0: int,
    r1: int,
    sigma_px: float,
    threshold: float,
    floor: float,
    method: str,
    size: int,
    window_pixels: int,
    encoding: ChainEncoding | None = None,
) -> dict[str, Any]:
    """The maps (``_tiles.CHAIN_MAPS``) of rows ``r0:r1`` (one tile row), computed on
    windows of the ``depth`` and ``count`` grids with a halo of twice the radius, each
    :func:`~microtopo.scale._tiles.column_span` columns wide: each map's rows (float32,
    full width), or with ``encoding`` the maps it names as their encoded TIFF rows of
    tiles (:class:`~microtopo.scale._output.RowTiles`), a window's columns at a time."""
    rows, cols = depth.rows, depth.cols
    halo = 2 * _tiles.kernel_radius(sigma_px, method)
    w0, w1 = max(0, r0 - halo), min(rows, r1 + halo)
    d, c = depth.read(w0, w1), count.read(w0, w1)
    names = _tiles.CHAIN_MAPS if encoding is None else encoding.names
    sink = RowMaps(names, r0, r1, cols) if encoding is None else encoding.rows(r0, r1, cols)
    span = _tiles.column_span(w1 - w0, cols, halo, size, window_pixels)
    try:
        for c0 in range(0, cols, span):
            tile = _tiles.Tile(r0, r1, c0, min(cols, c0 + span))
            win = _tiles.window_of(tile, halo, rows, cols)
            maps, _ = maps_from_raster(
                np.ascontiguousarray(d[:, win.c0 : win.c1], dtype=np.float64),
                np.ascontiguousarray(c[:, win.c0 : win.c1]),
                sigma_px,
                method,
                floor,
                threshold=threshold,
            )
            sl = (slice(tile.r0 - w0, tile.r1 - w0), slice(tile.c0 - win.c0, tile.c1 - win.c0))
            for name in names:
                sink.add(name, tile.c0, maps[name][sl])
            del maps
        return sink.finish()
    finally:
        sink.close()


def maps_stream(
    job: Job,
    raws: dict[str, RawGrid],
    grid: GridSpec,
    sigma_px: float,
    floor: float,
    encoding: ChainEncoding | None = None,
) -> float:
    """Grid passes: coverage sample (halo r), then the chain (halo 2r); returns the
    coverage threshold. The maps go to the chain's grids in ``raws``
    (:func:`chain_grids`)."""
    size, window = int(job.options.tile_size), int(job.options.window_pixels)
    method = job.options.gaussian_method
    samples: list[np.ndarray] = []
    rows_t = math.ceil(grid.rows / size)
    progress = Progress(rows_t, quiet=job.quiet)
    for i, r0 in enumerate(range(0, grid.rows, size)):
        progress.step(f"coverage, tile row {i + 1}/{rows_t}")
        r1 = min(grid.rows, r0 + size)
        samples += coverage_rows(raws["count"], r0, r1, sigma_px, method, size, window)
    progress.done()
    threshold = _tiles.threshold_of(samples, job.options.min_coverage)
    del samples
    progress = Progress(rows_t, quiet=job.quiet)
    for i, r0 in enumerate(range(0, grid.rows, size)):
        progress.step(f"maps, tile row {i + 1}/{rows_t}")
        r1 = min(grid.rows, r0 + size)
        out = chain_rows(
            raws["depth"], raws["count"], r0, r1, sigma_px, threshold, floor, method, size,
            window, encoding,
        )  # fmt: skip
        store_chain_rows(raws, r0, out)
        del out
    progress.done()
    return threshold


def chain_grids(
    raws: dict[str, Any], scratch: Path, grid: GridSpec, encoding: ChainEncoding | None
) -> None:
    """Add the chain's grids to ``raws`` before the chain runs: float32 scratch grids, or
    with ``encoding`` an :class:`~microtopo.scale._output.EncodedGrid` for each map it
    names (which the outputs' thread writes as the chain's rows come)."""
    if encoding is not None:
        raws.update({n: EncodedGrid(grid.rows, grid.cols) for n in encoding.names})
        return
    for name in _tiles.CHAIN_MAPS:
        raws[name] = RawGrid(scratch / f"{name}.f32", grid.rows, grid.cols, np.float32)


def store_chain_rows(raws: dict[str, Any], r0: int, out: dict[str, Any]) -> None:
    """Put what :func:`chain_rows` gave for the tile row at ``r0`` into the chain's grids
    (tile rows in order, top to bottom, for the encoded ones)."""
    for name, value in out.items():
        if isinstance(raws[name], EncodedGrid):
            raws[name].add(value)
        else:
            raws[name].write(r0, value)


# ------------------------------------------------------------------------------ the job


def resolution_rule(options: ScaleOptions, survey: Survey, plane: Plane) -> tuple[float, str]:
    """The resolution (given, or estimated from the pass-1 sample) and how it was chosen."""
    if isinstance(options.resolution, float):
        return options.resolution, "given"
    how = options.resolution or "mean"
    resolution = resolution_of(survey, plane, how)
    source = spacing_source(how) + ", from the pass-1 sample"
    log.info("resolution: %.6g (%s)", resolution, source)
    return float(resolution), source


def base_metadata(
    job: Job,
    survey: Survey,
    plane: Plane,
    grid: GridSpec,
    params: Parameters,
    threshold: float,
    mode: str,
) -> dict[str, Any]:
    """``metadata.json`` with the keys of the in-memory extraction, plus ``scale``."""
    options = job.options
    first = survey.first
    method = params.method
    radius = _tiles.kernel_radius(params.sigma_px, method)
    meta = maps_metadata(
        params,
        source=survey.meta.get("source", job.path),
        n_points=survey.n_points,
        units=job.units or survey.units,
        plane=plane,
        grid=grid,
        aggregate=options.aggregate,
        pixels_with_data=int(job.info.get("pixels_with_data", 0)),
        has_rgb=first is not None and first.rgb is not None,
        has_labels=first is not None and first.labels is not None,
    )
    meta.update(
        {
            "timings": dict(job.timings),
            "mesh_mode": "vertices",
            "support": {"kind": "plane"},
            "scale": {
                "mode": mode,
                "chunk_size": int(options.chunk_size),
                "tile_size": int(options.tile_size),
                "kernel": (
                    "exact Gaussian truncated at 4 sigma (scipy.ndimage.gaussian_filter)"
                    if method == "exact"
                    else "recursive (Deriche) Gaussian, as in memory; a tile's window reaches "
                    f"{_tiles.RECURSIVE_REACH_SIGMAS:g} sigma, beyond which its weights hold "
                    "2e-8 of their sum"
                ),
                "kernel_radius_px": radius,
                "halo_px": 2 * radius,
                "halo_definition": (
                    "2 x kernel reach: D -> D^ -> T -> Tv -> G*Tv chains two filters"
                ),
                "coverage_threshold": threshold,
                "coverage_sample_stride": _tiles.coverage_stride(grid.size),
                "row_bands": job.info.get("bands"),
                "bucket_bytes": job.info.get("bucket_bytes"),
                "points_output": "not produced by out-of-core extractions",
            },
        }
    )
    return meta


def extract_streaming(
    path: str | os.PathLike[str],
    outdir: str | os.PathLike[str],
    options: ScaleOptions = ScaleOptions(),
    *,
    overwrite: bool = False,
    quiet: bool = True,
    input_format: str | None = None,
    units: str | None = None,
    extra_metadata: dict[str, Any] | None = None,
    up: ArrayLike | None = None,
) -> Path:
    """Extract the maps of a point file of any size in bounded memory, into ``outdir``.

    The outputs are those of :func:`microtopo.pipeline.extract_to_folder` (tiled TIFFs; see
    :mod:`microtopo.scale` for the differences) and equal to the in-memory extraction with
    the same ``gaussian_method``: exactly for ``"exact"``, to the recursive filter's weights
    beyond its reach (below float32 resolution) for the default ``"auto"``.

    Parameters
    ----------
    path : path-like
        A point file; LAS/LAZ, binary PLY and text formats stream, others are read whole.
    outdir : path-like
        Output folder, written atomically (checked before any work starts).
    options : ScaleOptions
        Extraction and scale options.
    overwrite, quiet, input_format, units, extra_metadata
        As for :func:`microtopo.pipeline.extract_to_folder`.
    up : 3-vector, optional
        Overrides ``options.up``.

    Returns
    -------
    Path
        ``outdir``.
    """
    return run_job(
        path,
        outdir,
        options,
        backend=StreamBackend(),
        overwrite=overwrite,
        quiet=quiet,
        input_format=input_format,
        units=units,
        extra_metadata=extra_metadata,
        up=up,
    )


class StreamBackend:
    """Runs the passes in this process, chunk by chunk and tile by tile."""

    mode = "streaming"

    def __init__(self) -> None:
        self._info: dict[str, Any] = {}

    def info(self) -> dict[str, Any]:
        return dict(self._info)

    def survey(self, job: Job, scratch: Path) -> Survey:
        survey = survey_stream(job, scratch)
        if job.spill is not None:
            self._info["spill_bytes"] = job.spill.n * job.spill.dtype.itemsize
        return survey

    def bounds(self, job: Job, plane: Plane) -> tuple[float, float, float, float]:
        return bounds_stream(job, plane)

    def rasterize(
        self, job: Job, survey: Survey, plane: Plane, grid: GridSpec, scratch: Path
    ) -> dict[str, RawGrid]:
        return rasterize_stream(job, survey, plane, grid, scratch)

    def maps(
        self,
        job: Job,
        raws: dict[str, RawGrid],
        grid: GridSpec,
        sigma_px: float,
        floor: float,
        encoding: ChainEncoding | None = None,
    ) -> float:
        return maps_stream(job, raws, grid, sigma_px, floor, encoding)

    def chain_grids(
        self,
        job: Job,
        raws: dict[str, Any],
        scratch: Path,
        grid: GridSpec,
        encoding: ChainEncoding | None,
    ) -> None:
        """Add the chain's grids to ``raws`` (:func:`chain_grids`)."""
        chain_grids(raws, scratch, grid, encoding)

    def encoding_threads(self) -> int:
        """Threads that encode the chain's tiles as they are made: every core here."""
        return os.cpu_count() or 1

    def encoder(self, scratch: Path, quiet: bool) -> None:
        """None: :func:`~microtopo.io.tiff.write_tiff` encodes the tiles on this machine's
        cores."""
        return None

    def close(self) -> None:
        return None


def run_job(
    path: str | os.PathLike[str],
    outdir: str | os.PathLike[str],
    options: ScaleOptions,
    *,
    backend: Any,
    overwrite: bool,
    quiet: bool,
    input_format: str | None,
    units: str | None,
    extra_metadata: dict[str, Any] | None,
    up: ArrayLike | None,
) -> Path:
    """The stages of an out-of-core extraction, with ``backend`` running the heavy ones."""
    from .._atomic import check_output_dir, check_readable
    from ._source import is_mesh_file, point_count

    out = check_output_dir(outdir, overwrite=overwrite)
    options = options.validated()
    p = check_readable(path)
    if options.mesh_mode is None and is_mesh_file(p, input_format):
        raise InputError(
            f"{p.name} is a mesh; the in-memory path rasterizes its triangles, the out-of-core "
            "path streams points: pass mesh_mode='vertices' (--mesh-mode vertices) to treat "
            "its vertices as points, or extract it in memory"
        )
    job = Job(p, options, input_format, units, quiet, n_expected=point_count(p, input_format))
    parent = Path(options.scratch_dir) if options.scratch_dir else out.absolute().parent
    scratch = scratch_folder(parent)
    done = False
    try:
        _stages(job, out, scratch, backend, overwrite, extra_metadata, up)
        done = True
    finally:
        _clean_up(scratch, backend, at_once=done)
    return out


def _clean_up(scratch: Path, backend: Any, *, at_once: bool) -> None:
    """Remove the scratch folder and close the backend: at once after a job that
    succeeded, when no task runs (a LocalCluster's workers take 0.6-0.7 s to stop, the
    scratch of 200 M points 1.1-1.7 s to remove, each mostly the kernel's work on a core
    of its own); after a failed job, the backend first, so that no task of it still
    writes into the scratch."""
    if not at_once:
        backend.close()
        shutil.rmtree(scratch, ignore_errors=True)
        return
    remover = threading.Thread(
        target=shutil.rmtree, args=(scratch,), kwargs={"ignore_errors": True},
        name="microtopo-scratch", daemon=True,
    )  # fmt: skip
    remover.start()
    try:
        backend.close()
    finally:
        remover.join()


def _stages(
    job: Job,
    out: Path,
    scratch: Path,
    backend: Any,
    overwrite: bool,
    extra_metadata: dict[str, Any] | None,
    up: ArrayLike | None,
) -> None:
    """The passes of :func:`run_job` (``scratch`` is removed by the caller)."""
    from .._atomic import atomic_output_dir

    options = job.options
    t0 = time.perf_counter()
    survey = backend.survey(job, scratch)
    if survey.n_points < 3:
        raise InputError(f"extracting topography needs at least 3 points, got {survey.n_points}")
    up_vec = up if up is not None else options.up
    plane = (
        options.plane
        if options.plane is not None
        else plane_of(survey, up=up_vec, method=options.plane_method)
    )
    job.timings["pass1_survey"] = time.perf_counter() - t0
    resolution, res_source = resolution_rule(options, survey, plane)
    params = resolve(
        options,
        resolution=resolution,
        resolution_source=res_source,
        units=job.units or survey.units,
    )
    sigma_px = params.sigma_px
    job.options = options = replace(options, gaussian_method=cast(Any, params.method))
    t = time.perf_counter()
    bounds = backend.bounds(job, plane)
    grid = grid_for(bounds, resolution, in_memory=False)
    job.timings["pass2_bounds"] = time.perf_counter() - t
    params.check_grid(grid.rows, grid.cols)
    floor = params.log_floor
    log.info(
        "grid %d x %d (%.1f M pixels), sigma %.4g px, halo %d px, %s",
        grid.rows,
        grid.cols,
        grid.size / 1e6,
        sigma_px,
        _tiles.halo_pixels(sigma_px, options.gaussian_method),
        backend.mode,
    )
    chain_scratch = not encodes_chain(
        options.outputs, grid, int(options.npz_max_pixels), bool(options.zarr),
        int(options.tile_size),
    )  # fmt: skip
    job.options = options = fit_memory(
        options, grid, sigma_px, survey.n_points, chain=chain_scratch
    )
    check_scratch_space(scratch, survey, grid, chain=chain_scratch, outputs=options.outputs)
    try:
        t = time.perf_counter()
        raws = backend.rasterize(job, survey, plane, grid, scratch)
        job.timings["pass3_rasterize"] = time.perf_counter() - t
        meta = base_metadata(job, survey, plane, grid, params, math.nan, backend.mode)
        with atomic_output_dir(out, overwrite=overwrite) as tmp:
            writer = StreamedOutputs(
                tmp,
                raws,
                plane=plane,
                grid=grid,
                tile_size=int(options.tile_size),
                units=meta["units"],
                crs=crs_of(survey.meta),
                npz_max_pixels=int(options.npz_max_pixels),
                zarr=bool(options.zarr),
                outputs=options.outputs,
                encoder=backend.encoder(scratch, job.quiet),
            )
            t = time.perf_counter()
            encoding = writer.chain_encoding(scratch, backend.encoding_threads())
            backend.chain_grids(job, raws, scratch, grid, encoding)  # before the outputs' thread
            with _on_a_thread(writer.write_early, writer.stop):  # writing beside the maps
                threshold = backend.maps(job, raws, grid, sigma_px, floor, encoding)
                job.timings["maps"] = time.perf_counter() - t
            job.timings["maps_and_early_outputs"] = time.perf_counter() - t
            t = time.perf_counter()
            meta["scale"]["coverage_threshold"] = threshold
            meta["scale"]["chain_maps"] = (
                "scratch grids" if encoding is None else "encoded as they are made"
            )
            meta["scale"].update(backend_info(backend))
            if extra_metadata:
                meta.update(extra_metadata)
            job.timings["total_before_writing"] = time.perf_counter() - t0
            meta["timings"] = dict(job.timings)
            writer.write_rest(meta)
        log.info("outputs written in %.1f s", time.perf_counter() - t)
    except OSError as exc:
        if isinstance(exc, MicrotopoError):
            raise
        raise io_error("write the scratch files in", scratch, exc) from exc


@contextmanager
def _on_a_thread(work: Callable[[], None], stop: Callable[[], None]) -> Iterator[None]:
    """Run ``work`` on a thread while the block runs and wait for it at the end, raising
    its error; if the block fails, ``stop()`` asks ``work`` to stop early and the error
    goes on after at most :data:`STOP_WAIT_SECONDS` (the thread is a daemon: a command
    that exits does not wait for it)."""
    errors: list[BaseException] = []

    def run() -> None:
        try:
            work()
        except BaseException as exc:  # re-raised in the caller's thread
            errors.append(exc)

    thread = threading.Thread(target=run, name="microtopo-outputs", daemon=True)
    thread.start()
    try:
        yield
        thread.join()
    except BaseException:  # the block failed, or an interruption came while waiting
        stop()  # it gives up at its next band of rows; an interruption does not wait long
        thread.join(timeout=STOP_WAIT_SECONDS)
        raise
    if errors:
        raise errors[0]


#: Seconds a failed or interrupted job waits for its output thread to stop (it checks
#: between two bands of rows, well under a second apart).
STOP_WAIT_SECONDS = 5.0


#: Bytes per point of a chunk in memory: the reader's columns, the cloud, the pixel,
#: depth and order arrays, the records split by band.
CHUNK_BYTES_PER_POINT = 150
#: Bytes per pixel of a tile's window during the chain: a float64 depth, ten float32
#: buffers (mask, scratch, numerator, coverage, smoothed, topography, two maps per side)
#: and the filter's own temporaries.
CHAIN_BYTES_PER_PIXEL = 64


def stream_memory(
    options: ScaleOptions, grid: GridSpec, sigma_px: float, n_points: int, *, chain: bool = True
) -> dict[str, int]:
    """Bytes the out-of-core passes of ``n_points`` hold at a time: a chunk of points, a
    band, and a row of tiles with its halo (rows of depth and count, the float32 output
    rows unless the chain's maps are encoded as they are made, ``chain`` False, one
    tile's window through the chain)."""
    tile = min(int(options.tile_size), grid.rows)
    halo = _tiles.halo_pixels(sigma_px, method_for(options.gaussian_method, sigma_px))
    rows = min(grid.rows, tile + 2 * halo)
    span = _tiles.column_span(
        rows, grid.cols, halo, int(options.tile_size), int(options.window_pixels)
    )
    tile_row = (
        rows * grid.cols * (8 + 4)
        + (len(_tiles.CHAIN_MAPS) * tile * grid.cols * 4 if chain else 0)
        + rows * min(grid.cols, span + 2 * halo) * CHAIN_BYTES_PER_PIXEL
    )
    return {
        "chunk": min(int(options.chunk_size), n_points) * CHUNK_BYTES_PER_POINT,
        "band": min(int(options.band_budget), aggregation_bytes(n_points, grid)),
        "tile_row": int(tile_row),
    }


def fit_memory(
    options: ScaleOptions, grid: GridSpec, sigma_px: float, n_points: int, *, chain: bool = True
) -> ScaleOptions:
    """``options`` with the band budget lowered to half of the usable memory if it is
    larger; refuses a job whose chunks or tile rows would not fit, before any is
    allocated (``chain``: as in :func:`stream_memory`)."""
    from .._memory import available_memory, human_bytes
    from ..errors import ResourceError

    have = available_memory()
    budget = int(0.4 * have)
    if options.band_budget > budget:
        log.info("band budget lowered to %s (%s available)", human_bytes(budget), human_bytes(have))
        options = replace(options, band_budget=budget)
    window = max(1, budget // CHAIN_BYTES_PER_PIXEL)
    if options.window_pixels > window:
        options = replace(options, window_pixels=window)
    need = stream_memory(options, grid, sigma_px, n_points, chain=chain)
    if max(need.values()) <= 0.8 * have:
        return options
    raise ResourceError(
        f"the out-of-core extraction holds up to {human_bytes(max(need.values()))} in memory at a "
        f"time (a chunk of points: {human_bytes(need['chunk'])}; a band: "
        f"{human_bytes(need['band'])}; a row of {int(options.tile_size)}-pixel tiles across the "
        f"{grid.cols:,}-pixel-wide grid: {human_bytes(need['tile_row'])}) but only "
        f"{human_bytes(have)} are available; use a smaller --chunk-size or --tile-size "
        "(chunk_size=, tile_size=), or a coarser resolution"
    )


#: Bytes a pixel of each output's TIFF holds uncompressed (the maps as stored).
OUTPUT_PIXEL_BYTES = {"hillshade": 1, "labels": 2, "color": 3}
#: The compressed TIFFs' share of their uncompressed size the space check counts on: the
#: default codec gave 0.46 on the benchmark's scans (every default map, 200 M points).
COMPRESSED_SHARE = 0.6


def check_scratch_space(
    parent: Path, survey: Survey, grid: GridSpec, *, chain: bool, outputs: OutputOptions
) -> None:
    """Refuse a job whose scratch and output files would not fit on the disk, before
    writing any. The raw grids (depth, count, colour, labels, and the chain's seven
    float32 maps where ``chain``, :func:`encodes_chain`) stay to the end; the buckets
    (pass 3) are gone before the outputs are written: the need is the grids plus the
    larger of the two, the outputs counted at their uncompressed size times
    :data:`COMPRESSED_SHARE` (in full with ``compression="none"``)."""
    from .._memory import human_bytes
    from ..errors import ResourceError

    first = survey.first
    rgb = first is not None and first.rgb is not None
    labels = first is not None and first.labels is not None
    per_point = record_dtype(rgb=rgb, labels=labels).itemsize
    per_pixel = 8 + 4 + (4 * len(_tiles.CHAIN_MAPS) if chain else 0)
    per_pixel += (3 if rgb else 0) + (2 if labels else 0)
    made = [n for n in outputs.maps if n not in ("color", "labels")]
    made += [n for n, has in (("color", rgb), ("labels", labels)) if has and outputs.wants(n)]
    share = 1.0 if outputs.compression == "none" else COMPRESSED_SHARE
    written = share * sum(OUTPUT_PIXEL_BYTES.get(n, 4) for n in made)
    need = grid.size * per_pixel + max(survey.n_points * per_point, int(grid.size * written))
    have = disk_free(parent)
    if need > have:
        raise ResourceError(
            f"the out-of-core extraction needs about {human_bytes(need)} of scratch and output "
            f"space in {parent} but only {human_bytes(have)} are free; free space there, pass "
            "--scratch-dir (scratch_dir=...) on another disk, or use a coarser resolution"
        )


def backend_info(backend: Any) -> dict[str, Any]:
    info = getattr(backend, "info", None)
    return dict(info()) if callable(info) else {}
