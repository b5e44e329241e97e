"""PLY (Stanford polygon format) point and mesh reader and writer.

Reads ``ascii``, ``binary_little_endian`` and ``binary_big_endian`` files with any of the
standard scalar property types. The vertex element becomes the points; the ``face``
element (its ``vertex_indices`` or ``vertex_index`` list) becomes ``cloud.faces``, polygons
triangulated as fans; other elements (edges, cameras, ...) are skipped, their names and
counts are kept in ``meta``.

Binary vertex data is read in one :func:`numpy.fromfile` call with a structured dtype of
the file's byte order, starting at the vertex block's offset (nothing before or after it is
read). Elements with list properties are stepped over (or, for faces, read) with one
strided view when every list has the same length (the usual case for triangle meshes),
otherwise with a compiled scan. :func:`iter_ply` reads the vertices of a binary file in
chunks from a memory map.
"""

from __future__ import annotations

import dataclasses
import io
import logging
import os
import re
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._atomic import atomic_file, check_readable
from .._version import __version__
from ..errors import FileFormatError, InputError, MicrotopoIOError
from ..types import PointCloud, as_cloud
from ._common import (
    LabelColumn,
    assign_roles,
    build_cloud,
    check_read_memory,
    format_text_rows,
    units_from_comments,
    writer_columns,
)

__all__ = [
    "PlyElement",
    "PlyHeader",
    "PlyProperty",
    "iter_ply",
    "parse_ply_header",
    "read_ply",
    "read_ply_header",
    "write_ply",
]

FACE_INDEX_NAMES = ("vertex_indices", "vertex_index")
"""Names of the face property holding the vertex indices (the first one found is used)."""

log = logging.getLogger(__name__)

HEADER_LIMIT = 1 << 20
"""At most this many bytes are searched for ``end_header``."""

MAX_COUNT = 10**12
"""Element counts above this are rejected as corrupt."""

PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")

# PLY type name -> numpy type code (no byte order)
PLY_TYPES: dict[str, str] = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_CANONICAL = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int",
              "u4": "uint", "f4": "float", "f8": "double"}  # fmt: skip
_TYPE_HELP = (
    "valid types: char, uchar, short, ushort, int, uint, float, double "
    "(or int8, uint8, int16, uint16, int32, uint32, float32, float64)"
)
_END_HEADER = re.compile(rb"(?:\r\n|\n|\r)end_header[ \t]*(?:\r\n|\n|\r|\Z)")
_LINE_SPLIT = re.compile(r"\r\n|\n|\r")


@dataclass(frozen=True)
class PlyProperty:
    """One property of a PLY element.

    ``dtype`` is the numpy type code (``"f4"``...) of a scalar or of a list's items;
    ``count_dtype`` is set for list properties only.
    """

    name: str
    type_name: str
    dtype: str
    count_type_name: str | None = None
    count_dtype: str | None = None

    @property
    def is_list(self) -> bool:
        """Whether this is a ``property list`` (variable-length)."""
        return self.count_dtype is not None

    def describe(self) -> str:
        """The type as written in a header (``"float"`` or ``"list uchar int"``)."""
        if self.is_list:
            return f"list {self.count_type_name} {self.type_name}"
        return self.type_name


@dataclass(frozen=True)
class PlyElement:
    """One element declaration (``element vertex 100`` and its properties)."""

    name: str
    count: int
    properties: tuple[PlyProperty, ...]
    line: int = 0

    @property
    def has_lists(self) -> bool:
        """Whether any property is a list (items then have variable size)."""
        return any(p.is_list for p in self.properties)

    def scalar_itemsize(self) -> int:
        """Bytes per item when the element has no list property."""
        return sum(np.dtype(p.dtype).itemsize for p in self.properties)


@dataclass(frozen=True)
class PlyHeader:
    """A parsed PLY header.

    ``body_offset`` is the byte position just after the ``end_header`` line.
    """

    format: str
    version: str
    elements: tuple[PlyElement, ...]
    comments: tuple[str, ...]
    obj_info: tuple[str, ...]
    body_offset: int
    n_lines: int

    @property
    def byte_order(self) -> str:
        """``"<"``, ``">"`` or ``""`` (ascii)."""
        return {"binary_little_endian": "<", "binary_big_endian": ">"}.get(self.format, "")

    def element(self, name: str) -> PlyElement | None:
        """The first element called ``name`` (case-insensitive), or None."""
        for el in self.elements:
            if el.name.lower() == name.lower():
                return el
        return None


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _parse_count(tok: str, source: str, lineno: int, name: str) -> int:
    if re.fullmatch(r"[+]?[0-9]+", tok) is None:
        if re.fullmatch(r"-[0-9]+", tok):
            raise _fail(
                source,
                f"element {name!r} on header line {lineno} has a negative count {tok}; "
                "element counts must be >= 0",
            )
        raise _fail(
            source,
            f"element {name!r} on header line {lineno} has count {tok!r}, which is not a "
            "whole number; write e.g. 'element vertex 1000'",
        )
    count = int(tok)
    if count > MAX_COUNT:
        raise _fail(
            source,
            f"element {name!r} on header line {lineno} declares an absurd count {count} "
            f"(more than {MAX_COUNT}); the header is corrupt",
        )
    return count


def _scalar_type(tok: str, source: str, lineno: int, line: str) -> str:
    code = PLY_TYPES.get(tok.lower())
    if code is None:
        raise _fail(
            source,
            f"unknown PLY property type {tok!r} on header line {lineno} ({line!r}); " + _TYPE_HELP,
        )
    return code


