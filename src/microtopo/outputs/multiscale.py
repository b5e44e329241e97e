"""Write a :class:`~microtopo.topography.MultiScaleMaps` (multi-band outputs).

``OUTDIR/`` receives the names of the single-scale output contract (see
:mod:`microtopo.outputs.maps`), with the scale-dependent maps as multi-band TIFFs:

- ``smoothed.tif topography.tif valleys.tif peaks.tif coverage.tif``: float32, one band per
  scale (band k, 1-based as GDAL counts, is ``sigma[k-1]`` of ``metadata.json``), NaN = no
  data, row 0 at the top; ``depth.tif``, ``count.tif`` (and ``labels.tif``) single-band;
- ``height.tif`` and ``hillshade.tif`` (single-band, as for one scale; ``fill`` fills the
  depth, height, hillshade and every band of the topography alike);
- ``{map}_s{k}.png`` (k from 0): 8-bit renders of every band, ``depth.png``, ``count.png``
  (and ``color.png``, ``labels.png``); ``overview.png`` with ``figure=True`` (``--figure``);
- ``maps.npz`` (with ``--npz``): the stacks of shape (scales, rows, cols) by name,
  ``depth``, ``count``, ``rgb``, ``labels`` and ``sigmas``;
- ``metadata.json``: the single-scale metadata with ``sigma``, ``sigma_px``, ``window_px``
  and ``gaussian_method`` as lists (one per band), ``scales``, ``bands`` and ``cascade``;
- ``points.<format>`` (when ``cloud`` is given): per-point ``topography_s{k}``,
  ``valleys_s{k}``, ``peaks_s{k}`` (a PLY also ``quality`` = ``topography_s0``);
- on a curved support, ``area_scale.tif`` and ``length_scale.tif`` (as for one scale).

Everything is written into a temporary folder that replaces ``OUTDIR`` only when complete.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import atomic_output_dir
from ..io.numpy_formats import write_arrays
from ._writer import FileJobs

if TYPE_CHECKING:
    from ..topography import MultiScaleMaps
    from ..types import PointCloud
    from .maps import OutputOptions

log = logging.getLogger("microtopo")

__all__ = ["MULTIBAND_MAPS", "write_multiscale"]

#: Scale-dependent maps written as multi-band TIFFs, in this order.
MULTIBAND_MAPS = ("smoothed", "topography", "valleys", "peaks", "coverage")


def write_multiscale(
    maps: MultiScaleMaps,
    outdir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    cloud: PointCloud | None = None,
    points_format: str = "ply",
    extra_metadata: Mapping[str, Any] | None = None,
    figure: bool = False,
    outputs: OutputOptions | None = None,
    quiet: bool = True,
) -> Path:
    """Write ``maps`` into ``outdir`` (see the module docstring); returns the folder.

    ``figure`` adds ``overview.png`` (:func:`microtopo.viz.multiscale_figure`: the
    appearance and the valleys at every scale); ``outputs`` and ``quiet`` as for
    :func:`~microtopo.outputs.maps.write_maps`.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from microtopo.topography import multiscale
    >>> g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    >>> ms = multiscale(np.c_[g, np.zeros(len(g))], resolution=0.1, sigmas=[0.3, 0.6])
    >>> out = write_multiscale(ms, pathlib.Path(tempfile.mkdtemp()) / "maps")
    >>> sorted(p.name for p in out.glob("valleys*"))
    ['valleys.tif', 'valleys_s0.png', 'valleys_s1.png']
    """
    from ..topography import SCALE_MAPS
    from .maps import (
        OutputOptions,
        add_colour_and_labels,
        add_map,
        add_terrain,
        check_points_format,
        depth_layers,
        georeference,
        grid_description,
        raster_layers,
        with_quality,
        write_metadata,
    )

    outputs = OutputOptions() if outputs is None else outputs
    check_points_format(points_format)
    grid_desc = grid_description(maps)
    geo, tags = georeference(maps)
    t0 = time.perf_counter()
    with atomic_output_dir(outdir, overwrite=overwrite) as tmp:
        jobs = FileJobs(tmp)
        layers, fill = depth_layers(maps, outputs)
        for name in ("depth", "count"):
            if outputs.wants(name):
                values = layers["depth"] if name == "depth" else maps.count
                add_map(jobs, name, values, grid_desc, outputs, tags=tags)
        add_terrain(jobs, layers["depth"], maps.resolution, grid_desc, outputs, tags)
        for name in MULTIBAND_MAPS:
            if outputs.wants(name):
                bands = {"bands_sigma": list(maps.sigmas)}
                values = layers.get(name, maps.map(name))
                add_map(jobs, name, values, grid_desc, outputs, tags=tags, bands=bands)
        raster = maps.raster
        add_colour_and_labels(jobs, raster, grid_desc, outputs, tags)
        more: dict[str, NDArray[Any]] = {}
        if raster.support is not None:
            more["area_scale"], more["length_scale"] = raster.distortion()
            for name, values in more.items():
                add_map(jobs, name, values, grid_desc, outputs, tags=tags)
        if outputs.npz:
            arrays: dict[str, NDArray[Any]] = {n: maps.map(n) for n in SCALE_MAPS}
            arrays.update(depth=maps.depth, count=maps.count, sigmas=np.asarray(maps.sigmas))
            arrays.update(raster_layers(raster))
            arrays.update(more)
            jobs.add("maps.npz", lambda p: write_arrays(p, arrays, compress=False))
        if cloud is not None:
            from ..io import write_points

            fields = {
                f"{n}_s{k}": vals[:, k]
                for n, vals in maps.at_points().items()
                for k in range(maps.n_scales)
            }
            fields = with_quality(fields, "topography_s0", points_format)
            jobs.add(f"points.{points_format}", lambda p: write_points(p, cloud, fields=fields))
        if figure:
            from ..viz import multiscale_figure, save_figure

            jobs.add("overview.png", lambda p: save_figure(multiscale_figure(maps), p), "figure")
        files = jobs.run(quiet=quiet)
        meta = maps.metadata()
        meta["mesh_mode"] = raster.mesh_mode
        meta["outputs"] = outputs.describe(maps.depth.shape)
        meta.setdefault("timings", {})["write"] = time.perf_counter() - t0
        write_metadata(tmp, meta, files, georeferencing=geo, fill=fill, extra=extra_metadata)
    log.info("wrote %d files to %s", len(files) + 1, outdir)
    return Path(outdir)
