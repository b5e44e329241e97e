"""PCD (Point Cloud Library) files: ``ascii``, ``binary`` and ``binary_compressed`` data.

The header (``VERSION FIELDS SIZE TYPE COUNT WIDTH HEIGHT VIEWPOINT POINTS DATA``) is
parsed by :func:`parse_pcd_header`, which checks every line and every count against the
file before any data is read. Binary data is read with one structured :func:`numpy.fromfile`;
``binary_compressed`` data (LZF, stored field by field) is decompressed by a compiled
kernel that never reads or writes out of bounds, whatever the bytes.

Fields map to cloud attributes like the other formats: ``x y z``; ``rgb`` / ``rgba``
(packed ``0x00RRGGBB`` in a float or an unsigned int, as PCL writes it) or
``r g b``/``red green blue`` -> colours; ``normal_x normal_y normal_z`` -> normals;
``label`` -> labels; everything else (``intensity``, ``curvature``...) -> fields, a field
of COUNT k > 1 as ``name_0`` ... ``name_{k-1}``; padding fields ``_`` are skipped.
Points whose coordinates are not finite (the NaN points of organized clouds) are dropped,
their number is ``meta["n_invalid_dropped"]``.
"""

from __future__ import annotations

import io
import os
import re
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import check_readable
from ..errors import FileFormatError, MicrotopoIOError
from ..types import PointCloud
from ._common import LabelColumn, assign_roles, build_cloud

__all__ = ["PcdField", "PcdHeader", "parse_pcd_header", "read_pcd"]

HEADER_LIMIT = 1 << 16
"""At most this many bytes are searched for the ``DATA`` line."""
MAX_POINTS = 10**11
DATA_KINDS = ("ascii", "binary", "binary_compressed")
_KEYS = (
    "VERSION",
    "FIELDS",
    "SIZE",
    "TYPE",
    "COUNT",
    "WIDTH",
    "HEIGHT",
    "VIEWPOINT",
    "POINTS",
    "DATA",
)
_UINT = re.compile(r"\+?[0-9]+")
_TYPE_CODES = {
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
    ("F", 4): "f4",
    ("F", 8): "f8",
}


@dataclass(frozen=True)
class PcdField:
    """One field: ``name``, ``size`` in bytes, ``type`` (I, U or F), ``count`` values."""

    name: str
    size: int
    type: str
    count: int

    @property
    def dtype(self) -> np.dtype[Any]:
        """Little-endian numpy dtype of one value."""
        return np.dtype("<" + _TYPE_CODES[(self.type, self.size)])


@dataclass(frozen=True)
class PcdHeader:
    """A parsed PCD header; ``body_offset`` is the byte just after the ``DATA`` line."""

    version: str
    fields: tuple[PcdField, ...]
    width: int
    height: int
    viewpoint: tuple[float, ...]
    points: int
    data: str
    body_offset: int

    def dtype(self) -> np.dtype[Any]:
        """Structured dtype of one point (padding fields get unique names)."""
        names, formats = [], []
        for i, f in enumerate(self.fields):
            names.append(f.name if f.name != "_" else f"\x00pad{i}")
            formats.append(f.dtype if f.count == 1 else (f.dtype, (f.count,)))
        return np.dtype({"names": names, "formats": formats})


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _uint(tok: str, source: str, what: str, lineno: int) -> int:
    if _UINT.fullmatch(tok) is None:
        raise _fail(
            source,
            f"{what} on header line {lineno} is {tok[:20]!r}, not a whole number >= 0",
        )
    value = int(tok)
    if value > MAX_POINTS:
        raise _fail(source, f"{what} on header line {lineno} is absurd ({value}); corrupt")
    return value