def parse_ply_header(
    data: bytes, *, source: str = "PLY data", file_size: int | None = None
) -> PlyHeader:
    """Parse the header at the start of ``data`` (the first bytes of a PLY file).

    Parameters
    ----------
    data : bytes
        The file's first bytes: all of it or at least :data:`HEADER_LIMIT` bytes.
    source : str
        Name used in error messages.
    file_size : int, optional
        Size of the whole file, to tell "end_header missing" from "header too long".

    Returns
    -------
    PlyHeader

    Raises
    ------
    FileFormatError
        For anything that is not a valid PLY header; the message names the line.

    Examples
    --------
    >>> h = parse_ply_header(b"ply\\nformat ascii 1.0\\nelement vertex 2\\n"
    ...                      b"property float x\\nend_header\\n0\\n1\\n")
    >>> h.format, h.elements[0].name, h.elements[0].count, h.body_offset
    ('ascii', 'vertex', 2, 66)
    """
    data = bytes(data[:HEADER_LIMIT])
    first = re.split(rb"\r\n|\n|\r", data[:64], maxsplit=1)[0]
    if first.rstrip(b" \t") != b"ply":
        raise _fail(
            source,
            f"not a PLY file: it must start with the line 'ply' but starts with "
            f"{data[:16]!r}; check the file, or pass format= to read it as another format",
        )
    m = _END_HEADER.search(data)
    if m is None:
        size = len(data) if file_size is None else file_size
        if size > HEADER_LIMIT or len(data) >= HEADER_LIMIT:
            raise _fail(
                source,
                f"no 'end_header' line in the first {HEADER_LIMIT // (1 << 20)} MiB: the PLY "
                "header is too long or 'end_header' is missing (the file may be corrupt)",
            )
        raise _fail(
            source,
            "the PLY header has no 'end_header' line; the header must end with a line "
            "'end_header' (the file may be truncated)",
        )
    text = data[: m.start()].decode("utf-8", errors="replace")
    lines = _LINE_SPLIT.split(text)
    fmt: str | None = None
    version = ""
    comments: list[str] = []
    obj_info: list[str] = []
    elements: list[PlyElement] = []
    cur_name: str | None = None
    cur_count = 0
    cur_line = 0
    cur_props: list[PlyProperty] = []

    def close_element() -> None:
        if cur_name is not None:
            elements.append(PlyElement(cur_name, cur_count, tuple(cur_props), cur_line))

    for lineno, line in enumerate(lines[1:], start=2):
        tokens = line.split()
        if not tokens:
            continue
        key = tokens[0]
        if key == "comment":
            comments.append(line.split(None, 1)[1].strip() if len(tokens) > 1 else "")
        elif key == "obj_info":
            obj_info.append(line.split(None, 1)[1].strip() if len(tokens) > 1 else "")
        elif key == "format":
            if fmt is not None:
                raise _fail(source, f"second 'format' line on header line {lineno}")
            if len(tokens) < 2 or tokens[1] not in PLY_FORMATS:
                found = tokens[1] if len(tokens) > 1 else "nothing"
                raise _fail(
                    source,
                    f"unknown PLY format {found!r} on header line {lineno}; expected "
                    "'format ascii 1.0', 'format binary_little_endian 1.0' or "
                    "'format binary_big_endian 1.0'",
                )
            fmt = tokens[1]
            version = tokens[2] if len(tokens) > 2 else ""
        elif key == "element":
            if len(tokens) != 3:
                raise _fail(
                    source,
                    f"malformed element line {lineno} ({line!r}); expected "
                    "'element <name> <count>'",
                )
            close_element()
            cur_name, cur_line = tokens[1], lineno
            cur_count = _parse_count(tokens[2], source, lineno, tokens[1])
            cur_props = []
        elif key == "property":
            if cur_name is None:
                raise _fail(
                    source,
                    f"property on header line {lineno} comes before any 'element' line",
                )
            if len(tokens) >= 2 and tokens[1] == "list":
                if len(tokens) != 5:
                    raise _fail(
                        source,
                        f"malformed list property on header line {lineno} ({line!r}); "
                        "expected 'property list <count type> <item type> <name>'",
                    )
                ctype = _scalar_type(tokens[2], source, lineno, line)
                if ctype[0] == "f":
                    raise _fail(
                        source,
                        f"list property {tokens[4]!r} on header line {lineno} has count type "
                        f"{tokens[2]!r}; the count type of a list must be an integer type "
                        "(uchar, ushort, uint, char, short or int), e.g. "
                        "'property list uchar int vertex_indices'",
                    )
                itype = _scalar_type(tokens[3], source, lineno, line)
                prop = PlyProperty(tokens[4], tokens[3], itype, tokens[2], ctype)
            else:
                if len(tokens) != 3:
                    raise _fail(
                        source,
                        f"malformed property line {lineno} ({line!r}); expected "
                        "'property <type> <name>' or 'property list <count type> "
                        "<item type> <name>'",
                    )
                code = _scalar_type(tokens[1], source, lineno, line)
                prop = PlyProperty(tokens[2], tokens[1], code)
            if any(p.name == prop.name for p in cur_props):
                raise _fail(
                    source,
                    f"element {cur_name!r} declares property {prop.name!r} twice "
                    f"(header line {lineno}); property names must be unique",
                )
            cur_props.append(prop)
        else:
            raise _fail(
                source,
                f"unexpected PLY header line {lineno}: {line[:80]!r}; expected a comment, "
                "obj_info, format, element or property line",
            )
    close_element()
    if fmt is None:
        raise _fail(
            source,
            "the PLY header has no 'format' line; its second line must be e.g. "
            "'format binary_little_endian 1.0' or 'format ascii 1.0'",
        )
    return PlyHeader(
        format=fmt,
        version=version,
        elements=tuple(elements),
        comments=tuple(comments),
        obj_info=tuple(obj_info),
        body_offset=m.end(),
        n_lines=len(lines) + 1,
    )


