"""Out-of-core extraction: streaming in bounded memory, seamless tiles, Dask.

The same stages as :func:`microtopo.extract`, reorganised so that no stage holds all the
points or the whole grid:

- :func:`extract_streaming` streams a file three times (plane moments and sample; extent;
  points bucketed by row band of the grid; a compressed or text file is decoded once, the
  later passes read its points back from a raw spill), aggregates each band alone, then
  filters the grid tile by tile with a halo of twice the Gaussian's reach and writes tiled TIFFs;
- :func:`extract_dask` runs the same stages on Dask: point partitions reduced into the
  plane moments and bounds, shuffled by row band through files on the scratch folder and
  aggregated per band, then the coverage and the maps one tile row per task, every task
  writing its rows as its own files (no grid is held whole on a worker); on a
  ``dask.distributed`` cluster given by its address, or a local one started for the job.

Both equal the in-memory extraction with the same filter: exactly with
``gaussian_method="exact"``; with the default (``"auto"``: the recursive Gaussian from 3
pixels up), to the recursive filter's weights beyond the tiles' reach of 10 sigma (below
the maps' float32 resolution); see ``DESIGN.md``, "Scale". Building blocks: :class:`Moments`
(Chan's combinable moments), :class:`Survey`, :func:`halo_pixels`, :func:`kernel_radius`.

Examples
--------
>>> halo_pixels(62 / 6)  # the paper's W = 62 px: sigma 10.3 px, exact radius 41 px
82
>>> halo_pixels(62 / 6, "recursive")  # the recursive filter's reach: 10 sigma
208
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ._source import is_mesh_file, point_count
from ._stream import DEFAULT_CHUNK_SIZE, DEFAULT_TILE_SIZE, ScaleOptions, extract_streaming
from ._survey import Moments, Survey, plane_of
from ._tiles import halo_pixels, kernel_radius

if TYPE_CHECKING:
    from ._dask import extract_dask

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_TILE_SIZE",
    "Moments",
    "ScaleOptions",
    "Survey",
    "extract_dask",
    "extract_streaming",
    "halo_pixels",
    "is_mesh_file",
    "kernel_radius",
    "plane_of",
    "point_count",
]


def __getattr__(name: str) -> Any:
    if name == "extract_dask":
        from ._dask import extract_dask

        return extract_dask
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