def parse_pcd_header(
    data: bytes, *, source: str = "PCD data", file_size: int | None = None
) -> PcdHeader:
    """Parse the header at the start of ``data`` (the first bytes of a PCD file).

    Parameters
    ----------
    data : bytes
        The file's first bytes (at least :data:`HEADER_LIMIT` of them, or all).
    source : str
        Name used in error messages.
    file_size : int, optional
        Size of the whole file (unused by the parser; kept for symmetry with PLY).

    Returns
    -------
    PcdHeader

    Raises
    ------
    FileFormatError
        For anything that is not a valid PCD header; the message names the line.

    Examples
    --------
    >>> h = parse_pcd_header(b"VERSION .7\\nFIELDS x y z\\nSIZE 4 4 4\\nTYPE F F F\\n"
    ...                      b"COUNT 1 1 1\\nWIDTH 2\\nHEIGHT 1\\nPOINTS 2\\nDATA ascii\\n0 0 0\\n")
    >>> [f.name for f in h.fields], h.points, h.data
    (['x', 'y', 'z'], 2, 'ascii')
    """
    data = bytes(data[:HEADER_LIMIT])
    values: dict[str, tuple[int, list[str]]] = {}
    pos = 0
    lineno = 0
    body_offset = None
    while pos < len(data):
        nl = data.find(b"\n", pos)
        end = len(data) if nl < 0 else nl + 1
        raw = data[pos:end]
        pos = end
        lineno += 1
        line = raw.decode("latin-1").strip()
        if not line or line.startswith("#"):
            continue
        tokens = line.split()
        key = tokens[0].upper()
        if key not in _KEYS:
            if not values:
                raise _fail(
                    source,
                    f"not a PCD file: the first header line is {line[:40]!r}; a PCD file "
                    "starts with '# .PCD', 'VERSION' or 'FIELDS' lines",
                )
            raise _fail(
                source,
                f"unexpected PCD header line {lineno}: {line[:60]!r}; expected one of "
                f"{', '.join(_KEYS)}",
            )
        if key in values:
            raise _fail(source, f"the PCD header repeats {key} (line {lineno})")
        values[key] = (lineno, tokens[1:])
        if key == "DATA":
            if nl < 0 and len(data) >= HEADER_LIMIT:
                break
            body_offset = end
            break
    if "DATA" not in values or body_offset is None:
        if not values:
            raise _fail(source, f"not a PCD file: it starts with {data[:16]!r}")
        raise _fail(
            source,
            "the PCD header has no complete 'DATA ascii|binary|binary_compressed' line "
            f"in its first {HEADER_LIMIT // 1024} KiB; the file is truncated or not PCD",
        )
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH"):
        if key not in values:
            raise _fail(source, f"the PCD header has no {key} line; it is required")
    line_f, names = values["FIELDS"]
    if not names:
        raise _fail(source, f"the FIELDS line {line_f} names no field")
    nfield = len(names)

    def per_field(key: str, default: str | None) -> tuple[int, list[str]]:
        if key not in values:
            assert default is not None
            return 0, [default] * nfield
        ln, toks = values[key]
        if len(toks) != nfield:
            raise _fail(
                source,
                f"{key} on header line {ln} has {len(toks)} entries but FIELDS names "
                f"{nfield} fields; give one per field",
            )
        return ln, toks

    ln_s, sizes = per_field("SIZE", None)
    ln_t, types = per_field("TYPE", None)
    ln_c, counts = per_field("COUNT", "1")
    fields = []
    seen: set[str] = set()
    for name, size_t, type_t, count_t in zip(names, sizes, types, counts, strict=True):
        size = _uint(size_t, source, f"SIZE of field {name!r}", ln_s)
        count = _uint(count_t, source, f"COUNT of field {name!r}", ln_c)
        kind = type_t.upper()
        if (kind, size) not in _TYPE_CODES:
            raise _fail(
                source,
                f"field {name!r} has TYPE {type_t!r} and SIZE {size_t!r} (header lines {ln_t} "
                f"and {ln_s}); valid are I or U with 1, 2, 4 or 8 bytes, F with 4 or 8",
            )
        if count < 1:
            raise _fail(source, f"field {name!r} has COUNT {count}; it must be at least 1")
        if name != "_" and name in seen:
            raise _fail(source, f"the FIELDS line {line_f} names {name!r} twice")
        seen.add(name)
        fields.append(PcdField(name, size, kind, count))
    width = _uint(
        values["WIDTH"][1][0] if values["WIDTH"][1] else "", source, "WIDTH", values["WIDTH"][0]
    )
    height = 1
    if "HEIGHT" in values:
        ln, toks = values["HEIGHT"]
        height = _uint(toks[0] if toks else "", source, "HEIGHT", ln)
    points = width * height
    if "POINTS" in values:
        ln, toks = values["POINTS"]
        points = _uint(toks[0] if toks else "", source, "POINTS", ln)
        if points != width * height:
            raise _fail(
                source,
                f"POINTS {points} on header line {ln} is not WIDTH x HEIGHT = "
                f"{width} x {height}; the header is inconsistent",
            )
    viewpoint: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    if "VIEWPOINT" in values:
        ln, toks = values["VIEWPOINT"]
        try:
            vp = tuple(float(t) for t in toks)
        except ValueError:
            vp = ()
        if len(vp) != 7 or not all(np.isfinite(vp)):
            raise _fail(
                source,
                f"VIEWPOINT on header line {ln} must be 7 numbers (tx ty tz qw qx qy qz)",
            )
        viewpoint = vp
    ln_d, kind_t = values["DATA"]
    kind = kind_t[0].lower() if kind_t else ""
    if kind not in DATA_KINDS:
        raise _fail(
            source,
            f"DATA on header line {ln_d} is {' '.join(kind_t)[:30]!r}; expected ascii, binary "
            "or binary_compressed",
        )
    version = values["VERSION"][1][0] if values.get("VERSION", (0, []))[1] else ""
    return PcdHeader(version, tuple(fields), width, height, viewpoint, points, kind, body_offset)


