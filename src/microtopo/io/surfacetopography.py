"""Instrument height-map formats (X3P, SUR, PLU, AL3D, DATX, SDF, MNT, FRT, ...) read by
SurfaceTopography (``pip install 'microtopo[metrology]'``).

Why SurfaceTopography and not surfalize (both on the package index): it reads 19 of the
20 real instrument files of ``metrology-surfacetopography`` (surfalize 7: no DI, FRT, MNT,
MI, NID, IBW, STP, TIFF, and it fails on the OPD file), its licence is MIT (surfalize's is
the GPL-3, which a BSD-licensed library should not depend on), and it reports masked
(non-measured) pixels, physical sizes and units per channel (see ``DESIGN.md``).

The heights are returned in the file's own length unit with row 0 at the top (largest
y): SurfaceTopography's ``heights()[ix, iy]`` is transposed and flipped into image order.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np

from .._atomic import check_readable
from .._units import normalise_unit
from ..errors import FileFormatError, InputError, MissingDependencyError
from ..types import HeightMap
from .heightmap import resample_square

__all__ = ["FORMATS", "read_instrument_file", "read_surfacetopography", "read_text_matrix"]

#: microtopo format name -> (suffixes, SurfaceTopography format name, description).
FORMATS: dict[str, tuple[tuple[str, ...], str, str]] = {
    "x3p": ((".x3p",), "x3p", "ISO 25178-72 XML 3D surface profile"),
    "sur": ((".sur",), "sur", "Digital Surf SUR"),
    "plu": ((".plu",), "plu", "Sensofar PLu confocal/interferometer"),
    "plux": ((".plux",), "plux", "Sensofar PLUX"),
    "al3d": ((".al3d",), "al3d", "Alicona AL3D focus variation"),
    "datx": ((".datx",), "datx", "Zygo DATX"),
    "metropro": ((".dat",), "metropro", "Zygo MetroPro DAT"),
    "sdf": ((".sdf",), "sdf", "ISO 25178-71 surface data file"),
    "mnt": ((".mnt",), "mnt", "Digital Surf Mountains document"),
    "frt": ((".frt",), "frt", "FRT MicroProf"),
    "opd": ((".opd",), "opd", "Wyko/Bruker OPD"),
    "opdx": ((".opdx",), "opdx", "Bruker Dektak OPDx"),
    "vk": ((".vk3", ".vk4", ".vk6", ".vk7"), "vk", "Keyence VK"),
    "lext": ((".lext",), "lext", "Olympus LEXT"),
    "oir": ((".oir",), "oir", "Olympus OIR"),
    "zon": ((".zon",), "zon", "Keyence ZON"),
    "os3d": ((".os3d",), "os3d", "Olympus OS3D"),
    "nms": ((".nms",), "nms", "NanoFocus NMS"),
    "gwy": ((".gwy",), "gwy", "Gwyddion"),
    "di": ((".di", ".spm"), "di", "Bruker/Veeco Nanoscope AFM"),
    "ibw": ((".ibw",), "ibw", "Igor binary wave (Asylum AFM)"),
    "mi": ((".mi",), "mi", "Molecular Imaging AFM"),
    "nid": ((".nid",), "ezd", "Nanosurf AFM"),
    "wsxm": ((".stp",), "wsxm", "WSxM STM/AFM"),
    "mdt": ((".mdt",), "mdt", "NT-MDT AFM"),
    "tmd": ((".tmd",), "tmd", "GelSight TMD"),
}
#: Largest relative difference of the two pixel sides still taken as a square pixel (their
#: mean is used: a lateral error of at most 0.05 %); beyond it the map is resampled
#: (:func:`microtopo.io.heightmap.resample_square`).
SQUARE_TOLERANCE = 1e-3
INSTALL = "pip install 'microtopo[metrology]'"


def _open(what: Any, st_format: str | None, source: str) -> Any:
    """SurfaceTopography's reader of ``what`` (a path, or a text stream)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NuMPI warns about mpi4py on import
            from SurfaceTopography import open_topography
    except ImportError as exc:
        raise MissingDependencyError(
            f"reading {source} needs SurfaceTopography: {INSTALL}"
        ) from exc
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return open_topography(what, format=st_format)
    except (MemoryError, OSError):
        raise
    except Exception as exc:  # SurfaceTopography raises many types on unreadable files
        raise _unreadable(source, st_format, exc) from None


def _unreadable(source: str, st_format: str | None, exc: Exception) -> FileFormatError:
    return FileFormatError(
        f"{source}: SurfaceTopography cannot read it as {st_format or 'a height map'} "
        f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
    )


def _channel(reader: Any, channel: Any, source: str) -> Any:
    channels = list(reader.channels)
    if channel is None:
        return reader.default_channel
    names = [str(c.name) for c in channels]
    if isinstance(channel, int) or str(channel).isdigit():
        k = int(channel)
        if not 0 <= k < len(channels):
            raise InputError(f"{source}: no channel {k}; channels: {names}")
        return channels[k]
    if str(channel) not in names:
        raise InputError(f"{source}: no channel {channel!r}; channels: {names}")
    return channels[names.index(str(channel))]


