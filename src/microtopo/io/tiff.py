"""Single-band float32 TIFF maps (NaN = no data)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["read_tiff", "write_tiff"]


def write_tiff(
    path: str | os.PathLike[str],
    values: NDArray[Any],
    *,
    description: Mapping[str, Any] | None = None,
) -> None:
    """Write a 2D map as a zlib-compressed single-band TIFF, row 0 at the top.

    Floating maps are stored as float32 with NaN for no data, integer maps as they are.
    ``description`` (JSON-serialisable) goes into the ImageDescription tag, so a TIFF
    alone says where its pixels are. The bytes are deterministic (no time stamp).
    """
    import tifffile

    arr = np.asarray(values)
    if np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float32)
    tifffile.imwrite(
        path,
        arr,
        photometric="minisblack",
        compression="zlib",
        description=json.dumps(dict(description or {}), sort_keys=True),
        metadata=None,
        software="microtopo",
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
