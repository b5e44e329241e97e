"""Delimited text point files: ``.xyz``, ``.txt``, ``.csv``, ``.asc``, ``.pts`` (also ``.gz``).

One point per line, values separated by whitespace, commas or semicolons (detected from the
first data line). Lines starting with ``#`` or ``//`` are comments. The numbers are parsed
by :func:`numpy.loadtxt` in one call (C speed); the first lines are inspected in Python
only to find the header, the delimiter and the column count.
"""

from __future__ import annotations

import gzip
import io
import itertools
import os
import re
import warnings
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._atomic import atomic_file, check_readable
from ..errors import FileFormatError, InputError, MicrotopoIOError
from ..types import PointCloud, as_cloud
from ._common import (
    LabelColumn,
    Roles,
    _labels_from,
    _rgb_from,
    assign_roles,
    build_cloud,
    clean_name,
    format_text_rows,
    rgb_mode_of,
    units_from_comments,
    writer_columns,
)

__all__ = ["iter_xyz", "read_xyz", "write_csv", "write_xyz"]

LINE_LIMIT = 1 << 20
"""Longest line accepted while looking for the header (bytes)."""

MAX_LEADING_LINES = 100_000
"""At most this many comment/blank lines may precede the data."""

_NUMBER = re.compile(
    r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE
)
_UINT = re.compile(r"\+?\d+")
_GZIP_MAGIC = b"\x1f\x8b"


def _is_number(tok: str) -> bool:
    return _NUMBER.fullmatch(tok) is not None


def _strip_comment(line: str) -> str:
    for marker in ("#", "//"):
        i = line.find(marker)
        if i >= 0:
            line = line[:i]
    return line.strip()


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return [t.strip() for t in line.split(delimiter)]


def _detect_delimiter(line: str) -> str | None:
    if ";" in line:
        return ";"
    if "," in line:
        return ","
    return None