def read_instrument_file(
    path: str | os.PathLike[str],
    *,
    st_format: str | None = None,
    pixel_size: float | None = None,
    channel: Any = None,
) -> HeightMap:
    """Read an instrument height map with SurfaceTopography (format ``st_format`` or
    detected from the content).

    Parameters
    ----------
    path : path-like
    st_format : str, optional
        SurfaceTopography's name of the format (``"x3p"``); detected when None.
    pixel_size : float, optional
        Replaces the file's pixel size (same unit as the heights).
    channel : int or str, optional
        Channel index or name (default: the file's default channel, usually the heights).

    Returns
    -------
    HeightMap
        ``meta``: ``source``, ``format``, ``channel``, ``channels``, ``instrument``,
        ``reader`` (SurfaceTopography and its version), ``physical_size``.
    """
    p = check_readable(path)
    return _height_map(_open(p, st_format, str(p)), str(p), pixel_size, channel, st_format)


def read_text_matrix(
    path: str | os.PathLike[str], *, pixel_size: float | None = None, channel: Any = None
) -> HeightMap:
    """Read a text height matrix (one row of heights per line, optionally under a header
    such as MountainsMap's and Gwyddion's ``h=``, ``w=``, ``pixel size=``; gzipped too)
    with SurfaceTopography's ASC reader.

    Gzip is decompressed first, within the memory budget of a whole text read (counted as
    it expands: :func:`microtopo.io.xyz.open_text`). A matrix without a pixel size in its
    header needs ``pixel_size``. The lines are rows of increasing y, as SurfaceTopography
    reads them: the first line is the bottom row of the image.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "map.txt"
    >>> _ = path.write_text("\\n".join(" ".join(str(r + c) for c in range(20)) for r in range(3)))
    >>> read_text_matrix(path, pixel_size=0.5).shape
    (3, 20)
    """
    from .xyz import is_gzip, open_text

    p = check_readable(path)
    source = str(p)
    what: Any = p
    if is_gzip(p):
        import gzip
        import io
        import zlib

        try:
            with open_text(p, whole=True) as f:
                what = io.StringIO(f.read())
        except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
            raise FileFormatError(
                f"{source}: the gzip data is corrupt or truncated ({exc})"
            ) from None
    return _height_map(_open(what, "asc", source), source, pixel_size, channel, "asc")


def _height_map(
    reader: Any, source: str, pixel_size: float | None, channel: Any, fmt: str | None = None
) -> HeightMap:
    """The height map of a SurfaceTopography reader's channel, in image order."""
    ch = _channel(reader, channel, source)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sizes = None
        if ch.physical_sizes is None:
            if fmt != "asc" and pixel_size is None:
                # an instrument file records its pixel size: one without may not be one
                raise _unreadable(
                    source,
                    fmt,
                    ValueError("it gives no pixel size; if it is a height map, add --pixel-size P"),
                )
            if pixel_size is None:
                raise InputError(
                    f"{source}: the file does not say its pixel size; give it: microtopo "
                    "extract FILE --pixel-size P (Python: pixel_size=P), in the unit of the "
                    "heights"
                )
            sizes = tuple(float(n) * float(pixel_size) for n in ch.nb_grid_pts)
        try:
            topo = ch.topography(physical_sizes=sizes) if sizes is not None else ch.topography()
        except (MemoryError, OSError):
            raise
        except Exception as exc:  # a text file taken for an ASC map with no pixel size...
            raise _unreadable(source, fmt, exc) from None
        if topo.dim != 2:
            raise FileFormatError(f"{source}: channel {ch.name!r} is a line scan, not a height map")
        if not topo.is_uniform:
            raise FileFormatError(f"{source}: channel {ch.name!r} is not on a regular grid")
        h = topo.heights()
        nx, ny = (int(n) for n in topo.nb_grid_pts)
        sx, sy = (float(s) for s in topo.physical_sizes)
        unit = topo.unit
        info = dict(topo.info)
    heights = np.ma.filled(np.ma.asarray(h, dtype=np.float64), np.nan)
    image = np.ascontiguousarray(heights.T[::-1])  # heights[ix, iy] -> rows from the top
    dx, dy = sx / nx, sy / ny
    instrument = info.get("instrument", {})
    import SurfaceTopography

    meta: dict[str, Any] = {
        "source": source,
        "format": fmt or str(reader.format()),
        "channel": str(ch.name),
        "channels": [str(c.name) for c in reader.channels],
        "instrument": instrument.get("name") if isinstance(instrument, dict) else None,
        "reader": f"SurfaceTopography {SurfaceTopography.__version__}",
        "physical_size": [sx, sy],
    }
    if pixel_size is not None:
        size = float(pixel_size)
    elif abs(dx - dy) <= SQUARE_TOLERANCE * max(dx, dy):
        size = 0.5 * (dx + dy)
    else:
        image, size, meta["resampled"] = resample_square(image, dx, dy, source=source)
    units = normalise_unit(str(unit)) if unit else None
    return HeightMap(image, size, units=units, meta=meta)


def read_surfacetopography(
    path: str | os.PathLike[str], *, pixel_size: float | None = None, channel: Any = None
) -> HeightMap:
    """Height-map reader of the registry for the instrument formats of :data:`FORMATS`
    (the format is detected from the content, so a misnamed file is still read right)."""
    return read_instrument_file(path, pixel_size=pixel_size, channel=channel)
