"""8-bit renders of maps: colour maps, robust stretch, shaded relief.

Colour maps and stretches (documented in ``DESIGN.md``; NaN = transparent):

============== ============ =====================================================
map            colour map   stretch
============== ============ =====================================================
depth          ``cividis``  1st-99th percentile (deeper = brighter)
smoothed       ``cividis``  1st-99th percentile
topography     ``RdBu_r``   symmetric about 0 at the 99th percentile of abs(T);
                            red = valley (below the smoothed surface), blue = peak
valleys, peaks ``magma``    1st-99.5th percentile of the log map
count          ``gray``     0 to the 99th percentile
coverage       ``gray``     0 to 1
labels         ``viridis``  0 to 1 (yellow = the labelled class)
probability    ``magma``    0 to 1 (an engraving probability of ``classify``)
============== ============ =====================================================
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import IO, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "MULTIDIRECTIONAL",
    "PREVIEW_MAX_SIDE",
    "STYLES",
    "hillshade",
    "preview",
    "render",
    "render_indexed",
    "render_map",
    "write_hillshade_png",
    "write_map_png",
    "write_png",
]

#: Light azimuths (degrees clockwise from north, the image's up) of the multi-directional
#: hillshade: the four of gdaldem's ``-multidirectional`` (after Mark, 1992).
MULTIDIRECTIONAL = (225.0, 270.0, 315.0, 360.0)

#: name -> (colour map, stretch); stretch is "percentile", "symmetric", "count" or "unit".
STYLES: dict[str, tuple[str, str]] = {
    "depth": ("cividis", "percentile"),
    "smoothed": ("cividis", "percentile"),
    "topography": ("RdBu_r", "symmetric"),
    "valleys": ("magma", "percentile_high"),
    "peaks": ("magma", "percentile_high"),
    "valleys_raw": ("magma", "percentile_high"),
    "peaks_raw": ("magma", "percentile_high"),
    "valleys_smoothed": ("magma", "percentile_high"),
    "peaks_smoothed": ("magma", "percentile_high"),
    "count": ("gray", "count"),
    "coverage": ("gray", "unit"),
    "labels": ("viridis", "unit"),
    "probability": ("magma", "unit"),
    "hillshade": ("gray", "byte"),
}


#: Finite values the display limits are computed from at most (an even stride over the
#: map): percentiles of a 12 M-pixel map cost 0.3-0.7 s each, of this sample 0.01 s.
LIMITS_SAMPLE = 1 << 20
#: Longest side of a PNG render by default (``--preview-size``); larger maps are shown by
#: every k-th row and column, the TIFFs keep the full resolution. Encoding the PNGs of a
#: 12 M-pixel extraction at full size was the largest part of writing it (measured: ~4 s
#: of 6 on 2 cores); at 2048 px a quarter of that. ``--preview-size full`` for full size.
PREVIEW_MAX_SIDE = 2048


def limits_for(values: NDArray[Any], stretch: str) -> tuple[float, float]:
    """Display limits of ``values`` (finite ones) for a stretch of :data:`STYLES`.

    The percentiles are those of an evenly strided sample of at most
    :data:`LIMITS_SAMPLE` values (all of them for a smaller map), so the limits are
    deterministic and cheap on maps of any size.
    """
    flat = np.asarray(values).reshape(-1)
    flat = flat[:: max(1, flat.size // LIMITS_SAMPLE)]
    finite = flat[np.isfinite(flat)].astype(np.float64)
    if finite.size == 0:
        return (0.0, 1.0)
    if stretch == "symmetric":
        hi = float(np.percentile(np.abs(finite), 99))
        lo = -hi
    elif stretch == "count":
        lo, hi = 0.0, float(np.percentile(finite, 99))
    elif stretch == "unit":
        lo, hi = 0.0, 1.0
    elif stretch == "byte":  # values stored as 1-255 (0 = no data): palette index = value
        lo, hi = 1.0, 255.0
    elif stretch == "percentile_high":
        lo, hi = (float(x) for x in np.percentile(finite, [1, 99.5]))
    else:
        lo, hi = (float(x) for x in np.percentile(finite, [1, 99]))
    if not hi > lo:
        hi = lo + 1.0
    return lo, hi


def preview(values: NDArray[Any], max_side: int | None = PREVIEW_MAX_SIDE) -> NDArray[Any]:
    """Every k-th row and column of ``values`` with k the smallest step that brings the
    long side to at most ``max_side`` pixels (a view; the map itself when it fits or
    ``max_side`` is None)."""
    step = preview_step(values.shape[:2], max_side)
    return values if step == 1 else values[::step, ::step]


def preview_step(shape: tuple[int, ...], max_side: int | None = PREVIEW_MAX_SIDE) -> int:
    """The decimation step of :func:`preview` for a map of ``shape``."""
    if max_side is None:
        return 1
    return max(1, -(-max(shape[0], shape[1]) // int(max_side)))


def render(
    values: NDArray[Any], *, cmap: str = "gray", limits: tuple[float, float] | None = None
) -> NDArray[np.uint8]:
    """RGBA uint8 image of shape (M, N, 4) of a 2D map; NaN pixels are transparent.

    Examples
    --------
    >>> import numpy as np
    >>> render(np.array([[0.0, 1.0], [np.nan, 0.5]]), limits=(0, 1))[1, 0]
    array([0, 0, 0, 0], dtype=uint8)
    """
    index, palette = render_indexed(values, cmap=cmap, limits=limits)
    return palette[index]


#: Colour levels of a render: index 0 is "no data" (transparent), 1..255 the colour map.
_LEVELS = 255


def render_indexed(
    values: NDArray[Any], *, cmap: str = "gray", limits: tuple[float, float] | None = None
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A 2D map as palette indices and the palette: ``(index (M, N) uint8, RGBA (256, 4))``.

    Index 0 is transparent (NaN, no data); 1..255 sample ``cmap`` evenly between the
    ``limits`` (default: the 1st-99th percentiles), values outside are clipped. A palette
    PNG of this is a quarter of the bytes of the RGBA image and encodes about 4x faster,
    with the same 8-bit colour resolution (matplotlib's colour maps have 256 entries).

    Examples
    --------
    >>> import numpy as np
    >>> index, palette = render_indexed(np.array([[0.0, 1.0, np.nan]]), limits=(0, 1))
    >>> index.tolist(), palette[0].tolist(), palette[255].tolist()
    ([[1, 255, 0]], [0, 0, 0, 0], [255, 255, 255, 255])
    """
    arr = np.asarray(values)
    if not np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float64)
    lo, hi = limits if limits is not None else limits_for(arr, "percentile")
    with np.errstate(invalid="ignore", over="ignore"):
        scaled = (arr - lo) * ((_LEVELS - 1) / (hi - lo))
        np.clip(scaled, 0.0, _LEVELS - 1, out=scaled)
        scaled += 1.5  # the cast truncates: level round(x) + 1
        index = scaled.astype(np.uint8)  # NaN casts to garbage, set to 0 below
    index[~np.isfinite(arr)] = 0
    palette = np.zeros((256, 4), dtype=np.uint8)
    palette[1:] = colour_levels(cmap)
    return index, palette