def read_ply_header(path: str | os.PathLike[str]) -> PlyHeader:
    """Parse the header of the PLY file at ``path`` (reads at most 1 MiB).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = write_ply(pathlib.Path(tmp) / "a.ply", PointCloud(np.zeros((3, 3))))
    ...     h = read_ply_header(p)
    >>> h.format, [(e.name, e.count) for e in h.elements]
    ('binary_little_endian', [('vertex', 3)])
    """
    p = check_readable(path)
    try:
        with open(p, "rb") as f:
            data = f.read(HEADER_LIMIT)
        size = p.stat().st_size
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    return parse_ply_header(data, source=str(p), file_size=size)


# ------------------------------------------------------------------------------ reading


def _count_view(
    buf: NDArray[np.uint8], start: int, stride: int, count: int, dtype: np.dtype[Any]
) -> NDArray[Any]:
    return np.ndarray((count,), dtype=dtype, buffer=buf, offset=start, strides=(stride,))


def _first_item_layout(
    buf: NDArray[np.uint8], start: int, el: PlyElement, bo: str
) -> tuple[int, list[tuple[int, int]]] | None:
    """Size of the element's first item and (offset, count) of its lists; None if truncated."""
    pos = 0
    lists: list[tuple[int, int]] = []
    for p in el.properties:
        if p.count_dtype is not None:
            cdt = np.dtype(bo + p.count_dtype)
            if start + pos + cdt.itemsize > buf.shape[0]:
                return None
            c = int(buf[start + pos : start + pos + cdt.itemsize].view(cdt)[0])
            if c < 0:
                return None
            lists.append((pos, c))
            pos += cdt.itemsize + c * np.dtype(p.dtype).itemsize
        else:
            pos += np.dtype(p.dtype).itemsize
    return pos, lists


def _element_dtype(el: PlyElement, bo: str, counts: Sequence[int] | None = None) -> np.dtype[Any]:
    """Packed structured dtype of one item (lists with the given fixed counts)."""
    names: list[str] = []
    formats: list[Any] = []
    k = 0
    for p in el.properties:
        if p.count_dtype is not None:
            assert counts is not None
            names += [f"\x00list{k}_count", f"\x00list{k}_items"]
            formats += [bo + p.count_dtype, (np.dtype(bo + p.dtype), (counts[k],))]
            k += 1
        else:
            names.append(p.name)
            formats.append(bo + p.dtype)
    return np.dtype({"names": names, "formats": formats})


def _fixed_list_layout(
    buf: NDArray[np.uint8], start: int, el: PlyElement, bo: str
) -> tuple[int, list[int]] | None:
    """(item size, list counts) if every item of ``el`` has the same list lengths."""
    first = _first_item_layout(buf, start, el, bo)
    if first is None:
        return None
    size, lists = first
    if size == 0 or start + el.count * size > buf.shape[0]:
        return None
    list_props = [p for p in el.properties if p.count_dtype is not None]
    for (off, c), p in zip(lists, list_props, strict=True):
        assert p.count_dtype is not None
        view = _count_view(buf, start + off, size, el.count, np.dtype(bo + p.count_dtype))
        if not bool(np.all(view == c)):
            return None
    return size, [c for _, c in lists]


def _scan_variable(buf: NDArray[np.uint8], start: int, el: PlyElement, bo: str, source: str) -> int:
    from ._kernels import SCAN_NEGATIVE_COUNT, SCAN_TRUNCATED, scan_binary_element

    is_list = np.array([p.is_list for p in el.properties], dtype=np.bool_)
    sizes = np.array(
        [np.dtype(p.count_dtype or p.dtype).itemsize for p in el.properties], dtype=np.int64
    )
    item_sizes = np.array([np.dtype(p.dtype).itemsize for p in el.properties], dtype=np.int64)
    signed = np.array(
        [p.count_dtype is not None and p.count_dtype[0] == "i" for p in el.properties],
        dtype=np.bool_,
    )
    end = int(
        scan_binary_element(buf, start, el.count, is_list, sizes, item_sizes, signed, bo == ">")
    )
    if end == SCAN_TRUNCATED:
        raise _fail(
            source,
            f"the binary data of element {el.name!r} ({el.count} items declared) runs past "
            "the end of the file; the file is truncated or its header is wrong",
        )
    if end == SCAN_NEGATIVE_COUNT:
        raise _fail(
            source,
            f"element {el.name!r} contains a negative list length; the file is corrupt",
        )
    return end


def _check_list_element_fits(el: PlyElement, available: int, source: str, where: str) -> None:
    """Refuse an element with lists whose items, each at least its scalars and list counts,
    cannot fit in the ``available`` bytes (``where``: the place named in the message)."""
    min_item = sum(np.dtype(p.count_dtype or p.dtype).itemsize for p in el.properties)
    if el.count * min_item > available:
        raise _fail(
            source,
            f"header declares {el.count} {el.name!r} items (at least {el.count * min_item} "
            f"bytes){where} but only {max(available, 0)} bytes follow; the file is truncated "
            "or its header is wrong",
        )


