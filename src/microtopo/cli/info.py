"""``microtopo info INPUT``: what a scan holds."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ._common import add_verbosity


def describe(path: str, *, input_format: str | None = None) -> dict[str, Any]:
    """Format, point count, attributes, bounds, support plane and estimated spacing."""
    from ..geometry import fit_plane
    from ..io import read_points
    from ..raster import estimate_spacing

    cloud = read_points(path, format=input_format)
    info: dict[str, Any] = {
        "input": path,
        "format": cloud.meta.get("format"),
        "n_points": len(cloud),
        "attributes": cloud.attribute_names(),
        "units": cloud.units or "unknown",
    }
    for key in ("n_faces", "ply_format", "elements", "crs"):
        if key in cloud.meta:
            info[key] = cloud.meta[key]
    if len(cloud):
        lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
        info["bounds"] = {"min": lo.tolist(), "max": hi.tolist(), "extent": (hi - lo).tolist()}
    if len(cloud) >= 3:
        plane = fit_plane(cloud)
        info["plane"] = {"normal": plane.normal.tolist(), "rms": plane.rms}
        info["spacing"] = estimate_spacing(cloud, plane=plane)
    if cloud.labels is not None:
        values, counts = __import__("numpy").unique(cloud.labels, return_counts=True)
        info["labels"] = {str(int(v)): int(c) for v, c in zip(values, counts, strict=True)}
    return info


def _text(info: dict[str, Any]) -> str:
    lines = [f"{info['input']}: {info['format']}, {info['n_points']:,} points"]
    if "n_faces" in info:
        lines[0] += f", {info['n_faces']:,} faces"
    lines.append(f"  attributes: {', '.join(info['attributes']) or '-'}")
    lines.append(f"  units:      {info['units']}")
    if "bounds" in info:
        b = info["bounds"]
        fmt = ", ".join
        lines.append(f"  min:        {fmt(f'{v:.6g}' for v in b['min'])}")
        lines.append(f"  max:        {fmt(f'{v:.6g}' for v in b['max'])}")
        lines.append(f"  extent:     {fmt(f'{v:.6g}' for v in b['extent'])}")
    if "plane" in info:
        n = ", ".join(f"{v:.4f}" for v in info["plane"]["normal"])
        lines.append(f"  plane:      normal ({n}), rms {info['plane']['rms']:.4g}")
        lines.append(f"  spacing:    {info['spacing']:.4g} (median nearest-neighbour distance)")
    if "labels" in info:
        lines.append(
            "  labels:     " + ", ".join(f"{k}: {v:,}" for k, v in info["labels"].items())
        )
    return "\n".join(lines)


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("info", help="describe a point cloud file")
    parser.add_argument("input", help="point cloud file")
    parser.add_argument("--format", help="input format, overriding the file suffix")
    parser.add_argument("--json", action="store_true", help="print JSON")
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    info = describe(args.input, input_format=args.format)
    print(json.dumps(info, indent=2) if args.json else _text(info))
    return 0
