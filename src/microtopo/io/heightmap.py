"""Height maps from NumPy arrays and TIFF/GeoTIFF DEMs.

* ``.npy``: a numeric 2D array, read as an image: row 0 at the top (largest y), column 0
  at the left (the convention of TIFF, ``imshow``, Gwyddion and surfalize). NPY has no
  metadata, so the pixel size must be given.
* ``.npz``: the 2D array ``heights`` (or ``height`` / ``z``, or the archive's only 2D
  array), optional scalars ``pixel_size`` and ``units`` (a string).
* ``.tif`` / ``.tiff``: the first page (or page ``channel``), any numeric type; the pixel
  size from the GeoTIFF ``ModelPixelScale`` tag, from a microtopo map's description, or
  ``pixel_size``; the GDAL no-data value becomes NaN. A TIFF without either (an
  instrument's own TIFF, e.g. Park Systems) is handed to SurfaceTopography when it is
  installed (:mod:`microtopo.io.surfacetopography`).

Non-finite values are "not measured" (NaN).
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import check_readable
from .._units import normalise_unit
from ..errors import FileFormatError, InputError, MissingDependencyError
from ..types import HeightMap
from .numpy_formats import load_npy, load_npz

__all__ = [
    "read_npy_height_map",
    "read_npz_height_map",
    "read_tiff_height_map",
    "resample_square",
]

HEIGHT_KEYS = ("heights", "height", "z")
#: microtopo maps that hold depths (minus heights): read back as heights with their sign flipped.
_DEPTH_MAPS = ("depth", "smoothed", "topography")
_MODEL_PIXEL_SCALE, _GDAL_NODATA = 33550, 42113


#: Bytes an extraction needs per pixel of its map (checked before a resampled map is made).
_BYTES_PER_PIXEL = 128


def resample_square(
    heights: NDArray[np.float64], pixel_x: float, pixel_y: float, *, source: str = "map"
) -> tuple[NDArray[np.float64], float, dict[str, Any]]:
    """Resample a height map of rectangular pixels onto square pixels of the finer pitch.

    Only the coarser axis is resampled, by linear interpolation between its two nearest
    samples (the finer axis keeps its samples as they are, so no detail is lost and
    nothing aliases); a new pixel is measured only where both of them are (NaN
    propagates). The first row and column stay where they were; the extent along the
    resampled axis loses less than one new pixel at its far end.

    Parameters
    ----------
    heights : ndarray of shape (rows, cols)
        Row 0 at the top; NaN where not measured.
    pixel_x, pixel_y : float
        Pixel sides along the columns (x) and the rows (y).
    source : str
        Named in the messages.

    Returns
    -------
    heights : ndarray
        The map on square pixels.
    pixel_size : float
        ``min(pixel_x, pixel_y)``.
    info : dict
        ``pixel_x``, ``pixel_y`` (the original sides), ``axis`` ("rows" or "columns"),
        ``method`` and ``shape`` (the original shape), for ``meta["resampled"]``.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, np.nan]])   # 3 rows of 2 x 1 pixels
    >>> out, size, info = resample_square(z, 1.0, 2.0)
    >>> out.shape, size, info["axis"]
    ((5, 2), 1.0, 'rows')
    >>> out[:, 0].tolist(), bool(np.isnan(out[3, 1]))
    ([0.0, 1.0, 2.0, 3.0, 4.0], True)
    """
    from .._memory import available_memory, human_bytes
    from ..errors import ResourceError

    pitch = min(pixel_x, pixel_y)
    axis = 0 if pixel_y > pixel_x else 1
    coarse = max(pixel_x, pixel_y)
    n = heights.shape[axis]
    m = math.floor((n - 1) * coarse / pitch * (1 + 1e-12)) + 1
    shape = (m, heights.shape[1]) if axis == 0 else (heights.shape[0], m)
    need = _BYTES_PER_PIXEL * shape[0] * shape[1]
    if need > 0.8 * available_memory():
        raise ResourceError(
            f"{source}: resampling its {pixel_x:g} x {pixel_y:g} pixels to square ones of "
            f"{pitch:g} makes a {shape[0]} x {shape[1]} map whose extraction needs about "
            f"{human_bytes(need)}, more than the memory available; resample it coarser first, or "
            "give --pixel-size to take the pixels as square"
        )
    t = np.arange(m) * (pitch / coarse)  # new samples in old sample units
    lo = np.minimum(np.floor(t).astype(np.intp), n - 1)
    hi = np.minimum(lo + 1, n - 1)
    w = t - lo
    a = np.take(heights, lo, axis=axis)
    b = np.take(heights, hi, axis=axis)
    w = w[:, None] if axis == 0 else w[None, :]
    with np.errstate(invalid="ignore"):
        out = np.where(w == 0.0, a, (1.0 - w) * a + w * b)
    info = {
        "pixel_x": float(pixel_x),
        "pixel_y": float(pixel_y),
        "axis": "rows" if axis == 0 else "columns",
        "method": "linear interpolation along the coarser axis onto its finer pitch",
        "shape": list(heights.shape),
    }
    return np.ascontiguousarray(out), float(pitch), info


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def _pixel_size(given: float | None, found: float | None, source: str, how: str) -> float:
    if given is not None:
        return float(given)
    if found is None:
        raise InputError(
            f"{source}: the pixel size of this height map is unknown ({how}); give it: "
            "microtopo extract FILE --pixel-size P (Python: pixel_size=P), in the unit of "
            "the heights"
        )
    return found


def _heights(arr: NDArray[Any], source: str, what: str) -> NDArray[np.float64]:
    if arr.dtype.kind not in "biuf" or arr.ndim != 2:
        raise _fail(
            source, f"{what} must be a numeric 2D array, got shape {arr.shape} and {arr.dtype}"
        )
    out = np.asarray(arr, dtype=np.float64)
    if not np.isfinite(out).all():
        out = np.where(np.isfinite(out), out, np.nan)
    return out


def read_npy_height_map(
    path: str | os.PathLike[str], *, pixel_size: float | None = None, channel: Any = None
) -> HeightMap:
    """Read a 2D ``.npy`` array as a height map (row 0 at the top).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "map.npy"
    ...     np.save(path, np.arange(12.0).reshape(3, 4))
    ...     hm = read_npy_height_map(path, pixel_size=0.5)
    >>> hm.shape, hm.pixel_size
    ((3, 4), 0.5)
    """
    p = check_readable(path)
    source = str(p)
    heights = _heights(load_npy(p), source, "the .npy array")
    size = _pixel_size(pixel_size, None, source, ".npy files carry no pixel size")
    return HeightMap(heights, size, meta={"source": source, "format": "npy"})


def read_npz_height_map(
    path: str | os.PathLike[str], *, pixel_size: float | None = None, channel: Any = None
) -> HeightMap:
    """Read the height map of an ``.npz`` archive (``heights``, ``pixel_size``, ``units``).

    ``channel`` names the array when the archive holds several 2D arrays.
    """
    p = check_readable(path)
    source = str(p)
    arrays = load_npz(p)
    if channel is not None:
        if str(channel) not in arrays:
            raise InputError(f"{source}: no array {channel!r} (keys: {sorted(arrays)})")
        key = str(channel)
    else:
        lower = {k.lower(): k for k in arrays}
        found = [lower[k] for k in HEIGHT_KEYS if k in lower]
        grids = [k for k, a in arrays.items() if a.ndim == 2]
        if found:
            key = found[0]
        elif len(grids) == 1:
            key = grids[0]
        else:
            raise _fail(
                source,
                f"no height map found (keys: {sorted(arrays)}); store it under 'heights' or "
                "choose the array with --channel NAME",
            )
    heights = _heights(arrays[key], source, f"array {key!r}")
    stored: float | None = None
    if "pixel_size" in arrays:
        a = arrays["pixel_size"]
        if a.shape != () or a.dtype.kind not in "iuf" or not (math.isfinite(a) and a > 0):
            raise _fail(source, f"'pixel_size' must be one length > 0, got {a!r}")
        stored = float(a)
    units: str | None = None
    if "units" in arrays and arrays["units"].shape == () and arrays["units"].dtype.kind in "US":
        units = str(arrays["units"].item()) or None
    size = _pixel_size(pixel_size, stored, source, "the archive has no 'pixel_size'")
    meta = {"source": source, "format": "npz", "channel": key}
    return HeightMap(heights, size, units=units, meta=meta)


def read_tiff_height_map(
    path: str | os.PathLike[str], *, pixel_size: float | None = None, channel: Any = None
) -> HeightMap:
    """Read a single-band TIFF / GeoTIFF DEM as a height map.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np, tifffile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = pathlib.Path(tmp) / "dem.tif"
    ...     tifffile.imwrite(path, np.ones((4, 5), np.float32),
    ...                      extratags=[(33550, "d", 3, (0.25, 0.25, 0.0), True)])
    ...     hm = read_tiff_height_map(path)
    >>> hm.shape, hm.pixel_size
    ((4, 5), 0.25)
    """
    import tifffile

    p = check_readable(path)
    source = str(p)
    page_index = 0 if channel is None else int(channel)
    try:
        with tifffile.TiffFile(p) as tif:
            if not 0 <= page_index < len(tif.pages):
                raise InputError(f"{source}: no page {page_index} ({len(tif.pages)} pages)")
            page = tif.pages[page_index]
            tags = {tag.code: tag.value for tag in page.tags.values()}  # type: ignore[union-attr]
            arr = page.asarray()
    except (InputError, MemoryError, OSError):
        raise
    except Exception as exc:  # tifffile raises many types on corrupt input
        raise _fail(source, f"not a readable TIFF ({type(exc).__name__}: {exc})") from None
    if arr.ndim == 3 and arr.shape[0] == 1:
        arr = arr[0]
    heights = _heights(arr, source, "the TIFF image")
    nodata = tags.get(_GDAL_NODATA)
    if nodata is not None:
        try:
            value = float(str(nodata).strip("\x00 "))
        except ValueError:
            value = math.nan
        if math.isfinite(value):
            heights[heights == value] = np.nan
    found, units, sign = _tiff_scale(tags, source)
    if found is None and pixel_size is None:
        return _instrument_tiff(p, source)
    size = _pixel_size(pixel_size, found, source, "no GeoTIFF pixel scale")
    meta = {"source": source, "format": "tiff", "channel": page_index}
    return HeightMap(sign * heights, size, units=units, meta=meta)


def _tiff_scale(tags: dict[int, Any], source: str) -> tuple[float | None, str | None, float]:
    """Pixel size, unit and height sign from a microtopo description (a microtopo map also
    carries ``ModelPixelScale``, but its depth is minus the height), else GeoTIFF tags."""
    try:
        desc = json.loads(str(tags.get(270, "")))
    except json.JSONDecodeError:
        desc = None
    if isinstance(desc, dict) and "grid" in desc and "map" in desc:
        if desc["map"] not in _DEPTH_MAPS:
            raise _fail(
                source,
                f"this microtopo map ({desc['map']!r}) is not a height map; read depth.tif "
                f"(or {', '.join(_DEPTH_MAPS[1:])}.tif)",
            )
        units = normalise_unit(str(desc.get("units", ""))) or None
        return float(desc["grid"]["resolution"]), units, -1.0
    scale = tags.get(_MODEL_PIXEL_SCALE)
    if scale is None:
        return None, None, 1.0
    sx, sy = float(scale[0]), float(scale[1])
    if not math.isclose(sx, sy, rel_tol=1e-6):
        raise _fail(
            source,
            f"the pixels are not square ({sx:g} x {sy:g}); resample the DEM to square "
            "pixels first (e.g. gdalwarp -tr)",
        )
    return sx, None, 1.0


def _instrument_tiff(p: os.PathLike[str], source: str) -> HeightMap:
    from .surfacetopography import read_instrument_file

    try:
        return read_instrument_file(p, st_format="ps")
    except MissingDependencyError:
        raise InputError(
            f"{source}: the pixel size of this TIFF is unknown (no GeoTIFF pixel scale); give "
            "it with --pixel-size P, or install SurfaceTopography (pip install "
            "'microtopo[metrology]') if it is an instrument's TIFF"
        ) from None
    except FileFormatError:
        raise InputError(
            f"{source}: the pixel size of this TIFF is unknown (no GeoTIFF pixel scale, not an "
            "instrument TIFF that SurfaceTopography reads); give it with --pixel-size P"
        ) from None
