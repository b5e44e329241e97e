"""Georeferencing of the maps of a georeferenced input (LAS/LAZ with a CRS).

The maps live in the plane frame ``(u, v, height)``; the cloud's coordinates are CRS
coordinates. :func:`plane_to_crs` is the 4x4 matrix taking ``(u, v, height, 1)`` to CRS
``(x, y, z, 1)``; it is always recorded in ``metadata.json``. When the support plane is
near-horizontal (its normal within :data:`MAX_TILT_DEG` of the CRS z axis), the grid maps
to CRS x/y by a 2D affine transform (the map's pixel corners at height 0, the small
horizontal shift of relief off the plane, ``height * sin(tilt)``, neglected), and the
TIFFs are written as GeoTIFFs: ``ModelPixelScale`` + ``ModelTiepoint`` when the image
axes follow east and north, ``ModelTransformation`` otherwise (any rotation), and a
``GeoKeyDirectory`` holding the CRS (the input's GeoTIFF keys when it has them, else the
EPSG code) with ``GTRasterType = PixelIsArea``. GDAL, QGIS and rasterio read them; no
GIS library is needed to write them (tifffile's ``extratags``).

A tilted plane (a rock face, a wall) has no such 2D transform: the TIFFs then carry no
GeoTIFF tags and ``metadata.json`` says why; the 4x4 matrix still locates every pixel in
the CRS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..types import GridSpec, Plane

__all__ = ["MAX_TILT_DEG", "frame_tags", "georeferencing", "is_north_up", "plane_to_crs"]

#: Largest angle (degrees) between the plane normal and the CRS z axis for GeoTIFF tags.
MAX_TILT_DEG = 1.0

_PIXEL_SCALE, _TIEPOINT, _TRANSFORMATION = 33550, 33922, 34264
_GEOKEYS, _GEODOUBLES, _GEOASCII = 34735, 34736, 34737
_MODEL_TYPE, _RASTER_TYPE, _CITATION = 1024, 1025, 1026
_GEOGRAPHIC_TYPE, _PROJECTED_TYPE = 2048, 3072


def frame_tags(grid: GridSpec) -> list[tuple[int, str, int, Any, bool]]:
    """``ModelPixelScale`` and ``ModelTiepoint`` of a map without a CRS: the pixel size and
    the top-left corner in the map's own frame (the plane's u, v), so GDAL, QGIS, rasterio
    and RVT read the true pixel size (not 1 unit per pixel) and slopes and hillshades come
    out right. No GeoKeyDirectory: there is no CRS to name.

    Examples
    --------
    >>> tags = frame_tags(GridSpec(u0=-1.0, v0=2.0, resolution=0.25, rows=4, cols=4))
    >>> [(t[0], t[3]) for t in tags]
    [(33550, (0.25, 0.25, 0.0)), (33922, (0.0, 0.0, 0.0, -1.0, 2.0, 0.0))]
    """
    res = float(grid.resolution)
    return [
        (_PIXEL_SCALE, "d", 3, (res, res, 0.0), True),
        (_TIEPOINT, "d", 6, (0.0, 0.0, 0.0, float(grid.u0), float(grid.v0), 0.0), True),
    ]


def is_north_up(affine: list[list[float]], resolution: float) -> bool:
    """Whether a ``pixel_to_crs`` affine ``[[a, b, c], [d, e, f]]`` of pixels of side
    ``resolution`` has columns east and rows south (no rotation, to 1e-12 of the pixel
    size): a plain pixel scale and tie point.

    Examples
    --------
    >>> is_north_up([[0.5, 0, 10.0], [0, -0.5, 20.0]], 0.5), is_north_up([[0, 1, 0], [1, 0, 0]], 1)
    (True, False)
    """
    (a, b, _), (d, e, _) = affine
    tol = 1e-12 * resolution
    return abs(b) <= tol and abs(d) <= tol and a > 0 and e < 0


def plane_to_crs(plane: Plane) -> NDArray[np.float64]:
    """The 4x4 matrix mapping plane coordinates ``(u, v, height, 1)`` to CRS ``(x, y, z, 1)``.

    Examples
    --------
    >>> p = Plane(origin=[100, 200, 5], e1=[0, 1, 0], e2=[-1, 0, 0], normal=[0, 0, 1])
    >>> plane_to_crs(p) @ [1.0, 2.0, 0.5, 1.0]
    array([ 98. , 201. ,   5.5,   1. ])
    """
    m = np.eye(4)
    m[:3, 0] = plane.e1
    m[:3, 1] = plane.e2
    m[:3, 2] = plane.normal
    m[:3, 3] = plane.origin
    return m


def _geokeys(crs: Mapping[str, Any]) -> tuple[list[int], list[float], str]:
    """GeoKeyDirectory (with PixelIsArea), double and ascii parameters for the CRS."""
    entries: dict[int, tuple[int, int, int]] = {}
    doubles = [float(v) for v in crs.get("geo_doubles") or []]
    ascii_ = str(crs.get("geo_ascii") or "")
    raw = crs.get("geokeys")
    if raw and len(raw) >= 4:
        n = min(int(raw[3]), (len(raw) - 4) // 4)
        for i in range(n):
            kid, loc, count, val = (int(v) for v in raw[4 + 4 * i : 8 + 4 * i])
            if kid == 0:
                continue
            if (loc == _GEODOUBLES and val + count > len(doubles)) or (
                loc == _GEOASCII and val + count > len(ascii_)
            ):
                continue  # a key pointing past its parameters: drop it
            entries[kid] = (loc, count, val)
    epsg = crs.get("epsg")
    if not entries and epsg:
        geographic = bool(crs.get("geographic"))
        entries[_MODEL_TYPE] = (0, 1, 2 if geographic else 1)
        entries[_GEOGRAPHIC_TYPE if geographic else _PROJECTED_TYPE] = (0, 1, int(epsg))
    if not entries:  # only a WKT we cannot turn into keys: say so in the citation
        name = str(crs.get("name") or "user-defined CRS, see metadata.json") + "|"
        entries[_CITATION] = (_GEOASCII, len(name), len(ascii_))
        ascii_ += name
    entries[_RASTER_TYPE] = (0, 1, 1)  # PixelIsArea: (I, J) = (0, 0) is a pixel corner
    keys = [1, 1, 0, len(entries)]
    for kid in sorted(entries):
        loc, count, val = entries[kid]
        keys += [kid, loc, count, val]
    return keys, doubles, ascii_


def georeferencing(
    plane: Plane,
    grid: GridSpec,
    crs: Mapping[str, Any],
    *,
    max_tilt_deg: float = MAX_TILT_DEG,
) -> tuple[dict[str, Any], list[tuple[int, str, int, Any, bool]]]:
    """Metadata entry and GeoTIFF tags (tifffile ``extratags``) of maps on ``grid``.

    Returns
    -------
    metadata : dict
        ``crs`` (epsg, name, wkt, units), ``plane_to_crs`` (4x4, rows), ``geotiff``
        (bool), ``tilt_deg``, and either ``pixel_to_crs`` (the 2D affine
        ``[[a, b, c], [d, e, f]]`` taking (col, row) of a pixel corner to CRS x, y) or
        ``reason`` (why there are no GeoTIFF tags).
    extratags : list
        Empty for a tilted plane.

    Examples
    --------
    >>> p = Plane(origin=[500.0, 100.0, 2.0], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])
    >>> g = GridSpec(u0=-1.0, v0=1.0, resolution=0.5, rows=4, cols=4)
    >>> meta, tags = georeferencing(p, g, {"epsg": 32632})
    >>> meta["geotiff"], meta["pixel_to_crs"]
    (True, [[0.5, 0.0, 499.0], [0.0, -0.5, 101.0]])
    >>> sorted(t[0] for t in tags)
    [33550, 33922, 34735]
    """
    cos_tilt = min(1.0, abs(float(plane.normal[2])))
    tilt = math.degrees(math.acos(cos_tilt))
    info: dict[str, Any] = {
        "crs": {k: crs.get(k) for k in ("epsg", "name", "wkt", "units")},
        "plane_to_crs": plane_to_crs(plane).tolist(),
        "plane_to_crs_definition": "CRS (x, y, z, 1) = M @ (u, v, height, 1); map pixel "
        "(row, col) has its centre at u = u0 + (col + 0.5) res, v = v0 - (row + 0.5) res, "
        "and height = -depth",
        "tilt_deg": tilt,
    }
    if tilt > max_tilt_deg:
        info["geotiff"] = False
        info["reason"] = (
            f"the support plane is tilted {tilt:.3g} degrees from the CRS horizontal (more "
            f"than {max_tilt_deg:g}), so the map grid has no 2D affine georeferencing; use "
            "plane_to_crs to locate pixels"
        )
        return info, []
    res = grid.resolution
    e1, e2, o = plane.e1, plane.e2, plane.origin
    a, b = res * e1[0], -res * e2[0]
    d, e = res * e1[1], -res * e2[1]
    c = o[0] + grid.u0 * e1[0] + grid.v0 * e2[0]
    f = o[1] + grid.u0 * e1[1] + grid.v0 * e2[1]
    affine = [[float(v) + 0.0 for v in (a, b, c)], [float(v) + 0.0 for v in (d, e, f)]]
    info["geotiff"] = True
    info["pixel_to_crs"] = affine
    info["pixel_to_crs_definition"] = (
        "CRS x = a col + b row + c, y = d col + e row + f at pixel corners (PixelIsArea)"
    )
    keys, doubles, ascii_ = _geokeys(crs)
    tags: list[tuple[int, str, int, Any, bool]] = []
    if is_north_up(affine, res):
        tags.append((_PIXEL_SCALE, "d", 3, (float(a), float(-e), 0.0), True))
        tags.append((_TIEPOINT, "d", 6, (0.0, 0.0, 0.0, float(c), float(f), 0.0), True))
    else:
        matrix = (a, b, 0.0, c, d, e, 0.0, f, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        tags.append((_TRANSFORMATION, "d", 16, tuple(float(v) for v in matrix), True))
    tags.append((_GEOKEYS, "H", len(keys), tuple(keys), True))
    if doubles:
        tags.append((_GEODOUBLES, "d", len(doubles), tuple(doubles), True))
    if ascii_:
        tags.append((_GEOASCII, "s", 0, ascii_, True))
    return info, tags
