"""The out-of-core stages on Dask (``pip install 'microtopo[scale]'``).

Every task holds what a streaming step holds (a chunk of points, a band, a tile row with
its halo), never a whole grid; the points and the grids go through files in the job's
scratch folder, which every worker must see at the same path (on one machine, any disk;
on a cluster, shared storage: ``scratch_dir``), and the client never gathers more than
summaries.

- **Partitions** are ranges of ``chunk_size`` points. Workers read their own ranges where
  the format allows it (binary PLY, LAS/LAZ); otherwise the client reads the file once
  (pass 1, streamed) into the raw spill on the scratch, whose ranges the workers read.
- **Pass 1 / 2** (plane moments and sample, bounds): one summary per partition, merged by
  the client in input order (:class:`~microtopo.scale.Survey`, :func:`merge_bounds`).
- **Pass 3** shuffles **through disk**: each partition task writes its records (pixel,
  depth[, rgb, label]) sorted by row band to one file and returns where each band starts
  in it; one task per band then reads its slice of every partition file, in partition
  order, aggregates it (every aggregate, median included, as in memory) and writes its
  rows of depth and count (rgb, labels) as its own files (:class:`BandedGrid`).
- **Maps**: one task per tile row computes the coverage sample (halo r) from the count
  files, then, once the client has the threshold, one task per tile row computes the
  chain (halo 2r) and encodes its rows of every map into TIFF tiles in files of the
  scratch (:class:`~microtopo.scale._output.ChainEncoding`; or writes them as scratch
  grids where ``maps.npz``, ``maps.zarr`` or ``--fill`` read them again): the functions
  of streaming (:func:`coverage_rows`, :func:`chain_rows`) run on the workers.
- **Outputs**: the chain's maps are encoded already; for the others (depth, count,
  height, hillshade, colour, labels) one task per map and row of TIFF tiles encodes them
  (:func:`~microtopo.scale._output.encode_rows`) into a file of the scratch. The client
  copies the encoded bytes into each TIFF (the files are streaming's, byte for byte) and
  writes the small PNGs from the previews the tasks return.

No cluster code of our own: ``scheduler`` is the address of an existing
``dask.distributed`` scheduler, ``workers`` starts a ``LocalCluster`` for the job (worker
processes whose numba kernels use ``threads_per_worker`` threads each).
"""

from __future__ import annotations

import collections
import logging
import os
import queue
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from .._progress import Progress
from ..errors import InputError, MissingDependencyError, ResourceError
from ..raster import point_pixels
from ..types import GridSpec, Plane, PointCloud
from . import _tiles
from ._output import ChainEncoding, EncodedRow, Encoder, encode_rows
from ._store import (
    BandedGrid,
    Bands,
    RawGrid,
    aggregate_band,
    record_dtype,
    release,
    split_by_band,
)
from ._stream import (
    Job,
    ScaleOptions,
    aggregation_bytes,
    chain_grids,
    chain_rows,
    coverage_rows,
    plan_bands,
    run_job,
    store_band,
    store_chain_rows,
    survey_stream,
)
from ._survey import Survey, merge_bounds, uv_bounds

log = logging.getLogger("microtopo")

__all__ = ["extract_dask"]

INSTALL_HINT = "pip install 'microtopo[scale]'  (or: pip install 'dask[distributed]')"


def _import_dask() -> tuple[Any, Any]:
    try:
        import dask
        import distributed
    except ImportError as exc:
        raise MissingDependencyError(
            f"the Dask backend needs dask and distributed, which are not installed: {exc}; "
            f"install them with: {INSTALL_HINT}"
        ) from None
    return dask, distributed


# -------------------------------------------------------------------- partition tasks


@dataclass(frozen=True)
class Source:
    """Where the workers read partitions: the input file by range, or the client's spill."""

    path: str
    format: str | None = None
    rgb_mode: str | None = None
    spill_dtype: Any = None
    units: str | None = None

    def read(self, start: int, stop: int) -> PointCloud:
        if self.spill_dtype is None:
            from ._source import read_range

            return read_range(self.path, start, stop, format=self.format, rgb_mode=self.rgb_mode)
        from ._store import read_spill

        return read_spill(Path(self.path), np.dtype(self.spill_dtype), start, stop, self.units)


def _group_task(func: Callable[..., Any], calls: Sequence[Sequence[Any]]) -> list[Any]:
    """``func(*args)`` for each of ``calls``, one after the other: a task that runs
    several partitions or rows (each read, worked on and freed before the next)."""
    return [func(*args) for args in calls]


