"""Write a :class:`~microtopo.topography.MultiScaleMaps` (multi-band outputs).

``OUTDIR/`` receives the names of the single-scale output contract (see
:mod:`microtopo.io.maps`), with the scale-dependent maps as multi-band TIFFs:

- ``smoothed.tif topography.tif valleys.tif peaks.tif coverage.tif``: float32, one band per
  scale (band k, 1-based as GDAL counts, is ``sigma[k-1]`` of ``metadata.json``), NaN = no
  data, row 0 at the top; ``depth.tif``, ``count.tif`` (and ``labels.tif``) single-band;
- ``{map}_s{k}.png`` (k from 0): 8-bit renders of every band, ``depth.png``, ``count.png``
  (and ``color.png``, ``labels.png``); ``overview.png`` with ``figure=True`` (``--figure``);
- ``maps.npz``: the stacks of shape (scales, rows, cols) by name, ``depth``, ``count``,
  ``rgb``, ``labels`` and ``sigmas``;
- ``metadata.json``: the single-scale metadata with ``sigma``, ``sigma_px``, ``window_px``
  and ``gaussian_method`` as lists (one per band), ``scales``, ``bands`` and ``cascade``;
- ``points.<format>`` (when ``cloud`` is given): per-point ``topography_s{k}``,
  ``valleys_s{k}``, ``peaks_s{k}``;
- on a curved support, ``area_scale.tif`` and ``length_scale.tif`` (as for one scale).

Everything is written into a temporary folder that replaces ``OUTDIR`` only when complete.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ._atomic import atomic_output_dir
from .numpy_formats import write_arrays
from .tiff import write_tiff

if TYPE_CHECKING:
    from ..topography import MultiScaleMaps
    from ..types import PointCloud

log = logging.getLogger("microtopo")

__all__ = ["MULTIBAND_MAPS", "write_multiband_tiff", "write_multiscale"]

#: Scale-dependent maps written as multi-band TIFFs, in this order.
MULTIBAND_MAPS = ("smoothed", "topography", "valleys", "peaks", "coverage")


def write_multiband_tiff(
    path: str | os.PathLike[str],
    bands: NDArray[Any],
    *,
    description: Mapping[str, Any] | None = None,
) -> None:
    """Write a (bands, rows, cols) stack as one zlib-compressed float32 TIFF page with one
    sample per band (planar configuration "separate", read by GDAL as bands).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo.io.tiff import read_tiff
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     write_multiband_tiff(pathlib.Path(tmp) / "m.tif", np.zeros((3, 4, 5)))
    ...     arr, _ = read_tiff(pathlib.Path(tmp) / "m.tif")
    >>> arr.shape, arr.dtype
    ((3, 4, 5), dtype('float32'))
    """
    import tifffile

    arr = np.asarray(bands)
    if arr.ndim != 3:
        raise ValueError(f"bands must have shape (bands, rows, cols), got {arr.shape}")
    one = arr.shape[0] == 1  # tifffile refuses a "separate" page of one sample
    tifffile.imwrite(
        path,
        (arr[0] if one else arr).astype(np.float32),
        photometric="minisblack",
        planarconfig=None if one else "separate",
        compression="zlib",
        description=json.dumps(dict(description or {}), sort_keys=True),
        metadata=None,
        software="microtopo",
    )


def write_multiscale(
    maps: MultiScaleMaps,
    outdir: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    cloud: PointCloud | None = None,
    points_format: str = "ply",
    extra_metadata: Mapping[str, Any] | None = None,
    figure: bool = False,
) -> Path:
    """Write ``maps`` into ``outdir`` (see the module docstring); returns the folder.

    ``figure`` adds ``overview.png`` (:func:`microtopo.viz.multiscale_figure`: the
    appearance and the valleys at every scale).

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
    from ..viz import render_map, write_png
    from .maps import check_points_format, grid_description, write_colour_and_labels

    check_points_format(points_format)
    grid_desc = grid_description(maps)
    with atomic_output_dir(outdir, overwrite=overwrite) as tmp:
        files: list[str] = []
        for name in ("depth", "count"):
            values = maps.map(name)
            write_tiff(tmp / f"{name}.tif", values, description={"map": name, **grid_desc})
            write_png(tmp / f"{name}.png", render_map(name, values))
            files += [f"{name}.tif", f"{name}.png"]
        for name in MULTIBAND_MAPS:
            stack = maps.map(name)
            desc = {"map": name, "bands_sigma": list(maps.sigmas), **grid_desc}
            write_multiband_tiff(tmp / f"{name}.tif", stack, description=desc)
            files.append(f"{name}.tif")
            for k in range(maps.n_scales):
                write_png(tmp / f"{name}_s{k}.png", render_map(name, stack[k]))
                files.append(f"{name}_s{k}.png")
        arrays: dict[str, NDArray[Any]] = {n: maps.map(n) for n in SCALE_MAPS}
        arrays.update(depth=maps.depth, count=maps.count, sigmas=np.asarray(maps.sigmas))
        raster = maps.raster
        files += write_colour_and_labels(tmp, raster, arrays, grid_desc, [])
        if raster.support is not None:
            area, length = raster.distortion()
            for name, values in (("area_scale", area), ("length_scale", length)):
                write_tiff(tmp / f"{name}.tif", values, description={"map": name, **grid_desc})
                arrays[name] = values
                files.append(f"{name}.tif")
        write_arrays(tmp / "maps.npz", arrays, compress=True)
        files.append("maps.npz")
        if cloud is not None:
            from . import write_points

            fields = {
                f"{n}_s{k}": vals[:, k]
                for n, vals in maps.at_points().items()
                for k in range(maps.n_scales)
            }
            name = f"points.{points_format}"
            write_points(tmp / name, cloud, fields=fields)
            files.append(name)
        if figure:
            from ..viz import multiscale_figure

            multiscale_figure(maps).savefig(tmp / "overview.png", metadata={"Software": None})
            files.append("overview.png")
        meta = maps.metadata()
        meta["mesh_mode"] = raster.mesh_mode
        if extra_metadata:
            meta.update(extra_metadata)
        meta["files"] = sorted([*files, "metadata.json"])
        (tmp / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
    log.info("wrote %d files to %s", len(files) + 1, outdir)
    return Path(outdir)
