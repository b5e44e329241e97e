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

    resolution: float | None = None
    sigma: float | None = None
    window: float | None = None
    aggregate: str = "mean"
    up: tuple[float, float, float] | None = None
    plane_method: str = "lstsq"
    gaussian_method: str = "auto"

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
) -> Path:
    """Read a cloud (or take one), extract its maps and write them per the output contract.

    The output folder is checked before any work starts and written atomically at the end.
    """
    from .io import read_points
    from .io.maps import write_maps
    from .topography import extract

    check_output_dir(outdir, overwrite=overwrite)
    progress = Progress(7, quiet=quiet)
    t0 = time.perf_counter()
    if isinstance(source, PointCloud):
        cloud = source
    else:
        progress.step(f"reading {Path(source).name}")
        cloud = read_points(source, format=input_format)
    if units is not None:
        cloud = PointCloud(
            cloud.xyz, rgb=cloud.rgb, labels=cloud.labels, normals=cloud.normals,
            fields=cloud.fields, units=units, meta=cloud.meta,
        )
    read_s = time.perf_counter() - t0
    log.info("%d points, attributes: %s", len(cloud), ", ".join(cloud.attribute_names()) or "-")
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
    )
    maps.timings["write"] = time.perf_counter() - t
    progress.done()
    return out
