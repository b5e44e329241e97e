"""``microtopo extract INPUT -o OUTDIR``: topography maps of a scan."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ._common import add_verbosity, positive_float, resolution_value, vector3

if TYPE_CHECKING:
    from ..pipeline import ExtractOptions


def add_extract_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``extract`` and ``demo``: resolution, smoothing, plane."""
    parser.add_argument(
        "--resolution",
        type=resolution_value,
        metavar="R",
        help="pixel size in the cloud's unit, or 'mean' (default: the estimated mean point "
        "spacing, about one point per pixel) or 'nn' (median nearest-neighbour distance)",
    )
    scale = parser.add_mutually_exclusive_group()
    scale.add_argument(
        "--sigma",
        type=positive_float,
        metavar="S",
        help="Gaussian standard deviation in the cloud's unit",
    )
    scale.add_argument(
        "--window",
        type=positive_float,
        metavar="W",
        help="Gaussian support in pixels, the paper's W (sigma = W/6); default 62",
    )
    parser.add_argument(
        "--aggregate",
        choices=("mean", "min", "max", "median", "count"),
        default="mean",
        help="how the depths of the points of a pixel combine (default: mean)",
    )
    parser.add_argument(
        "--up",
        type=vector3,
        metavar="X,Y,Z",
        help="direction out of the surface, toward the scanner (default: +z)",
    )
    parser.add_argument(
        "--plane-method",
        choices=("lstsq", "robust"),
        default="lstsq",
        help="support-plane fit: least squares or robust to outliers (default: lstsq)",
    )
    parser.add_argument(
        "--gaussian",
        choices=("auto", "recursive", "exact"),
        default="auto",
        dest="gaussian_method",
        help="Gaussian filter: recursive (fast), exact (scipy), auto (default)",
    )
    parser.add_argument("--points", action="store_true", help="also write points.ply")
    parser.add_argument("--figure", action="store_true", help="also write overview.png")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing OUTDIR")


def options_from(args: argparse.Namespace) -> ExtractOptions:
    """The :class:`~microtopo.pipeline.ExtractOptions` of parsed arguments."""
    from ..pipeline import ExtractOptions

    return ExtractOptions(
        resolution=args.resolution,
        sigma=args.sigma,
        window=args.window,
        aggregate=args.aggregate,
        up=args.up,
        plane_method=args.plane_method,
        gaussian_method=args.gaussian_method,
        mesh_mode=getattr(args, "mesh_mode", None),
    )


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "extract",
        help="topography and enhanced topography maps of a scan",
        description="Fit the support plane, project the points to a depth map, remove the "
        "global shape with a Gaussian and write the topography, valley and peak maps.",
    )
    parser.add_argument(
        "input",
        help="point cloud or mesh (PLY, LAS/LAZ, E57, PCD, OBJ, STL, XYZ/TXT/CSV[.gz], NPY/NPZ)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="output folder")
    parser.add_argument("--format", help="input format, overriding the file suffix")
    parser.add_argument("--units", help="length unit of the coordinates (e.g. mm), for metadata")
    parser.add_argument(
        "--mesh-mode",
        choices=("faces", "vertices"),
        default=None,
        help="for a mesh: rasterize its triangles (faces, the default: no holes) or treat "
        "its vertices as points (vertices)",
    )
    parser.add_argument(
        "--points-format",
        choices=("ply", "las", "laz"),
        default=None,
        help="format of the per-point output points.<format> (default: ply); implies --points",
    )
    add_extract_options(parser)
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..pipeline import extract_to_folder

    out = extract_to_folder(
        args.input,
        args.output,
        options_from(args),
        points=args.points or args.points_format is not None,
        points_format=args.points_format or "ply",
        figure=args.figure,
        overwrite=args.overwrite,
        quiet=args.quiet,
        input_format=args.format,
        units=args.units,
    )
    if not args.quiet:
        print(f"maps written to {out}")
    return 0