def _skip_binary_element(
    path: Path, el: PlyElement, offset: int, file_size: int, bo: str, source: str
) -> int:
    """Byte offset just past element ``el`` starting at ``offset``."""
    available = file_size - offset
    if not el.has_lists:
        nbytes = el.count * el.scalar_itemsize()
        if nbytes > available:
            raise _fail(
                source,
                f"header declares {el.count} {el.name!r} items ({nbytes} bytes) before the "
                f"vertex data but only {max(available, 0)} bytes follow; the file is truncated",
            )
        return offset + nbytes
    if el.count == 0:
        return offset
    _check_list_element_fits(el, available, source, " before the vertex data")
    buf = np.memmap(path, dtype=np.uint8, mode="r")
    try:
        arr = buf.view(np.ndarray)
        fixed = _fixed_list_layout(arr, offset, el, bo)
        if fixed is not None:
            return offset + el.count * fixed[0]
        return _scan_variable(arr, offset, el, bo, source)
    finally:
        del buf


def _binary_vertex_layout(
    path: Path, header: PlyHeader, vertex: PlyElement, source: str
) -> tuple[int, np.dtype[Any]]:
    """Byte offset and structured dtype of the binary vertex block (checked against the file)."""
    bo = header.byte_order
    file_size = path.stat().st_size
    offset = header.body_offset
    for el in header.elements:
        if el is vertex:
            break
        offset = _skip_binary_element(path, el, offset, file_size, bo, source)
    available = max(file_size - offset, 0)
    if vertex.has_lists:
        if vertex.count == 0:
            dtype = _element_dtype(vertex, bo, [0] * len(vertex.properties))
        else:
            buf = np.memmap(path, dtype=np.uint8, mode="r")
            try:
                fixed = _fixed_list_layout(buf.view(np.ndarray), offset, vertex, bo)
            finally:
                del buf
            if fixed is None:
                raise _fail(
                    source,
                    "the vertex element has list properties of varying length (or is "
                    "truncated); only scalar vertex properties, or lists of one fixed "
                    "length, are supported - convert the file, e.g. with CloudCompare",
                )
            dtype = _element_dtype(vertex, bo, fixed[1])
    else:
        dtype = _element_dtype(vertex, bo)
    nbytes = vertex.count * dtype.itemsize
    if nbytes > available:
        raise _fail(
            source,
            f"header declares {vertex.count} vertices ({nbytes} bytes) but only {available} "
            "bytes follow; the file is truncated (re-export or re-download it)",
        )
    return offset, dtype


def _read_binary_vertices(
    path: Path, header: PlyHeader, vertex: PlyElement, source: str
) -> NDArray[Any]:
    offset, dtype = _binary_vertex_layout(path, header, vertex, source)
    extra = path.stat().st_size - offset - vertex.count * dtype.itemsize
    if vertex is header.elements[-1] and extra > 0:
        log.warning(
            "%s: %d bytes (%.4g vertices) follow the %d vertices the header declares; they "
            "are not read - is the count right?",
            source,
            extra,
            extra / dtype.itemsize,
            vertex.count,
        )
    if vertex.count == 0:
        return np.zeros(0, dtype=dtype)
    return np.fromfile(path, dtype=dtype, count=vertex.count, offset=offset)


def _diagnose_ascii(
    path: Path, header: PlyHeader, skip: int, vertex: PlyElement, source: str
) -> FileFormatError:
    """Find the first bad ascii vertex line (only called after a parse error)."""
    nprop = len(vertex.properties)
    with open(path, "rb") as fb:
        fb.seek(header.body_offset)
        text = io.TextIOWrapper(fb, encoding="latin-1", newline=None)
        lineno = header.n_lines
        seen = 0
        done = 0
        for raw in text:
            lineno += 1
            if seen < skip:
                seen += 1
                continue
            tokens = raw.split()
            if not tokens:
                continue
            if done >= vertex.count:
                break
            done += 1
            if len(tokens) != nprop:
                return _fail(
                    source,
                    f"ascii vertex {done} (line {lineno}) has {len(tokens)} values but the "
                    f"vertex element declares {nprop} properties; the header declares "
                    f"{vertex.count} vertices - is the count right?",
                )
            for j, tok in enumerate(tokens):
                try:
                    float(tok)
                except ValueError:
                    return _fail(
                        source,
                        f"ascii vertex {done} (line {lineno}) has the non-numeric value "
                        f"{tok[:40]!r} for property {vertex.properties[j].name!r}",
                    )
    return _fail(source, "could not parse the ascii vertex lines")


def _read_ascii_vertices(
    path: Path, header: PlyHeader, vertex: PlyElement, source: str
) -> dict[str, NDArray[Any]]:
    if vertex.has_lists:
        raise _fail(
            source,
            "list properties in the vertex element of an ascii PLY are not supported; "
            "convert the file to binary PLY or remove the list property",
        )
    skip = 0
    for el in header.elements:
        if el is vertex:
            break
        skip += el.count
    available = max(path.stat().st_size - header.body_offset, 0)
    nprop = len(vertex.properties)
    if skip + vertex.count * max(nprop, 1) > available + 1:
        raise _fail(
            source,
            f"header declares {vertex.count} vertices (and {skip} lines before them) but the "
            f"ascii body has only {available} bytes; the file is truncated or the count is "
            "wrong",
        )
    names = [p.name for p in vertex.properties]
    if vertex.count == 0:
        return {q.name: np.zeros(0, dtype=q.dtype) for q in vertex.properties}
    try:
        with open(path, "rb") as fb, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            fb.seek(header.body_offset)
            text = io.TextIOWrapper(fb, encoding="latin-1", newline=None)
            data = np.loadtxt(
                text,
                dtype=np.float64,
                comments=None,
                skiprows=skip,
                max_rows=vertex.count,
                ndmin=2,
            )
    except (ValueError, TypeError, OverflowError):
        raise _diagnose_ascii(path, header, skip, vertex, source) from None
    if data.shape[0] < vertex.count:
        raise _fail(
            source,
            f"header declares {vertex.count} vertices but only {data.shape[0]} ascii vertex "
            "lines follow; the file is truncated or the count is wrong",
        )
    if data.shape[1] != nprop:
        raise _fail(
            source,
            f"ascii vertex lines have {data.shape[1]} values but the vertex element declares "
            f"{nprop} properties ({', '.join(names)})",
        )
    out: dict[str, NDArray[Any]] = {}
    for j, p in enumerate(vertex.properties):
        col = data[:, j]
        dt = np.dtype(p.dtype)
        if dt.kind in "iu":
            info = np.iinfo(dt)
            ok = np.isfinite(col) & (col == np.round(col)) & (col >= info.min) & (col <= info.max)
            if not ok.all():
                bad = int(np.flatnonzero(~ok)[0])
                raise _fail(
                    source,
                    f"ascii vertex {bad + 1} has value {col[bad]!r} for {p.type_name} property "
                    f"{p.name!r}, which is not an integer in [{info.min}, {info.max}]",
                )
        with np.errstate(all="ignore"):
            out[p.name] = col.astype(dt)
    return out


