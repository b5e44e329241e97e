"""The one registry of point-cloud file formats, and the dispatching ``read_points`` /
``write_points``.

A format maps a name to its file suffixes and to a reader and/or writer. Readers and
writers may be given as ``"module:function"`` strings so that a format with an optional
dependency (LAS/LAZ, E57...) costs nothing until it is used; the module raises
:class:`~microtopo.errors.MissingDependencyError` itself when its dependency is missing.

Reader protocol: ``reader(path, *, label_column=None) -> PointCloud``.
Writer protocol: ``writer(path, cloud, *, fields=None, overwrite=False) -> Path``.
Chunk reader protocol: ``chunks(path, *, chunk_size, label_column=None) -> Iterator[PointCloud]``
(formats without one are read whole by :func:`iter_points` and cut into chunks).
Height-map reader protocol: ``height_map(path, *, pixel_size=None, channel=None) -> HeightMap``
(instrument formats such as X3P hold only height maps; NPY/NPZ hold either: a 2D array is
read as a height map when a pixel size is given). :func:`read_surface` reads either kind.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from .._atomic import check_readable, io_error
from ..errors import FileFormatError, InputError, MicrotopoError, ResourceError
from ..types import HeightMap, PointCloud
from ._common import LabelColumn, check_read_memory

__all__ = [
    "PointFormat",
    "format_for_path",
    "get_format",
    "iter_points",
    "read_height_map",
    "read_points",
    "read_surface",
    "register_format",
    "supported_formats",
    "unregister_format",
    "write_points",
]

Reader = Callable[..., PointCloud]
Writer = Callable[..., Path]
ChunkReader = Callable[..., Iterator[PointCloud]]
HeightMapReader = Callable[..., HeightMap]


@dataclass(frozen=True)
class PointFormat:
    """A registered point-cloud file format.

    Attributes
    ----------
    name : str
        Short name, as passed to ``format=`` (``"ply"``).
    suffixes : tuple of str
        Lower-case suffixes with the dot (``(".ply",)``).
    reader, writer : callable or "module:function" string or None
        See the module docstring for the protocols.
    gzip : bool
        Whether ``<suffix>.gz`` files are accepted too.
    description : str
        One line for help texts.
    chunks : callable or "module:function" string or None
        Chunked reader (see the module docstring), used by :func:`iter_points`.
    height_map : callable or "module:function" string or None
        Height-map reader (see the module docstring), used by :func:`read_height_map`.
    """

    name: str
    suffixes: tuple[str, ...]
    reader: Reader | str | None = None
    writer: Writer | str | None = None
    gzip: bool = False
    description: str = ""
    chunks: ChunkReader | str | None = None
    height_map: HeightMapReader | str | None = None

    def _resolve(self, target: Callable[..., Any] | str) -> Callable[..., Any]:
        if callable(target):
            return target
        module, _, attr = target.partition(":")
        return cast(Callable[..., Any], getattr(importlib.import_module(module), attr))

    def get_reader(self) -> Reader:
        """The reader function (imported on first use)."""
        if self.reader is None and self.height_map is not None:
            raise FileFormatError(
                f"{self.name!r} files are height maps, not point clouds; read them with "
                "read_height_map() or read_surface() (microtopo extract and info do)"
            )
        if self.reader is None:
            raise FileFormatError(
                f"format {self.name!r} can be written but not read; readable formats: "
                f"{', '.join(n for n, f in _FORMATS.items() if f.reader is not None)}"
            )
        return cast(Reader, self._resolve(self.reader))

    def get_writer(self) -> Writer:
        """The writer function (imported on first use)."""
        if self.writer is None:
            raise FileFormatError(
                f"format {self.name!r} can be read but not written; writable suffixes: "
                f"{', '.join(_suffix_list(writable=True))}"
            )
        return cast(Writer, self._resolve(self.writer))

    def get_height_map_reader(self) -> HeightMapReader:
        """The height-map reader (imported on first use)."""
        if self.height_map is None:
            raise FileFormatError(
                f"{self.name!r} files are point clouds, not height maps; formats that hold "
                f"height maps: {', '.join(n for n, f in _FORMATS.items() if f.height_map)}"
            )
        return cast(HeightMapReader, self._resolve(self.height_map))

    def get_chunk_reader(self) -> ChunkReader | None:
        """The chunked reader (imported on first use), or None."""
        return None if self.chunks is None else cast(ChunkReader, self._resolve(self.chunks))


_FORMATS: dict[str, PointFormat] = {}


def register_format(
    name: str,
    *,
    suffixes: tuple[str, ...] | list[str],
    reader: Reader | str | None = None,
    writer: Writer | str | None = None,
    gzip: bool = False,
    description: str = "",
    replace: bool = False,
    chunks: ChunkReader | str | None = None,
    height_map: HeightMapReader | str | None = None,
) -> PointFormat:
    """Register a point-cloud format so that :func:`read_points` / :func:`write_points` use it.

    Parameters
    ----------
    name : str
        Format name (``format=`` value), case-insensitive.
    suffixes : sequence of str
        File suffixes, e.g. ``[".las"]``; a suffix may belong to one format only.
    reader, writer : callable or "module:function", optional
        ``reader(path, *, label_column=None) -> PointCloud`` and
        ``writer(path, cloud, *, fields=None, overwrite=False) -> Path``.
    gzip : bool
        Also accept ``<suffix>.gz`` (the reader must handle gzip content).
    description : str
        One line for help texts.
    replace : bool
        Replace an existing registration of ``name`` (and take over its suffixes).
    chunks : callable or "module:function", optional
        ``chunks(path, *, chunk_size, label_column=None) -> Iterator[PointCloud]``.
    height_map : callable or "module:function", optional
        ``height_map(path, *, pixel_size=None, channel=None) -> HeightMap``.

    Returns
    -------
    PointFormat

    Examples
    --------
    >>> fmt = register_format("demo", suffixes=[".demo"], reader="microtopo.io.xyz:read_xyz")
    >>> format_for_path("scan.DEMO").name
    'demo'
    >>> _ = unregister_format("demo")
    """
    key = name.lower()
    sfx = tuple(s.lower() if s.startswith(".") else "." + s.lower() for s in suffixes)
    if not sfx:
        raise ValueError("a format needs at least one suffix")
    if key in _FORMATS and not replace:
        raise ValueError(f"format {key!r} is already registered; pass replace=True")
    for other in _FORMATS.values():
        if other.name == key:
            continue
        clash = set(other.suffixes).intersection(sfx)
        if clash:
            raise ValueError(f"suffixes {sorted(clash)} already belong to format {other.name!r}")
    fmt = PointFormat(key, sfx, reader, writer, gzip, description, chunks, height_map)
    _FORMATS[key] = fmt
    return fmt


def unregister_format(name: str) -> PointFormat:
    """Remove a registered format (mainly for tests); returns it."""
    return _FORMATS.pop(name.lower())


def supported_formats() -> dict[str, PointFormat]:
    """The registered formats by name (a copy).

    Examples
    --------
    >>> {"ply", "xyz", "csv", "npy", "npz", "las", "laz", "pcd", "obj", "stl", "e57"} <= set(
    ...     supported_formats())
    True
    """
    return dict(_FORMATS)


def _suffix_list(*, writable: bool = False) -> list[str]:
    out: list[str] = []
    for fmt in _FORMATS.values():
        if (fmt.writer if writable else fmt.reader or fmt.height_map) is None:
            continue
        for s in fmt.suffixes:
            out.append(s)
            if fmt.gzip:
                out.append(s + ".gz")
    return out


def get_format(name: str) -> PointFormat:
    """The format called ``name`` (or having the suffix ``name``, e.g. ``"txt"``)."""
    key = name.lower().strip()
    if key in _FORMATS:
        return _FORMATS[key]
    dotted = key if key.startswith(".") else "." + key
    for fmt in _FORMATS.values():
        if dotted in fmt.suffixes:
            return fmt
    raise FileFormatError(f"unknown format {name!r}; known formats: {', '.join(_FORMATS)}")


def format_for_path(path: str | os.PathLike[str], *, writing: bool = False) -> PointFormat:
    """The format of ``path`` from its suffix (case-insensitive; ``.gz`` is looked through).

    Examples
    --------
    >>> format_for_path("scan.XYZ.gz").name, format_for_path("a.b.ply").name
    ('xyz', 'ply')
    """
    name = Path(path).name.lower()
    gz = name.endswith(".gz")
    base = name[:-3] if gz else name
    suffix = Path(base).suffix
    for fmt in _FORMATS.values():
        if suffix and suffix in fmt.suffixes and (fmt.gzip or not gz):
            return fmt
    action = "write" if writing else "read"
    shown = suffix + (".gz" if gz else "") if suffix else (".gz" if gz else "(none)")
    raise FileFormatError(
        f"cannot tell how to {action} {Path(path).name!r} from its suffix {shown!r}; "
        f"supported suffixes: {', '.join(_suffix_list(writable=writing))}; "
        f"pass format=... (one of {', '.join(_FORMATS)}) to choose the format explicitly"
    )


def read_points(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    label_column: LabelColumn = None,
) -> PointCloud:
    """Read a point cloud from any supported file.

    Parameters
    ----------
    path : path-like, or an Open3D / trimesh / laspy object
        The file (an object of those libraries is converted as
        :func:`~microtopo.as_cloud` does). Its format comes from the suffix
        (case-insensitive; ``.xyz.gz``, ``.csv.gz``... are gzipped text): ``.ply``;
        ``.xyz .txt .asc .pts .csv``; ``.npy``; ``.npz``; ``.las .laz``; ``.e57`` (needs
        pye57); ``.pcd``; meshes
        ``.obj .stl`` (and PLY with faces). See :func:`supported_formats`.
    format : str, optional
        Format name (``"ply"``, ``"xyz"``, ``"csv"``, ``"npy"``, ``"npz"``, ``"las"``,
        ``"laz"``, ``"e57"``, ``"pcd"``, ``"obj"``, ``"stl"``, or a suffix such as ``"txt"``)
        overriding the suffix.
    label_column : int or str, optional
        Which column/property holds per-point labels (see the format's reader).

    Returns
    -------
    PointCloud
        With ``meta["source"]`` (the path) and ``meta["format"]`` plus format details;
        ``faces`` for meshes.

    Raises
    ------
    MicrotopoIOError
        The file is missing, a folder, or unreadable.
    FileFormatError
        Unknown suffix or format, or a file that cannot be parsed.
    MissingDependencyError
        The format needs an optional package that is not installed (the message says
        which, and how to install it).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_points(pathlib.Path(tmp) / "scan.ply", PointCloud(np.eye(3)))
    ...     cloud = read_points(path)
    >>> cloud.n_points, cloud.meta["format"]
    (3, 'ply')
    """
    if not isinstance(path, str | os.PathLike):  # an Open3D, trimesh or laspy object
        from ..types import as_cloud

        return as_cloud(path)
    p = check_readable(path)
    fmt = get_format(format) if format is not None else format_for_path(p)
    reader = fmt.get_reader()
    check_read_memory(p, fmt.name)
    memory = (
        f"not enough memory to read {p} ({p.stat().st_size / 2**20:.0f} MiB on disk); "
        "use a machine with more memory or subsample the file first"
    )
    with _errors_as_microtopo("read", p, memory):
        return reader(p, label_column=label_column)


def read_height_map(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    pixel_size: float | None = None,
    channel: Any = None,
) -> HeightMap:
    """Read a height map: an instrument file (X3P, SUR, PLU, AL3D, DATX, SDF, MNT, FRT...,
    through SurfaceTopography: ``pip install 'microtopo[metrology]'``), a TIFF/GeoTIFF DEM,
    or a 2D ``.npy`` / ``.npz`` array.

    Parameters
    ----------
    path : path-like
    format : str, optional
        Format name or suffix overriding the file's suffix.
    pixel_size : float, optional
        Side of a pixel in the unit of the heights: needed for ``.npy`` and for a TIFF
        without a GeoTIFF pixel scale; replaces the file's own otherwise.
    channel : int or str, optional
        Channel (instrument files), page (TIFF) or array name (``.npz``).

    Returns
    -------
    HeightMap
        Row 0 at the top, NaN where nothing was measured.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "map.npy"
    ...     np.save(path, np.zeros((200, 296)))
    ...     hm = read_height_map(path, pixel_size=0.438)
    >>> hm.shape
    (200, 296)
    """
    p = check_readable(path)
    fmt = get_format(format) if format is not None else format_for_path(p)
    reader = fmt.get_height_map_reader()
    if pixel_size is not None and not (np.isfinite(pixel_size) and pixel_size > 0):
        raise InputError(f"pixel_size must be a finite length > 0, got {pixel_size!r}")
    memory = (
        f"not enough memory to read {p} ({p.stat().st_size / 2**20:.0f} MiB on disk); "
        "use a machine with more memory or crop the map first"
    )
    with _errors_as_microtopo("read", p, memory):
        return reader(p, pixel_size=pixel_size, channel=channel)


def read_surface(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    pixel_size: float | None = None,
    channel: Any = None,
    label_column: LabelColumn = None,
) -> PointCloud | HeightMap:
    """Read a point cloud or a height map, whichever the file holds.

    Instrument and TIFF files are height maps; NPY/NPZ and text files are read as height
    maps when ``pixel_size`` is given (or, for ``.npz``, when the archive has ``heights``
    and no ``xyz``; for text, when it is a height matrix: a matrix header or rows of more
    numbers than a point has, gzipped too), else as points; every other format as points
    (:func:`read_points`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "map.npy"
    ...     np.save(path, np.zeros((20, 30)))
    ...     kind = type(read_surface(path, pixel_size=1.0)).__name__
    >>> kind
    'HeightMap'
    """
    p = check_readable(path)
    fmt = get_format(format) if format is not None else format_for_path(p)
    if fmt.height_map is not None and (fmt.reader is None or pixel_size is not None):
        return read_height_map(p, format=fmt.name, pixel_size=pixel_size, channel=channel)
    if fmt.name == "npz" and fmt.height_map is not None and _npz_holds_heights(p):
        return read_height_map(p, format=fmt.name, channel=channel)
    if fmt.name == "xyz" and fmt.height_map is not None and _text_holds_heights(p):
        return read_height_map(p, format=fmt.name, channel=channel)
    if pixel_size is not None or channel is not None:
        raise InputError(
            f"{p.name}: pixel_size and channel apply to height maps; a {fmt.name!r} file "
            "holds points"
        )
    return read_points(p, format=fmt.name, label_column=label_column)


def _text_holds_heights(p: Path) -> bool:
    """Whether a text file holds a height matrix (:func:`microtopo.io.xyz.holds_height_matrix`)."""
    from .xyz import holds_height_matrix

    return holds_height_matrix(p)


def _npz_holds_heights(p: Path) -> bool:
    """Whether an ``.npz`` archive holds a height map (``heights`` and no points)."""
    import zipfile

    try:
        with zipfile.ZipFile(p) as zf:
            names = {n.removesuffix(".npy").lower() for n in zf.namelist()}
    except (OSError, zipfile.BadZipFile):
        return False
    return "heights" in names and not names & {"xyz", "points", "vertices"}


def iter_points(
    path: str | os.PathLike[str],
    *,
    chunk_size: int = 1_000_000,
    format: str | None = None,
    label_column: LabelColumn = None,
) -> Iterator[PointCloud]:
    """Read a point cloud in chunks of at most ``chunk_size`` points.

    LAS/LAZ (laspy's chunk iterator), binary PLY (slices of a memory map of the vertex
    block) and delimited text (streamed lines, gzip too) are read chunk by chunk, so a
    file larger than memory can be processed. Other formats are read whole and cut into
    chunks. Concatenating the chunks gives exactly :func:`read_points` of the file (the
    first chunk decides how colours map to 8 bits and which columns are colours or labels;
    a later chunk that contradicts it raises FileFormatError). Chunks never carry
    ``faces``: a mesh is read whole with :func:`read_points`.

    Parameters
    ----------
    path : path-like
    chunk_size : int
        Most points per chunk.
    format : str, optional
        Format name overriding the suffix.
    label_column : int or str, optional
        As for :func:`read_points`.

    Yields
    ------
    PointCloud

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from microtopo import PointCloud
    >>> cloud = PointCloud(np.random.default_rng(0).random((10, 3)))
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_points(pathlib.Path(tmp) / "scan.ply", cloud)
    ...     chunks = list(iter_points(path, chunk_size=4))
    >>> [len(c) for c in chunks]
    [4, 4, 2]
    >>> bool(np.array_equal(np.concatenate([c.xyz for c in chunks]), cloud.xyz))
    True
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer):
        raise InputError(f"chunk_size must be a whole number of points, got {chunk_size!r}")
    if chunk_size < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    p = check_readable(path)
    fmt = get_format(format) if format is not None else format_for_path(p)
    if fmt.reader is None:
        fmt.get_reader()  # raises: the format cannot be read
    return _iterate(p, fmt, int(chunk_size), label_column)


def _iterate(
    p: Path, fmt: PointFormat, chunk_size: int, label_column: LabelColumn
) -> Iterator[PointCloud]:
    memory = (
        f"not enough memory to read {p} in chunks of {chunk_size} points; use a smaller chunk_size"
    )
    with _errors_as_microtopo("read", p, memory):
        chunks = fmt.get_chunk_reader()
        if chunks is not None:
            yield from chunks(p, chunk_size=chunk_size, label_column=label_column)
            return
        cloud = read_points(p, format=fmt.name, label_column=label_column)
        if len(cloud) == 0:
            yield cloud.subset(np.arange(0))
        for start in range(0, len(cloud), chunk_size):
            yield cloud.subset(np.arange(start, min(start + chunk_size, len(cloud))))


@contextmanager
def _errors_as_microtopo(
    action: str, path: str | os.PathLike[str], memory: str | None = None
) -> Iterator[None]:
    """Let MicrotopoErrors through; an OSError becomes a one-line MicrotopoIOError, a
    MemoryError the ResourceError ``memory`` (when given)."""
    try:
        yield
    except MicrotopoError:
        raise
    except MemoryError as exc:
        if memory is None:
            raise
        raise ResourceError(memory) from exc
    except OSError as exc:
        raise io_error(action, path, exc) from exc


def write_points(
    path: str | os.PathLike[str],
    cloud: PointCloud | ArrayLike,
    *,
    fields: Mapping[str, ArrayLike] | None = None,
    format: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a point cloud, choosing the writer from the suffix (or ``format=``).

    Parameters
    ----------
    path : path-like
        Output file: ``.ply`` (binary little endian; with the faces of a mesh), ``.las`` /
        ``.laz`` (fields as extra-bytes dimensions), ``.npz``, ``.xyz .txt .asc .pts``
        (space-separated) or ``.csv`` (comma-separated), text optionally ``.gz``.
    cloud : PointCloud or array of shape (P, 3)
        The points.
    fields : mapping of str to array of shape (P,), optional
        Extra per-point scalar fields written after the cloud's own.
    format : str, optional
        Format name overriding the suffix.
    overwrite : bool
        Replace an existing file (otherwise MicrotopoIOError).

    Returns
    -------
    Path
        ``path``. Writing is atomic and byte-deterministic.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = write_points(pathlib.Path(tmp) / "pts.csv", np.zeros((2, 3)),
    ...                        fields={"depth": np.array([0.5, 1.5])})
    ...     print(out.read_text(), end="")
    x,y,z,depth
    0.0,0.0,0.0,0.5
    0.0,0.0,0.0,1.5
    """
    fmt = get_format(format) if format is not None else format_for_path(path, writing=True)
    writer = fmt.get_writer()
    with _errors_as_microtopo("write", path):
        return writer(path, cloud, fields=fields, overwrite=overwrite)


register_format(
    "ply",
    suffixes=(".ply",),
    reader="microtopo.io.ply:read_ply",
    writer="microtopo.io.ply:write_ply",
    chunks="microtopo.io.ply:iter_ply",
    description="Stanford PLY (ascii, binary little/big endian); points or triangle meshes",
)
register_format(
    "xyz",
    suffixes=(".xyz", ".txt", ".asc", ".pts"),
    reader="microtopo.io.xyz:read_xyz",
    writer="microtopo.io.xyz:write_xyz",
    chunks="microtopo.io.xyz:iter_xyz",
    gzip=True,
    height_map="microtopo.io.surfacetopography:read_text_matrix",
    description="whitespace/comma/semicolon-delimited text, one point per line, or a text "
    "height matrix (one row of heights per line)",
)
register_format(
    "csv",
    suffixes=(".csv",),
    reader="microtopo.io.xyz:read_xyz",
    writer="microtopo.io.xyz:write_csv",
    chunks="microtopo.io.xyz:iter_xyz",
    gzip=True,
    description="comma-separated text with a header line",
)
register_format(
    "npy",
    suffixes=(".npy",),
    reader="microtopo.io.numpy_formats:read_npy",
    height_map="microtopo.io.heightmap:read_npy_height_map",
    description="NumPy (N, 3+) array of points, or a 2D height map (with a pixel size)",
)
register_format(
    "npz",
    suffixes=(".npz",),
    reader="microtopo.io.numpy_formats:read_npz",
    writer="microtopo.io.numpy_formats:write_npz",
    height_map="microtopo.io.heightmap:read_npz_height_map",
    description="NumPy archive with xyz, rgb, labels, normals and fields, or heights",
)
register_format(
    "las",
    suffixes=(".las",),
    reader="microtopo.io.las:read_las",
    writer="microtopo.io.las:write_las",
    chunks="microtopo.io.las:iter_las",
    description="ASPRS LAS lidar points (laspy); fields as extra-bytes dimensions",
)
register_format(
    "laz",
    suffixes=(".laz",),
    reader="microtopo.io.las:read_las",
    writer="microtopo.io.las:write_laz",
    chunks="microtopo.io.las:iter_las",
    description="compressed LAS (laspy with lazrs)",
)
register_format(
    "e57",
    suffixes=(".e57",),
    reader="microtopo.io.e57:read_e57",
    description="ASTM E57 scans, merged with their poses (needs pye57: microtopo[e57])",
)
register_format(
    "pcd",
    suffixes=(".pcd",),
    reader="microtopo.io.pcd:read_pcd",
    description="PCL point cloud data (ascii, binary, binary_compressed)",
)
register_format(
    "obj",
    suffixes=(".obj",),
    reader="microtopo.io.obj:read_obj",
    description="Wavefront OBJ mesh (vertices and faces; polygons triangulated)",
)
register_format(
    "stl",
    suffixes=(".stl",),
    reader="microtopo.io.stl:read_stl",
    description="STL triangle mesh (binary or ascii; identical vertices merged)",
)
register_format(
    "tiff",
    suffixes=(".tif", ".tiff"),
    height_map="microtopo.io.heightmap:read_tiff_height_map",
    description="TIFF/GeoTIFF height map (DEM); pixel size from the GeoTIFF tags or given",
)


def _register_instrument_formats() -> None:
    from .surfacetopography import FORMATS

    for name, (suffixes, _, what) in FORMATS.items():
        register_format(
            name,
            suffixes=suffixes,
            height_map="microtopo.io.surfacetopography:read_surfacetopography",
            description=f"{what} height map (needs SurfaceTopography: microtopo[metrology])",
        )


_register_instrument_formats()
