"""X3P output (ISO 25178-72, the XML 3D surface profile format of metrology software).

An X3P file is a zip archive: ``main.xml`` (the axes, the matrix size, a link to the data
and its MD5 checksum), ``bindata/data.bin`` (the heights, little-endian, x fastest, y
upward), ``bindata/valid.bin`` where points are missing (one bit a point, 1 = measured;
the float data also hold NaN there) and ``md5checksum.hex`` (the checksum of
``main.xml``). Every length is in metres: the heights and the pixel size are converted
from the map's unit, so a map whose unit is unknown is refused.

Written here, not through a library (see ``DESIGN.md``, "Height maps"): SurfaceTopography's
``to_x3p`` stamps the current time into ``main.xml`` and into every zip entry, so its bytes
differ from run to run, against this project's determinism rule, and stores the data
uncompressed. This writer's bytes depend on the data alone (the date is given, by default
that of the source file); SurfaceTopography's reader is the reference of the round-trip
test.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
from numpy.typing import ArrayLike

from .._atomic import atomic_file
from .._units import convert_length
from ..errors import InputError

__all__ = ["metres_per", "write_x3p"]

_NAMESPACE = "http://www.opengps.eu/2008/ISO5436_2"
_EPOCH = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
_DATA_TYPES = {np.dtype(np.float32): "F", np.dtype(np.float64): "D"}


def write_x3p(
    path: str | os.PathLike[str],
    heights: ArrayLike,
    *,
    pixel_size: float,
    units: str | None,
    origin: tuple[float, float] = (0.0, 0.0),
    date: dt.datetime | None = None,
    comment: str = "",
    overwrite: bool = False,
) -> Path:
    """Write a height map as an X3P file (ISO 25178-72), in metres.

    Parameters
    ----------
    path : path-like
        The ``.x3p`` file (written atomically).
    heights : ndarray of shape (rows, cols)
        Heights upward, row 0 at the top (the image convention of microtopo's maps); NaN
        where not measured. float32 is stored as float32 ("F"), anything else as float64.
    pixel_size : float
        Side of a square pixel, in ``units``.
    units : str
        Unit of the heights and the pixel size (``"mm"``, ``"um"``...); converted to metres.
    origin : (float, float)
        Position (x, y) of the centre of the bottom-left pixel, in ``units`` (the X3P axis
        offsets).
    date : datetime, optional
        The file's creation date (Record2); default 1970-01-01 UTC, so that the bytes depend
        on the data alone.
    comment : str
        Record2's comment.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, pathlib, zipfile
    >>> import numpy as np
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     path = write_x3p(pathlib.Path(tmp) / "map.x3p", np.zeros((3, 4), np.float32),
    ...                      pixel_size=0.5, units="um")
    ...     names = zipfile.ZipFile(path).namelist()
    >>> names
    ['main.xml', 'bindata/data.bin', 'md5checksum.hex']
    """
    z = np.asarray(heights)
    if z.ndim != 2 or min(z.shape) < 1 or z.dtype.kind not in "iuf":
        raise InputError(f"heights must be a numeric 2D array, got shape {z.shape} and {z.dtype}")
    metres = metres_per(units)
    if not (np.isfinite(pixel_size) and pixel_size > 0):
        raise InputError(f"pixel_size must be a finite length > 0, got {pixel_size!r}")
    dtype = np.dtype(np.float32) if z.dtype == np.float32 else np.dtype(np.float64)
    # rows from the bottom (y upward), x fastest: the X3P point order
    data = np.ascontiguousarray((z[::-1] * metres).astype(dtype.newbyteorder("<")))
    payload = data.tobytes()
    valid = np.isfinite(data)
    valid_bits = None if valid.all() else np.packbits(valid.ravel(), bitorder="little").tobytes()
    when = _EPOCH if date is None else date
    xml = _main_xml(
        rows=z.shape[0],
        cols=z.shape[1],
        pixel=float(pixel_size) * metres,
        origin=(origin[0] * metres, origin[1] * metres),
        data_type=_DATA_TYPES[dtype],
        data_md5=hashlib.md5(payload).hexdigest(),
        valid_md5=None if valid_bits is None else hashlib.md5(valid_bits).hexdigest(),
        date=when.isoformat(timespec="seconds"),
        comment=comment,
    ).encode("utf-8")
    members: list[tuple[str, bytes]] = [("main.xml", xml), ("bindata/data.bin", payload)]
    if valid_bits is not None:
        members.append(("bindata/valid.bin", valid_bits))
    members.append(("md5checksum.hex", f"{hashlib.md5(xml).hexdigest()} *main.xml\n".encode()))
    with (
        atomic_file(path, overwrite=overwrite) as tmp,
        zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf,
    ):
        for name, content in members:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            zf.writestr(info, content, compresslevel=1)
    return Path(path)


def metres_per(units: str | None) -> float:
    """Metres per ``units``; an unknown unit is refused (X3P lengths are in metres)."""
    if units is None or not str(units).strip() or units == "unknown":
        raise InputError(
            "X3P stores lengths in metres, but the unit of this map is unknown; give it "
            "(microtopo extract --units mm, or a PLY 'comment units mm')"
        )
    return convert_length(1.0, str(units), "m")


def _main_xml(
    *,
    rows: int,
    cols: int,
    pixel: float,
    origin: tuple[float, float],
    data_type: str,
    data_md5: str,
    valid_md5: str | None,
    date: str,
    comment: str,
) -> str:
    """``main.xml`` of ISO 5436-2 / ISO 25178-72 for a surface (FeatureType SUR)."""
    from .._version import __version__

    def axis(name: str, offset: float) -> str:
        return (
            f"      <{name}><AxisType>I</AxisType><DataType>D</DataType>"
            f"<Increment>{pixel!r}</Increment><Offset>{offset!r}</Offset></{name}>\n"
        )

    valid = (
        ""
        if valid_md5 is None
        else "      <ValidPointsLink>bindata/valid.bin</ValidPointsLink>\n"
        f"      <MD5ChecksumValidPoints>{valid_md5.upper()}</MD5ChecksumValidPoints>\n"
    )
    return (
        '<?xml version="1.0" encoding="UTF-8" standalone="no"?>\n'
        f'<p:ISO5436_2 xmlns:p="{_NAMESPACE}" '
        'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        f'xsi:schemaLocation="{_NAMESPACE} {_NAMESPACE}/ISO5436_2.xsd">\n'
        "  <Record1>\n"
        "    <Revision>ISO5436 - 2000</Revision>\n"
        "    <FeatureType>SUR</FeatureType>\n"
        "    <Axes>\n"
        f"{axis('CX', origin[0])}{axis('CY', origin[1])}"
        f"      <CZ><AxisType>A</AxisType><DataType>{data_type}</DataType>"
        "<Increment>1</Increment><Offset>0</Offset></CZ>\n"
        "    </Axes>\n"
        "  </Record1>\n"
        "  <Record2>\n"
        f"    <Date>{date}</Date>\n"
        "    <Creator>microtopo</Creator>\n"
        "    <Instrument><Manufacturer>microtopo</Manufacturer><Model>microtopo</Model>"
        f"<Serial>not available</Serial><Version>{escape(__version__)}</Version></Instrument>\n"
        f"    <CalibrationDate>{date}</CalibrationDate>\n"
        "    <ProbingSystem><Type>Software</Type>"
        "<Identification>microtopo extraction</Identification></ProbingSystem>\n"
        f"    <Comment>{escape(comment)}</Comment>\n"
        "  </Record2>\n"
        "  <Record3>\n"
        f"    <MatrixDimension><SizeX>{cols}</SizeX><SizeY>{rows}</SizeY>"
        "<SizeZ>1</SizeZ></MatrixDimension>\n"
        "    <DataLink>\n"
        "      <PointDataLink>bindata/data.bin</PointDataLink>\n"
        f"      <MD5ChecksumPointData>{data_md5.upper()}</MD5ChecksumPointData>\n"
        f"{valid}"
        "    </DataLink>\n"
        "  </Record3>\n"
        "  <Record4><ChecksumFile>md5checksum.hex</ChecksumFile></Record4>\n"
        "</p:ISO5436_2>\n"
    )
