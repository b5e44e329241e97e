"""Single-band float32 TIFF maps (NaN = no data)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["read_tiff", "write_tiff"]


def write_tiff(
    path: str | os.PathLike[str],
    values: NDArray[Any],
    *,
    description: Mapping[str, Any] | None = None,
    extratags: Sequence[tuple[int, str, int, Any, bool]] = (),
) -> None:
    """Write a 2D map as a zlib-compressed single-band TIFF, row 0 at the top.

    Floating maps are stored as float32 with NaN for no data, integer maps as they are.
    ``description`` (JSON-serialisable) goes into the ImageDescription tag, so a TIFF
    alone says where its pixels are. ``extratags`` are written as given (tifffile's
    ``(code, dtype, count, value, writeonce)``), e.g. the GeoTIFF tags of
    :func:`microtopo.io.geotiff.georeferencing`; float maps then also get
    ``GDAL_NODATA = nan``. The bytes are deterministic (no time stamp).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     write_tiff(pathlib.Path(tmp) / "m.tif", np.eye(3), description={"map": "demo"})
    ...     arr, meta = read_tiff(pathlib.Path(tmp) / "m.tif")
    >>> arr.dtype, meta
    (dtype('float32'), {'map': 'demo'})
    """
    import tifffile

    arr = np.asarray(values)
    tags = list(extratags)
    if np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float32)
        if tags:
            tags.append((42113, "s", 0, "nan", True))  # GDAL_NODATA
    tifffile.imwrite(
        path,
        arr,
        photometric="minisblack",
        compression="zlib",
        description=json.dumps(dict(description or {}), sort_keys=True),
        metadata=None,
        software="microtopo",
        extratags=tags,
    )


def read_tiff(path: str | os.PathLike[str]) -> tuple[NDArray[Any], dict[str, Any]]:
    """Read a map written by :func:`write_tiff`: ``(array, description)``."""
    import tifffile

    with tifffile.TiffFile(path) as tif:
        page = tif.pages.first
        arr = page.asarray()
        desc = str(getattr(page, "description", ""))
    try:
        meta = json.loads(desc) if desc else {}
    except json.JSONDecodeError:
        meta = {"description": desc}
    return arr, meta
