"""The out-of-core stages on Dask (``pip install 'microtopo[scale]'``).

- **Partitions** are ranges of ``chunk_size`` points. Workers read their own ranges where
  the format allows it (binary PLY, LAS/LAZ); otherwise the client streams the chunks and
  scatters them.
- **Pass 1 / 2** (plane moments and sample, bounds) are per-partition summaries reduced
  by a tree of merges (:class:`~microtopo.scale.Survey`, :func:`merge_bounds`).
- **Pass 3** shuffles: each partition splits its records (pixel, depth[, rgb, label]) by
  row band of the grid; one task per band concatenates its pieces in partition order and
  aggregates them (every aggregate, median included, as in memory). The bands form the
  depth and count arrays, rechunked to tiles and kept on the workers.
- **Maps**: the coverage sample is a ``map_blocks`` over the count array overlapped by the
  kernel radius; the chain (D^, T, Tv/Tp, the enhanced maps) is a ``map_blocks`` over the
  arrays overlapped by twice the radius (``dask.array.overlap``, i.e. ``map_overlap``
  with the halo computed from the filter's support, no padding at the grid's border).
- The client gathers one tile row at a time and writes the tiled TIFFs as in streaming.

No cluster code of our own: ``scheduler`` is the address of an existing
``dask.distributed`` scheduler, ``workers`` starts a ``LocalCluster`` for the job.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._progress import Progress
from ..errors import InputError, MissingDependencyError, ResourceError
from ..raster._rasterize import point_pixels
from ..types import GridSpec, Plane, PointCloud
from . import _tiles
from ._store import Bands, RawGrid, aggregate_band, record_dtype, split_by_band
from ._stream import (
    Job,
    ScaleOptions,
    new_grids,
    plan_bands,
    run_job,
    store_band,
)
from ._survey import Survey, merge_bounds, uv_bounds

log = logging.getLogger("microtopo")

__all__ = ["extract_dask"]

INSTALL_HINT = "pip install 'microtopo[scale]'  (or: pip install 'dask[distributed]')"


def _import_dask() -> tuple[Any, Any]:
    try:
        import dask
        import dask.array
        import distributed
    except ImportError as exc:
        raise MissingDependencyError(
            f"the Dask backend needs dask and distributed, which are not installed: {exc}; "
            f"install them with: {INSTALL_HINT}"
        ) from None
    return dask, distributed


def import_optional(name: str, hint: str) -> Any:
    """Import an optional module, or raise MissingDependencyError with the install line."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{name} is needed but not installed ({exc}); install it with: {hint}"
        ) from None


# -------------------------------------------------------------------- partition tasks


def _partition(
    path: str, start: int, stop: int, fmt: str | None, rgb_mode: str | None
) -> PointCloud:
    from ._source import read_range

    return read_range(path, start, stop, format=fmt, rgb_mode=rgb_mode)


def _survey_task(cloud: PointCloud, start: int, n_expected: int | None, order: int) -> Survey:
    return Survey.of(cloud, start=start, n_expected=n_expected, order=order)


def _merge(*items: Any) -> Any:
    out = items[0]
    for item in items[1:]:
        out = out.merge(item) if isinstance(out, Survey) else merge_bounds(out, item)
    return out


def _bounds_task(cloud: PointCloud, plane: Plane) -> tuple[float, float, float, float]:
    return uv_bounds(cloud.xyz, plane)


def _bucket_task(
    cloud: PointCloud, plane: Plane, grid: GridSpec, starts: Sequence[int], dtype: np.dtype[Any]
) -> dict[int, np.ndarray]:
    bands = Bands(list(starts))
    pix, depth = point_pixels(np.ascontiguousarray(cloud.xyz, dtype=np.float64), plane, grid)
    return dict(split_by_band(pix, depth, cloud.rgb, cloud.labels, grid, bands, dtype))


def _band_task(
    band: int,
    nrows: int,
    cols: int,
    aggregate: str,
    dtype: np.dtype[Any],
    *pieces: dict[int, np.ndarray],
) -> dict[str, np.ndarray]:
    parts = [p[band] for p in pieces if band in p]
    records = np.concatenate(parts) if parts else np.empty(0, dtype=dtype)
    return aggregate_band(records, nrows, cols, aggregate)


def _take(result: dict[str, np.ndarray], name: str) -> np.ndarray:
    return result[name]


# ------------------------------------------------------------------------- map blocks


def _crop(
    block_id: tuple[int, ...], layout: tuple[tuple[int, ...], ...], halo: int
) -> tuple[slice, slice]:
    """Where the block itself lies inside its overlapped block (no halo at the border)."""
    sl = []
    for i, sizes in zip(block_id[-2:], layout, strict=True):
        before = min(halo, sum(sizes[:i]))
        sl.append(slice(before, before + sizes[i]))
    return sl[0], sl[1]


