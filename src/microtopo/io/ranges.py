"""Points by ranges: what a binary PLY or LAS/LAZ file says of itself, and any range of
its points read alone (the out-of-core paths of :mod:`microtopo.scale` and their Dask
workers read their partitions with it).

Binary PLY is read with plain reads into one buffer (a memory map of the whole file would
count as resident memory as it is read through), LAS/LAZ through laspy's seek. A range
equals the chunk :func:`~microtopo.io.iter_points` gives for the same range (colours
converted to 8 bits the way the first chunk says, :func:`first_rgb_mode`).

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> from microtopo import PointCloud
>>> from microtopo.io import write_points
>>> cloud = PointCloud(np.arange(30.0).reshape(10, 3))
>>> path = write_points(pathlib.Path(tempfile.mkdtemp()) / "scan.ply", cloud)
>>> point_count(path), random_access(path)
(10, True)
>>> read_range(path, 4, 6).xyz[:, 0].tolist()
[12.0, 15.0]
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..errors import MicrotopoError
from ..types import PointCloud

__all__ = [
    "first_rgb_mode",
    "is_mesh_file",
    "point_count",
    "random_access",
    "read_into",
    "read_range",
]


def _format_name(path: Path, format: str | None) -> str:
    from ._registry import format_for_path, get_format

    fmt = get_format(format) if format is not None else format_for_path(path)
    return fmt.name


def point_count(path: str | os.PathLike[str], format: str | None = None) -> int | None:
    """Points in the file as its header declares them (PLY, LAS/LAZ), else None."""
    p = Path(path)
    name = _format_name(p, format)
    try:
        if name == "ply":
            from .ply import read_ply_header

            vertex = read_ply_header(p).element("vertex")
            return None if vertex is None else int(vertex.count)
        if name in ("las", "laz"):
            from .las import read_las_header

            return int(read_las_header(p)["point_count"])
    except MicrotopoError:
        raise
    return None


def is_mesh_file(path: str | os.PathLike[str], format: str | None = None) -> bool:
    """Whether the file holds triangles (rasterized by faces in memory)."""
    p = Path(path)
    name = _format_name(p, format)
    if name in ("obj", "stl"):
        return True
    if name == "ply":
        from .ply import read_ply_header

        face = read_ply_header(p).element("face")
        return face is not None and face.count > 0
    return False


def random_access(path: str | os.PathLike[str], format: str | None = None) -> bool:
    """Whether :func:`read_range` can read any range of this file cheaply."""
    p = Path(path)
    name = _format_name(p, format)
    if name == "ply":
        from .ply import read_ply_header

        header = read_ply_header(p)
        vertex = header.element("vertex")
        return header.format != "ascii" and vertex is not None and vertex.count > 0
    return name in ("las", "laz")


def read_range(
    path: str | os.PathLike[str],
    start: int,
    stop: int,
    *,
    format: str | None = None,
    rgb_mode: str | None = None,
) -> PointCloud:
    """Points ``start:stop`` of a binary PLY or LAS/LAZ file (see the module docstring)."""
    p = Path(path)
    name = _format_name(p, format)
    if name == "ply":
        return _ply_range(p, start, stop, rgb_mode)
    return _las_range(p, start, stop, rgb_mode)


def first_rgb_mode(path: str | os.PathLike[str], chunk_size: int, format: str | None) -> str | None:
    """How the first chunk of ``chunk_size`` points converts colours (None: no colours)."""
    from ._common import rgb_mode_of

    cloud = read_range(path, 0, chunk_size, format=format, rgb_mode="__raw__")
    raw = cloud.meta.get("_raw_rgb")
    return None if raw is None else str(rgb_mode_of(raw))


def _ply_range(p: Path, start: int, stop: int, rgb_mode: str | None) -> PointCloud:
    from ._common import assign_roles, build_cloud, units_from_comments
    from .ply import _binary_vertex_layout, _header_meta, read_ply_header

    source = str(p)
    header = read_ply_header(p)
    vertex = header.element("vertex")
    assert vertex is not None
    template = _header_meta(p, header, vertex)
    names = [q.name for q in vertex.properties if not q.is_list]
    roles = assign_roles(names, label_column=None, what="PLY vertex element", source=source)
    units = units_from_comments([*header.comments, *header.obj_info])
    offset, dtype = _binary_vertex_layout(p, header, vertex, source)
    start, stop = max(0, start), min(stop, vertex.count)
    # plain reads, not a memory map: mapped pages of a file read through would count as
    # resident memory of the process until the map is closed
    # (and readinto, which releases the GIL while it reads: a prefetching thread overlaps)
    part = np.empty(max(0, stop - start), dtype=dtype)
    with open(p, "rb", buffering=0) as f:
        f.seek(offset + start * dtype.itemsize)
        got = read_into(f, memoryview(cast(Any, part)).cast("B"))
    part = part[: got // dtype.itemsize]
    # the columns are views of the records: the cloud copies what it keeps
    return _build(build_cloud, names, [part[n] for n in names], roles, template, units, rgb_mode)


def read_into(f: Any, buffer: memoryview) -> int:
    """Fill ``buffer`` from the unbuffered file ``f`` (a read returns at most 2 GiB);
    returns the bytes read (fewer at the end of the file)."""
    got = 0
    while got < len(buffer):
        k = f.readinto(buffer[got:])
        if not k:
            break
        got += k
    return got


def _las_range(p: Path, start: int, stop: int, rgb_mode: str | None) -> PointCloud:
    from ._common import assign_roles, build_cloud
    from .las import _columns, _las_meta, _laspy, _wrap, read_las_header

    laspy = _laspy()
    source = str(p)
    checked = read_las_header(p)
    try:
        with laspy.open(p) as reader:
            header = reader.header
            meta = _las_meta(source, header, checked)
            units = meta.get("crs", {}).get("units")
            reader.seek(start)
            points = reader.read_points(max(0, min(stop, checked["point_count"]) - start))
            names, cols = _columns(points, header)
    except (MemoryError, OSError, MicrotopoError):
        raise
    except Exception as exc:  # laspy/lazrs errors
        raise _wrap(source, exc) from None
    roles = assign_roles(names, label_column=None, what="LAS point format", source=source)
    return _build(build_cloud, names, cols, roles, meta, units, rgb_mode)


def _build(
    build_cloud: Any,
    names: list[str],
    columns: list[Any],
    roles: Any,
    meta: dict[str, Any],
    units: str | None,
    rgb_mode: str | None,
) -> PointCloud:
    if rgb_mode == "__raw__":
        raw = None if roles.rgb is None else np.stack([columns[i] for i in roles.rgb], axis=1)
        return PointCloud(np.zeros((0, 3)), meta={"_raw_rgb": raw})
    mode = rgb_mode if roles.rgb is not None else None
    return build_cloud(names, columns, roles, meta=meta, units=units, rgb_mode=mode)
