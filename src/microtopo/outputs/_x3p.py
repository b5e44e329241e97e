"""The X3P files of an extraction (``--x3p``): the S-L surface and the levelled surface
as ISO 25178-72 files (:func:`microtopo.io.x3p.write_x3p`)."""

from __future__ import annotations

import datetime as dt
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..io.x3p import metres_per, write_x3p

if TYPE_CHECKING:
    from ..topography import TopographyMaps
    from ._writer import FileJobs

__all__ = ["X3P_MAPS", "add_x3p"]

#: The X3P files of an extraction (``--x3p``): file -> (what, how it is made from the maps).
X3P_MAPS = {
    "topography.x3p": "the S-L surface: heights upward, -topography",
    "height.x3p": "the levelled surface: heights upward, -depth",
}


def add_x3p(jobs: FileJobs, maps: TopographyMaps) -> None:
    """Schedule the X3P files of :data:`X3P_MAPS` for ``maps`` on ``jobs`` (refused before
    anything is written when the maps' unit is unknown)."""
    grid = maps.grid
    x0, y0 = grid.centre_of(grid.rows - 1, 0)  # the bottom-left pixel
    units = maps.units
    metres_per(units)  # before any file is written
    date = _source_date(maps.source)
    surfaces: dict[str, Callable[[], NDArray[np.floating]]] = {
        "topography.x3p": lambda: maps.sl_surface,
        "height.x3p": lambda: np.negative(maps.depth),
    }

    def writer(name: str) -> Callable[[Path], object]:
        def write(path: Path) -> Path:
            return write_x3p(
                path,
                surfaces[name](),
                pixel_size=maps.resolution,
                units=units,
                origin=(float(x0), float(y0)),
                date=date,
                comment=f"microtopo {name[:-4]}: {X3P_MAPS[name]}",
                overwrite=True,
            )

        return write

    for name in surfaces:
        jobs.add(name, writer(name))


def _source_date(source: Any) -> dt.datetime | None:
    """The modification time of the source file (a deterministic date), if there is one."""
    if not isinstance(source, str | os.PathLike):
        return None
    try:
        stamp = Path(source).stat().st_mtime
    except OSError:
        return None
    return dt.datetime.fromtimestamp(int(stamp), tz=dt.UTC)