def _coverage_block(
    count: np.ndarray,
    *,
    sigma_px: float,
    method: str,
    radius: int,
    layout: tuple[tuple[int, ...], ...],
    cols: int,
    stride: int,
    block_id: tuple[int, int] | None = None,
) -> np.ndarray:
    assert block_id is not None
    rs, cs = _crop(block_id, layout, radius)
    cov = _tiles.coverage_window(count, sigma_px, method)
    r0 = sum(layout[0][: block_id[0]])
    c0 = sum(layout[1][: block_id[1]])
    sample = _tiles.coverage_sample(cov[rs, cs], count[rs, cs], r0, c0, cols, stride)
    out = np.empty((1, 1), dtype=object)
    out[0, 0] = sample
    return out


def _chain_block(
    depth: np.ndarray,
    count: np.ndarray,
    *,
    sigma_px: float,
    method: str,
    halo: int,
    threshold: float,
    floor: float,
    layout: tuple[tuple[int, ...], ...],
    block_id: tuple[int, int, int] | None = None,
) -> np.ndarray:
    assert block_id is not None
    rs, cs = _crop(block_id, layout, halo)
    maps = _tiles.chain(depth, count, sigma_px, threshold, floor, method)
    return np.stack([maps[name][rs, cs] for name in _tiles.CHAIN_MAPS])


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
            cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=threads_per_worker or 1,
                processes=processes,
                memory_limit=memory_limit,
                dashboard_address=":0",
            )
            self.client = distributed.Client(cluster)
            self._own += [self.client, cluster]
        self._info: dict[str, Any] = {}
        self._scattered: list[Any] = []
        self._arrays: dict[str, Any] = {}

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

    def _get(self, collection: Any) -> Any:
        """Compute on this backend's client (not whichever client is current)."""
        return self.client.compute(collection).result()

    # -- partitions

    def _partitions(self, job: Job) -> list[tuple[int, Any]]:
        """``(start, future_or_delayed cloud)`` per partition, in input order."""
        from ._source import first_rgb_mode, random_access

        size = int(job.options.chunk_size)
        if job.n_expected is not None and random_access(job.path, job.input_format):
            mode = first_rgb_mode(job.path, size, job.input_format)
            delayed = self.dask.delayed(_partition, pure=True)
            return [
                (
                    s,
                    delayed(
                        str(job.path), s, min(s + size, job.n_expected), job.input_format, mode
                    ),
                )
                for s in range(0, job.n_expected, size)
            ]
        parts = []
        start = 0
        for chunk in job.chunks():
            parts.append((start, self.client.scatter(chunk, hash=False)))
            start += len(chunk)
        # the persisted arrays depend on the scattered chunks: keep them until the job ends
        self._scattered = parts
        return parts

    def _tree(self, items: list[Any], split: int = 8) -> Any:
        merge = self.dask.delayed(_merge, pure=True)
        while len(items) > 1:
            items = [merge(*items[i : i + split]) for i in range(0, len(items), split)]
        return items[0]

    def survey(self, job: Job, scratch: Path) -> Survey:
        parts = self._partitions(job)
        task = self.dask.delayed(_survey_task, pure=True)
        surveys = [task(c, s, job.n_expected, k) for k, (s, c) in enumerate(parts)]
        if not job.quiet:
            log.info("pass 1/3 on dask: %d partitions", len(parts))
        result = self.client.compute(self._tree(surveys)).result()
        if job.n_expected is not None and result.n_points != job.n_expected:
            raise InputError(
                f"{job.path} declares {job.n_expected} points but {result.n_points} were read"
            )
        return result

    def bounds(self, job: Job, plane: Plane) -> tuple[float, float, float, float]:
        parts = self._partitions(job)
        task = self.dask.delayed(_bounds_task, pure=True)
        if not job.quiet:
            log.info("pass 2/3 on dask: %d partitions", len(parts))
        return tuple(self.client.compute(self._tree([task(c, plane) for _, c in parts])).result())

    def rasterize(
        self, job: Job, survey: Survey, plane: Plane, grid: GridSpec, scratch: Path
    ) -> dict[str, RawGrid]:
        import dask.array as da

        first = survey.first
        has_rgb = first is not None and first.rgb is not None
        has_labels = first is not None and first.labels is not None
        bands = plan_bands(survey, plane, grid, job.options)
        dtype = record_dtype(rgb=has_rgb, labels=has_labels)
        parts = self._partitions(job)
        bucket = self.dask.delayed(_bucket_task, pure=True)
        starts = [int(s) for s in bands.starts]
        pieces = [bucket(c, plane, grid, starts, dtype) for _, c in parts]
        band = self.dask.delayed(_band_task, pure=True)
        take = self.dask.delayed(_take, pure=True)
        results = [
            band(b, r1 - r0, grid.cols, job.options.aggregate, dtype, *pieces)
            for b, r0, r1 in bands
        ]
        if not job.quiet:
            log.info(
                "pass 3/3 on dask: %d partitions shuffled into %d row bands",
                len(parts),
                bands.count,
            )
        size = int(job.options.tile_size)
        arrays: dict[str, Any] = {}
        for name, dt in (("depth", np.float64), ("count", np.int32)):
            blocks = [
                da.from_delayed(take(res, name), shape=(r1 - r0, grid.cols), dtype=dt)
                for res, (_, r0, r1) in zip(results, bands, strict=True)
            ]
            arrays[name] = da.concatenate(blocks, axis=0).rechunk((size, size))
        extras = [n for n, on in (("rgb", has_rgb), ("labels", has_labels)) if on]
        names = list(arrays)
        self._arrays = dict(
            zip(names, self.client.persist([arrays[n] for n in names]), strict=True)
        )
        # the raw grids for the TIFFs of depth and count (and rgb, labels), band by band
        raws = new_grids(scratch, grid, has_rgb, has_labels)
        with_data = 0
        progress = Progress(bands.count, quiet=job.quiet)
        futures = self.client.compute(results) if extras else None
        for b, r0, r1 in bands:
            progress.step(f"gathering band {b + 1}/{bands.count}")
            if futures is not None:
                got = futures[b].result()
                futures[b] = None
            else:
                got = {
                    "depth": self._get(self._arrays["depth"][r0:r1]),
                    "count": self._get(self._arrays["count"][r0:r1]),
                }
            with_data += store_band(raws, r0, got)
            del got
        progress.done()
        job.info["bands"] = bands.count
        job.info["bucket_bytes"] = int(survey.n_points) * dtype.itemsize
        job.info["pixels_with_data"] = with_data
        return raws

    def maps(
        self,
        job: Job,
        raws: dict[str, RawGrid],
        grid: GridSpec,
        sigma_px: float,
        floor: float,
        scratch: Path,
    ) -> float:
        import dask.array as da
        from dask.array.overlap import ensure_minimum_chunksize

        def fit(arr: Any, size: int) -> Any:
            # blocks at least as large as the overlap (dask's overlap needs it; a tile
            # smaller than the halo is merged with its neighbour)
            return arr.rechunk(tuple(ensure_minimum_chunksize(size, c) for c in arr.chunks))

        method = job.options.gaussian_method
        radius = _tiles.kernel_radius(sigma_px, method)
        halo = 2 * radius
        stride = _tiles.coverage_stride(grid.size)
        count = fit(self._arrays["count"], radius)
        chunks = count.chunks
        cov_in = da.overlap.overlap(count, depth={0: radius, 1: radius}, boundary="none")
        samples = da.map_blocks(
            _coverage_block,
            cov_in,
            sigma_px=sigma_px,
            method=method,
            radius=radius,
            layout=chunks,
            chunks=tuple((1,) * len(c) for c in chunks),
            cols=grid.cols,
            stride=stride,
            dtype=object,
            meta=np.empty((0, 0), dtype=object),
        )
        if not job.quiet:
            log.info("coverage sample on dask: %d tiles", samples.size)
        gathered = self._get(samples)
        threshold = _tiles.threshold_of(list(gathered.ravel()), job.options.min_coverage)
        depth, count = fit(self._arrays["depth"], halo), fit(self._arrays["count"], halo)
        chunks = depth.chunks
        d_in = da.overlap.overlap(depth, depth={0: halo, 1: halo}, boundary="none")
        c_in = da.overlap.overlap(count, depth={0: halo, 1: halo}, boundary="none")
        stack = da.map_blocks(
            _chain_block,
            d_in,
            c_in,
            sigma_px=sigma_px,
            method=method,
            halo=halo,
            threshold=threshold,
            floor=floor,
            layout=chunks,
            chunks=((len(_tiles.CHAIN_MAPS),), *chunks),
            new_axis=0,
            dtype=np.float32,
            meta=np.empty((0, 0, 0), dtype=np.float32),
        )
        for name in _tiles.CHAIN_MAPS:
            raws[name] = RawGrid(scratch / f"{name}.f32", grid.rows, grid.cols, np.float32)
        row_starts = np.cumsum((0, *chunks[0]))
        n_rows = len(chunks[0])
        window = max(2, 2 * len(self.client.scheduler_info().get("workers", {})))
        progress = Progress(n_rows, quiet=job.quiet)
        pending: dict[int, Any] = {}
        for i in range(n_rows):
            pending[i] = self.client.compute(stack[:, row_starts[i] : row_starts[i + 1]])
            if i + 1 < window and i + 1 < n_rows:
                continue
            self._drain(pending, raws, row_starts, progress, keep=window - 1)
        self._drain(pending, raws, row_starts, progress, keep=0)
        progress.done()
        self._arrays = {}
        self._scattered = []
        return threshold

    @staticmethod
    def _drain(
        pending: dict[int, Any],
        raws: dict[str, RawGrid],
        row_starts: np.ndarray,
        progress: Progress,
        keep: int,
    ) -> None:
        while len(pending) > keep:
            i = min(pending)
            block = pending.pop(i).result()
            progress.step(f"maps on dask, tile row {i + 1}")
            for k, name in enumerate(_tiles.CHAIN_MAPS):
                raws[name].write(int(row_starts[i]), block[k])
            del block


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
    from ..io._atomic import check_output_dir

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
