"""NumPy ``.npy`` / ``.npz`` point files (read with ``allow_pickle=False``).

* ``.npy``: an (N, 3) or (N, k > 3) numeric array (columns from 3 on become fields
  ``col3``, ``col4``...), or a 1-D structured array whose field names follow the PLY/text
  naming rules (``x y z``, ``red green blue``, ``nx ny nz``, ``label``...).
* ``.npz``: keys ``xyz`` (or ``points`` / ``vertices``), optional ``rgb``, ``labels``,
  ``normals``, ``units`` (a string), ``faces`` (an (F, 3) integer array of 0-based vertex
  indices: the cloud is a mesh); every other 1-D array of length N is a field, other
  arrays are listed in ``meta["other_keys"]`` (``faces`` too, by its shape).

A plain array is a point cloud only if its rows are points: x, y, z and at most
``MAX_POINT_COLUMNS - 3`` attribute columns (colour, normal, intensity, label...). Any
other 2D array (a height map of 200 x 296 pixels, a transposed (3, N) array) is refused
with a message pointing to the height-map path (:mod:`microtopo.io.heightmap`), rather
than read as a few points with hundreds of fields.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._atomic import atomic_file, check_readable
from ..errors import FileFormatError, InputError, MicrotopoIOError
from ..types import PointCloud, as_cloud
from ._common import (
    LabelColumn,
    Roles,
    assign_roles,
    build_cloud,
    writer_columns,
)

__all__ = ["read_npy", "read_npz", "write_npz"]

XYZ_KEYS = ("xyz", "points", "vertices")
#: Most columns a plain point array may have: x, y, z plus colour (3), normal (3),
#: intensity, label and a few more scalar fields.
MAX_POINT_COLUMNS = 16
RESERVED_KEYS = frozenset({*XYZ_KEYS, "rgb", "labels", "normals", "units", "faces"})


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _is_numeric(dtype: np.dtype[Any]) -> bool:
    return dtype.kind in "biuf"


def _label_index(label_column: LabelColumn, ncols: int) -> int | None:
    if label_column is None:
        return None
    if isinstance(label_column, bool) or not isinstance(label_column, int):
        raise InputError(
            f"label_column for a plain array must be a column index, got {label_column!r}"
        )
    idx = label_column + ncols if label_column < 0 else label_column
    if not 3 <= idx < ncols:
        raise InputError(
            f"label_column={label_column} must index one of the columns 3 to {ncols - 1} "
            f"(the array has {ncols} columns; 0-2 are x, y, z)"
        )
    return idx


def not_points_message(shape: tuple[int, ...], what: str) -> str:
    """Why an array of ``shape`` is not a point array, and what to do instead."""
    if len(shape) == 2 and shape[0] == 3 and shape[1] > MAX_POINT_COLUMNS:
        hint = "it looks transposed: store the points as rows (array.T) of x, y, z"
    elif len(shape) == 2:
        hint = (
            "if it is a height map, give its pixel size (microtopo extract FILE --pixel-size P; "
            "Python: microtopo.read_height_map(FILE, pixel_size=P))"
        )
    else:
        hint = "store the points as an (N, 3) array of x, y, z rows"
    return (
        f"{what} of shape {tuple(shape)} is not a point cloud (points are rows of x, y, z with at "
        f"most {MAX_POINT_COLUMNS - 3} attribute columns); {hint}"
    )


def _cloud_from_matrix(
    arr: NDArray[Any], label_column: LabelColumn, meta: dict[str, Any], what: str
) -> PointCloud:
    if not _is_numeric(arr.dtype):
        raise _fail(
            meta["source"],
            f"{what} must be a numeric (N, 3) or (N, k>3) array of points, got dtype {arr.dtype}",
        )
    if arr.ndim != 2 or not 3 <= arr.shape[1] <= MAX_POINT_COLUMNS:
        raise _fail(meta["source"], not_points_message(arr.shape, what))
    ncols = arr.shape[1]
    names = ["x", "y", "z", *(f"col{i}" for i in range(3, ncols))]
    label = _label_index(label_column, ncols)
    roles = Roles(
        xyz=(0, 1, 2),
        label=label,
        label_explicit=label is not None,
        fields=[i for i in range(3, ncols) if i != label],
    )
    columns = [arr[:, j] for j in range(ncols)]
    return build_cloud(names, columns, roles, meta=meta)


def read_npy(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read points from a ``.npy`` file.

    Parameters
    ----------
    path : path-like
        An (N, 3) or (N, k) numeric array, or a structured array with x, y, z fields.
    label_column : int or str, optional
        Column index (plain arrays, >= 3) or field name (structured arrays) of the labels.

    Returns
    -------
    PointCloud
        ``meta``: ``source``, ``format`` ("npy"), ``shape``, ``dtype``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "pts.npy"
    ...     np.save(path, np.array([[0.0, 0, 0, 7], [1, 1, 1, 8]]))
    ...     cloud = read_npy(path)
    >>> cloud.n_points, cloud.fields["col3"]
    (2, array([7., 8.]))
    """
    p = check_readable(path)
    source = str(p)
    arr = load_npy(p)
    meta: dict[str, Any] = {
        "source": source,
        "format": "npy",
        "shape": list(arr.shape),
        "dtype": str(arr.dtype),
    }
    if arr.dtype.names is not None:
        if arr.ndim != 1:
            raise _fail(source, f"a structured point array must be 1-D, got shape {arr.shape}")
        names = list(arr.dtype.names)
        bad = [n for n in names if arr.dtype[n].shape or not _is_numeric(arr.dtype[n])]
        if bad:
            raise _fail(
                source,
                f"structured array fields {bad} are not numeric scalars; only numeric "
                "scalar fields can be read",
            )
        roles = assign_roles(
            names, label_column=label_column, what="structured array", source=source
        )
        columns = [np.ascontiguousarray(arr[n]) for n in names]
        return build_cloud(names, columns, roles, meta=meta)
    return _cloud_from_matrix(arr, label_column, meta, "the .npy array")