# -------------------------------------------------------------------------------- faces


def _face_index_property(el: PlyElement, source: str) -> int | None:
    """Index (among ``el.properties``) of the list of vertex indices, or None."""
    lists = [i for i, p in enumerate(el.properties) if p.is_list]
    chosen = None
    for name in FACE_INDEX_NAMES:
        for i in lists:
            if el.properties[i].name.lower() == name:
                chosen = i
                break
        if chosen is not None:
            break
    if chosen is None:
        ints = [i for i in lists if el.properties[i].dtype[0] in "iu"]
        if len(ints) != 1:
            return None
        chosen = ints[0]
    prop = el.properties[chosen]
    if prop.dtype[0] not in "iu":
        raise _fail(
            source,
            f"face property {prop.name!r} is a list of {prop.type_name}; vertex indices must "
            "be integers (e.g. 'property list uchar int vertex_indices')",
        )
    return chosen


def _scan_error(code: int, el: PlyElement, source: str) -> FileFormatError:
    from ._kernels import SCAN_NEGATIVE_COUNT, SCAN_TRUNCATED

    if code == SCAN_TRUNCATED:
        return _fail(
            source,
            f"the data of element {el.name!r} ({el.count} items declared) runs past the end "
            "of the file; the file is truncated or its header is wrong",
        )
    if code == SCAN_NEGATIVE_COUNT:
        return _fail(source, f"element {el.name!r} contains a negative list length; corrupt")
    return _fail(
        source,
        f"element {el.name!r} holds a list length or vertex index that is not a whole "
        "number; the file is corrupt",
    )


def _binary_polygons(
    path: Path, header: PlyHeader, face: PlyElement, which: int, source: str
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float32] | None]:
    """(vertices per polygon, their indices one after the other, the per-corner
    ``texcoord`` of a triangle mesh or None) of a binary face element; the texture
    coordinates are read where every face is a triangle with six of them (MeshLab's
    layout)."""
    bo = header.byte_order
    file_size = path.stat().st_size
    offset = header.body_offset
    for el in header.elements:
        if el is face:
            break
        offset = _skip_binary_element(path, el, offset, file_size, bo, source)
    if face.count == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), None
    _check_list_element_fits(face, file_size - offset, source, "")
    buf = np.memmap(path, dtype=np.uint8, mode="r")
    try:
        arr = buf.view(np.ndarray)
        fixed = _fixed_list_layout(arr, offset, face, bo)
        if fixed is not None:
            k = sum(1 for p in face.properties[:which] if p.is_list)
            dtype = _element_dtype(face, bo, fixed[1])
            table = np.ndarray((face.count,), dtype=dtype, buffer=arr, offset=offset)
            items = table[f"\x00list{k}_items"]
            flat = items.reshape(-1).astype(np.int64)
            counts = np.full(face.count, fixed[1][k], dtype=np.int64)
            lists = [p for p in face.properties if p.is_list]
            uv = None
            for j, prop in enumerate(lists):
                triangles = fixed[1][k] == 3
                if (
                    prop.name == "texcoord"
                    and prop.dtype[0] == "f"
                    and fixed[1][j] == 6
                    and triangles
                ):
                    uv = np.array(table[f"\x00list{j}_items"], dtype=np.float32)
            return counts, flat, uv
        from ._kernels import ply_list_scan

        props = face.properties
        is_list = np.array([p.is_list for p in props], dtype=np.bool_)
        sizes = np.array([np.dtype(p.count_dtype or p.dtype).itemsize for p in props], np.int64)
        item_sizes = np.array([np.dtype(p.dtype).itemsize for p in props], dtype=np.int64)
        signed = np.array([p.count_dtype is not None and p.count_dtype[0] == "i" for p in props])
        item_signed = props[which].dtype[0] == "i"
        counts = np.zeros(face.count, dtype=np.int64)
        args = (
            arr,
            offset,
            face.count,
            is_list,
            sizes,
            item_sizes,
            signed,
            bo == ">",
            which,
            item_signed,
            counts,
        )
        end = int(ply_list_scan(*args, np.zeros(0, np.int64), False))
        if end < 0:
            raise _scan_error(end, face, source)
        flat = np.empty(int(counts.sum()), dtype=np.int64)
        ply_list_scan(*args, flat, True)
        return counts, flat, None
    finally:
        del buf


