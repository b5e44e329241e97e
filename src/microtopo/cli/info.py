"""``microtopo info INPUT``: what a scan holds."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ._common import add_verbosity, vector3
from ._surface import add_height_map_options


def describe_height_map(path: str, height_map: Any) -> dict[str, Any]:
    """Format, grid, pixel size, unit, measured pixels and height range of a height map."""
    import numpy as np

    h = height_map.heights
    measured = np.isfinite(h)
    info: dict[str, Any] = {
        "input": path,
        "format": height_map.meta.get("format"),
        "kind": "height map",
        "shape": list(height_map.shape),
        "pixel_size": height_map.pixel_size,
        "units": height_map.units or "unknown",
        "measured_pixels": int(measured.sum()),
        "heights": {"min": float(h[measured].min()), "max": float(h[measured].max())},
    }
    for key in ("channel", "channels", "instrument", "reader", "resampled"):
        if height_map.meta.get(key) is not None:
            info[key] = height_map.meta[key]
    return info


#: The line of ``microtopo --help``.
HELP = "describe a point cloud or height map file"


def describe(
    path: str,
    *,
    input_format: str | None = None,
    up: tuple[float, float, float] | None = None,
    pixel_size: float | None = None,
    channel: Any = None,
) -> dict[str, Any]:
    """Format, point and face counts, attributes, CRS, bounds, support plane and spacing
    (for a height map: :func:`describe_height_map`)."""
    from ..errors import InputError
    from ..geometry import fit_plane
    from ..io import read_surface
    from ..raster import estimate_spacing
    from ..types import HeightMap

    cloud = read_surface(path, format=input_format, pixel_size=pixel_size, channel=channel)
    if isinstance(cloud, HeightMap):
        return describe_height_map(path, cloud)
    info: dict[str, Any] = {
        "input": path,
        "format": cloud.meta.get("format"),
        "n_points": len(cloud),
        "attributes": cloud.attribute_names(),
        "units": cloud.units or "unknown",
    }
    if cloud.faces is not None:
        info["n_faces"] = cloud.n_faces
    elif "n_faces" in cloud.meta:
        info["n_faces"] = cloud.meta["n_faces"]
    for key in ("ply_format", "stl_format", "pcd_data", "elements"):
        if key in cloud.meta:
            info[key] = cloud.meta[key]
    las = cloud.meta.get("las")
    if isinstance(las, dict):
        info["las"] = {
            k: las[k] for k in ("version", "point_format", "scales", "offsets") if k in las
        }
    crs = cloud.meta.get("crs")
    if isinstance(crs, dict):
        info["crs"] = {k: crs.get(k) for k in ("epsg", "name", "units")}
        info["crs"]["wkt"] = crs.get("wkt")
    if "scans" in cloud.meta:
        info["scans"] = len(cloud.meta["scans"])
    if len(cloud):
        lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
        info["bounds"] = {"min": lo.tolist(), "max": hi.tolist(), "extent": (hi - lo).tolist()}
    if len(cloud) >= 3:
        try:
            plane = fit_plane(cloud, up=up)
        except InputError as exc:  # e.g. a plane seen edge-on from +z: report, go on
            info["plane_error"] = str(exc)
        else:
            info["plane"] = {"normal": plane.normal.tolist(), "rms": plane.rms}
            info["spacing"] = estimate_spacing(cloud, plane=plane)
            info["spacing_nn"] = estimate_spacing(cloud, plane=plane, method="nn")
    if cloud.labels is not None:
        values, counts = __import__("numpy").unique(cloud.labels, return_counts=True)
        info["labels"] = {str(int(v)): int(c) for v, c in zip(values, counts, strict=True)}
    return info


def _text(info: dict[str, Any]) -> str:
    if info.get("kind") == "height map":
        rows, cols = info["shape"]
        lines = [
            f"{info['input']}: {info['format']} height map, {rows} x {cols} pixels",
            f"  pixel size: {info['pixel_size']:.6g} {info['units']}",
            f"  measured:   {info['measured_pixels']:,} pixels",
            f"  heights:    {info['heights']['min']:.6g} to {info['heights']['max']:.6g}",
        ]
        for key in ("channel", "instrument", "reader"):
            if key in info:
                lines.append(f"  {key + ':':11s} {info[key]}")
        if "resampled" in info:
            r = info["resampled"]
            rows0, cols0 = r["shape"]
            lines.append(
                f"  resampled:  from {rows0} x {cols0} pixels of {r['pixel_x']:.6g} x "
                f"{r['pixel_y']:.6g} (x by y), linearly along the {r['axis']}"
            )
        return "\n".join(lines)
    lines = [f"{info['input']}: {info['format']}, {info['n_points']:,} points"]
    if "n_faces" in info:
        lines[0] += f", {info['n_faces']:,} faces"
    if "scans" in info:
        lines[0] += f" ({info['scans']} scans)"
    lines.append(f"  attributes: {', '.join(info['attributes']) or '-'}")
    lines.append(f"  units:      {info['units']}")
    if "crs" in info:
        crs = info["crs"]
        epsg = f"EPSG:{crs['epsg']}" if crs.get("epsg") else "no EPSG code"
        lines.append(f"  crs:        {crs.get('name') or 'unnamed'} ({epsg})")
    if "bounds" in info:
        b = info["bounds"]
        fmt = ", ".join
        lines.append(f"  min:        {fmt(f'{v:.6g}' for v in b['min'])}")
        lines.append(f"  max:        {fmt(f'{v:.6g}' for v in b['max'])}")
        lines.append(f"  extent:     {fmt(f'{v:.6g}' for v in b['extent'])}")
    if "plane" in info:
        n = ", ".join(f"{v:.4f}" for v in info["plane"]["normal"])
        lines.append(f"  plane:      normal ({n}), rms {info['plane']['rms']:.4g}")
        lines.append(
            f"  spacing:    {info['spacing']:.4g} mean (the default resolution), "
            f"{info['spacing_nn']:.4g} median nearest-neighbour distance"
        )
    if "plane_error" in info:
        lines.append(f"  plane:      not fitted: {info['plane_error']}")
    if "labels" in info:
        lines.append("  labels:     " + ", ".join(f"{k}: {v:,}" for k, v in info["labels"].items()))
    return "\n".join(lines)


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("info", help=HELP)
    parser.add_argument("input", help="point cloud or height map file")
    parser.add_argument("--format", help="input format, overriding the file suffix")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--up",
        type=vector3,
        metavar="X,Y,Z",
        help="direction out of the surface, to orient the support plane (default: as for "
        "extract: the scanner position, else agreeing point or face normals, else +z)",
    )
    add_height_map_options(parser)
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    info = describe(
        args.input,
        input_format=args.format,
        up=args.up,
        pixel_size=args.pixel_size,
        channel=args.channel,
    )
    print(json.dumps(info, indent=2) if args.json else _text(info))
    return 0
