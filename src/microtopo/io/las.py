"""LAS / LAZ point clouds (ASPRS lidar format), through laspy with the lazrs backend.

Reading gives the scaled coordinates, colours (``red green blue``), the ``classification``
as labels, every other standard dimension and every extra-bytes dimension as a field, and
the coordinate reference system (from the GeoTIFF keys or the WKT record) in
``meta["crs"]``. :func:`iter_las` reads in chunks (laspy's chunk iterator). Writing
(:func:`write_las`, :func:`write_laz`) keeps the header scales, point format and CRS of a
cloud that was read from LAS, and stores every extra per-point field as an extra-bytes
dimension that CloudCompare shows as a scalar field.

The public header is checked before laspy sees the file, so a file that is not LAS, is
truncated, or declares an absurd point count is refused with a clear message instead of
an attempt to allocate memory for it.
"""

from __future__ import annotations

import datetime
import logging
import math
import os
import re
import struct
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._atomic import atomic_file, check_readable
from .._version import __version__
from ..errors import FileFormatError, InputError, MicrotopoError, ResourceError
from ..types import PointCloud, as_cloud
from ._common import (
    LabelColumn,
    assign_roles,
    build_cloud,
    rgb_mode_of,
    writer_columns,
)

__all__ = ["iter_las", "las_crs", "read_las", "read_las_header", "write_las", "write_laz"]

log = logging.getLogger(__name__)

SIGNATURE = b"LASF"
#: Compressed (LAZ) data is accepted up to this many times the file size when decompressed.
MAX_EXPANSION = 2000
#: Point formats that carry red, green, blue; and the format to use to add colours.
RGB_FORMATS = frozenset({2, 3, 5, 7, 8, 10})
WITH_RGB = {0: 2, 1: 3, 4: 5, 6: 7, 9: 10}
#: Linear unit codes of the GeoTIFF keys (EPSG unit of measure) -> microtopo unit names.
UNIT_CODES = {9001: "m", 9002: "ft", 9003: "us-ft", 9036: "km"}
_FIXED_DATE = datetime.date(2000, 1, 1)
_RESERVED = frozenset({"x", "y", "z", "red", "green", "blue", "classification"})


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _laspy() -> Any:
    import laspy  # a core dependency; imported here so that importing microtopo stays fast

    return laspy


# ------------------------------------------------------------------------------ header