def _survey_task(source: Source, start: int, stop: int, n_expected: int, order: int) -> Survey:
    return Survey.of(source.read(start, stop), start=start, n_expected=n_expected, order=order)


def _bounds_task(source: Source, start: int, stop: int, plane: Plane) -> tuple[float, ...]:
    return uv_bounds(source.read(start, stop).xyz, plane)


def _bucket_task(
    source: Source,
    start: int,
    stop: int,
    plane: Plane,
    grid: GridSpec,
    starts: Sequence[int],
    dtype: np.dtype[Any],
    path: str,
) -> np.ndarray:
    """Write the partition's records, band after band, to ``path``; returns the record
    index where each band starts (and the total)."""
    cloud = source.read(start, stop)
    bands = Bands(list(starts))
    pix, depth = point_pixels(np.ascontiguousarray(cloud.xyz, dtype=np.float64), plane, grid)
    edges = np.zeros(bands.count + 1, dtype=np.int64)
    with open(path, "wb") as f:
        for b, rec in split_by_band(pix, depth, cloud.rgb, cloud.labels, grid, bands, dtype):
            f.write(memoryview(cast(Any, rec)).cast("B"))
            edges[b + 1] = len(rec)
    return np.cumsum(edges)


def _band_task(
    band: int,
    r0: int,
    r1: int,
    aggregate: str,
    dtype: np.dtype[Any],
    pieces: Sequence[tuple[str, int, int]],
    raws: dict[str, RawGrid],
    done: str,
) -> int:
    """Aggregate band ``band`` from its ``(file, first, stop)`` record ranges (in partition
    order) and write its rows of every raw grid; returns its pixels with data.

    Once its rows are written, it notes so in the file ``done`` and only then gives back
    the pages of its records (:func:`~microtopo.scale._store.release`), for the next bands'
    rows to reuse. A rerun (its worker died after that) finds the note and reads nothing;
    a run beside another (a worker taken for lost but still running) that finds the note
    once it has read may have read freed, zeroed, records, and writes nothing."""
    from ._source import read_into

    noted = _noted(done)
    if noted is not None:
        return noted
    total = sum(stop - first for _, first, stop in pieces)
    records = np.empty(total, dtype=dtype)
    at = 0
    for path, first, stop in pieces:
        with open(path, "rb", buffering=0) as f:
            f.seek(first * dtype.itemsize)
            read_into(f, memoryview(cast(Any, records[at : at + stop - first])).cast("B"))
        at += stop - first
    noted = _noted(done)
    if noted is not None:
        return noted
    band_maps = aggregate_band(records, r1 - r0, raws["depth"].cols, aggregate)
    del records
    with_data = store_band(raws, r0, band_maps)
    Path(f"{done}.partial").write_text(str(with_data))
    os.replace(f"{done}.partial", done)
    for path, first, stop in pieces:
        release(path, first * dtype.itemsize, (stop - first) * dtype.itemsize)
    return with_data


def _noted(done: str) -> int | None:
    """The pixels with data a finished run of the band task noted in ``done``, if any."""
    try:
        return int(Path(done).read_text())
    except FileNotFoundError:
        return None


def _coverage_task(
    count: RawGrid, r0: int, r1: int, sigma_px: float, method: str, size: int, window: int
) -> list[np.ndarray]:
    return coverage_rows(count, r0, r1, sigma_px, method, size, window)


def _chain_task(
    raws: dict[str, RawGrid],
    r0: int,
    r1: int,
    sigma_px: float,
    threshold: float,
    floor: float,
    method: str,
    size: int,
    window: int,
    encoding: ChainEncoding | None,
) -> dict[str, list[EncodedRow]] | None:
    """The chain of one tile row: its maps written as rows of the scratch grids, or with
    ``encoding`` encoded into files of the scratch, whose rows of tiles it returns."""
    out = chain_rows(
        raws["depth"], raws["count"], r0, r1, sigma_px, threshold, floor, method, size,
        window, encoding,
    )  # fmt: skip
    if encoding is not None:
        return out
    for name in _tiles.CHAIN_MAPS:
        raws[name].write(r0, out[name])
    return None


# ------------------------------------------------------------------------------ backend


