"""Wavefront OBJ meshes: vertices (``v``) and faces (``f``).

``v x y z [w]`` lines give the vertices; ``v x y z r g b`` (the colour extension written
by MeshLab, CloudCompare and many photogrammetry tools) also colours. ``f`` lines may use
the ``v``, ``v/vt``, ``v//vn`` and ``v/vt/vn`` forms and negative (relative) indices;
polygons are split into triangle fans. Texture coordinates, normals (``vt``, ``vn``),
groups, materials, lines and curves are ignored. Parsing is vectorised: the vertex lines
are read by :func:`numpy.loadtxt` and the face indices in one conversion, so there is no
Python loop over points or faces.
"""

from __future__ import annotations

import os
import re
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import check_readable
from ..errors import FileFormatError, MicrotopoIOError
from ..types import PointCloud
from ._common import (
    LabelColumn,
    assign_roles,
    build_cloud,
    fan_triangulate,
    units_from_comments,
)

__all__ = ["read_obj"]

_LINES = re.compile(rb"^[ \t]*(v|f)[ \t]+([^\r\n]*)", re.MULTILINE)
_COMMENTS = re.compile(rb"^[ \t]*#[ \t]*([^\r\n]*)", re.MULTILINE)
_SLASH = re.compile(rb"/[^ \t]*")


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _vertices(lines: list[bytes], source: str) -> NDArray[np.float64]:
    if not lines:
        return np.zeros((0, 3))
    widths = {len(ln.split()) for ln in lines[:1000]}
    text = b"\n".join(lines).decode("latin-1")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            if len(widths) == 1:
                return np.loadtxt(text.splitlines(), dtype=np.float64, ndmin=2, comments=None)
            raise ValueError("mixed widths")
    except ValueError:
        pass
    rows = [ln.split() for ln in lines]  # mixed widths (rare): first 3 or 6 values per line
    width = 6 if all(len(r) >= 6 for r in rows) else 3
    if any(len(r) < 3 for r in rows):
        bad = next(i for i, r in enumerate(rows) if len(r) < 3)
        raise _fail(source, f"vertex {bad + 1} has fewer than 3 coordinates")
    try:
        return np.array([r[:width] for r in rows], dtype=np.float64)
    except ValueError:
        raise _fail(source, "a vertex line holds a value that is not a number") from None


def read_obj(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read an OBJ mesh: its vertices as points and its faces as triangles.

    Parameters
    ----------
    path : path-like
        A Wavefront ``.obj`` file (text).
    label_column : int or str, optional
        Unused (OBJ has no per-vertex labels); accepted for the reader protocol.

    Returns
    -------
    PointCloud
        ``xyz``, ``rgb`` from ``v x y z r g b`` lines (floats in [0, 1], or 0-255 when
        some value exceeds 1),
        ``faces`` of shape (F, 3), ``meta``: ``source``, ``format`` ("obj"), ``n_faces``
        (polygons in the file), ``comments``, ``units`` when a comment states them.

    Raises
    ------
    FileFormatError
        No vertex lines, non-numeric values, index 0, or an index referring to a vertex
        that does not exist (the message gives the face's line).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> text = "v 0 0 0\\nv 1 0 0\\nv 1 1 0\\nv 0 1 0\\nf 1/1/1 2/2/1 3/3/1 4/4/1\\nf -4 -3 -1\\n"
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "quad.obj"
    ...     _ = path.write_text(text)
    ...     mesh = read_obj(path)
    >>> mesh.n_points, mesh.faces.tolist()
    (4, [[0, 1, 2], [0, 2, 3], [0, 1, 3]])
    """
    p = check_readable(path)
    source = str(p)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    if b"\x00" in data[:65536]:
        raise _fail(
            source,
            "contains NUL bytes: this is a binary file, not a text OBJ mesh; pass format= if "
            "its suffix is misleading",
        )
    found = _LINES.findall(data)
    kinds = np.array([k == b"v" for k, _ in found], dtype=bool)
    vlines = [rest.split(b"#", 1)[0] for k, rest in found if k == b"v"]
    flines = [rest.split(b"#", 1)[0] for k, rest in found if k == b"f"]
    if not vlines:
        raise _fail(
            source,
            "no vertex ('v x y z') lines: this is not an OBJ mesh, or it holds no geometry",
        )
    verts = _vertices(vlines, source)
    if verts.shape[1] < 3:
        raise _fail(source, "vertex lines must hold at least 3 coordinates (v x y z)")
    n = verts.shape[0]
    faces = np.zeros((0, 3), dtype=np.int64)
    meta: dict[str, Any] = {"source": source, "format": "obj", "n_faces": len(flines)}
    if flines:
        joined = b"\n".join(_SLASH.sub(b"", ln).strip() for ln in flines)
        buf = np.frombuffer(joined, dtype=np.uint8)
        tokens = joined.split()
        nl = buf == 10
        line_of = np.cumsum(nl)
        sep = nl | (buf == 32) | (buf == 9) | (buf == 11) | (buf == 12) | (buf == 13)
        token_start = ~sep & np.r_[True, sep[:-1]] if buf.size else np.zeros(0, bool)
        counts = np.bincount(line_of[token_start], minlength=len(flines)).astype(np.int64)
        try:
            idx = np.array(tokens, dtype=np.int64) if tokens else np.zeros(0, np.int64)
        except (ValueError, OverflowError):
            bad = next(t for t in tokens if re.fullmatch(rb"[+-]?\d+", t) is None)
            raise _fail(
                source, f"face index {bad[:20].decode('latin-1')!r} is not an integer"
            ) from None
        if idx.size != counts.sum():
            raise _fail(source, "could not split the face lines into indices")
        if (idx == 0).any():
            raise _fail(
                source,
                "a face uses vertex index 0; OBJ indices start at 1 (or are negative, "
                "counting back from the last vertex)",
            )
        # negative indices count back from the vertices defined so far
        verts_before = np.cumsum(kinds)[~kinds]
        poly_of = np.repeat(np.arange(len(flines)), counts)
        zero_based = np.where(idx > 0, idx - 1, verts_before[poly_of] + idx)
        faces, dropped = fan_triangulate(counts, zero_based, n, source=source)
        if dropped:
            meta["degenerate_faces_dropped"] = dropped
    comments = [c.decode("utf-8", "replace").strip() for c in _COMMENTS.findall(data)[:100]]
    meta["comments"] = comments
    names = ["x", "y", "z"]
    cols = [verts[:, 0], verts[:, 1], verts[:, 2]]
    if verts.shape[1] >= 6:
        names += ["red", "green", "blue"]
        cols += [verts[:, 3], verts[:, 4], verts[:, 5]]
    elif verts.shape[1] == 4:
        names.append("w")
        cols.append(verts[:, 3])
    roles = assign_roles(names, label_column=label_column, what="OBJ vertices", source=source)
    if not np.isfinite(verts[:, :3]).all():
        raise _fail(source, "a vertex has a NaN or infinite coordinate")
    units = units_from_comments(comments)
    return build_cloud(names, cols, roles, meta=meta, units=units, faces=faces)
