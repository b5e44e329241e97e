"""Composition of the stages into the jobs the command line runs.

The CLI only parses options and calls these; they are usable from Python too.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._progress import Progress
from .io._atomic import check_output_dir
from .types import PointCloud

log = logging.getLogger("microtopo")

__all__ = ["ExtractOptions", "extract_to_folder"]


@dataclass(frozen=True)
class ExtractOptions:
    """Options of :func:`microtopo.extract` as the command line gives them."""

    resolution: float | str | None = None
    sigma: float | None = None
    window: float | None = None
    aggregate: str = "mean"
    up: tuple[float, float, float] | None = None
    plane_method: str = "lstsq"
    gaussian_method: str = "auto"
    mesh_mode: str | None = None

    def as_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`microtopo.extract`."""
        return {
            "resolution": self.resolution,
            "sigma": self.sigma,
            "window": self.window,
            "aggregate": self.aggregate,
            "up": None if self.up is None else np.asarray(self.up, dtype=float),
            "plane_method": self.plane_method,
            "gaussian_method": self.gaussian_method,
            "mesh_mode": self.mesh_mode,
        }


def extract_to_folder(
    source: str | os.PathLike[str] | PointCloud,
    outdir: str | os.PathLike[str],
    options: ExtractOptions = ExtractOptions(),
    *,
    points: bool = False,
    figure: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    input_format: str | None = None,
    units: str | None = None,
    extra_metadata: dict[str, Any] | None = None,
    points_format: str = "ply",
) -> Path:
    """Read a cloud (or take one), extract its maps and write them per the output contract.

    The output folder is checked before any work starts and written atomically at the end.
    With ``points``, the per-point maps go to ``points.<points_format>`` (``"ply"``,
    ``"las"`` or ``"laz"``). A georeferenced input (``cloud.meta["crs"]``, from LAS/LAZ)
    gets georeferenced maps (see :mod:`microtopo.io.geotiff`).
    """
    from .io import read_points
    from .io.maps import POINTS_FORMATS, write_maps
    from .topography import extract

    check_output_dir(outdir, overwrite=overwrite)
    if points_format not in POINTS_FORMATS:
        from .errors import InputError

        raise InputError(
            f"points_format must be one of {', '.join(POINTS_FORMATS)}, got {points_format!r}"
        )
    progress = Progress(7, quiet=quiet)
    t0 = time.perf_counter()
    if isinstance(source, PointCloud):
        cloud = source
    else:
        progress.step(f"reading {Path(source).name}")
        cloud = read_points(source, format=input_format)
    if units is not None:
        cloud = PointCloud(
            cloud.xyz,
            rgb=cloud.rgb,
            labels=cloud.labels,
            normals=cloud.normals,
            fields=cloud.fields,
            units=units,
            meta=cloud.meta,
            faces=cloud.faces,
        )
    read_s = time.perf_counter() - t0
    log.info("%d points, attributes: %s", len(cloud), ", ".join(cloud.attribute_names()) or "-")
    if cloud.faces is not None:
        log.info("mesh of %d triangles", cloud.n_faces)
    maps = extract(cloud, progress=progress.step, **options.as_kwargs())
    maps.timings["read"] = read_s
    progress.step("writing outputs")
    t = time.perf_counter()
    out = write_maps(
        maps,
        outdir,
        overwrite=overwrite,
        cloud=cloud if points else None,
        figure=figure,
        extra_metadata=extra_metadata,
        points_format=points_format,
        crs=cloud.meta.get("crs") if isinstance(cloud.meta.get("crs"), dict) else None,
    )
    maps.timings["write"] = time.perf_counter() - t
    progress.done()
    return out
