"""STL triangle meshes, binary and ascii.

STL stores every triangle with its own three corners, so a mesh's shared vertices are
repeated. The reader merges identical corners (bit-identical float32 coordinates, -0.0
and 0.0 counted the same) with one lexsort of the rows (what :func:`numpy.unique` on
the rows gives, 6 times faster), which orders the vertices lexicographically: the result
is deterministic and independent of the triangle order. Facet normals and the attribute
bytes are ignored.

Binary or ascii is decided from the content, not from the leading ``solid`` (many binary
writers start their 80-byte header with it): a file whose size is exactly
``84 + 50 * n`` for the count ``n`` it declares is binary.
"""

from __future__ import annotations

import logging
import os
import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import check_readable
from ..errors import FileFormatError, MicrotopoIOError
from ..types import PointCloud
from ._common import LabelColumn

__all__ = ["read_stl"]

log = logging.getLogger("microtopo")

_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (9,)), ("attr", "<u2")])
_VERTEX = re.compile(rb"vertex[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.IGNORECASE)
_FACET = re.compile(rb"\bfacet\b", re.IGNORECASE)


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _corners_binary(data: bytes, source: str) -> NDArray[np.float32]:
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    need = 84 + 50 * n
    if len(data) < need:
        raise _fail(
            source,
            f"the binary STL header declares {n} triangles ({need} bytes) but the file has "
            f"only {len(data)} bytes; it is truncated",
        )
    if len(data) > need:
        log.warning(
            "%s: %d bytes (%.4g triangles) follow the %d triangles the header declares; "
            "they are not read - is the count right?",
            source,
            len(data) - need,
            (len(data) - need) / 50,
            n,
        )
    rec = np.frombuffer(data, dtype=_RECORD, count=n, offset=84)
    return rec["corners"].reshape(-1, 3)


def _corners_ascii(data: bytes, source: str) -> NDArray[np.float32]:
    found = _VERTEX.findall(data)
    nfacet = len(_FACET.findall(data))
    if not found:
        raise _fail(source, "an ascii STL must hold 'vertex x y z' lines; none found")
    if len(found) % 3 or (nfacet and len(found) != 3 * nfacet):
        raise _fail(
            source,
            f"the ascii STL has {len(found)} vertex lines for {nfacet} facets; every facet "
            "must have exactly 3 vertices (the file is truncated or not a triangle mesh)",
        )
    try:
        values = np.array(found, dtype=np.float64)
    except ValueError:
        raise _fail(source, "a 'vertex' line holds a value that is not a number") from None
    return values.astype(np.float32)


def _merge(corners: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """The distinct rows in lexicographic order and each row's index among them: what
    ``numpy.unique(corners, axis=0, return_inverse=True)`` gives, 6 times faster (one
    lexsort of the three columns instead of a sort of row records; 0.66 against 4.2 s
    for 900 k corners)."""
    order = np.lexsort((corners[:, 2], corners[:, 1], corners[:, 0]))
    ranked = corners[order]
    new = np.ones(len(ranked), dtype=bool)
    new[1:] = (ranked[1:] != ranked[:-1]).any(axis=1)
    inverse = np.empty(len(ranked), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return ranked[new], inverse


def read_stl(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read a binary or ascii STL mesh, merging identical vertices.

    Parameters
    ----------
    path : path-like
        An ``.stl`` file.
    label_column : int or str, optional
        Unused (STL has no per-vertex attributes); accepted for the reader protocol.

    Returns
    -------
    PointCloud
        ``xyz`` (the distinct corners, float32 values as float64, sorted), ``faces`` of
        shape (F, 3); ``meta``: ``source``, ``format`` ("stl"), ``stl_format`` ("binary"
        or "ascii"), ``n_faces``, ``header`` (the 80-byte text of a binary file).

    Raises
    ------
    FileFormatError
        Truncated or malformed files, non-finite coordinates.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> text = '''solid t
    ... facet normal 0 0 1
    ...  outer loop
    ...   vertex 0 0 0
    ...   vertex 1 0 0
    ...   vertex 0 1 0
    ...  endloop
    ... endfacet
    ... facet normal 0 0 1
    ...  outer loop
    ...   vertex 1 0 0
    ...   vertex 1 1 0
    ...   vertex 0 1 0
    ...  endloop
    ... endfacet
    ... endsolid t
    ... '''
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "sq.stl"
    ...     _ = path.write_text(text)
    ...     mesh = read_stl(path)
    >>> mesh.n_points, mesh.faces.tolist()
    (4, [[0, 2, 1], [2, 3, 1]])
    """
    p = check_readable(path)
    source = str(p)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    meta: dict[str, Any] = {"source": source, "format": "stl"}
    binary = False
    if len(data) >= 84:
        n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        exact = len(data) == 84 + 50 * n
        padded = len(data) > 84 + 50 * n and b"\x00" in data[:4096]
        binary = exact or padded or data[:5].lower() != b"solid"
    if binary:
        corners = _corners_binary(data, source)
        meta["stl_format"] = "binary"
        meta["header"] = data[:80].split(b"\x00", 1)[0].decode("latin-1").strip()
    else:
        if not data[:5].lower() == b"solid":
            raise _fail(
                source,
                f"not an STL file: too short for a binary STL ({len(data)} bytes) and it "
                "does not start with 'solid'",
            )
        if b"\x00" in data:
            raise _fail(source, "the file starts like an ascii STL but holds NUL bytes")
        corners = _corners_ascii(data, source)
        meta["stl_format"] = "ascii"
    if not np.isfinite(corners).all():
        raise _fail(source, "a triangle corner has a NaN or infinite coordinate; corrupt")
    corners = corners + np.float32(0.0)  # -0.0 -> 0.0, so that equal points merge
    xyz, inverse = _merge(corners)
    faces = inverse.reshape(-1, 3)
    meta["n_faces"] = int(faces.shape[0])
    return PointCloud(xyz.astype(np.float64), faces=faces, meta=meta)