def _read_ascii(path: Any, header: PcdHeader, source: str) -> NDArray[Any]:
    dtype = header.dtype()
    ncols = sum(f.count for f in header.fields)
    if header.points == 0:
        return np.zeros(0, dtype=dtype)
    with open(path, "rb") as fb, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fb.seek(header.body_offset)
        text = io.TextIOWrapper(fb, encoding="latin-1", newline=None)
        try:
            table = np.loadtxt(
                text, dtype=np.float64, comments="#", ndmin=2, max_rows=header.points
            )
        except (ValueError, TypeError, OverflowError) as exc:
            raise _fail(source, f"cannot parse the ascii point lines: {exc}") from None
    if table.shape[0] < header.points:
        raise _fail(
            source,
            f"the header declares {header.points} points but only {table.shape[0]} ascii "
            "lines follow; the file is truncated",
        )
    if table.shape[1] != ncols:
        raise _fail(
            source,
            f"the ascii point lines have {table.shape[1]} values but the fields need {ncols}",
        )
    out = np.zeros(header.points, dtype=dtype)
    col = 0
    for name, f in zip(dtype.names or (), header.fields, strict=True):
        block = table[:, col : col + f.count]
        col += f.count
        if f.name in ("rgb", "rgba") and f.type == "F" and f.size == 4:
            with np.errstate(all="ignore"):
                vals: NDArray[Any] = block.astype(np.float32)
        elif f.type in "IU":
            info = np.iinfo(f.dtype)
            ok = np.isfinite(block) & (block >= info.min) & (block <= info.max)
            if not ok.all():
                raise _fail(source, f"field {f.name!r} holds values outside its {f.dtype} range")
            vals = block.astype(f.dtype)
        else:
            with np.errstate(all="ignore"):
                vals = block.astype(f.dtype)
        out[name] = vals[:, 0] if f.count == 1 else vals
    return out


def _read_binary(path: Any, header: PcdHeader, source: str, size: int) -> NDArray[Any]:
    dtype = header.dtype()
    need = header.points * dtype.itemsize
    available = size - header.body_offset
    if need > available:
        raise _fail(
            source,
            f"the header declares {header.points} points of {dtype.itemsize} bytes "
            f"({need} bytes) but only {available} bytes follow; the file is truncated",
        )
    if header.points == 0:
        return np.zeros(0, dtype=dtype)
    return np.fromfile(path, dtype=dtype, count=header.points, offset=header.body_offset)


def _read_compressed(path: Any, header: PcdHeader, source: str, size: int) -> NDArray[Any]:
    from ._kernels import lzf_decompress

    dtype = header.dtype()
    with open(path, "rb") as fh:
        fh.seek(header.body_offset)
        sizes = fh.read(8)
        if len(sizes) < 8:
            raise _fail(source, "the binary_compressed data is truncated (no size words)")
        csize, usize = (int(v) for v in np.frombuffer(sizes, dtype="<u4"))
        expected = header.points * dtype.itemsize
        if usize != expected:
            raise _fail(
                source,
                f"the compressed data unpacks to {usize} bytes but {header.points} points "
                f"of {dtype.itemsize} bytes need {expected}; the file is corrupt",
            )
        if usize > 200 * csize + 64:  # LZF expands at most ~130 times
            raise _fail(
                source,
                f"the compressed data ({csize} bytes) cannot unpack to the declared {usize} "
                "bytes; the file is corrupt",
            )
        if csize > size - header.body_offset - 8:
            raise _fail(
                source,
                f"the compressed data declares {csize} bytes but only "
                f"{size - header.body_offset - 8} follow; the file is truncated",
            )
        src = np.frombuffer(fh.read(csize), dtype=np.uint8)
    dst = np.empty(usize, dtype=np.uint8)
    if usize:
        written = int(lzf_decompress(src, dst))
        if written != usize:
            raise _fail(
                source,
                "the LZF-compressed point data is corrupt (it does not decompress to the "
                "declared size)",
            )
    out = np.zeros(header.points, dtype=dtype)
    pos = 0
    for name, f in zip(dtype.names or (), header.fields, strict=True):
        n = header.points * f.count
        vals = np.frombuffer(dst, dtype=f.dtype, count=n, offset=pos)
        pos += n * f.size
        out[name] = vals if f.count == 1 else vals.reshape(header.points, f.count)
    return out