def is_gzip(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(2) == _GZIP_MAGIC


#: A header line of the text height matrices SurfaceTopography's ASC reader takes
#: (MountainsMap/Gwyddion ``h=``, ``w=``, ``pixel size=``; Wyko; SPIP; ``x-pixels``).
_MATRIX_HEADER = re.compile(
    r"^\s*#?\s*(?:(?:h|w|nx|ny|x-pixels|y-pixels|pixel size)\s*[:=]"
    r"|wyko ascii data file format|file format\s*=\s*ascii)",
    re.IGNORECASE,
)
#: Lines looked at by :func:`holds_height_matrix`.
_SNIFF_LINES = 64


def holds_height_matrix(path: str | os.PathLike[str]) -> bool:
    """Whether a text file holds a height matrix (a row of heights per line), not points:
    a matrix header line, or a first data line of more numbers than a point has columns
    (``MAX_POINT_COLUMNS``). Reads at most the first 64 lines (gzip too).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "map.txt"
    ...     np.savetxt(path, np.zeros((4, 40)))
    ...     holds_height_matrix(path)
    True
    """
    from .numpy_formats import MAX_POINT_COLUMNS

    try:
        with open_text(Path(path)) as f:
            for line in itertools.islice(f, _SNIFF_LINES):
                text = line.strip()
                if _MATRIX_HEADER.match(text):
                    return True
                if not text or text.startswith(("#", "//")):
                    continue
                tokens = re.split(r"[\s,;]+", text)
                if all(_is_number(t) for t in tokens):
                    return len(tokens) > MAX_POINT_COLUMNS
    except (OSError, EOFError, zlib.error, UnicodeError):
        return False
    return False


#: Deflate's largest expansion (bytes out per byte in).
_MAX_DEFLATE_RATIO = 1032


def _check_expansion(path: Path, limit: float) -> None:
    """Refuse gzip text that expands to more than ``limit`` bytes, before any is parsed: the
    size of gzip text is not known before it is read (a 13 MB ``.xyz.gz`` expanded to 2 GB
    past the memory budget; counted while parsing, the refusal came after 27 s). A file too
    small to reach the limit passes at once; the trailer's size (modulo 4 GiB, of the last
    member: never more than the truth) refuses at once; otherwise a pass that only
    decompresses counts the bytes, stopping at the limit (about 1 s per 400 MB, several
    times less than parsing them). A corrupt stream is left to the read to report."""
    size = path.stat().st_size
    if size * _MAX_DEFLATE_RATIO <= limit:
        return
    with open(path, "rb") as f:
        f.seek(-4, os.SEEK_END)
        total = int.from_bytes(f.read(4), "little")
    if total <= limit:
        total = 0
        try:
            with gzip.GzipFile(path, "rb") as g:
                while total <= limit and (chunk := g.read(1 << 22)):
                    total += len(chunk)
        except (OSError, EOFError, zlib.error):
            return
    if total > limit:
        from .._memory import human_bytes
        from ..errors import ResourceError

        raise ResourceError(
            f"{path} expands to more than {human_bytes(limit)} of text, more than a whole read "
            "fits in the available memory; extract it out of core (microtopo extract "
            "--chunk-size N streams text), or read it in chunks with microtopo.io.iter_points"
        )


def open_text(path: Path, *, whole: bool = False) -> IO[str]:
    """The file as text (utf-8, undecodable bytes replaced), decompressing gzip; ``whole``:
    for a read of the whole file, which must fit the memory budget (checked first)."""
    if is_gzip(path):
        if whole:
            from .._memory import available_memory
            from ._common import READ_BYTES_PER_FILE_BYTE

            _check_expansion(path, 0.8 * available_memory() / READ_BYTES_PER_FILE_BYTE["xyz"])
        unpacked = gzip.GzipFile(path, "rb")  # closed with the text wrapper
        return io.TextIOWrapper(
            cast(IO[bytes], unpacked), encoding="utf-8", errors="replace", newline=None
        )
    return open(path, encoding="utf-8", errors="replace", newline=None)


@dataclass
class _Layout:
    skiprows: int = 0
    first_line: int = 0
    delimiter: str | None = None
    ncols: int = 0
    first_tokens: list[str] = field(default_factory=list)
    names: list[str] | None = None
    header_line: int | None = None
    comments: list[str] = field(default_factory=list)
    declared_count: int | None = None


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _scan(f: IO[str], source: str) -> _Layout:
    """Find comments, the header, the delimiter and the column count from the first lines."""
    lay = _Layout()
    lineno = 0
    last_comment: tuple[int, str] | None = None
    header: tuple[int, str] | None = None
    count_line: tuple[int, int] | None = None
    seen_content = 0
    while True:
        line = f.readline(LINE_LIMIT)
        if line == "":  # no data lines
            if header is not None:
                lay.header_line, text = header
                lay.delimiter = _detect_delimiter(text)
                lay.names = _split(text, lay.delimiter)
            return lay
        lineno += 1
        if len(line) >= LINE_LIMIT and not line.endswith("\n"):
            raise _fail(
                source,
                f"line {lineno} is longer than {LINE_LIMIT // (1 << 20)} MiB; this does not "
                "look like a text point file",
            )
        if "\x00" in line:
            raise _fail(
                source,
                f"line {lineno} contains NUL bytes: this is a binary file, not a text point "
                "file; pass format= if its suffix is misleading",
            )
        stripped = line.strip()
        if not stripped:
            if lineno > MAX_LEADING_LINES:
                raise _fail(source, f"no data in the first {MAX_LEADING_LINES} lines")
            continue
        if stripped.startswith("#") or stripped.startswith("//"):
            text = stripped.lstrip("#/").strip()
            if len(lay.comments) < 100:
                lay.comments.append(text)
            last_comment = (lineno, stripped)
            if lineno > MAX_LEADING_LINES:
                raise _fail(source, f"no data in the first {MAX_LEADING_LINES} lines")
            continue
        content = _strip_comment(stripped)
        if not content:
            continue
        seen_content += 1
        guess = _detect_delimiter(content)
        tokens = _split(content, guess)
        numeric = all(_is_number(t) for t in tokens)
        if header is None and seen_content == 1 and not any(_is_number(t) for t in tokens):
            header = (lineno, content)
            continue
        if (
            numeric
            and seen_content == 1
            and len(tokens) == 1
            and _UINT.fullmatch(tokens[0]) is not None
        ):
            count_line = (lineno, int(tokens[0]))  # e.g. the point count line of Leica .pts
            continue
        lay.skiprows = lineno - 1
        lay.first_line = lineno
        lay.delimiter = guess
        lay.first_tokens = tokens
        lay.ncols = len(tokens)
        break
    if count_line is not None:
        lay.declared_count = count_line[1]
    if header is not None:
        lay.header_line, text = header
        lay.names = _split(text, lay.delimiter)
        if lay.delimiter is None and len(lay.names) != lay.ncols:
            lay.names = [t for t in re.split(r"[,;\s]+", text) if t]
        if len(lay.names) != lay.ncols:
            raise _fail(
                source,
                f"header line {lay.header_line} names {len(lay.names)} columns "
                f"({', '.join(lay.names[:12])}) but line {lay.first_line} has {lay.ncols} "
                "values; make the header match the data",
            )
    elif last_comment is not None and last_comment[0] == lay.first_line - 1:
        # CloudCompare writes the header as a comment: //X,Y,Z,R,G,B
        text = last_comment[1].lstrip("#/").strip()
        names = _split(text, lay.delimiter) if lay.delimiter else text.split()
        cleaned = {clean_name(n) for n in names}
        if (
            len(names) == lay.ncols
            and {"x", "y", "z"} <= cleaned
            and not any(_is_number(n) for n in names)
        ):
            lay.names = names
            lay.header_line = last_comment[0]
    return lay


def _diagnose(path: Path, lay: _Layout, source: str, detail: str) -> FileFormatError:
    """Find the first bad data line (only called after a parse error)."""
    try:
        return _find_bad_line(path, lay, source, detail)
    except (OSError, EOFError, zlib.error) as exc:
        return _fail(source, f"could not parse the data: {detail} ({exc})")


def _find_bad_line(path: Path, lay: _Layout, source: str, detail: str) -> FileFormatError:
    with open_text(path) as f:
        found = _bad_line(enumerate(f, start=1), lay, source)
    return found or _fail(source, f"could not parse the data: {detail}")


def _bad_line(
    numbered: Iterable[tuple[int, str]], lay: _Layout, source: str
) -> FileFormatError | None:
    """The error for the first data line (of ``(line number, text)``) that is not ``ncols``
    numbers, or None."""
    for lineno, raw in numbered:
        if lineno < lay.first_line:
            continue
        content = _strip_comment(raw)
        if not content:
            continue
        tokens = _split(content, lay.delimiter)
        if len(tokens) != lay.ncols:
            return _fail(
                source,
                f"line {lineno} has {len(tokens)} values but line {lay.first_line} has "
                f"{lay.ncols}; every line must have the same number of columns",
            )
        for j, tok in enumerate(tokens):
            if not _is_number(tok):
                hint = ""
                if lay.delimiter == ";" and re.fullmatch(r"[+-]?\d*,\d+", tok):
                    hint = " (decimal commas are not supported; use points)"
                return _fail(
                    source, f"line {lineno}, column {j + 1}: {tok[:40]!r} is not a number{hint}"
                )
    return None


def _loadtxt(path: Path, lay: _Layout, source: str) -> NDArray[np.float64]:
    last: Exception | None = None
    for comments in ("#", ["#", "//"]):  # one marker is about twice as fast
        try:
            with open_text(path, whole=True) as f, warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
                data = np.loadtxt(
                    f,
                    dtype=np.float64,
                    comments=comments,
                    delimiter=lay.delimiter,
                    skiprows=lay.skiprows,
                    ndmin=2,
                )
            if data.shape[1] != lay.ncols and data.shape[0] > 0:
                raise ValueError(f"found {data.shape[1]} columns")
            return data
        except (ValueError, TypeError, OverflowError) as exc:
            last = exc
        except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
            raise _fail(source, f"the gzip data is corrupt or truncated ({exc})") from None
    raise _diagnose(path, lay, source, str(last)) from None


def _headerless_roles(
    lay: _Layout, data: NDArray[np.float64], label_column: LabelColumn, is_pts: bool
) -> tuple[list[str], Roles, bool]:
    n = lay.ncols
    names = ["x", "y", "z", *(f"col{i}" for i in range(3, n))]
    if isinstance(label_column, str) and label_column.lower() in ("x", "y", "z"):
        raise InputError(f"label_column={label_column!r} is a coordinate column")
    label = None
    if label_column is not None:
        if isinstance(label_column, bool) or not isinstance(label_column, int | str):
            raise InputError(f"label_column must be a column index or name, got {label_column!r}")
        if isinstance(label_column, int):
            label = label_column + n if label_column < 0 else label_column
            if not 0 <= label < n:
                raise InputError(
                    f"label_column={label_column} is out of range: the file has {n} columns "
                    f"(0 to {n - 1})"
                )
        else:
            if label_column.lower() not in names:
                raise InputError(
                    f"label_column={label_column!r} is not a column of this file, which has "
                    f"no header; columns are {names}; pass an index or one of these names"
                )
            label = names.index(label_column.lower())
        if label < 3:
            raise InputError(
                f"label_column={label_column!r} is the {names[label]} coordinate column; "
                "choose another column for the labels"
            )

    def colour_like(cols: tuple[int, int, int]) -> bool:
        if label in cols or max(cols) >= n:
            return False
        if not all(_UINT.fullmatch(lay.first_tokens[i]) for i in cols):
            return False
        block = data[:, list(cols)]
        return bool(((block >= 0) & (block <= 255) & (block == np.round(block))).all())

    rgb: tuple[int, int, int] | None = None
    if is_pts and n == 7 and colour_like((4, 5, 6)):
        rgb = (4, 5, 6)
        names[3] = "intensity"
    elif n >= 6 and colour_like((3, 4, 5)):
        rgb = (3, 4, 5)
    used = {0, 1, 2, *(rgb or ()), *(() if label is None else (label,))}
    roles = Roles(
        xyz=(0, 1, 2),
        rgb=rgb,
        label=label,
        label_explicit=label is not None,
        fields=[i for i in range(n) if i not in used],
    )
    return names, roles, rgb is not None


def _text_suffix(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    return Path(name).suffix


def read_xyz(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read a delimited text point file (``.xyz .txt .csv .asc .pts``, optionally ``.gz``).

    Parameters
    ----------
    path : path-like
        The file; gzip compression is detected from its content.
    label_column : int or str, optional
        Column holding per-point integer labels: an index (0-based), a header name, or
        (without a header) ``"colN"``. With a header, a column named ``label``, ``class``,
        ``classification`` or ``scalar_label`` is used by default.

    Returns
    -------
    PointCloud
        ``meta`` holds ``source``, ``format`` (``"csv"`` for ``.csv``, else ``"xyz"``),
        ``delimiter``, ``columns``, ``header`` (bool), ``comments``, ``compressed`` and,
        when a comment such as ``# units: mm`` gives them, ``units``.

    Notes
    -----
    * **Delimiter**: ``;`` if the first data line has one, else ``,`` if it has one, else
      any whitespace.
    * **Header**: the first non-comment line is a header of column names when none of its
      values is a number; a comment line right before the data that names as many columns as there
      are, including x, y and z (CloudCompare's ``//X,Y,Z,R,G,B``), is one too. Names map
      like PLY properties: ``x y z`` (any case), ``red green blue`` or ``r g b`` -> rgb,
      ``nx ny nz`` -> normals, ``label``/``class``/``classification`` -> labels, others
      -> ``fields`` by name.
    * **No header**: columns 0-2 are x, y, z. If there are at least 6 columns and
      columns 3-5 are whole numbers in 0..255 on every line (and written without a
      decimal point on the first data line), they are taken as rgb. For ``.pts`` files with
      7 columns (Leica: x y z intensity r g b) columns 4-6 are tested first and column 3
      is the field ``intensity``. Remaining columns become fields ``col3``, ``col4``...
    * A first line holding a single integer (the point count of ``.pts`` files) is
      skipped and kept as ``meta["declared_count"]``.

    Raises
    ------
    MicrotopoIOError
        The file is missing or unreadable.
    FileFormatError
        Fewer than 3 columns, lines with differing column counts, non-numeric values
        (the message gives the line number), binary or corrupt gzip data.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "scan.xyz"
    ...     _ = path.write_text("# units: mm\\n0 0 1 255 0 0\\n1 0 2 0 255 0\\n")
    ...     cloud = read_xyz(path)
    >>> cloud.xyz[:, 2], cloud.rgb[0], cloud.units
    (array([1., 2.]), array([255,   0,   0], dtype=uint8), 'mm')
    """
    p = check_readable(path)
    source = str(p)
    suffix = _text_suffix(p)
    try:
        compressed = is_gzip(p)
        with open_text(p) as f:
            lay = _scan(f, source)
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise _fail(source, f"the gzip data is corrupt or truncated ({exc})") from None
    except OSError as exc:
        raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    if lay.ncols and lay.ncols < 3:
        raise _fail(
            source,
            f"line {lay.first_line} has {lay.ncols} value(s); a point file needs at least "
            "3 columns (x y z)",
        )
    if lay.ncols:
        try:
            data = _loadtxt(p, lay, source)
        except OSError as exc:
            raise MicrotopoIOError(f"cannot read {p}: {exc}") from exc
    else:
        ncols = len(lay.names) if lay.names else 3
        data = np.zeros((0, ncols))
        lay.ncols = ncols
        lay.first_tokens = ["0"] * ncols
    rgb_guess = False
    if lay.names is not None:
        names = list(lay.names)
        roles = assign_roles(names, label_column=label_column, what="header", source=source)
    else:
        names, roles, rgb_guess = _headerless_roles(lay, data, label_column, suffix == ".pts")
    meta: dict[str, Any] = {
        "source": source,
        "format": "csv" if suffix == ".csv" else "xyz",
        "delimiter": lay.delimiter or "whitespace",
        "columns": names,
        "header": lay.names is not None,
        "comments": lay.comments,
        "compressed": compressed,
    }
    if lay.names is None:
        meta["rgb_from_columns_3_to_5"] = rgb_guess
    if lay.declared_count is not None:
        meta["declared_count"] = lay.declared_count
    units = units_from_comments(lay.comments)
    columns = [data[:, j] for j in range(data.shape[1])]
    return build_cloud(names, columns, roles, meta=meta, units=units, text_colours=True)


def _parse_lines(lines: list[str], lay: _Layout, source: str, first: int) -> NDArray[np.float64]:
    """The numbers of a block of data lines (``first``: file line number of the first)."""
    last: Exception | None = None
    for comments in ("#", ["#", "//"]):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(
                    lines, dtype=np.float64, comments=comments, delimiter=lay.delimiter, ndmin=2
                )
            if data.shape[0] and data.shape[1] != lay.ncols:
                raise ValueError(f"found {data.shape[1]} columns")
            return data if data.shape[0] else np.zeros((0, lay.ncols))
        except (ValueError, TypeError, OverflowError) as exc:
            last = exc
    found = _bad_line(((first + k, raw) for k, raw in enumerate(lines)), lay, source)
    raise found or _fail(source, f"could not parse the data: {last}")


def iter_xyz(
    path: str | os.PathLike[str],
    *,
    chunk_size: int = 1_000_000,
    label_column: LabelColumn = None,
) -> Iterator[PointCloud]:
    """Read a delimited text point file in chunks of at most ``chunk_size`` lines.

    The lines are streamed (gzip too) and parsed a chunk at a time, so the memory used
    does not depend on the file's size. The first chunk decides what :func:`read_xyz`
    decides from the whole file (which columns are colours when there is no header, how
    colours become 8 bits, whether a ``label`` column holds labels); a later chunk that
    contradicts it raises FileFormatError (use :func:`read_xyz`, or a larger chunk). So
    the chunks, concatenated, equal :func:`read_xyz` of the file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "scan.xyz"
    ...     _ = path.write_text("x y z\\n" + "".join(f"{i} 0 1\\n" for i in range(5)))
    ...     print([c.xyz[:, 0].tolist() for c in iter_xyz(path, chunk_size=2)])
    [[0.0, 1.0], [2.0, 3.0], [4.0]]
    """
    if int(chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    p = check_readable(path)
    return _xyz_chunks(p, int(chunk_size), label_column)


def _xyz_chunks(p: Path, chunk_size: int, label_column: LabelColumn) -> Iterator[PointCloud]:
    source = str(p)
    suffix = _text_suffix(p)
    try:
        compressed = is_gzip(p)
        with open_text(p) as f:
            lay = _scan(f, source)
        if lay.ncols and lay.ncols < 3:
            raise _fail(
                source,
                f"line {lay.first_line} has {lay.ncols} value(s); a point file needs at least "
                "3 columns (x y z)",
            )
        if not lay.ncols:
            yield read_xyz(p, label_column=label_column)
            return
        meta: dict[str, Any] = {
            "source": source,
            "format": "csv" if suffix == ".csv" else "xyz",
            "delimiter": lay.delimiter or "whitespace",
            "header": lay.names is not None,
            "comments": lay.comments,
            "compressed": compressed,
        }
        if lay.declared_count is not None:
            meta["declared_count"] = lay.declared_count
        units = units_from_comments(lay.comments)
        roles: Roles | None = None
        names: list[str] = []
        mode = None
        label_ok: bool | None = None
        with open_text(p) as f:
            for _ in range(lay.skiprows):
                f.readline(LINE_LIMIT)
            line_no = lay.skiprows + 1
            while True:
                lines = list(itertools.islice(f, chunk_size))
                if not lines and roles is not None:
                    return
                data = _parse_lines(lines, lay, source, line_no)
                line_no += len(lines)
                columns = [data[:, j] for j in range(data.shape[1])]
                if roles is None:
                    if lay.names is not None:
                        names = list(lay.names)
                        roles = assign_roles(
                            names, label_column=label_column, what="header", source=source
                        )
                        rgb_guess = False
                    else:
                        names, roles, rgb_guess = _headerless_roles(
                            lay, data, label_column, suffix == ".pts"
                        )
                        meta["rgb_from_columns_3_to_5"] = rgb_guess
                    meta["columns"] = names
                    if roles.label is not None:
                        label_ok = (
                            _labels_from(
                                columns[roles.label],
                                names[roles.label],
                                explicit=roles.label_explicit,
                            )
                            is not None
                        )
                    if roles.rgb is not None:
                        mode = rgb_mode_of(_rgb_from([columns[i] for i in roles.rgb], True))
                else:
                    _check_chunk(lay, data, roles, names, label_ok, line_no - len(lines), source)
                chunk_roles = roles
                if roles.label is not None and not label_ok:
                    chunk_roles = Roles(
                        xyz=roles.xyz,
                        rgb=roles.rgb,
                        normals=roles.normals,
                        fields=sorted([*roles.fields, roles.label]),
                    )
                yield build_cloud(
                    names,
                    columns,
                    chunk_roles,
                    meta=meta,
                    units=units,
                    text_colours=True,
                    rgb_mode=mode,
                )
                if len(lines) < chunk_size:
                    return
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise _fail(source, f"the gzip data is corrupt or truncated ({exc})") from None


def _check_chunk(
    lay: _Layout,
    data: NDArray[np.float64],
    roles: Roles,
    names: list[str],
    label_ok: bool | None,
    first: int,
    source: str,
) -> None:
    """Fail if a later chunk contradicts what the first one decided."""
    if lay.names is None and roles.rgb is not None and data.shape[0]:
        block = data[:, list(roles.rgb)]
        if not bool(((block >= 0) & (block <= 255) & (block == np.round(block))).all()):
            raise _fail(
                source,
                f"columns 4-6 were taken as colours from the first chunk, but the chunk "
                f"starting at line {first} holds values that are not colours; add a header "
                "line naming the columns, or read the file whole",
            )
    if roles.label is not None and label_ok:
        name = names[roles.label]
        if roles.label_explicit:
            _labels_from(data[:, roles.label], name, explicit=True)  # raises on bad values
        elif _labels_from(data[:, roles.label], name, explicit=False) is None:
            raise _fail(
                source,
                f"column {name!r} held integer labels in the first chunk but the chunk "
                f"starting at line {first} holds other values; read the file whole",
            )


def write_xyz(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    delimiter: str | None = None,
    header: bool = True,
    overwrite: bool = False,
) -> Path:
    """Write a point cloud as delimited text, one point per line.

    Columns: ``x y z``, then ``red green blue`` (if rgb), ``nx ny nz`` (if normals),
    ``label`` (if labels), then every cloud field and every entry of ``fields`` (which
    replace cloud fields of the same name). Floats are written with their shortest exact
    representation, so reading the file back gives identical float64 values.

    Parameters
    ----------
    path : path-like
        Output file; a ``.gz`` suffix writes gzip (deterministic: no timestamp).
    cloud : PointCloud or array of shape (P, 3)
        The points.
    fields : mapping of str to array of shape (P,), optional
        Extra per-point scalar columns.
    delimiter : str, optional
        Default ``","`` for ``.csv`` files, otherwise a space.
    header : bool
        Write a first line of column names (read back by :func:`read_xyz`).
    overwrite : bool
        Replace an existing file (otherwise MicrotopoIOError).

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> cloud = PointCloud([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]], labels=[0, 1])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_xyz(pathlib.Path(tmp) / "pts.csv", cloud)
    ...     print(out.read_text(), end="")
    x,y,z,label
    0.1,0.2,0.3,0
    1.0,2.0,3.0,1
    """
    pc = as_cloud(cloud)
    p = Path(path)
    if delimiter is None:
        delimiter = "," if _text_suffix(p) == ".csv" else " "
    if delimiter not in (" ", "\t", ",", ";"):
        raise InputError(f"delimiter must be ' ', '\\t', ',' or ';', got {delimiter!r}")
    columns = writer_columns(pc, fields)
    compress = p.name.lower().endswith(".gz")
    with atomic_file(p, overwrite=overwrite) as tmp, open(tmp, "wb") as raw:
        out: IO[bytes] | gzip.GzipFile = raw
        if compress:
            out = gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0)
        try:
            if header:
                out.write((delimiter.join(c.name for c in columns) + "\n").encode("utf-8"))
            for chunk in format_text_rows([c.values for c in columns], delimiter):
                out.write(chunk.encode("ascii"))
        finally:
            if compress:
                out.close()
    return p


def write_csv(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    header: bool = True,
    overwrite: bool = False,
) -> Path:
    """Write a comma-separated point file; same as ``write_xyz(..., delimiter=",")``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_csv(pathlib.Path(tmp) / "pts.txt", [[1.5, 2.0, 3.0]])
    ...     print(out.read_text(), end="")
    x,y,z
    1.5,2.0,3.0
    """
    return write_xyz(path, cloud, fields=fields, delimiter=",", header=header, overwrite=overwrite)