def load_npy(p: Path) -> NDArray[Any]:
    """The array of an ``.npy`` file (no pickles), or FileFormatError / MicrotopoIOError."""
    source = str(p)
    try:
        with open(p, "rb") as fh:
            loaded = np.load(fh, allow_pickle=False)
            if isinstance(loaded, np.lib.npyio.NpzFile):
                loaded.close()
                raise _fail(source, "this is an .npz archive, not an .npy array; pass format='npz'")
    except (FileFormatError, MemoryError):
        raise
    except (FileNotFoundError, PermissionError) as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    except Exception as exc:  # numpy raises many types on corrupt input (incl. SyntaxError)
        raise _fail(source, f"not a valid .npy array file ({type(exc).__name__}: {exc})") from None
    return np.asarray(loaded)


def load_npz(p: Path) -> dict[str, NDArray[Any]]:
    """The arrays of an ``.npz`` archive (no pickles), or FileFormatError / MicrotopoIOError."""
    source = str(p)
    try:
        with open(p, "rb") as fh:
            archive = np.load(fh, allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise _fail(source, "this is an .npy array, not an .npz archive; pass format='npy'")
            with archive:
                return {key: np.asarray(archive[key]) for key in archive.files}
    except (FileFormatError, MemoryError):
        raise
    except (FileNotFoundError, PermissionError) as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    except Exception as exc:  # zipfile/numpy raise many types on corrupt input
        raise _fail(source, f"not a valid .npz archive ({type(exc).__name__}: {exc})") from None


def read_npz(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read points from a ``.npz`` archive.

    Parameters
    ----------
    path : path-like
        Archive with ``xyz`` (or ``points`` / ``vertices``) of shape (N, 3), optional
        ``rgb`` (N, 3), ``labels`` (N,), ``normals`` (N, 3), ``units`` (string); other
        1-D arrays of length N become fields.
    label_column : str or int, optional
        Key of the array to use as labels instead of ``labels`` (e.g. ``"vertex_labels"``),
        or, when the coordinate array has more than 3 columns, a column index (>= 3).

    Returns
    -------
    PointCloud
        ``meta``: ``source``, ``format`` ("npz"), ``keys``, ``other_keys`` (name -> shape
        of arrays that are not per-point).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "pts.npz"
    ...     np.savez(path, xyz=np.zeros((3, 3)), labels=np.array([0, 1, 0]),
    ...              faces=np.array([[0, 1, 2]]))
    ...     cloud = read_npz(path)
    >>> cloud.labels, cloud.meta["other_keys"]
    (array([0, 1, 0], dtype=int32), {'faces': [1, 3]})
    """
    p = check_readable(path)
    return _cloud_from_arrays(load_npz(p), label_column, str(p))


def _cloud_from_arrays(
    arrays: dict[str, NDArray[Any]], label_column: LabelColumn, source: str
) -> PointCloud:
    lower = {k.lower(): k for k in arrays}
    xyz_key = next((lower[k] for k in XYZ_KEYS if k in lower), None)
    if xyz_key is None:
        grids = [k for k, a in arrays.items() if a.ndim == 2 and min(a.shape) > MAX_POINT_COLUMNS]
        hint = (
            f"; its 2D array {grids[0]!r} may be a height map: give its pixel size "
            "(microtopo extract FILE --pixel-size P; Python: microtopo.read_height_map(FILE, "
            "pixel_size=P))"
            if grids
            else ""
        )
        raise _fail(
            source,
            f"the .npz archive has no 'xyz' array (keys: {sorted(arrays)}); store the "
            f"points under 'xyz' (or 'points' / 'vertices'){hint}",
        )
    xyz = arrays[xyz_key]
    meta: dict[str, Any] = {"source": source, "format": "npz", "keys": sorted(arrays)}
    if not _is_numeric(xyz.dtype):
        raise _fail(
            source,
            f"array {xyz_key!r} must be a numeric (N, 3) array, got dtype {xyz.dtype}",
        )
    if xyz.ndim != 2 or not 3 <= xyz.shape[1] <= MAX_POINT_COLUMNS:
        raise _fail(source, not_points_message(xyz.shape, f"array {xyz_key!r}"))
    n = xyz.shape[0]
    names = ["x", "y", "z", *(f"col{i}" for i in range(3, xyz.shape[1]))]
    columns: list[NDArray[Any]] = [xyz[:, j] for j in range(xyz.shape[1])]
    roles = Roles(xyz=(0, 1, 2), fields=list(range(3, xyz.shape[1])))

    def per_point(key: str, width: int | None) -> NDArray[Any]:
        a = arrays[key]
        want = (n,) if width is None else (n, width)
        if a.shape != want or not _is_numeric(a.dtype):
            raise _fail(
                source,
                f"array {key!r} must be numeric with shape {want} to match the {n} points "
                f"of {xyz_key!r}, got shape {a.shape} and dtype {a.dtype}",
            )
        return a

    def add(key: str, width: int | None) -> tuple[int, ...]:
        a = per_point(key, width)
        start = len(names)
        if width is None:
            names.append(key)
            columns.append(a)
            return (start,)
        for j in range(width):
            names.append(f"{key}{j}")
            columns.append(a[:, j])
        return tuple(range(start, start + width))

    if "rgb" in lower:
        idx = add(lower["rgb"], 3)
        roles.rgb = (idx[0], idx[1], idx[2])
    if "normals" in lower:
        idx = add(lower["normals"], 3)
        roles.normals = (idx[0], idx[1], idx[2])
    label_key: str | None = None
    if label_column is not None:
        if isinstance(label_column, str):
            if label_column not in arrays:
                raise InputError(
                    f"label_column={label_column!r} is not a key of the archive "
                    f"(keys: {sorted(arrays)})"
                )
            label_key = label_column
        else:
            roles.label = _label_index(label_column, xyz.shape[1])
            roles.label_explicit = True
            roles.fields = [i for i in roles.fields if i != roles.label]
    elif "labels" in lower:
        label_key = lower["labels"]
    if label_key is not None:
        (roles.label,) = add(label_key, None)
        roles.label_explicit = True
    units: str | None = None
    if "units" in lower:
        u = arrays[lower["units"]]
        if u.shape != () or u.dtype.kind not in "US":
            raise _fail(source, f"'units' must be a string, got shape {u.shape} dtype {u.dtype}")
        units = str(u.item().decode() if isinstance(u.item(), bytes) else u.item()) or None
    taken = {xyz_key, label_key} | {lower[k] for k in ("rgb", "normals", "units") if k in lower}
    other: dict[str, list[int]] = {}
    for key in sorted(arrays):
        if key in taken:
            continue
        a = arrays[key]
        if a.shape == (n,) and _is_numeric(a.dtype):
            (i,) = add(key, None)
            roles.fields.append(i)
        else:
            other[key] = list(a.shape)
    if other:
        meta["other_keys"] = other
    faces = None
    if "faces" in lower:
        faces = _faces_from(arrays[lower["faces"]], n, source)
        meta["n_faces"] = int(faces.shape[0])
    return build_cloud(names, columns, roles, meta=meta, units=units, faces=faces)


def _faces_from(a: NDArray[Any], n: int, source: str) -> NDArray[np.int64]:
    from ._common import fan_triangulate

    if a.ndim != 2 or a.shape[1] != 3 or a.dtype.kind not in "iu":
        raise _fail(
            source,
            f"array 'faces' must be an integer (F, 3) array of 0-based vertex indices, got "
            f"shape {a.shape} and dtype {a.dtype}",
        )
    flat = a.astype(np.int64).reshape(-1)
    tris, _ = fan_triangulate(np.full(a.shape[0], 3), flat, n, source=source)
    return tris


def write_arrays(
    path: str | os.PathLike[str], arrays: Mapping[str, NDArray[Any]], *, compress: bool = False
) -> None:
    """Write named arrays to an ``.npz`` readable by :func:`numpy.load`, deterministically.

    (:func:`numpy.savez` stamps each member with the current time; this does not.) The file
    is written in place: callers that need atomicity pass a temporary name.
    """
    with zipfile.ZipFile(path, "w") as zf:
        for name, arr in arrays.items():
            _write_member(zf, name, np.asarray(arr), compress)


def _write_member(zf: zipfile.ZipFile, name: str, array: NDArray[Any], compress: bool) -> None:
    info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    info.create_system = 3
    info.external_attr = 0o644 << 16
    with zf.open(info, "w", force_zip64=True) as f:
        data = array if array.flags.c_contiguous else np.ascontiguousarray(array)
        np.lib.format.write_array(f, data, allow_pickle=False)


def write_npz(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    compress: bool = False,
    overwrite: bool = False,
) -> Path:
    """Write a point cloud as an ``.npz`` archive readable by :func:`read_npz`.

    Keys: ``xyz`` (float64), ``rgb`` (uint8), ``labels`` (int32), ``normals`` (float64),
    ``units`` (string, if set), ``faces`` (int64, for a mesh), then every cloud field and
    every entry of ``fields`` under its own name (extra fields replace cloud fields of the
    same name).

    Parameters
    ----------
    path : path-like
        Output file, written atomically.
    cloud : PointCloud or array of shape (P, 3)
        The points.
    fields : mapping of str to array of shape (P,), optional
        Extra per-point arrays.
    compress : bool
        Deflate the members (like :func:`numpy.savez_compressed`).
    overwrite : bool
        Replace an existing file (otherwise MicrotopoIOError).

    Returns
    -------
    Path
        ``path``. The bytes are deterministic (fixed member timestamps).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_npz(pathlib.Path(tmp) / "pts.npz", PointCloud(np.eye(3), units="mm"))
    ...     sorted(np.load(out).files)
    ['units', 'xyz']
    """
    pc = as_cloud(cloud)
    cols = writer_columns(pc, fields, sanitise=False)  # validates the fields
    members: dict[str, NDArray[Any]] = {"xyz": pc.xyz}
    if pc.rgb is not None:
        members["rgb"] = pc.rgb
    if pc.labels is not None:
        members["labels"] = pc.labels
    if pc.normals is not None:
        members["normals"] = pc.normals
    if pc.units:
        members["units"] = np.array(str(pc.units))
    if pc.faces is not None:
        members["faces"] = pc.faces
    for c in cols:
        if c.kind != "field":
            continue
        if c.name.lower() in RESERVED_KEYS or c.name in members:
            raise InputError(
                f"field {c.name!r} clashes with the .npz key {c.name!r} used for the points; "
                "rename the field"
            )
        members[c.name] = c.values
    with atomic_file(path, overwrite=overwrite) as tmp:
        write_arrays(tmp, members, compress=compress)
    return Path(path)
