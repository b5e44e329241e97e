"""Point-cloud readers and writers.

:func:`read_points` and :func:`write_points` pick the format from the file suffix using the
single registry in :mod:`microtopo.io._registry`; new formats (LAS/LAZ, E57, PCD, meshes)
plug in with :func:`register_format`. Supported now: PLY (ascii and binary), delimited
text (``.xyz .txt .csv .asc .pts``, also gzipped) and NumPy ``.npy`` / ``.npz``.

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> from microtopo import PointCloud
>>> from microtopo.io import read_points, write_points
>>> cloud = PointCloud(np.random.default_rng(0).random((5, 3)), units="mm")
>>> with tempfile.TemporaryDirectory() as tmp:
...     back = read_points(write_points(pathlib.Path(tmp) / "scan.ply", cloud))
>>> bool(np.array_equal(back.xyz, cloud.xyz)), back.units
(True, 'mm')
"""

from __future__ import annotations

from ._atomic import atomic_file, atomic_output_dir, check_output_dir
from ._registry import (
    PointFormat,
    format_for_path,
    get_format,
    read_points,
    register_format,
    supported_formats,
    unregister_format,
    write_points,
)
from .numpy_formats import read_npy, read_npz, write_npz
from .ply import PlyHeader, read_ply, read_ply_header, write_ply
from .xyz import read_xyz, write_csv, write_xyz

__all__ = [
    "PlyHeader",
    "PointFormat",
    "atomic_file",
    "atomic_output_dir",
    "check_output_dir",
    "format_for_path",
    "get_format",
    "read_npy",
    "read_npz",
    "read_ply",
    "read_ply_header",
    "read_points",
    "read_xyz",
    "register_format",
    "supported_formats",
    "unregister_format",
    "write_csv",
    "write_npz",
    "write_ply",
    "write_points",
    "write_xyz",
]
