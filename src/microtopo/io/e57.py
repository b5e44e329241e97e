"""ASTM E57 scans (terrestrial laser scanners), read with the optional package pye57.

Every scan of the file is read with its pose applied (so all scans are in the file's
common frame) and the scans are merged into one cloud; ``fields["scan_index"]`` says which
scan each point came from. Invalid points (the scanner's "no return" cells) are dropped.
Colours are kept when every scan has them, intensity when any scan has it (NaN for the
others). Install the dependency with ``pip install 'microtopo[e57]'`` (or ``pip install
pye57``); without it, reading an E57 file raises MissingDependencyError with that hint.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import check_readable
from ..errors import FileFormatError, MicrotopoError, MissingDependencyError
from ..types import PointCloud
from ._common import LabelColumn

__all__ = ["read_e57"]

SIGNATURE = b"ASTM-E57"
INSTALL_HINT = "pip install 'microtopo[e57]' (or: pip install pye57)"
_COLOURS = ("colorRed", "colorGreen", "colorBlue")


def _pye57() -> Any:
    try:
        import pye57
    except ImportError as exc:
        raise MissingDependencyError(
            f"reading E57 files needs the optional package pye57, which is not installed "
            f"({exc}); install it with {INSTALL_HINT}"
        ) from None
    return pye57


def _fail(source: str, message: str) -> FileFormatError:
    return FileFormatError(f"{source}: {message}")


def read_e57(path: str | os.PathLike[str], *, label_column: LabelColumn = None) -> PointCloud:
    """Read all the scans of an E57 file, merged in the file's frame (needs pye57).

    Parameters
    ----------
    path : path-like
        An ``.e57`` file.
    label_column : int or str, optional
        Unused (E57 has no labels); accepted for the reader protocol.

    Returns
    -------
    PointCloud
        ``xyz`` (poses applied), ``rgb`` when every scan has colours, ``fields``:
        ``scan_index`` (int32) and ``intensity`` when present. ``meta``: ``source``,
        ``format`` ("e57"), ``scans`` (name, point count, pose of each),
        ``scanner_positions``, and ``scanner_position`` (their mean, which orients the
        support plane toward the scanners).

    Raises
    ------
    MissingDependencyError
        pye57 is not installed.
    FileFormatError
        Not an E57 file (wrong signature), or corrupt data.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as tmp:   # doctest: +SKIP
    ...     cloud = read_e57("scan.e57")
    ...     cloud.fields["scan_index"]
    """
    p = check_readable(path)
    source = str(p)
    with open(p, "rb") as f:
        magic = f.read(8)
    if magic != SIGNATURE:
        raise _fail(
            source,
            f"not an E57 file: it must start with 'ASTM-E57' but starts with {magic!r}",
        )
    pye57 = _pye57()
    try:
        return _read(pye57, p, source)
    except (MicrotopoError, MemoryError):
        raise
    except Exception as exc:  # libE57 raises its own exception types on corrupt files
        raise _fail(
            source, f"cannot read the E57 data ({type(exc).__name__}: {exc}); corrupt file?"
        ) from None


def _scan_name(header: Any, i: int) -> str:
    try:
        return str(header.node["name"].value())
    except Exception:  # an unnamed scan
        return f"scan {i}"


def _read(pye57: Any, p: os.PathLike[str], source: str) -> PointCloud:
    e57 = pye57.E57(str(p))
    try:
        n_scans = int(e57.scan_count)
        xyz: list[NDArray[Any]] = []
        rgb: list[NDArray[Any] | None] = []
        intensity: list[NDArray[Any] | None] = []
        index: list[NDArray[Any]] = []
        scans: list[dict[str, Any]] = []
        positions: list[list[float]] = []
        for i in range(n_scans):
            header = e57.get_header(i)
            names = set(header.point_fields)
            colours = all(c in names for c in _COLOURS)
            data = e57.read_scan(
                i,
                intensity="intensity" in names,
                colors=colours,
                transform=True,
                ignore_missing_fields=True,
            )
            pts = np.stack(
                [
                    np.asarray(data[k], dtype=np.float64)
                    for k in ("cartesianX", "cartesianY", "cartesianZ")
                ],
                axis=1,
            )
            finite = np.isfinite(pts).all(axis=1)
            xyz.append(pts[finite])
            rgb.append(
                np.stack([np.asarray(data[c])[finite] for c in _COLOURS], axis=1)
                if colours
                else None
            )
            intensity.append(
                np.asarray(data["intensity"], np.float64)[finite] if "intensity" in data else None
            )
            index.append(np.full(int(finite.sum()), i, dtype=np.int32))
            entry: dict[str, Any] = {"name": _scan_name(header, i), "n_points": int(finite.sum())}
            if header.has_pose():
                entry["rotation_wxyz"] = [float(v) for v in header.rotation]
                entry["translation"] = [float(v) for v in header.translation]
                positions.append(entry["translation"])
            scans.append(entry)
    finally:
        e57.close()
    all_xyz = np.concatenate(xyz) if xyz else np.zeros((0, 3))
    fields: dict[str, NDArray[Any]] = {
        "scan_index": np.concatenate(index) if index else np.zeros(0, np.int32)
    }
    if any(v is not None for v in intensity):
        fields["intensity"] = np.concatenate(
            [
                v if v is not None else np.full(len(x), np.nan)
                for v, x in zip(intensity, xyz, strict=True)
            ]
        )
    colours_all = None
    if rgb and all(v is not None for v in rgb):
        colours_all = np.concatenate([v for v in rgb if v is not None])
    meta: dict[str, Any] = {"source": source, "format": "e57", "scans": scans}
    if positions:
        meta["scanner_positions"] = positions
        meta["scanner_position"] = np.mean(np.asarray(positions), axis=0).tolist()
    return PointCloud(all_xyz, rgb=colours_all, fields=fields, meta=meta, units="m")