def colour_levels(cmap: str) -> NDArray[np.uint8]:
    """The 255 RGBA levels (uint8) of the colour map ``cmap``, sampled evenly as
    matplotlib's ``colormaps[cmap](linspace(0, 1, 255), bytes=True)``.

    The colour maps of :data:`STYLES` are stored (``_palettes``, the same bytes, tested):
    a command writing previews then does not import matplotlib (0.2-0.4 s of its start).

    Examples
    --------
    >>> colour_levels("gray")[[0, -1]].tolist()
    [[0, 0, 0, 255], [255, 255, 255, 255]]
    """
    from ._palettes import RGB_HEX

    stored = RGB_HEX.get(cmap)
    if stored is None:
        import matplotlib

        return np.asarray(matplotlib.colormaps[cmap](np.linspace(0.0, 1.0, _LEVELS), bytes=True))
    levels = np.full((_LEVELS, 4), 255, dtype=np.uint8)
    levels[:, :3] = np.frombuffer(bytes.fromhex("".join(stored)), dtype=np.uint8).reshape(-1, 3)
    return levels


def render_map(name: str, values: NDArray[Any]) -> NDArray[np.uint8]:
    """Render a map by its name with the colour map and stretch of :data:`STYLES`."""
    cmap, stretch = STYLES.get(name, ("gray", "percentile"))
    return render(values, cmap=cmap, limits=limits_for(values, stretch))