def read_las_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Check and decode the public header block of a LAS/LAZ file (without laspy).

    Returns
    -------
    dict
        ``version``, ``point_format``, ``compressed``, ``point_count``,
        ``record_length``, ``offset_to_points``, ``header_size``, ``scales``, ``offsets``,
        ``mins``, ``maxs``.

    Raises
    ------
    FileFormatError
        Not a LAS file (no ``LASF`` signature), an unknown version or point format, a
        header that does not fit the file, or point data that would run past its end.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_las(pathlib.Path(tmp) / "a.las", np.eye(3))
    ...     h = read_las_header(path)
    >>> h["version"], h["point_format"], h["point_count"]
    ('1.4', 6, 3)
    """
    p = check_readable(path)
    source = str(p)
    size = p.stat().st_size
    with open(p, "rb") as f:
        head = f.read(375)
    if head[:4] != SIGNATURE:
        raise _fail(
            source,
            f"not a LAS/LAZ file: it must start with 'LASF' but starts with {head[:8]!r}; "
            "check the file, or pass format= to read it as another format",
        )
    if len(head) < 227:
        raise _fail(source, f"the LAS header is truncated: the file has only {size} bytes")
    major, minor = head[24], head[25]
    if major != 1 or minor > 4:
        raise _fail(source, f"unsupported LAS version {major}.{minor}; versions 1.0-1.4 exist")
    header_size, offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    fmt_byte, record_length, legacy_count = struct.unpack_from("<BHI", head, 104)
    scales = struct.unpack_from("<3d", head, 131)
    offsets = struct.unpack_from("<3d", head, 155)
    mx, mn = struct.unpack_from("<6d", head, 179)[0::2], struct.unpack_from("<6d", head, 179)[1::2]
    compressed = bool(fmt_byte & 0x80)
    point_format = fmt_byte & 0x3F
    count = legacy_count
    if minor >= 4 and len(head) >= 255:
        count = max(count, struct.unpack_from("<Q", head, 247)[0])
    if point_format > 10:
        raise _fail(source, f"unknown LAS point format {point_format} (0 to 10 exist)")
    if header_size < 227 or header_size > size or offset < header_size or offset > size:
        raise _fail(
            source,
            f"the LAS header is corrupt: header size {header_size}, point data offset "
            f"{offset}, file size {size}",
        )
    if not all(math.isfinite(s) and s > 0 for s in scales) or not all(
        math.isfinite(o) for o in offsets
    ):
        raise _fail(source, f"the LAS header has invalid scales {scales} or offsets {offsets}")
    if record_length == 0 and count:
        raise _fail(source, "the LAS header declares points of 0 bytes; the header is corrupt")
    need = count * record_length
    available = size - offset
    if not compressed and need > available:
        raise _fail(
            source,
            f"the header declares {count} points of {record_length} bytes ({need} bytes) but "
            f"only {available} bytes of point data follow; the file is truncated",
        )
    if compressed and need > MAX_EXPANSION * max(available, 1):
        raise _fail(
            source,
            f"the header declares {count} points ({need} bytes once decompressed) but the "
            f"compressed data has only {available} bytes; the header is corrupt",
        )
    _check_vlrs(p, source, head, header_size, offset, n_vlrs, minor, size)
    return {
        "version": f"{major}.{minor}",
        "point_format": point_format,
        "compressed": compressed,
        "point_count": int(count),
        "record_length": record_length,
        "offset_to_points": offset,
        "header_size": header_size,
        "n_vlrs": n_vlrs,
        "scales": list(scales),
        "offsets": list(offsets),
        "mins": list(mn),
        "maxs": list(mx),
    }


def _check_vlrs(
    p: Path,
    source: str,
    head: bytes,
    header_size: int,
    offset: int,
    n_vlrs: int,
    minor: int,
    size: int,
) -> None:
    """Walk the (E)VLR chains so that a corrupt count or length cannot send laspy astray."""
    if n_vlrs > (offset - header_size) // 54:
        raise _fail(
            source,
            f"the LAS header declares {n_vlrs} variable-length records, which cannot fit "
            f"in the {offset - header_size} bytes before the point data; the header is corrupt",
        )
    with open(p, "rb") as f:
        f.seek(header_size)
        block = f.read(offset - header_size)
        pos = 0
        laszip = None
        for i in range(n_vlrs):
            if pos + 54 > len(block):
                raise _fail(source, f"variable-length record {i} runs past the point data")
            (rid, length) = struct.unpack_from("<HH", block, pos + 18)
            if rid == 22204 and pos + 54 + 16 <= len(block):
                laszip = block[pos + 54 : pos + 54 + length]
            pos += 54 + length
            if pos > len(block):
                raise _fail(source, f"variable-length record {i} runs past the point data")
        if head[104] & 0x80 and laszip is not None and len(laszip) >= 16:
            _check_chunk_table(f, source, head, laszip, offset, size)
        if minor < 4 or len(head) < 247:
            return
        start, count = struct.unpack_from("<QI", head, 235)
        if count == 0:
            return
        if start < offset or count > (size - start) // 60:
            raise _fail(
                source,
                f"the LAS header declares {count} extended records at byte {start}, which "
                f"do not fit in the {size}-byte file; the header is corrupt",
            )
        pos = start
        for i in range(count):
            f.seek(pos)
            evlr = f.read(60)
            if len(evlr) < 60:
                raise _fail(source, f"extended record {i} runs past the end of the file")
            (length,) = struct.unpack_from("<Q", evlr, 20)
            pos += 60 + length
            if pos > size:
                raise _fail(source, f"extended record {i} runs past the end of the file")


def _check_chunk_table(
    f: Any, source: str, head: bytes, laszip: bytes, offset: int, size: int
) -> None:
    """Check the LAZ chunk table's position and chunk count against the file."""
    (chunk_size,) = struct.unpack_from("<I", laszip, 12)
    (legacy,) = struct.unpack_from("<I", head, 107)
    count = (
        legacy
        if head[25] < 4 or len(head) < 255
        else max(legacy, struct.unpack_from("<Q", head, 247)[0])
    )
    f.seek(offset)
    raw = f.read(8)
    if len(raw) < 8:
        raise _fail(source, "the LAZ point data is truncated (no chunk table offset)")
    (table,) = struct.unpack("<q", raw)
    if table == -1:  # written at the end of the file
        f.seek(size - 8)
        (table,) = struct.unpack("<q", f.read(8))
    if not offset + 8 <= table <= size - 8:
        raise _fail(
            source,
            f"the LAZ chunk table offset {table} lies outside the compressed data "
            f"({offset + 8} to {size - 8}); the file is corrupt or truncated",
        )
    f.seek(table)
    version, n_chunks = struct.unpack("<II", f.read(8))
    most = count + 1 if chunk_size in (0, 0xFFFFFFFF) else -(-count // chunk_size) + 1
    if version != 0 or n_chunks > min(most, size - offset):
        raise _fail(
            source,
            f"the LAZ chunk table (version {version}, {n_chunks} chunks) does not match "
            f"{count} points in chunks of {chunk_size}; the file is corrupt",
        )
    layers = _layer_count(laszip)
    if layers:
        (record_length,) = struct.unpack_from("<H", head, 105)
        _check_layers(f, source, offset + 8, table, n_chunks, record_length, layers)


#: Layers of each LASzip 1.4 item type in a layered chunk (BYTE14: one per extra byte).
_LAYERS = {10: 9, 11: 1, 12: 2, 13: 1}


def _layer_count(laszip: bytes) -> int:
    """Layers per chunk of a layered (point formats 6-10) LAZ, 0 for other compressors."""
    compressor, n_items = struct.unpack_from("<H", laszip, 0)[0], 0
    if compressor != 3 or len(laszip) < 34:
        return 0
    (n_items,) = struct.unpack_from("<H", laszip, 32)
    total = 0
    for k in range(min(n_items, (len(laszip) - 34) // 6)):
        kind, item_size, _ = struct.unpack_from("<HHH", laszip, 34 + 6 * k)
        total += item_size if kind == 14 else _LAYERS.get(kind, 0)
    return total


def _check_layers(
    f: Any, source: str, start: int, end: int, n_chunks: int, record_length: int, layers: int
) -> None:
    """Walk the layered chunks (a raw first point, the point count, one size per layer,
    the layers): a corrupt layer size would make the decoder allocate that many bytes
    (gigabytes from one flipped byte of a small file) before it fails."""
    pos = start
    for k in range(n_chunks):
        f.seek(pos + record_length)
        raw = f.read(4 + 4 * layers)
        if len(raw) < 4 + 4 * layers or pos + record_length + len(raw) > end:
            raise _fail(source, f"LAZ chunk {k} runs past the compressed data; it is truncated")
        sizes = struct.unpack_from(f"<{layers}I", raw, 4)
        pos += record_length + len(raw) + sum(sizes)
        if pos > end:
            raise _fail(
                source,
                f"LAZ chunk {k} declares layers of {sum(sizes)} bytes, more than the "
                f"{end - (pos - sum(sizes))} bytes left before the chunk table; the file is "
                "corrupt",
            )


def _check_memory(source: str, header: Mapping[str, Any]) -> None:
    from .._memory import available_memory

    need = header["point_count"] * (3 * 8 + 3 * header["record_length"])
    have = available_memory()
    if need > 0.8 * have:
        raise ResourceError(
            f"{source}: reading {header['point_count']:,} points needs about "
            f"{need / 2**30:.1f} GiB but only {have / 2**30:.1f} GiB are available; read the "
            "file in chunks with microtopo.io.iter_points(path, chunk_size=...)"
        )


# --------------------------------------------------------------------------------- CRS


_EPSG_END = re.compile(r'(?:AUTHORITY|ID)\[\s*"EPSG"\s*,\s*"?(\d+)"?\s*\]\s*[\])]\s*$')
_WKT_NAME = re.compile(r'^\s*([A-Z_0-9]+)\s*[\[(]\s*"([^"]*)"')
_WKT_UNIT = re.compile(r'(?:UNIT|LENGTHUNIT)\[\s*"([^"]+)"')
_UNIT_NAMES = {
    "metre": "m",
    "meter": "m",
    "metres": "m",
    "meters": "m",
    "m": "m",
    "foot": "ft",
    "feet": "ft",
    "international foot": "ft",
    "foot_international": "ft",
    "us survey foot": "us-ft",
    "foot_us": "us-ft",
    "us_survey_foot": "us-ft",
    "foot us": "us-ft",
    "kilometre": "km",
}


def _wkt_info(wkt: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    m = _EPSG_END.search(wkt)
    if m:
        out["epsg"] = int(m.group(1))
    m2 = _WKT_NAME.match(wkt)
    if m2:
        out["kind"] = m2.group(1)
        out["name"] = m2.group(2)
    units = _WKT_UNIT.findall(wkt)
    if units:
        out["units"] = _UNIT_NAMES.get(units[-1].strip().lower())
    return out


def las_crs(vlrs: Any) -> dict[str, Any] | None:
    """The CRS described by a LAS file's VLRs (GeoTIFF keys and/or WKT), or None.

    Returns a dict with ``epsg`` (int or None), ``name``, ``wkt``, ``units`` (linear unit,
    e.g. ``"m"``, ``"ft"``), ``geographic`` (bool), and the raw GeoTIFF key directory
    (``geokeys``: list of int, ``geo_doubles``, ``geo_ascii``) that GeoTIFF writers copy.
    """
    geokeys: list[int] | None = None
    doubles: list[float] = []
    ascii_: str = ""
    wkt: str | None = None
    for vlr in vlrs:
        rid = getattr(vlr, "record_id", None)
        try:
            raw = bytes(vlr.record_data_bytes())
        except Exception:  # a VLR laspy cannot serialise: not a CRS we can use
            continue
        if rid == 34735:
            geokeys = np.frombuffer(raw[: len(raw) // 2 * 2], dtype="<u2").tolist()
        elif rid == 34736:
            doubles = np.frombuffer(raw[: len(raw) // 8 * 8], dtype="<f8").tolist()
        elif rid == 34737:
            ascii_ = raw.decode("latin-1")
        elif rid == 2112:
            wkt = raw.decode("latin-1").rstrip("\x00").strip() or None
    if geokeys is None and wkt is None:
        return None
    crs: dict[str, Any] = {"epsg": None, "name": None, "wkt": wkt, "units": None}
    keys: dict[int, int] = {}
    if geokeys is not None and len(geokeys) >= 4:
        n = min(geokeys[3], (len(geokeys) - 4) // 4)
        for i in range(n):
            kid, loc, _cnt, val = geokeys[4 + 4 * i : 8 + 4 * i]
            if loc == 0:
                keys[kid] = val
        crs["geokeys"] = geokeys
        crs["geo_doubles"] = doubles
        crs["geo_ascii"] = ascii_
    code = keys.get(3072) or keys.get(2048)
    crs["geographic"] = keys.get(1024) == 2 or (3072 not in keys and 2048 in keys)
    if code and 0 < code < 32767:
        crs["epsg"] = int(code)
    if keys.get(3076) in UNIT_CODES:
        crs["units"] = UNIT_CODES[keys[3076]]
    if wkt:
        info = _wkt_info(wkt)
        crs["epsg"] = crs["epsg"] or info.get("epsg")
        crs["name"] = info.get("name")
        crs["units"] = crs["units"] or info.get("units")
        if info.get("kind", "").startswith("GEOG"):
            crs["geographic"] = True
    if crs["name"] is None and ascii_:
        crs["name"] = ascii_.split("|")[0].strip() or None
    if crs["geographic"]:
        crs["units"] = None  # degrees: not a length
    return crs


# ------------------------------------------------------------------------------ reading


def _columns(points: Any, header: Any) -> tuple[list[str], list[NDArray[Any]]]:
    """Names and arrays of every dimension: scaled x y z first, then the others."""
    scales, offsets = header.scales, header.offsets
    names = ["x", "y", "z"]
    cols: list[NDArray[Any]] = []
    for j, dim in enumerate("XYZ"):
        raw = np.asarray(points[dim])
        cols.append(raw * scales[j] + offsets[j])
    for dim in points.point_format.dimension_names:
        if dim in ("X", "Y", "Z"):
            continue
        values = np.asarray(points[dim])
        if values.ndim == 2:  # an extra-bytes array dimension: one field per element
            for k in range(values.shape[1]):
                names.append(f"{dim}_{k}")
                cols.append(np.ascontiguousarray(values[:, k]))
        else:
            names.append(dim)
            cols.append(values)
    return names, cols


def _las_meta(source: str, header: Any, checked: Mapping[str, Any]) -> dict[str, Any]:
    fmt = "laz" if checked["compressed"] else "las"
    date = header.creation_date
    extra = list(header.point_format.extra_dimension_names)
    dims = [header.point_format.dimension_by_name(n) for n in extra]
    meta: dict[str, Any] = {
        "source": source,
        "format": fmt,
        "las": {
            "version": str(header.version),
            "point_format": int(header.point_format.id),
            "scales": [float(v) for v in header.scales],
            "offsets": [float(v) for v in header.offsets],
            "point_count": int(header.point_count),
            "compressed": checked["compressed"],
            "system_identifier": str(header.system_identifier).strip("\x00 "),
            "generating_software": str(header.generating_software).strip("\x00 "),
            "creation_date": date.isoformat() if date else None,
            "extra_dimensions": extra,
            # array dimensions (read as fields name_0, name_1, ...) and descriptions, so
            # that write_las gives them back as they were
            "extra_arrays": {d.name: int(d.num_elements) for d in dims if d.num_elements > 1},
            "extra_descriptions": {
                d.name: str(d.description).strip("\x00 ") for d in dims if d.description
            },
        },
        "vlrs": [
            {
                "user_id": str(v.user_id),
                "record_id": int(v.record_id),
                "description": str(v.description),
            }
            for v in header.vlrs
        ],
    }
    crs = las_crs(header.vlrs)
    if crs is not None:
        meta["crs"] = crs
    return meta


def _wrap(source: str, exc: BaseException) -> MicrotopoError:
    if isinstance(exc, MicrotopoError):
        return exc
    return _fail(
        source,
        f"cannot decode the LAS/LAZ data ({type(exc).__name__}: {exc}); the file is "
        "corrupt or truncated",
    )


def read_las(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read a LAS or LAZ file.

    Parameters
    ----------
    path : path-like
        ``.las`` or ``.laz`` (LAZ decompressed with lazrs).
    label_column : str or int, optional
        Dimension holding the labels (by name, e.g. ``"user_data"``, or index in the order
        x, y, z, then the point format's dimensions). Default: an extra dimension named
        ``label`` if there is one, else ``classification``.

    Returns
    -------
    PointCloud
        ``xyz`` scaled (``X * scale + offset``), ``rgb`` when the point format has colours,
        ``labels`` from ``classification``, ``normals`` from extra dimensions ``nx ny nz``,
        every other dimension (intensity, return_number, gps_time, extra bytes...) in
        ``fields``. ``units`` from the CRS's linear unit. ``meta``: ``source``, ``format``
        (``"las"`` or ``"laz"``), ``las`` (version, point format, scales, offsets...),
        ``vlrs``, and ``crs`` (see :func:`las_crs`) when the file is georeferenced.

    Raises
    ------
    FileFormatError
        Not a LAS file, truncated or corrupt data.
    ResourceError
        The points would not fit in memory (read them with :func:`iter_las`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> cloud = PointCloud([[0, 0, 0], [1.5, 2, 3], [4, 5, 6.25]], labels=[2, 2, 5])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     back = read_las(write_laz(pathlib.Path(tmp) / "a.laz", cloud,
    ...                               fields={"topography": np.array([0.1, 0.2, 0.3])}))
    >>> back.xyz[1], back.labels, back.fields["topography"], back.meta["format"]
    (array([1.5, 2. , 3. ]), array([2, 2, 5], dtype=int32), array([0.1, 0.2, 0.3]), 'laz')
    """
    laspy = _laspy()
    p = check_readable(path)
    source = str(p)
    checked = read_las_header(p)
    _check_memory(source, checked)
    try:
        with laspy.open(p) as reader:
            header = reader.header
            las = reader.read()
        if len(las.points) != checked["point_count"]:
            raise _fail(
                source,
                f"the header declares {checked['point_count']} points but "
                f"{len(las.points)} could be read; the file is truncated",
            )
        names, cols = _columns(las.points, header)
        meta = _las_meta(source, header, checked)
    except (MemoryError, OSError, KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # laspy/lazrs errors; lazrs panics are BaseExceptions
        raise _wrap(source, exc) from None
    roles = assign_roles(names, label_column=label_column, what="LAS point format", source=source)
    units = meta.get("crs", {}).get("units")
    mode = None
    if roles.rgb is not None:
        mode = rgb_mode_of(np.stack([cols[i] for i in roles.rgb], axis=1))
        meta["las"]["rgb_bits"] = _rgb_bits(mode)
    return build_cloud(names, cols, roles, meta=meta, units=units, rgb_mode=mode)


def _rgb_bits(mode: str) -> int:
    """8 when a file's colours are 8-bit values in the 16-bit fields (``rgb_mode`` "u8",
    written back unscaled), else 16."""
    return 8 if mode == "u8" else 16


def iter_las(
    path: str | os.PathLike[str], *, chunk_size: int = 1_000_000, label_column: LabelColumn = None
) -> Iterator[PointCloud]:
    """Read a LAS/LAZ file in chunks of at most ``chunk_size`` points.

    The chunks, concatenated, equal :func:`read_las` of the file. Colours are converted to
    8 bits the way the first chunk says (8-bit values stored in 16-bit fields stay as
    they are, real 16-bit colours are shifted); a later chunk that contradicts it raises
    FileFormatError.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_las(pathlib.Path(tmp) / "a.las", np.random.default_rng(0).random((10, 3)))
    ...     sizes = [len(c) for c in iter_las(path, chunk_size=4)]
    >>> sizes
    [4, 4, 2]
    """
    laspy = _laspy()
    if int(chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    p = check_readable(path)
    checked = read_las_header(p)
    return _las_chunks(laspy, p, checked, int(chunk_size), label_column)


def _las_chunks(
    laspy: Any, p: Path, checked: Mapping[str, Any], chunk_size: int, label_column: LabelColumn
) -> Iterator[PointCloud]:
    source = str(p)
    mode = None
    done = 0
    try:
        with laspy.open(p) as reader:
            header = reader.header
            meta = _las_meta(source, header, checked)
            units = meta.get("crs", {}).get("units")
            if checked["point_count"] == 0:
                names, cols = _columns(reader.read().points, header)
                roles = assign_roles(
                    names, label_column=label_column, what="LAS point format", source=source
                )
                yield build_cloud(names, cols, roles, meta=meta, units=units)
                return
            for points in reader.chunk_iterator(chunk_size):
                if len(points) == 0:
                    break
                names, cols = _columns(points, header)
                roles = assign_roles(
                    names, label_column=label_column, what="LAS point format", source=source
                )
                if roles.rgb is not None and mode is None:
                    mode = rgb_mode_of(np.stack([cols[i] for i in roles.rgb], axis=1))
                    meta["las"]["rgb_bits"] = _rgb_bits(mode)
                done += len(points)
                yield build_cloud(names, cols, roles, meta=meta, units=units, rgb_mode=mode)
    except (MemoryError, OSError, MicrotopoError, KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except BaseException as exc:  # laspy/lazrs errors; lazrs panics are BaseExceptions
        raise _wrap(source, exc) from None
    if done != checked["point_count"]:
        raise _fail(
            source,
            f"the header declares {checked['point_count']} points but {done} could be read; "
            "the file is truncated",
        )


# ------------------------------------------------------------------------------ writing


def _auto_scale_offset(xyz: NDArray[np.float64]) -> tuple[list[float], list[float]]:
    """Decimal scale keeping at least 1e-8 of the coordinate range, offsets at the centre."""
    if len(xyz) == 0:
        return [0.001] * 3, [0.0] * 3
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    extent = float((hi - lo).max())
    big = float(np.abs(xyz).max())
    extent = extent if extent > 0 else max(big, 1.0) * 1e-6
    scale = 10.0 ** math.floor(math.log10(extent / 1e8))
    step = 10.0 ** math.floor(math.log10(extent / 10)) if extent > 0 else 1.0
    centre = (lo + hi) / 2
    offsets = [float(np.round(c / step) * step) for c in centre]
    return [scale] * 3, offsets


def _ints(
    xyz: NDArray[np.float64], scales: list[float], offsets: list[float]
) -> NDArray[Any] | None:
    out = np.empty(xyz.shape, dtype=np.int32)
    for j in range(3):
        q = np.rint((xyz[:, j] - offsets[j]) / scales[j])
        if q.size and (q.min() < -(2**31) or q.max() > 2**31 - 1):
            return None
        out[:, j] = q
    return out


def _fits(values: NDArray[Any], lo: float, hi: float, integral: bool) -> bool:
    if values.size == 0:
        return True
    v = values.astype(np.float64) if values.dtype.kind == "b" else values
    if integral and v.dtype.kind == "f" and not bool(np.all(v == np.round(v))):
        return False
    return bool(v.min() >= lo and v.max() <= hi)


def _extra_type(values: NDArray[Any]) -> str:
    if values.dtype.kind == "b":
        return "u1"
    code = values.dtype.newbyteorder("<").str.lstrip("<|=")
    return f"{values.shape[1]}{code}" if values.ndim == 2 else code


def _regroup_arrays(
    extras: list[tuple[str, NDArray[Any]]], arrays: Mapping[str, int]
) -> list[tuple[str, NDArray[Any]]]:
    """``name_0 .. name_{n-1}`` fields of an input array dimension ``name`` (of ``n``
    elements) back into one (P, n) array, in the place of the first; others as they are."""
    by_name = dict(extras)
    out: list[tuple[str, NDArray[Any]]] = []
    used: set[str] = set()
    for name, values in extras:
        if name in used:
            continue
        stem, _, k = name.rpartition("_")
        n = arrays.get(stem)
        parts = [f"{stem}_{j}" for j in range(n or 0)]
        if k == "0" and n and all(p in by_name for p in parts):
            cols = [by_name[p] for p in parts]
            if len({c.dtype for c in cols}) == 1 and stem not in by_name:
                out.append((stem, np.stack(cols, axis=1)))
                used.update(parts)
                continue
        out.append((name, values))
    return out


def _description(name: str, given: Mapping[str, str]) -> str:
    """An extra dimension's description (at most 32 bytes, as LAS stores it)."""
    from ._common import field_description

    text = given.get(name) or field_description(name) or ""
    return text.encode("ascii", "replace")[:32].decode("ascii")


def write_las(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    overwrite: bool = False,
    compress: bool | None = None,
) -> Path:
    """Write a point cloud as LAS (or LAZ), with per-point fields as extra-bytes dimensions.

    Parameters
    ----------
    path : path-like
        Output file, written atomically; ``.laz`` compresses (lazrs) unless ``compress``
        says otherwise.
    cloud : PointCloud or array of shape (P, 3)
        The points.
    fields : mapping of str to array of shape (P,), optional
        Extra per-point scalar fields (e.g. ``topography``), replacing cloud fields of the
        same name.
    overwrite : bool
        Replace an existing file.
    compress : bool, optional
        Force LAZ (True) or LAS (False) whatever the suffix.

    Returns
    -------
    Path

    Notes
    -----
    * **Point format.** A cloud read from LAS keeps its point format (one with colours if
      colours must be added: 0 -> 2, 1 -> 3, 6 -> 7...), version, scales and offsets
      (when the coordinates still fit them) and its CRS records. Otherwise LAS 1.4 with
      point format 7 (colours) or 6; scales are a power of ten at most 1e-8 of the largest
      coordinate range (so coordinates are kept to within 5e-9 of the range) and the
      offsets sit at the centre of the points.
    * **Colours** are stored as 16-bit values (8-bit value x 257), as the LAS
      specification says; :func:`read_las` turns them back into the same 8-bit colours.
      A cloud read from a LAS file whose colours were 8-bit values in the 16-bit fields
      (``meta["las"]["rgb_bits"] == 8``) gets them back unscaled, as they were read.
    * **Array dimensions** of the input (``normal`` of type ``3f8``, read as the fields
      ``normal_0 .. normal_2``) are written back as one array dimension, and every extra
      dimension has a description: the input's, or for microtopo's per-point fields
      their meaning (:data:`~microtopo.io._common.FIELD_DESCRIPTIONS`).
    * **Labels** go into ``classification`` when they fit (0-31 for point formats 0-5,
      0-255 for 6-10); otherwise into an extra dimension ``label`` (int32), which
      :func:`read_las` prefers over ``classification``.
    * **Fields** named like a standard dimension of the point format (``intensity``,
      ``gps_time``, ``return_number``...) fill it when their values fit it; every other
      field, and ``nx ny nz`` normals, becomes an extra-bytes dimension of its own dtype.
    * The bytes are deterministic: fixed creation date, no GUID, generating software
      ``microtopo <version>``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_las(pathlib.Path(tmp) / "a.las", np.eye(3),
    ...                     fields={"valleys": np.array([-1.0, -2.0, -3.0])})
    ...     cloud = read_las(out)
    >>> cloud.fields["valleys"], cloud.meta["las"]["point_format"]
    (array([-1., -2., -3.]), 6)
    """
    laspy = _laspy()
    pc = as_cloud(cloud)
    columns = writer_columns(pc, fields)
    out = Path(path)
    if compress is None:
        compress = out.name.lower().endswith(".laz")
    src = pc.meta.get("las") if pc.meta.get("format") in ("las", "laz") else None
    if src is not None:
        fmt_id = int(src["point_format"])
        version = str(src["version"])
    else:
        fmt_id, version = 6, "1.4"
    if pc.rgb is not None and fmt_id not in RGB_FORMATS:
        fmt_id = WITH_RGB.get(fmt_id, 7)
    if fmt_id >= 6:
        version = "1.4"
    header = laspy.LasHeader(version=version, point_format=fmt_id)
    scales, offsets = _auto_scale_offset(pc.xyz)
    ints = None
    if src is not None:
        ints = _ints(pc.xyz, list(src["scales"]), list(src["offsets"]))
        if ints is not None:
            scales, offsets = list(src["scales"]), list(src["offsets"])
    if ints is None:
        ints = _ints(pc.xyz, scales, offsets)
        assert ints is not None
    header.scales = np.array(scales)
    header.offsets = np.array(offsets)
    header.creation_date = _FIXED_DATE
    header.system_identifier = "microtopo"
    header.generating_software = f"microtopo {__version__}"[:32]
    standard = {d.name: d for d in header.point_format.dimensions if d.is_standard}
    assign: dict[str, NDArray[Any]] = {}
    extras: list[tuple[str, NDArray[Any]]] = []
    if pc.labels is not None:
        top = 31 if fmt_id <= 5 else 255
        if _fits(pc.labels, 0, top, True):
            assign["classification"] = pc.labels
        else:
            extras.append(("label", pc.labels.astype(np.int32)))
    for col in columns:
        if col.kind in ("xyz", "rgb", "label"):
            continue
        name = col.name
        if col.kind == "field" and name in standard and name not in _RESERVED | {"X", "Y", "Z"}:
            dim = standard[name]
            integral = dim.kind.name != "FloatingPoint"
            if not _fits(col.values, float(dim.min), float(dim.max), integral):
                raise InputError(
                    f"field {name!r} does not fit the LAS dimension {name!r} "
                    f"({dim.num_bits}-bit {dim.kind.name}, {dim.min} to {dim.max}); rename "
                    "the field to write it as an extra dimension"
                )
            assign[name] = col.values
            continue
        if name == "classification" and "classification" in assign:
            raise InputError(
                "the cloud has labels (written as LAS classification) and also a field named "
                "'classification'; rename the field"
            )
        if name == "classification":
            dim = standard["classification"]
            if _fits(col.values, float(dim.min), float(dim.max), True):
                assign[name] = col.values
                continue
        if len(name.encode("ascii", "replace")) > 32 or not name.isascii():
            raise InputError(
                f"field name {name!r} cannot be a LAS extra dimension: names must be ASCII "
                "and at most 32 characters; rename the field"
            )
        extras.append((name, col.values))
    if src is not None:
        extras = _regroup_arrays(extras, src.get("extra_arrays") or {})
    if extras:
        given = (src or {}).get("extra_descriptions") or {}
        header.add_extra_dims(
            [
                laspy.ExtraBytesParams(
                    name=n, type=_extra_type(v), description=_description(n, given)
                )
                for n, v in extras
            ]
        )
    crs = pc.meta.get("crs")
    if isinstance(crs, Mapping):
        _add_crs_vlrs(laspy, header, crs)
    las = laspy.LasData(header)
    las.points = laspy.ScaleAwarePointRecord.zeros(len(pc), header=header)
    las.X = ints[:, 0]
    las.Y = ints[:, 1]
    las.Z = ints[:, 2]
    if pc.rgb is not None:
        scale = 1 if src is not None and src.get("rgb_bits") == 8 else 257  # 0-255 -> 0-65535
        rgb16 = pc.rgb.astype(np.uint16) * np.uint16(scale)
        las.red, las.green, las.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
    for name, values in assign.items():
        las[name] = values.astype(np.float64) if values.dtype.kind == "b" else values
    for name, values in extras:
        las[name] = values.astype(np.uint8) if values.dtype.kind == "b" else values
    las.update_header()
    las.header.creation_date = _FIXED_DATE
    with atomic_file(out, overwrite=overwrite) as tmp:
        try:
            with open(tmp, "wb") as fh:  # a file object: laspy would pick LAZ by suffix
                las.write(fh, do_compress=bool(compress))
        except MicrotopoError:
            raise
        except OSError:
            raise
        except Exception as exc:
            raise InputError(f"cannot write {out} as LAS: {type(exc).__name__}: {exc}") from exc
    return out


def _add_crs_vlrs(laspy: Any, header: Any, crs: Mapping[str, Any]) -> None:
    from laspy.vlrs import known

    keys = crs.get("geokeys")
    if not keys and not crs.get("wkt") and crs.get("epsg"):
        # only an EPSG code: GeoTIFF keys naming it (there is no WKT without a CRS library)
        kind = 2048 if crs.get("geographic") else 3072
        model = 2 if crs.get("geographic") else 1
        keys = [1, 1, 0, 2, 1024, 0, 1, model, kind, 0, 1, int(crs["epsg"])]
    if keys:
        vlr = known.GeoKeyDirectoryVlr()
        vlr.parse_record_data(np.asarray(keys, dtype="<u2").tobytes())
        header.vlrs.append(vlr)
        if crs.get("geo_doubles"):
            dv = known.GeoDoubleParamsVlr()
            dv.parse_record_data(np.asarray(crs["geo_doubles"], dtype="<f8").tobytes())
            header.vlrs.append(dv)
        if crs.get("geo_ascii"):
            av = known.GeoAsciiParamsVlr()
            av.parse_record_data(str(crs["geo_ascii"]).encode("latin-1"))
            header.vlrs.append(av)
    wkt = crs.get("wkt")
    if wkt:
        wv = known.WktCoordinateSystemVlr(str(wkt))
        header.vlrs.append(wv)
        if header.point_format.id >= 6:
            header.global_encoding.wkt = True


def write_laz(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a compressed LAZ file; same as ``write_las(..., compress=True)``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_laz(pathlib.Path(tmp) / "a.laz", np.eye(3))
    ...     read_las_header(out)["compressed"]
    True
    """
    return write_las(path, cloud, fields=fields, overwrite=overwrite, compress=True)
