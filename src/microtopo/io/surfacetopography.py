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

from ..errors import FileFormatError, InputError, MissingDependencyError
from ..types import HeightMap
from ._common import check_readable, normalise_unit

__all__ = ["FORMATS", "read_instrument_file", "read_surfacetopography"]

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
#: mean is used: a lateral error of at most 0.05 %).
SQUARE_TOLERANCE = 1e-3
INSTALL = "pip install 'microtopo[metrology]'"


def _open(path: os.PathLike[str], st_format: str | None) -> Any:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NuMPI warns about mpi4py on import
            from SurfaceTopography import open_topography
    except ImportError as exc:
        raise MissingDependencyError(
            f"reading {os.fspath(path)} needs SurfaceTopography: {INSTALL}"
        ) from exc
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return open_topography(os.fspath(path), format=st_format)
    except (MemoryError, OSError):
        raise
    except Exception as exc:  # SurfaceTopography raises many types on unreadable files
        raise _unreadable(path, st_format, exc) from None


def _unreadable(path: os.PathLike[str], st_format: str | None, exc: Exception) -> FileFormatError:
    return FileFormatError(
        f"{os.fspath(path)}: SurfaceTopography cannot read it as {st_format or 'a height map'} "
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
    source = str(p)
    reader = _open(p, st_format)
    ch = _channel(reader, channel, source)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            topo = ch.topography()
        except (MemoryError, OSError):
            raise
        except Exception as exc:  # a text file taken for an ASC map with no pixel size...
            raise _unreadable(p, st_format, exc) from None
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
    dx, dy = sx / nx, sy / ny
    if pixel_size is None and abs(dx - dy) > SQUARE_TOLERANCE * max(dx, dy):
        raise FileFormatError(
            f"{source}: the pixels are not square ({dx:.6g} x {dy:.6g} {unit}); microtopo "
            "needs square pixels: resample the map first (e.g. in Gwyddion or MountainsMap), "
            "or give --pixel-size to take them as square"
        )
    size = float(pixel_size) if pixel_size is not None else 0.5 * (dx + dy)
    instrument = info.get("instrument", {})
    import SurfaceTopography

    meta = {
        "source": source,
        "format": str(reader.format()),
        "channel": str(ch.name),
        "channels": [str(c.name) for c in reader.channels],
        "instrument": instrument.get("name") if isinstance(instrument, dict) else None,
        "reader": f"SurfaceTopography {SurfaceTopography.__version__}",
        "physical_size": [sx, sy],
    }
    image = np.ascontiguousarray(heights.T[::-1])  # heights[ix, iy] -> rows from the top
    return HeightMap(image, size, units=normalise_unit(str(unit)) if unit else None, meta=meta)


def read_surfacetopography(
    path: str | os.PathLike[str], *, pixel_size: float | None = None, channel: Any = None
) -> HeightMap:
    """Height-map reader of the registry for the instrument formats of :data:`FORMATS`
    (the format is detected from the content, so a misnamed file is still read right)."""
    return read_instrument_file(path, pixel_size=pixel_size, channel=channel)
