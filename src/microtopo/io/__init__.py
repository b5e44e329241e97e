"""Point-cloud and mesh readers and writers.

:func:`read_points` and :func:`write_points` pick the format from the file suffix using the
single registry in :mod:`microtopo.io._registry`; new formats plug in with
:func:`register_format`. :func:`iter_points` reads in chunks. Supported:

* PLY (ascii and binary; points, or meshes with faces), read and written;
* LAS / LAZ (laspy + lazrs), read, written (fields as extra-bytes dimensions), chunked;
* E57 (optional dependency pye57: ``pip install 'microtopo[e57]'``), read;
* PCD (ascii, binary, binary_compressed), read;
* OBJ and STL meshes, read;
* delimited text (``.xyz .txt .csv .asc .pts``, also gzipped) and NumPy ``.npy`` /
  ``.npz``;
* height maps (:func:`read_height_map`, :func:`read_surface`): instrument files (X3P, SUR,
  PLU, AL3D, DATX, SDF, MNT, FRT, ... through SurfaceTopography:
  ``pip install 'microtopo[metrology]'``), TIFF/GeoTIFF DEMs, 2D ``.npy`` / ``.npz``.

Optional dependencies are imported only when their format is used; a missing one raises
:class:`~microtopo.errors.MissingDependencyError` with the install command.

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

from typing import TYPE_CHECKING, Any

from .._atomic import atomic_file, atomic_output_dir, check_output_dir
from ._registry import (
    PointFormat,
    format_for_path,
    get_format,
    iter_points,
    read_height_map,
    read_points,
    read_surface,
    register_format,
    supported_formats,
    unregister_format,
    write_points,
)
from .numpy_formats import read_npy, read_npz, write_npz
from .ply import PlyHeader, iter_ply, read_ply, read_ply_header, write_ply
from .xyz import iter_xyz, read_xyz, write_csv, write_xyz

if TYPE_CHECKING:
    from .e57 import read_e57
    from .las import iter_las, read_las, write_las, write_laz
    from .obj import read_obj
    from .pcd import read_pcd
    from .stl import read_stl

_LAZY = {
    "read_e57": "microtopo.io.e57",
    "iter_las": "microtopo.io.las",
    "read_las": "microtopo.io.las",
    "write_las": "microtopo.io.las",
    "write_laz": "microtopo.io.las",
    "read_obj": "microtopo.io.obj",
    "read_pcd": "microtopo.io.pcd",
    "read_stl": "microtopo.io.stl",
}

__all__ = [
    "PlyHeader",
    "PointFormat",
    "atomic_file",
    "atomic_output_dir",
    "check_output_dir",
    "format_for_path",
    "get_format",
    "iter_las",
    "iter_ply",
    "iter_points",
    "iter_xyz",
    "read_e57",
    "read_height_map",
    "read_las",
    "read_npy",
    "read_npz",
    "read_obj",
    "read_pcd",
    "read_ply",
    "read_ply_header",
    "read_points",
    "read_stl",
    "read_surface",
    "read_xyz",
    "register_format",
    "supported_formats",
    "unregister_format",
    "write_csv",
    "write_las",
    "write_laz",
    "write_npz",
    "write_ply",
    "write_points",
    "write_xyz",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'microtopo.io' has no attribute {name!r}")