def hillshade(
    height: ArrayLike,
    resolution: float,
    *,
    azimuths: Sequence[float] = MULTIDIRECTIONAL,
    altitude: float = 45.0,
    z_factor: float = 1.0,
    as_bytes: bool = False,
) -> NDArray[Any]:
    """Shaded relief in [0, 1] of a height map (up = +height, row 0 at the top, north up),
    NaN where empty.

    The slope is Horn's 3 x 3 gradient in true units (``resolution``: the pixel size in
    the height's unit, so slopes are right); a missing neighbour takes the value of the
    centre pixel, so a speckled map is not punched through (fill it first with
    :func:`fill_gaps` for clean slopes). The shade of one light is Lambert's
    ``cos(angle between the surface normal and the light)``, clipped at 0; with several
    ``azimuths`` each light is weighted by the squared component of the gradient along
    its direction (the oblique weighting of Mark, 1992, as gdaldem's
    ``-multidirectional`` does), so every slope is lit across rather than along. A flat
    pixel gets ``sin(altitude)``.

    Parameters
    ----------
    height : ndarray of shape (rows, cols)
        Heights (NaN where empty).
    resolution : float
        Pixel size, in the unit of the heights.
    azimuths : sequence of float
        Light directions, degrees clockwise from north (up the image); default the four
        of :data:`MULTIDIRECTIONAL`; ``(315,)`` is the classic single light.
    altitude : float
        Light elevation above the horizon, degrees.
    z_factor : float
        Vertical exaggeration (-1 shades a depth map as its height).
    as_bytes : bool
        Return the stored form of ``hillshade.tif`` instead: uint8 ``1 + 254 * shade``,
        0 = no data, as gdaldem writes it.

    Returns
    -------
    ndarray of float32 in [0, 1], NaN where empty (uint8 with ``as_bytes``)

    Examples
    --------
    >>> import numpy as np
    >>> flat = np.zeros((5, 5))
    >>> round(float(hillshade(flat, 1.0)[2, 2]), 4)  # sin(45 degrees)
    0.7071
    >>> east_up = np.tile(np.arange(5.0), (5, 1))  # 45 degrees up to the east
    >>> [round(float(hillshade(east_up, 1.0, azimuths=(a,))[2, 2]), 3) for a in (270, 90)]
    [1.0, 0.0]
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise InputError(f"resolution must be a finite length > 0, got {resolution}")
    if not 0.0 < altitude <= 90.0:
        raise InputError(f"altitude must be in (0, 90] degrees, got {altitude}")
    if not azimuths:
        raise InputError("give at least one light azimuth")
    from .._jit import in_bands
    from . import _kernels

    h = np.ascontiguousarray(height, dtype=np.float32)
    if h.ndim != 2:
        raise InputError(f"hillshade takes a 2D map, got shape {h.shape}")
    az = np.radians(np.asarray(azimuths, dtype=np.float64))
    alt = math.radians(altitude)
    out = np.empty(h.shape, np.uint8 if as_bytes else np.float32)
    if h.size:
        in_bands(
            _kernels.hillshade_bytes if as_bytes else _kernels.hillshade,
            h.shape[0],
            h,
            float(resolution),
            float(z_factor),
            np.sin(az),
            np.cos(az),
            math.sin(alt),
            math.cos(alt),
            out,
        )
    return out


def write_hillshade_png(
    path: str | os.PathLike[str] | IO[bytes],
    stored: NDArray[np.uint8],
    *,
    max_side: int | None = PREVIEW_MAX_SIDE,
) -> None:
    """Render a stored hillshade (uint8 1-255, 0 = no data, as ``hillshade.tif``) in grey
    at preview size, transparent where there is no data."""
    shown = preview(np.asarray(stored), max_side)
    write_map_png(
        path, "hillshade", np.where(shown > 0, shown, np.nan).astype(np.float32), max_side=None
    )


def write_png(
    path: str | os.PathLike[str] | IO[bytes],
    image: NDArray[np.uint8],
    palette: NDArray[np.uint8] | None = None,
) -> None:
    """Write an RGB(A) uint8 image, or palette indices with their RGBA ``palette`` (from
    :func:`render_indexed`), as PNG: deterministic bytes (no time stamp), rows unfiltered,
    compressed by libdeflate at level 1 (``imagecodecs``; it releases the GIL).

    Written here rather than by Pillow: Pillow's zlib level 1 and its adaptive row
    filters cost 3.5x (palette) to 3x (RGB) the time for files of the same size
    (measured on the 12.3 M-point scan's previews, ``benchmarks/results.md``).

    Examples
    --------
    >>> import io
    >>> import numpy as np
    >>> from PIL import Image
    >>> buf = io.BytesIO()
    >>> write_png(buf, np.array([[0, 255], [10, 20]], dtype=np.uint8).reshape(2, 2, 1)
    ...           .repeat(3, axis=2))
    >>> Image.open(buf).getpixel((1, 0))
    (255, 255, 255)
    """
    import struct
    import zlib

    from imagecodecs import deflate_encode

    arr = np.ascontiguousarray(image, dtype=np.uint8)
    channels = 1 if palette is not None else arr.shape[-1]
    if arr.ndim != (2 if palette is not None else 3) or channels not in (1, 3, 4):
        raise InputError(
            f"a PNG takes (M, N) palette indices or an (M, N, 3|4) image, got {arr.shape}"
        )
    rows, cols = arr.shape[:2]
    body = np.empty((rows, cols * channels + 1), dtype=np.uint8)
    body[:, 0] = 0  # filter type "none" on every row
    body[:, 1:] = arr.reshape(rows, cols * channels)

    def chunk(tag: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(data, zlib.crc32(tag))
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", crc)

    colour_type = {1: 3, 3: 2, 4: 6}[channels]
    parts = [
        b"\x89PNG\r\n\x1a\n",
        chunk(b"IHDR", struct.pack(">IIBBBBB", cols, rows, 8, colour_type, 0, 0, 0)),
    ]
    if palette is not None:
        pal = np.ascontiguousarray(palette, dtype=np.uint8).reshape(-1, 4)
        parts.append(chunk(b"PLTE", pal[:, :3].tobytes()))
        translucent = np.flatnonzero(pal[:, 3] != 255)
        if translucent.size:  # alpha of the entries up to the last that is not opaque
            parts.append(chunk(b"tRNS", pal[: translucent[-1] + 1, 3].tobytes()))
    idat = deflate_encode(body, level=1)  # type: ignore[arg-type]  # (any buffer)
    parts.append(chunk(b"IDAT", bytes(idat)))
    parts.append(chunk(b"IEND", b""))
    data = b"".join(parts)
    if isinstance(path, str | os.PathLike):
        with open(path, "wb") as fh:
            fh.write(data)
    else:
        path.write(data)


def write_map_png(
    path: str | os.PathLike[str] | IO[bytes],
    name: str,
    values: NDArray[Any],
    *,
    max_side: int | None = PREVIEW_MAX_SIDE,
    limits: tuple[float, float] | None = None,
) -> None:
    """Render the map ``name`` (its colour map and stretch of :data:`STYLES`; other names
    in grey) at preview size (:func:`preview`) and write it as a palette PNG: the one
    path every map PNG takes."""
    shown = preview(np.asarray(values), max_side)
    cmap, stretch = STYLES.get(name, ("gray", "percentile"))
    if limits is None:
        limits = limits_for(shown, stretch)
    write_png(path, *render_indexed(shown, cmap=cmap, limits=limits))