def _ascii_polygons(
    path: Path, header: PlyHeader, face: PlyElement, which: int, source: str
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(vertices per polygon, their indices) of an ascii face element."""
    from ._kernels import ascii_list_scan

    skip = 0
    for el in header.elements:
        if el is face:
            break
        skip += el.count
    if face.count == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    with open(path, "rb") as fb:
        fb.seek(header.body_offset)
        text = fb.read().decode("latin-1")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    block = lines[skip : skip + face.count]
    if len(block) < face.count:
        raise _fail(
            source,
            f"header declares {face.count} {face.name!r} items but only {len(block)} ascii "
            "lines follow for them; the file is truncated or the count is wrong",
        )
    try:
        tokens = np.array(" ".join(block).split(), dtype=np.float64)
    except ValueError:
        raise _fail(
            source, f"the ascii {face.name!r} lines hold a value that is not a number"
        ) from None
    is_list = np.array([p.is_list for p in face.properties], dtype=np.bool_)
    counts = np.zeros(face.count, dtype=np.int64)
    used = int(
        ascii_list_scan(tokens, face.count, is_list, which, counts, np.zeros(0, np.int64), False)
    )
    if used < 0:
        raise _scan_error(used, face, source)
    if used != tokens.size:
        raise _fail(
            source,
            f"the ascii {face.name!r} lines hold {tokens.size} values but the header's "
            f"properties account for {used}; the lists' lengths do not match their items",
        )
    flat = np.empty(int(counts.sum()), dtype=np.int64)
    code = int(ascii_list_scan(tokens, face.count, is_list, which, counts, flat, True))
    if code < 0:
        raise _scan_error(code, face, source)
    return counts, flat


def _read_faces(
    path: Path, header: PlyHeader, n_vertices: int, source: str, meta: dict[str, Any]
) -> tuple[NDArray[np.int64] | None, NDArray[np.float32] | None]:
    from ._common import fan_triangulate

    face = header.element("face")
    if face is None:
        return None, None
    which = _face_index_property(face, source)
    if which is None:
        meta["faces_ignored"] = (
            f"the face element has no {' or '.join(FACE_INDEX_NAMES)} list property"
        )
        return None, None
    uv = None
    if header.format == "ascii":
        counts, flat = _ascii_polygons(path, header, face, which, source)
    else:
        counts, flat, uv = _binary_polygons(path, header, face, which, source)
    tris, dropped = fan_triangulate(counts, flat, n_vertices, source=source)
    if dropped:
        meta["degenerate_faces_dropped"] = dropped
    if bool((counts > 3).any()):
        meta["polygons_triangulated"] = int((counts > 3).sum())
    has_uv = any(p.name == "texcoord" for p in face.properties if p.is_list)
    if has_uv and (uv is None or dropped):
        uv = None
        meta["texcoords_ignored"] = (
            "per-corner texture coordinates are read from binary triangle meshes with six "
            "per face and no degenerate face"
        )
    return tris, uv


def read_ply(
    path: str | os.PathLike[str], *, label_column: LabelColumn = None, faces: bool = True
) -> PointCloud:
    """Read the vertices (and faces) of a PLY file as a point cloud or mesh.

    Parameters
    ----------
    path : path-like
        An ascii or binary (little or big endian) PLY file.
    label_column : int or str, optional
        Vertex property holding per-point labels: a name, or an index among the vertex
        element's scalar properties in header order. By default the first property named
        ``label``, ``class``, ``classification`` or ``scalar_label`` (any case) is used.
    faces : bool
        Read the ``face`` element into ``cloud.faces`` (default); polygons of more than 3
        vertices are split into triangle fans, polygons of fewer are dropped (their number
        is ``meta["degenerate_faces_dropped"]``). ``False`` skips faces (a point cloud).

    Returns
    -------
    PointCloud
        ``faces`` of shape (F, 3) when the file has a face element with a
        ``vertex_indices`` (or ``vertex_index``) list; ``xyz`` from x, y, z; ``rgb`` from
        red/green/blue (or r/g/b, diffuse_red/...);
        ``normals`` from nx/ny/nz; ``labels``; every other scalar vertex property in
        ``fields`` (native byte order, declared dtype). ``meta`` holds ``source``,
        ``format`` ("ply"), ``ply_format``, ``ply_version``, ``comments``, ``obj_info``,
        ``elements`` (name -> count), ``vertex_properties`` (name -> type),
        ``n_faces`` (if there is a face element) and ``units`` when a comment such as
        ``units mm`` states them (then ``cloud.units`` is set too).

    Raises
    ------
    MicrotopoIOError
        The file is missing or unreadable.
    FileFormatError
        The file is not a valid PLY point/mesh file (truncated, corrupt, faces referring to
        missing vertices, vertex indices that are not integers); the message says what is
        wrong.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> cloud = PointCloud(np.arange(12.0).reshape(4, 3), labels=[0, 1, 1, 0], units="mm")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_ply(pathlib.Path(tmp) / "scan.ply", cloud)
    ...     back = read_ply(path)
    >>> back.xyz[1], back.labels, back.units
    (array([3., 4., 5.]), array([0, 1, 1, 0], dtype=int32), 'mm')
    """
    p = check_readable(path)
    source = str(p)
    header = read_ply_header(p)
    vertex = header.element("vertex")
    if vertex is None:
        found = ", ".join(f"{e.name} {e.count}" for e in header.elements) or "none"
        raise _fail(
            source,
            f"the PLY file has no vertex element (elements: {found}); a point cloud needs "
            "'element vertex N' with x, y and z properties",
        )
    scalar = [q for q in vertex.properties if not q.is_list]
    names = [q.name for q in scalar]
    roles = assign_roles(names, label_column=label_column, what="PLY vertex element", source=source)
    try:
        if header.format == "ascii":
            cols_by_name = _read_ascii_vertices(p, header, vertex, source)
            columns = [cols_by_name[n] for n in names]
        else:
            arr = _read_binary_vertices(p, header, vertex, source)
            columns = [arr[n] for n in names]  # strided views; build_cloud copies them once
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    meta = _header_meta(p, header, vertex)
    tris = uv = None
    if faces:
        try:
            tris, uv = _read_faces(p, header, vertex.count, source, meta)
        except OSError as exc:
            raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    units = units_from_comments([*header.comments, *header.obj_info])
    cloud = build_cloud(names, columns, roles, meta=meta, units=units, faces=tris)
    return cloud if uv is None else dataclasses.replace(cloud, texcoords=uv)


def iter_ply(
    path: str | os.PathLike[str], *, chunk_size: int = 1_000_000, label_column: LabelColumn = None
) -> Iterator[PointCloud]:
    """Read the vertices of a PLY file in chunks of at most ``chunk_size`` points.

    Binary files are read through a memory map of the vertex block, one slice per chunk,
    so the memory used does not depend on the file's size; ascii files are read whole and
    cut. Faces are not read (a mesh is read whole with :func:`read_ply`). The chunks,
    concatenated, equal ``read_ply(path, faces=False)``; the first chunk decides how
    16-bit colours become 8 bits (a later chunk that contradicts it raises
    FileFormatError).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = write_ply(pathlib.Path(tmp) / "a.ply", np.arange(15.0).reshape(5, 3))
    ...     print([c.xyz[:, 0].tolist() for c in iter_ply(p, chunk_size=2)])
    [[0.0, 3.0], [6.0, 9.0], [12.0]]
    """
    if int(chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    p = check_readable(path)
    header = read_ply_header(p)
    return _ply_chunks(p, header, int(chunk_size), label_column)


def _ply_chunks(
    p: Path, header: PlyHeader, chunk_size: int, label_column: LabelColumn
) -> Iterator[PointCloud]:
    from ._common import rgb_mode_of

    source = str(p)
    vertex = header.element("vertex")
    if header.format == "ascii" or vertex is None or vertex.count == 0:
        check_read_memory(p, "xyz")  # read whole: as much memory as a text file
        cloud = read_ply(p, label_column=label_column, faces=False)
        yield cloud.subset(np.arange(min(len(cloud), chunk_size)))
        for start in range(chunk_size, len(cloud), chunk_size):
            yield cloud.subset(np.arange(start, min(start + chunk_size, len(cloud))))
        return
    template = _header_meta(p, header, vertex)
    scalar = [q for q in vertex.properties if not q.is_list]
    names = [q.name for q in scalar]
    roles = assign_roles(names, label_column=label_column, what="PLY vertex element", source=source)
    units = units_from_comments([*header.comments, *header.obj_info])
    try:
        offset, dtype = _binary_vertex_layout(p, header, vertex, source)
        table = np.memmap(p, dtype=dtype, mode="r", offset=offset, shape=(vertex.count,))
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    mode = None
    try:
        for start in range(0, vertex.count, chunk_size):
            part = table[start : start + chunk_size]
            columns = [np.asarray(part[n]) for n in names]
            if roles.rgb is not None and mode is None:
                mode = rgb_mode_of(np.stack([columns[i] for i in roles.rgb], axis=1))
            yield build_cloud(names, columns, roles, meta=template, units=units, rgb_mode=mode)
    finally:
        del table


def _header_meta(p: Path, header: PlyHeader, vertex: PlyElement) -> dict[str, Any]:
    """The ``meta`` that :func:`read_ply` gives a cloud read from this header."""
    elements: dict[str, int] = {}
    for el in header.elements:
        key, k = el.name, 1
        while key in elements:
            k += 1
            key = f"{el.name}#{k}"
        elements[key] = el.count
    meta: dict[str, Any] = {
        "source": str(p),
        "format": "ply",
        "ply_format": header.format,
        "ply_version": header.version,
        "comments": list(header.comments),
        "obj_info": list(header.obj_info),
        "elements": elements,
        "vertex_properties": {q.name: q.describe() for q in vertex.properties},
    }
    face = header.element("face")
    if face is not None:
        meta["n_faces"] = face.count
    ignored = [q.name for q in vertex.properties if q.is_list]
    if ignored:
        meta["ignored_properties"] = ignored
    return meta


# ------------------------------------------------------------------------------ writing


def ply_type_for(values: ArrayLike) -> str:
    """The PLY scalar type that stores ``values`` (float64 -> double, bool -> uchar, ...).

    64-bit integers become ``int`` or ``uint`` when their values fit, else ``double``
    (exact up to 2**53).

    Examples
    --------
    >>> import numpy as np
    >>> [ply_type_for(v) for v in (np.zeros(2, np.float32), [True], [7], [2**40])]
    ['float', 'uchar', 'int', 'double']
    """
    arr = np.asarray(values)
    dt = arr.dtype
    if dt.kind == "b":
        return "uchar"
    if dt.kind == "f":
        return "double" if dt.itemsize >= 8 else "float"
    if dt.kind in "iu":
        if dt.itemsize <= 4:
            return _CANONICAL[f"{dt.kind}{dt.itemsize}"]
        lo = int(arr.min()) if arr.size else 0
        hi = int(arr.max()) if arr.size else 0
        if lo >= -(2**31) and hi < 2**31:
            return "int"
        if lo >= 0 and hi < 2**32:
            return "uint"
        return "double"
    raise InputError(f"cannot store values of dtype {dt} in a PLY property; use numbers")


def write_ply(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    binary: bool = True,
    overwrite: bool = False,
    faces: bool = True,
) -> Path:
    """Write a point cloud (or a mesh, with its faces) as a PLY file.

    Parameters
    ----------
    path : path-like
        Output file; written atomically (a temporary file renamed into place).
    cloud : PointCloud or array of shape (P, 3)
        The points. ``x y z`` are written as ``double``, ``rgb`` as ``uchar red green
        blue``, normals as ``float nx ny nz``, labels as ``int label``, every entry of
        ``cloud.fields`` as a scalar property of the matching type (see
        :func:`ply_type_for`).
    fields : mapping of str to array of shape (P,), optional
        Extra per-point scalar properties (e.g. ``topography``); they replace cloud fields
        of the same name. Whitespace, commas and semicolons in names become ``_``.
    binary : bool
        ``binary_little_endian`` (default) or ``ascii``.
    overwrite : bool
        Replace an existing file (otherwise MicrotopoIOError).
    faces : bool
        Write ``cloud.faces``, when the cloud has them, as a ``face`` element with a
        ``property list uchar int vertex_indices`` (``uint`` past 2**31 vertices), so
        MeshLab and CloudCompare show the mesh with the per-vertex fields.

    Returns
    -------
    Path
        ``path``.

    Notes
    -----
    The output is byte-deterministic: the header holds ``comment generated by microtopo
    <version>`` and, if ``cloud.units`` is set, ``comment units <unit>``; no timestamps.
    A textured mesh read from PLY keeps its ``comment TextureFile`` lines (MeshLab's),
    the path made relative to the new file's folder so the texture is still found, and
    its texture coordinates: per vertex (``texture_u``/``texture_v`` or ``s``/``t``, read as
    fields) or per corner (``cloud.texcoords``, written as the face list ``texcoord``).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> cloud = PointCloud(np.zeros((2, 3)), rgb=[[255, 0, 0], [0, 255, 0]])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_ply(pathlib.Path(tmp) / "a.ply", cloud, fields={"depth": [0.5, 1.0]})
    ...     print(out.read_bytes().split(b"end_header")[0].decode())  # doctest: +ELLIPSIS
    ply
    format binary_little_endian 1.0
    comment generated by microtopo ...
    element vertex 2
    property double x
    property double y
    property double z
    property uchar red
    property uchar green
    property uchar blue
    property double depth
    <BLANKLINE>
    """
    pc = as_cloud(cloud)
    columns = writer_columns(pc, fields)
    types: list[str] = []
    for c in columns:
        if c.kind == "xyz":
            types.append("double")
        elif c.kind == "rgb":
            types.append("uchar")
        elif c.kind == "normal":
            types.append("float")
        elif c.kind == "label":
            types.append("int")
        else:
            types.append(ply_type_for(c.values))
    lines = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        f"comment generated by microtopo {__version__}",
    ]
    if pc.units:
        lines.append(f"comment units {' '.join(str(pc.units).split())}")
    lines += [f"comment TextureFile {t}" for t in _texture_files(pc, Path(path))]
    lines.append(f"element vertex {len(pc)}")
    lines += [f"property {t} {c.name}" for c, t in zip(columns, types, strict=True)]
    tris = pc.faces if faces and pc.faces is not None else None
    index_type = "int" if len(pc) < 2**31 else "uint"
    uv = pc.texcoords if tris is not None else None
    if tris is not None:
        lines.append(f"element face {len(tris)}")
        lines.append(f"property list uchar {index_type} vertex_indices")
    if uv is not None:
        lines.append("property list uchar float texcoord")
    lines.append("end_header")
    head = ("\n".join(lines) + "\n").encode("utf-8")
    dtypes = [np.dtype("<" + PLY_TYPES[t]) for t in types]
    with atomic_file(path, overwrite=overwrite) as tmp, open(tmp, "wb") as f:
        f.write(head)
        if binary:
            table = np.empty(
                len(pc), dtype=np.dtype({"names": [c.name for c in columns], "formats": dtypes})
            )
            for c, dt in zip(columns, dtypes, strict=True):
                table[c.name] = c.values.astype(dt, copy=False)
            f.write(table.view(np.uint8).data if len(pc) else b"")
        else:
            vals = [c.values.astype(dt, copy=False) for c, dt in zip(columns, dtypes, strict=True)]
            for chunk in format_text_rows(vals, " "):
                f.write(chunk.encode("ascii"))
        if tris is not None:
            idx_dt = np.dtype("<i4" if index_type == "int" else "<u4")
            layout = [("n", "u1"), ("v", idx_dt, (3,))]
            if uv is not None:
                layout += [("m", "u1"), ("t", "<f4", (6,))]
            if binary:
                table = np.empty(len(tris), dtype=layout)
                table["n"] = 3
                table["v"] = tris
                if uv is not None:
                    table["m"] = 6
                    table["t"] = uv
                f.write(table.view(np.uint8).data if len(tris) else b"")
            else:
                three = np.full(len(tris), 3, dtype=np.uint8)
                cols = [three, *(tris[:, j].astype(idx_dt) for j in range(3))]
                if uv is not None:
                    cols += [np.full(len(tris), 6, np.uint8), *(uv[:, j] for j in range(6))]
                for chunk in format_text_rows(cols, " "):
                    f.write(chunk.encode("ascii"))
    return Path(path)


def _texture_files(cloud: PointCloud, out: Path) -> list[str]:
    """The ``TextureFile`` comments of a PLY mesh the cloud was read from, as paths from
    the folder of ``out`` (absolute ones kept)."""
    meta = cloud.meta
    if meta.get("format") != "ply" or not meta.get("source"):
        return []
    folder = Path(str(meta["source"])).parent
    names = []
    for comment in meta.get("comments") or []:
        key, _, name = str(comment).partition(" ")
        if key != "TextureFile" or not name.strip():
            continue
        texture = Path(name.strip())
        if not texture.is_absolute():
            texture = Path(os.path.relpath(folder / texture, out.resolve().parent))
        names.append(texture.as_posix())
    return names