class DaskBackend:
    """Runs the stages on a ``dask.distributed`` client."""

    mode = "dask"

    def __init__(
        self,
        *,
        client: Any = None,
        scheduler: str | None = None,
        workers: int | None = None,
        threads_per_worker: int | None = None,
        processes: bool = True,
        memory_limit: str | float | None = "auto",
    ) -> None:
        self.dask, distributed = _import_dask()
        self._own: list[Any] = []
        if client is not None:
            self.client = client
        elif scheduler is not None:
            try:
                self.client = distributed.Client(scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise InputError(
                    f"cannot reach a Dask scheduler at {scheduler!r} within "
                    f"{SCHEDULER_TIMEOUT:g} s ({type(exc).__name__}: {exc}); check the address "
                    "(tcp://HOST:8786) and that dask-scheduler runs there, or use --workers N "
                    "for a local cluster"
                ) from None
            self._own.append(self.client)
        else:
            n = workers if workers is not None else max(1, (os.cpu_count() or 1))
            if n < 1:
                raise InputError(f"workers must be >= 1, got {n}")
            threads = threads_per_worker or 1
            with _local_cluster_settings(self.dask, threads):
                cluster = distributed.LocalCluster(
                    n_workers=n,
                    threads_per_worker=threads,
                    processes=processes,
                    memory_limit=memory_limit,
                    dashboard_address=":0",
                )
                self.client = distributed.Client(cluster)
            self._own += [self.client, cluster]
        self._info: dict[str, Any] = {}
        self._source: Source | None = None

    def info(self) -> dict[str, Any]:
        workers = self.client.scheduler_info().get("workers", {})
        return {
            "dask_workers": len(workers),
            "dask_threads": int(sum(w.get("nthreads", 0) for w in workers.values())),
            **self._info,
        }

    def close(self) -> None:
        for obj in self._own:
            try:
                obj.close()
            except Exception:  # pragma: no cover - best effort on shutdown
                log.debug("closing %r failed", obj, exc_info=True)
        self._own = []

    def _run(
        self, func: Callable[..., Any], calls: Iterable[Sequence[Any]], label: str, quiet: bool
    ) -> list[Any]:
        """``func(*args)`` for each of ``calls`` on the workers; the results in call order."""
        return list(self._submit(func, calls, label, quiet))

    def _in_groups(
        self, func: Callable[..., Any], calls: Sequence[Sequence[Any]], label: str, quiet: bool
    ) -> _Tasks:
        """:meth:`_submit` with ``calls`` grouped, in order, into :data:`TASKS_PER_THREAD`
        tasks per worker thread; iterating gives each call's result, in call order. Dask's own
        work costs about 10 ms of CPU per task, on the client and the workers, which
        share the cores with the tasks: a task for each partition (100 for 200 M points
        in 2 M chunks) and each TIFF row of tiles made most of a job's tasks (DESIGN.md,
        "Dask")."""
        size = max(1, -(-len(calls) // (TASKS_PER_THREAD * self._threads())))
        groups = [(func, calls[k : k + size]) for k in range(0, len(calls), size)]
        return self._submit(_group_task, groups, label, quiet, flat=True, name=func.__name__)

    def _threads(self) -> int:
        """The threads of the cluster's workers (at least 1)."""
        workers = self.client.scheduler_info().get("workers", {}).values()
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers))

    def _submit(
        self,
        func: Callable[..., Any],
        calls: Iterable[Sequence[Any]],
        label: str,
        quiet: bool,
        flat: bool = False,
        name: str | None = None,
    ) -> _Tasks:
        """Submit ``func(*args)`` for each of ``calls`` now; iterate the answer for their
        results in call order (with ``flat``, for the items of each result). The tasks'
        keys are ``name`` (default: ``func``'s) and a unique suffix, so that the
        dashboard and the worker plugins see the work a group does, not ``_group_task``."""
        prefix = name or func.__name__
        futures = [
            self.client.submit(func, *args, key=f"{prefix}-{uuid.uuid4().hex}") for args in calls
        ]
        return _Tasks(self, futures, label, quiet, flat)

    def encoder(self, scratch: Path, quiet: bool) -> Encoder:
        """The workers encode the TIFF tiles (:func:`~microtopo.scale._output.encode_rows`,
        a task per row of tiles, into files of ``scratch``): the client only copies them
        into each TIFF, so the encoding, the largest part of the writing, runs on every
        worker instead of the client's cores."""
        from ..io.tiff import TILE

        folder = scratch / "tiles"
        folder.mkdir(exist_ok=True)

        def encode(name: str, grid: Any, compression: str, step: int) -> Iterator[Any]:
            calls = [
                (grid, r0, compression, step, str(folder / f"{name}.{k:05d}"))
                for k, r0 in enumerate(range(0, grid.rows, TILE))
            ]
            return self._in_groups(encode_rows, calls, f"encoding {name}.tif", quiet)

        return encode

    def _next_done(self, done: queue.Queue[int], futures: list[Any], label: str) -> int:
        """The index of the next finished future; raises when the cluster is stuck."""
        quiet_since = time.monotonic()
        while True:
            try:
                return done.get(timeout=min(STALL_POLL_SECONDS, STALL_SECONDS))
            except queue.Empty:
                pass
            if any(self.client.processing().values()):  # busy (with ours or others')
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since >= STALL_SECONDS:
                pending = sum(f is not None for f in futures)
                raise _stalled(label, pending, len(futures), self.client)

    def _ranges(self, job: Job) -> list[tuple[int, int]]:
        n = job.spill.n if job.spill is not None else job.n_expected
        size = int(job.options.chunk_size)
        return [(s, min(s + size, int(n or 0))) for s in range(0, int(n or 0), size)]

    def survey(self, job: Job, scratch: Path) -> Survey:
        from ._source import first_rgb_mode, random_access

        size = int(job.options.chunk_size)
        if job.n_expected is None or not random_access(job.path, job.input_format):
            survey = survey_stream(job, scratch)  # read once here, into the spill
            spill = job.spill
            if spill is None:  # nothing read: no point to work on
                return survey
            self._source = Source(str(spill.path), spill_dtype=spill.dtype, units=spill.units)
            return survey
        mode = first_rgb_mode(job.path, size, job.input_format)
        self._source = Source(str(job.path), job.input_format, mode)
        calls = [
            (self._source, a, b, job.n_expected, k) for k, (a, b) in enumerate(self._ranges(job))
        ]
        surveys = list(self._in_groups(_survey_task, calls, "pass 1/3 on dask", job.quiet))
        survey = Survey()
        for item in surveys:
            survey = survey.merge(item)
        if survey.n_points != job.n_expected:
            raise InputError(
                f"{job.path} declares {job.n_expected} points but {survey.n_points} were read"
            )
        return survey

    def bounds(self, job: Job, plane: Plane) -> tuple[float, float, float, float]:
        calls = [(self._source, a, b, plane) for a, b in self._ranges(job)]
        bounds = (np.inf, -np.inf, np.inf, -np.inf)
        for item in self._in_groups(_bounds_task, calls, "pass 2/3 on dask", job.quiet):
            bounds = merge_bounds(bounds, item)
        return bounds

    def rasterize(
        self, job: Job, survey: Survey, plane: Plane, grid: GridSpec, scratch: Path
    ) -> dict[str, RawGrid]:
        from ..types import LABEL_NONE

        first = survey.first
        has_rgb = first is not None and first.rgb is not None
        has_labels = first is not None and first.labels is not None
        bands = plan_bands(survey, plane, grid, self._band_options(job.options, survey, grid))
        dtype = record_dtype(rgb=has_rgb, labels=has_labels)
        folder = scratch / "buckets"
        folder.mkdir()
        starts = [int(s) for s in bands.starts]
        ranges = self._ranges(job)
        paths = [str(folder / f"part{k:06d}.bin") for k in range(len(ranges))]
        calls = [
            (self._source, a, b, plane, grid, starts, dtype, path)
            for (a, b), path in zip(ranges, paths, strict=True)
        ]
        edges = list(self._in_groups(_bucket_task, calls, "pass 3/3 on dask: bucketing", job.quiet))
        if job.spill is not None:  # the points are all in the partition files now
            job.spill.path.unlink(missing_ok=True)
            job.spill = None
        raws: dict[str, RawGrid] = {
            "depth": BandedGrid(scratch / "depth.f64", starts, grid.cols, np.float64),
            "count": BandedGrid(scratch / "count.i32", starts, grid.cols, np.int32),
        }
        if has_rgb:
            raws["rgb"] = BandedGrid(scratch / "rgb.u8", starts, grid.cols, np.uint8, channels=3)
        if has_labels:
            raws["labels"] = BandedGrid(
                scratch / "labels.i16", starts, grid.cols, np.int16, fill=LABEL_NONE
            )
        band_calls = []
        for b, r0, r1 in bands:
            pieces = [
                (path, int(e[b]), int(e[b + 1]))
                for path, e in zip(paths, edges, strict=True)
                if e[b + 1] > e[b]
            ]
            done = str(folder / f"band{b:06d}.done")
            band_calls.append((b, r0, r1, job.options.aggregate, dtype, pieces, raws, done))
        with_data = self._run(_band_task, band_calls, "aggregating band", job.quiet)
        for path in paths:
            Path(path).unlink(missing_ok=True)
        job.info["bands"] = bands.count
        job.info["bucket_bytes"] = int(survey.n_points) * dtype.itemsize
        job.info["pixels_with_data"] = int(sum(with_data))
        return raws

    def _band_options(self, options: ScaleOptions, survey: Survey, grid: GridSpec) -> ScaleOptions:
        """``options`` with a band budget small enough for :data:`TASKS_PER_THREAD` bands
        per worker thread (a band is one task: a few large bands leave workers idle)."""
        from dataclasses import replace

        tasks = TASKS_PER_THREAD * self._threads()
        budget = max(1, aggregation_bytes(survey.n_points, grid) // tasks)
        return replace(options, band_budget=min(int(options.band_budget), budget))

    def maps(
        self,
        job: Job,
        raws: dict[str, RawGrid],
        grid: GridSpec,
        sigma_px: float,
        floor: float,
        encoding: ChainEncoding | None = None,
    ) -> float:
        size, window = int(job.options.tile_size), int(job.options.window_pixels)
        method = job.options.gaussian_method
        rows = [(r0, min(grid.rows, r0 + size)) for r0 in range(0, grid.rows, size)]
        cover = [(raws["count"], r0, r1, sigma_px, method, size, window) for r0, r1 in rows]
        samples = self._run(_coverage_task, cover, "coverage on dask, tile row", job.quiet)
        threshold = _tiles.threshold_of(
            [s for row in samples for s in row], job.options.min_coverage
        )
        del samples
        # what the tasks read and write: no EncodedGrid, which stays here
        grids = {n: raws[n] for n in ("depth", "count", *(() if encoding else _tiles.CHAIN_MAPS))}
        calls = [
            (grids, r0, r1, sigma_px, threshold, floor, method, size, window, encoding)
            for r0, r1 in rows
        ]
        for (r0, _), out in zip(
            rows, self._submit(_chain_task, calls, "maps on dask, tile row", job.quiet), strict=True
        ):
            if out is not None:
                store_chain_rows(raws, r0, out)
        return threshold

    def chain_grids(
        self,
        job: Job,
        raws: dict[str, Any],
        scratch: Path,
        grid: GridSpec,
        encoding: ChainEncoding | None,
    ) -> None:
        """Add the chain's grids to ``raws``: as streaming's with ``encoding``
        (:func:`~microtopo.scale._stream.chain_grids`), else scratch grids of one file per
        tile row, each written by one task."""
        if encoding is not None:
            chain_grids(raws, scratch, grid, encoding)
            return
        size = int(job.options.tile_size)
        starts = [*range(0, grid.rows, size), grid.rows]
        for name in _tiles.CHAIN_MAPS:
            raws[name] = BandedGrid(scratch / f"{name}.f32", starts, grid.cols, np.float32)

    def encoding_threads(self) -> int:
        """Threads that encode the chain's tiles as they are made: a worker's own (the
        fewest of any worker)."""
        workers = self.client.scheduler_info().get("workers", {}).values()
        return max(1, min((int(w.get("nthreads", 1)) for w in workers), default=1))


class _Tasks:
    """Tasks submitted to the cluster; iterating gives their results in submission order,
    each fetched (and its future released) as soon as its task ends.

    Each future tells a queue when it is done through its own client's loop
    (``add_done_callback``), never through ``as_completed``/``wait``, which run on the
    *default* client's loop: with another client current (a notebook's, a test's) that
    loop drives this client's connections from a second thread and a result can be lost,
    leaving the job waiting forever. If nothing finishes for :data:`STALL_SECONDS` while no
    worker runs any task, the cluster is stuck and :func:`_stalled` says so.

    When the iteration stops early (a task failed, the cluster is stuck, the consumer gave
    up: :meth:`close`), the tasks not finished are cancelled, so that none runs on
    against the scratch folder the failed job removes."""

    def __init__(
        self, backend: DaskBackend, futures: list[Any], label: str, quiet: bool, flat: bool
    ):
        self.backend, self.futures, self.label, self.flat = backend, futures, label, flat
        self.items: collections.deque[Any] = collections.deque()  # with flat: those not given
        self.done: queue.Queue[int] = queue.Queue()
        for i, future in enumerate(futures):
            future.add_done_callback(lambda _f, i=i: self.done.put(i))
        self.results: dict[int, Any] = {}
        self.next = 0
        self.progress = Progress(len(futures), quiet=quiet)
        self.finished = 0

    def __iter__(self) -> _Tasks:
        return self

    def __next__(self) -> Any:
        if not self.flat:
            return self._next_result()
        while not self.items:
            self.items.extend(self._next_result())
        return self.items.popleft()

    def _next_result(self) -> Any:
        if self.next == len(self.futures):
            self.progress.done()
            raise StopIteration
        try:
            while self.next not in self.results:
                i = self.backend._next_done(self.done, self.futures, self.label)
                future = self.futures[i]
                try:
                    self.results[i] = future.result()
                finally:
                    future.release()
                    self.futures[i] = None
                self.finished += 1
                self.progress.step(f"{self.label} {self.finished}/{len(self.futures)}")
        except BaseException:
            self.close()
            raise
        self.next += 1
        return self.results.pop(self.next - 1)

    def close(self) -> None:
        """Cancel the tasks not finished (nothing to do once all are)."""
        pending = [f for f in self.futures if f is not None]
        self.futures = [None] * len(self.futures)
        self.next = len(self.futures)
        self.results.clear()
        self.items.clear()
        if not pending:
            return
        try:
            self.backend.client.cancel(pending)
        except Exception:  # pragma: no cover - a dead cluster: nothing left to cancel
            log.debug("cancelling %d tasks failed", len(pending), exc_info=True)


def _stalled(label: str, pending: int, total: int, client: Any) -> ResourceError:
    workers = len(client.scheduler_info().get("workers", {}))
    return ResourceError(
        f"the Dask cluster is stuck in {label.split(',')[0]}: {pending} of its {total} tasks "
        f"have not finished and its {workers} workers have run nothing for "
        f"{STALL_SECONDS:g} s; nothing was written. Look at the workers' logs or the "
        "scheduler's dashboard, restart the cluster (dask-scheduler / dask-worker, or "
        "--workers N for a local one), or run without --scheduler/--workers to stream on "
        "this machine"
    )


#: Seconds without a finished task, while no worker runs any task, after which the
#: cluster is taken as stuck (tasks that run for longer, or a cluster busy with other
#: jobs, are not).
STALL_SECONDS = 120.0
#: Seconds between two looks at the cluster while waiting for a task.
STALL_POLL_SECONDS = 5.0
#: glibc's malloc settings under which a worker reuses its heap: one arena for every
#: thread, every block from it (never a fresh ``mmap``), and its top never given back.
#: Each task's arrays (tens to hundreds of MB) then reuse the last task's pages instead of
#: faulting in, and zeroing, new ones. Each one is needed: the task runs on a thread,
#: whose own arena maps every block larger than its 64 MB heaps afresh whatever
#: ``MALLOC_MMAP_MAX_`` says, and Dask sets the trim threshold to 64 KB. Measured on 200 M
#: points (DESIGN.md, "Dask"): the workers' CPU about 10 s less (of 60-107 s).
HEAP_REUSE = {
    "MALLOC_ARENA_MAX": "1",
    "MALLOC_MMAP_MAX_": "0",
    "MALLOC_TRIM_THRESHOLD_": str(2**40),
}


#: Dask settings of the local clusters a job starts: the periodic work of an idle
#: cluster (the workers' statistical profiler, a thread that takes the GIL every 10 ms,
#: the event-loop tick every 20 ms, the memory monitor every 100 ms, the system monitor
#: every 500 ms) took 12-14 % of a core with 2 workers, under 2 % with these
#: (``benchmarks/bench_dask_overhead.py``; DESIGN.md, "Dask"). Given up: the dashboard's
#: profile, coarser system plots, and a worker past its memory limit is caught within
#: 1 s, not 0.1 s. A cluster given as ``scheduler`` or ``client`` keeps its own settings.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


@contextmanager
def _local_cluster_settings(dask: Any, threads: int) -> Iterator[None]:
    """Within the block, a local cluster starts with :data:`LOCAL_CLUSTER_CONFIG`, and
    its workers' processes with :data:`HEAP_REUSE` and ``NUMBA_NUM_THREADS=threads`` in
    their environment; the caller's environment is as it was after.

    Dask's ``distributed.nanny.pre-spawn-environ`` sets the variables before the process
    starts. Not the nanny's ``env``, applied once the worker runs: a process started by
    ``spawn`` imports the parent's main module first, and a script that imports
    :mod:`microtopo.scale` at its top has imported numba by then, which reads its thread
    count once (each worker ran its kernels on every core: measured, issue 19). The
    caller's variables take precedence over that config (``nanny._get_env_variables``),
    and every nanny writes its config's values into the caller's environment and leaves
    them there, so after any other local cluster in the process Dask's
    ``MALLOC_TRIM_THRESHOLD_=65536`` would win: the values go into the caller's
    environment too, for the block only.
    """
    saved = dict(os.environ)
    values = {**HEAP_REUSE, "NUMBA_NUM_THREADS": str(int(threads))}
    os.environ.update(values)
    spawn = {f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in values.items()}
    try:
        with dask.config.set({**LOCAL_CLUSTER_CONFIG, **spawn}):
            yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


#: Tasks per worker thread of a pass over the points (each runs a group of partitions)
#: or of a map's TIFF rows, and the row bands per worker thread the bucketing aims at
#: (each band is one aggregation task).
TASKS_PER_THREAD = 4
#: Seconds to wait for a ``--scheduler`` to answer (distributed's default is 30).
SCHEDULER_TIMEOUT = 5.0
#: Most local workers per core ``workers=`` may start (each is a process with its own
#: memory; more only thrash).
MAX_WORKERS_PER_CORE = 4


def extract_dask(
    path: str | os.PathLike[str],
    outdir: str | os.PathLike[str],
    options: ScaleOptions | None = None,
    *,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    threads_per_worker: int | None = None,
    processes: bool = True,
    overwrite: bool = False,
    quiet: bool = True,
    input_format: str | None = None,
    units: str | None = None,
    extra_metadata: dict[str, Any] | None = None,
    up: ArrayLike | None = None,
) -> Path:
    """:func:`~microtopo.scale.extract_streaming` with the stages run on Dask.

    Parameters
    ----------
    client : distributed.Client, optional
        Use this client.
    scheduler : str, optional
        Address of a running ``dask.distributed`` scheduler (``tcp://host:8786``).
    workers : int, optional
        Start a ``LocalCluster`` of this many workers (default: one per core) for the job
        and close it at the end; ``threads_per_worker`` (default 1) and ``processes``
        (default True) are passed to it.

    The other parameters are those of :func:`~microtopo.scale.extract_streaming`; the
    outputs are the same files with the same values.
    """
    if sum(x is not None for x in (client, scheduler, workers)) > 1:
        raise InputError("give one of client, scheduler (an address) or workers, not several")
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise InputError(f"workers must be a whole number >= 1, got {workers!r}")
    cores = os.cpu_count() or 1
    if workers is not None and int(workers) > MAX_WORKERS_PER_CORE * cores:
        raise InputError(
            f"workers={workers} would start {workers} processes on a machine with {cores} "
            f"cores (at most {MAX_WORKERS_PER_CORE * cores} here, {MAX_WORKERS_PER_CORE} per "
            "core): give fewer, or a --scheduler address for a cluster of several machines"
        )
    from .._atomic import check_output_dir

    check_output_dir(outdir, overwrite=overwrite)
    _, distributed = _import_dask()
    backend = DaskBackend(
        client=client,
        scheduler=scheduler,
        workers=None if workers is None else int(workers),
        threads_per_worker=threads_per_worker,
        processes=processes,
    )
    try:
        return run_job(
            path,
            outdir,
            options if options is not None else ScaleOptions(),
            backend=backend,
            overwrite=overwrite,
            quiet=quiet,
            input_format=input_format,
            units=units,
            extra_metadata=extra_metadata,
            up=up,
        )
    except distributed.KilledWorker as exc:
        raise ResourceError(
            f"Dask workers died while running the job ({exc}); nothing was written to "
            f"{outdir} (previous outputs there are kept). Workers are restarted when they pass "
            "their memory limit: give them more memory, use a smaller --chunk-size, or rerun"
        ) from None
    finally:
        backend.close()
