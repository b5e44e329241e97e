"""Composition of the stages into the jobs the command line runs.

The CLI only parses options and calls these; they are usable from Python too.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._atomic import check_inputs_kept, check_output_dir
from ._progress import Progress
from .topography import ExtractOptions
from .types import HeightMap, PointCloud

if TYPE_CHECKING:
    from .outputs.maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["ExtractOptions", "extract_to_folder"]


def extract_to_folder(
    source: str | os.PathLike[str] | PointCloud | HeightMap,
    outdir: str | os.PathLike[str],
    options: ExtractOptions = ExtractOptions(),  # noqa: B008 (frozen: one shared default)
    *,
    points: bool = False,
    figure: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    input_format: str | None = None,
    units: str | None = None,
    extra_metadata: dict[str, Any] | None = None,
    points_format: str = "ply",
    chunk_size: int | None = None,
    tile_size: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    zarr: bool = False,
    scratch_dir: str | os.PathLike[str] | None = None,
    outputs: OutputOptions | None = None,
    pixel_size: float | None = None,
    channel: Any = None,
) -> Path:
    """Read a cloud or a height map (or take one), extract its maps and write them per the
    output contract.

    A height-map file (X3P, SUR, ... TIFF, or a 2D NPY/NPZ with ``pixel_size``) is read by
    :func:`~microtopo.io.read_surface` (``pixel_size``, ``channel``) and goes through the
    same stages without the projection; ``options.cutoff`` sets the Gaussian as an ISO
    cutoff wavelength.

    The output folder is checked before any work starts and written atomically at the end.
    With ``points``, the per-point maps go to ``points.<points_format>`` (``"ply"``,
    ``"las"`` or ``"laz"``). A georeferenced input (``cloud.meta["crs"]``, from LAS/LAZ)
    gets georeferenced maps (see :mod:`microtopo.io.geotiff`). ``outputs`` chooses the files
    (:class:`~microtopo.outputs.maps.OutputOptions`: the maps, ``maps.npz``, the TIFF codec and
    the preview size); they are written on all cores with a progress bar per file.

    Out of core (:mod:`microtopo.scale`): ``chunk_size`` or ``tile_size`` streams the file
    in bounded memory, ``workers`` (a local cluster) or ``scheduler`` (an address) runs the
    same stages on Dask. A file whose in-memory extraction would not fit in the available
    memory is streamed without being asked (one that needs the in-memory path -- a mesh
    rasterized by its faces, a curved support, patches, several scales -- is refused with
    a ResourceError before it is read); ``zarr`` also writes ``maps.zarr`` (out of core);
    ``scratch_dir`` is where an out-of-core run keeps its band files (default: beside
    ``outdir``; on a cluster, a folder every worker reaches).
    See ``DESIGN.md``, "Scale".

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib, json
    >>> from microtopo import PointCloud
    >>> g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    >>> cloud = PointCloud(np.c_[g, 0.01 * np.sin(g[:, 0] * 9)], units="mm")
    >>> out = extract_to_folder(cloud, pathlib.Path(tempfile.mkdtemp()) / "maps",
    ...                         ExtractOptions(resolution=0.1, sigma=0.4), quiet=True)
    >>> json.loads((out / "metadata.json").read_text())["units"]
    'mm'
    """
    from ._jit import announce_first_compile
    from .io import read_surface
    from .outputs.maps import OutputOptions, check_points_format, write_maps
    from .topography import extract_with, kernels_cached

    outputs = OutputOptions() if outputs is None else outputs
    check_output_dir(outdir, overwrite=overwrite)
    scale_args = (chunk_size, tile_size, workers, scheduler, True if zarr else None)
    if not isinstance(source, PointCloud | HeightMap):
        check_inputs_kept(outdir, [source])
    if not isinstance(source, PointCloud | HeightMap) and _out_of_core(
        source, input_format, scale_args, options
    ):
        if options.cutoff is not None or pixel_size is not None:
            from .errors import InputError

            raise InputError(
                "--cutoff and --pixel-size (height maps) need the in-memory extraction; give "
                "--sigma in the cloud's unit for an out-of-core run"
            )
        if options.in_memory_only:
            from .errors import InputError

            raise InputError(
                "--support cylinder/quadric, --patches and multi-scale maps need the in-memory "
                "extraction; they are not available out of core (--chunk-size, --tile-size, "
                "--workers, --scheduler, or a file too large for memory)"
            )
        if points:
            from .errors import InputError

            raise InputError(
                "--points is not available with the out-of-core extraction (--chunk-size, "
                "--tile-size, --workers, --scheduler, --zarr, or a file too large for memory)"
            )
        return _extract_out_of_core(
            source,
            outdir,
            options,
            scale_args,
            outputs,
            scratch_dir=scratch_dir,
            overwrite=overwrite,
            quiet=quiet,
            input_format=input_format,
            units=units,
            extra_metadata=extra_metadata,
        )
    check_points_format(points_format)  # before the work
    announce_first_compile(kernels_cached(), quiet=quiet)
    progress = Progress(6, quiet=quiet)
    t0 = time.perf_counter()
    surface: PointCloud | HeightMap
    if isinstance(source, PointCloud | HeightMap):
        surface = source
    else:
        progress.step(f"reading {Path(source).name}")
        surface = read_surface(source, format=input_format, pixel_size=pixel_size, channel=channel)
    if units is not None:
        surface = dataclasses.replace(surface, units=units)
    read_s = time.perf_counter() - t0
    if isinstance(surface, HeightMap):
        log.info("height map %d x %d, pixel size %.6g", *surface.shape, surface.pixel_size)
        if options.is_multiscale or options.patches is not None:
            from .errors import InputError

            raise InputError("--patches and several scales are not available for height maps yet")
        cloud = surface.to_cloud() if points else None
        maps_input: PointCloud | HeightMap = surface
    else:
        cloud = surface
        maps_input = cloud
        log.info("%d points, attributes: %s", len(cloud), ", ".join(cloud.attribute_names()) or "-")
        if cloud.faces is not None:
            log.info("mesh of %d triangles", cloud.n_faces)
    if cloud is not None and (options.is_multiscale or options.patches is not None):
        out = _extract_curved_or_multiscale(
            cloud,
            outdir,
            options,
            progress.step,
            points=points,
            figure=figure,
            overwrite=overwrite,
            extra_metadata=extra_metadata,
            points_format=points_format,
            outputs=outputs,
            quiet=quiet,
        )
        progress.done()
        return out
    maps = extract_with(maps_input, options, progress=progress.step)
    maps.timings["read"] = read_s
    progress.step("writing outputs")  # write_maps records its own time in the metadata
    out = write_maps(
        maps,
        outdir,
        overwrite=overwrite,
        cloud=cloud if points else None,
        figure=figure,
        extra_metadata=extra_metadata,
        points_format=points_format,
        outputs=outputs,
        quiet=quiet,
    )
    progress.done()
    return out


#: Bytes an in-memory extraction needs per input point (the cloud, per-point buffers and,
#: at the default resolution of about one point per pixel, the maps).
IN_MEMORY_BYTES_PER_POINT = 170


def _out_of_core(
    source: str | os.PathLike[str],
    input_format: str | None,
    scale_args: tuple[Any, ...],
    options: ExtractOptions,
) -> bool:
    """Whether to extract out of core: asked for, or too large for memory (refused when
    the options need the in-memory path)."""
    if any(a is not None for a in scale_args):
        return True
    from ._memory import available_memory, human_bytes
    from .errors import ResourceError
    from .scale import is_mesh_file, point_count

    try:
        n = point_count(source, input_format)
        faces = n is not None and options.mesh_mode != "vertices"
        mesh = faces and is_mesh_file(source, input_format)
    except Exception:  # let the in-memory reader report a bad file
        return False
    if n is None:
        return False
    need = n * IN_MEMORY_BYTES_PER_POINT
    have = available_memory()
    if need <= 0.8 * have:
        return False
    if mesh or options.in_memory_only:
        why = (
            "a mesh is rasterized by its triangles in memory (--mesh-mode vertices streams "
            "its vertices instead)"
            if mesh
            else "curved supports, patches and multi-scale maps are computed in memory only"
        )
        raise ResourceError(
            f"{source}: {n:,} points need about {human_bytes(need)} in memory but only "
            f"{human_bytes(have)} are available, and {why}; crop or subsample the scan, or drop "
            "those options so that it is extracted out of core"
        )
    log.info(
        "%d points need about %.1f GB in memory, %.1f GB are available: streaming out of core",
        n,
        need / 2**30,
        have / 2**30,
    )
    return True


def _extract_out_of_core(
    source: str | os.PathLike[str],
    outdir: str | os.PathLike[str],
    options: ExtractOptions,
    scale_args: tuple[Any, ...],
    outputs: OutputOptions,
    *,
    scratch_dir: str | os.PathLike[str] | None,
    **kwargs: Any,
) -> Path:
    from .scale import DEFAULT_CHUNK_SIZE, DEFAULT_TILE_SIZE, ScaleOptions, extract_streaming

    chunk_size, tile_size, workers, scheduler, zarr = scale_args
    scale = ScaleOptions(
        **options.fields(),
        chunk_size=DEFAULT_CHUNK_SIZE if chunk_size is None else int(chunk_size),
        tile_size=DEFAULT_TILE_SIZE if tile_size is None else int(tile_size),
        zarr=bool(zarr),
        scratch_dir=None if scratch_dir is None else os.fspath(scratch_dir),
        outputs=outputs,
    )
    if workers is None and scheduler is None:
        return extract_streaming(source, outdir, scale, **kwargs)
    from .scale import extract_dask

    return extract_dask(source, outdir, scale, workers=workers, scheduler=scheduler, **kwargs)


def _extract_curved_or_multiscale(
    cloud: PointCloud,
    outdir: str | os.PathLike[str],
    options: ExtractOptions,
    step: Any,
    *,
    points: bool,
    figure: bool,
    overwrite: bool,
    extra_metadata: dict[str, Any] | None,
    points_format: str,
    outputs: OutputOptions,
    quiet: bool,
) -> Path:
    """``--patches`` (a mosaic of patch maps) or multi-scale maps (multi-band outputs)."""
    from .errors import InputError

    if options.patches is not None:
        from .topography import patches_with

        if options.is_multiscale:
            raise InputError("--patches and multi-scale maps cannot be combined yet")
        pm = patches_with(cloud, options, progress=step)
        step("writing outputs")
        return pm.save(
            outdir,
            overwrite=overwrite,
            cloud=cloud if points else None,
            figure=figure,
            points_format=points_format,
            extra_metadata=extra_metadata,
            outputs=outputs,
            quiet=quiet,
        )
    from .outputs.multiscale import write_multiscale
    from .topography import multiscale_with

    ms = multiscale_with(cloud, dataclasses.replace(options, multiscale=True), progress=step)
    step("writing outputs")
    return write_multiscale(
        ms,
        outdir,
        overwrite=overwrite,
        cloud=cloud if points else None,
        points_format=points_format,
        extra_metadata=extra_metadata,
        figure=figure,
        outputs=outputs,
        quiet=quiet,
    )
