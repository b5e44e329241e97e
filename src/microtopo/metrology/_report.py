"""The areal parameters of an extraction as a JSON or CSV report."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from ._parameters import PARAMETERS

if TYPE_CHECKING:
    from ..topography import TopographyMaps

__all__ = ["parameter_report", "write_parameter_report"]


def parameter_report(maps: TopographyMaps, *, s: float = 0.2) -> dict[str, Any]:
    """The parameters of ``maps``'s S-L surface with their units and definitions, and the
    filter that made the surface (JSON-ready; NaN becomes None)."""
    values = maps.parameters(s=s)
    length = maps.units or "unit of the input"
    params = {}
    for name, (family, unit, definition) in PARAMETERS.items():
        v = float(values[name])
        params[name] = {
            "value": v if math.isfinite(v) else None,
            "unit": length if unit == "length" else unit,
            "family": family,
            "definition": definition,
        }
    return {
        "input": maps.source,
        "surface": "S-L surface: -topography (heights upward, about their mean), the map "
        "minus its ISO 16610-61 Gaussian L-filter",
        "units": maps.units or "unknown",
        "cutoff": maps.cutoff,
        "sigma": maps.sigma,
        "pixel_size": maps.resolution,
        "grid": list(maps.grid.shape),
        "measured_pixels": int(values["n_measured"]),
        "acf_threshold": s,
        "parameters": params,
    }


def write_parameter_report(
    report: dict[str, Any], path: str | os.PathLike[str], *, overwrite: bool = False
) -> Path:
    """Write ``report`` as ``.json`` or ``.csv`` (by the suffix), atomically."""
    from .._atomic import atomic_file

    suffix = Path(path).suffix.lower()
    if suffix not in (".json", ".csv"):
        raise InputError(f"the parameter report must be a .json or .csv file, got {path!s}")
    text = json.dumps(report, indent=2) + "\n" if suffix == ".json" else _csv(report)
    with atomic_file(path, overwrite=overwrite) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _csv(report: dict[str, Any]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["parameter", "value", "unit", "family", "definition"])
    for name, p in report["parameters"].items():
        value = "" if p["value"] is None else repr(p["value"])
        w.writerow([name, value, p["unit"], p["family"], p["definition"]])
    return buf.getvalue()