def _unpack_rgb(values: NDArray[Any]) -> list[NDArray[np.uint8]]:
    packed = values.view(np.uint32) if values.dtype.kind == "f" else values
    packed = packed.astype(np.uint32)
    return [((packed >> s) & 0xFF).astype(np.uint8) for s in (16, 8, 0)]


def read_pcd(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read a PCD file (PCL's format) as a point cloud.

    Parameters
    ----------
    path : path-like
        ``ascii``, ``binary`` or ``binary_compressed`` PCD (versions 0.5 to 0.7).
    label_column : int or str, optional
        Field holding the labels (default: ``label``, ``class`` or ``classification``).

    Returns
    -------
    PointCloud
        See the module docstring for the mapping of fields. ``meta``: ``source``,
        ``format`` ("pcd"), ``pcd_data``, ``pcd_version``, ``fields`` (name -> type),
        ``width``, ``height`` (``height > 1``: an organized cloud), ``viewpoint``;
        ``scanner_position`` when the viewpoint is not the origin (it orients the support
        plane); ``n_invalid_dropped``.

    Raises
    ------
    FileFormatError
        Not a PCD file, or a corrupt/truncated one; the message says what is wrong.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> text = ("# .PCD v0.7\\nVERSION 0.7\\nFIELDS x y z rgb\\nSIZE 4 4 4 4\\nTYPE F F F U\\n"
    ...         "COUNT 1 1 1 1\\nWIDTH 2\\nHEIGHT 1\\nPOINTS 2\\nDATA ascii\\n"
    ...         "0 0 1 16711680\\n1 0 2 65280\\n")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "a.pcd"
    ...     _ = path.write_text(text)
    ...     cloud = read_pcd(path)
    >>> cloud.xyz[:, 2], cloud.rgb.tolist()
    (array([1., 2.]), [[255, 0, 0], [0, 255, 0]])
    """
    p = check_readable(path)
    source = str(p)
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(HEADER_LIMIT)
        header = parse_pcd_header(head, source=source, file_size=size)
        if header.data == "ascii":
            table = _read_ascii(p, header, source)
        elif header.data == "binary":
            table = _read_binary(p, header, source, size)
        else:
            table = _read_compressed(p, header, source, size)
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    names: list[str] = []
    cols: list[NDArray[Any]] = []
    for name, f in zip(table.dtype.names or (), header.fields, strict=True):
        if f.name == "_":
            continue
        values = table[name]
        if f.name.lower() in ("rgb", "rgba") and f.count == 1 and f.size == 4:
            r, g, b = _unpack_rgb(values)
            names += ["red", "green", "blue"]
            cols += [r, g, b]
            if f.name.lower() == "rgba":
                names.append("alpha")
                packed = values.view(np.uint32) if values.dtype.kind == "f" else values
                cols.append(((packed.astype(np.uint32) >> 24) & 0xFF).astype(np.uint8))
        elif f.count == 1:
            names.append(f.name)
            cols.append(values)
        else:
            for k in range(f.count):
                names.append(f"{f.name}_{k}")
                cols.append(np.ascontiguousarray(values[:, k]))
    roles = assign_roles(names, label_column=label_column, what="PCD fields", source=source)
    with np.errstate(invalid="ignore"):  # signalling NaNs (missing points) are dropped here
        xyz = np.stack([cols[i] for i in roles.xyz], axis=1) if len(cols) else np.zeros((0, 3))
        finite = np.isfinite(xyz).all(axis=1)
    dropped = int((~finite).sum())
    if dropped:
        cols = [c[finite] for c in cols]
    meta: dict[str, Any] = {
        "source": source,
        "format": "pcd",
        "pcd_data": header.data,
        "pcd_version": header.version,
        "fields": {f.name: f"{f.type}{f.size}x{f.count}" for f in header.fields},
        "width": header.width,
        "height": header.height,
        "viewpoint": list(header.viewpoint),
        "n_invalid_dropped": dropped,
    }
    if any(header.viewpoint[:3]):
        meta["scanner_position"] = list(header.viewpoint[:3])
    return build_cloud(names, cols, roles, meta=meta)
