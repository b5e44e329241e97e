"""``microtopo parameters INPUT``: ISO 25178-2 areal parameters of the S-L surface."""

from __future__ import annotations

import argparse
import json

from ._common import add_verbosity, positive_float
from ._surface import add_cutoff_option, add_height_map_options

#: The line of ``microtopo --help``.
HELP = "ISO 25178-2 areal parameters (Sa, Sq, ..., Sdq, Sdr, Sal, Str) of a surface"


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "parameters",
        help=HELP,
        description="Extract the scale-limited (S-L) surface -- the map minus its Gaussian "
        "L-filter -- and print or write its ISO 25178-2 height, hybrid and spatial "
        "parameters (definitions: docs/metrology.md).",
    )
    parser.add_argument("input", help="height map or point cloud (as for microtopo extract)")
    parser.add_argument(
        "-o", "--output", metavar="FILE", help="write FILE.json or FILE.csv (default: print)"
    )
    parser.add_argument("--format", help="input format, overriding the file suffix")
    parser.add_argument("--units", help="length unit of the input (e.g. um)")
    scale = parser.add_mutually_exclusive_group()
    add_cutoff_option(scale)
    scale.add_argument("--sigma", type=positive_float, metavar="S", help="Gaussian sigma")
    scale.add_argument(
        "--window", type=positive_float, metavar="W", help="Gaussian support W in pixels"
    )
    parser.add_argument(
        "--resolution", type=positive_float, metavar="R", help="pixel size for a point cloud"
    )
    parser.add_argument(
        "--acf-threshold",
        type=float,
        default=0.2,
        metavar="S",
        help="autocorrelation threshold of Sal and Str (default 0.2, ISO 25178-3)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace an existing FILE")
    add_height_map_options(parser)
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from .._atomic import check_output_file
    from ..io import read_surface
    from ..metrology import parameter_report, write_parameter_report
    from ..topography import extract

    if args.output is not None:
        check_output_file(args.output, overwrite=args.overwrite)  # before the work
    surface = read_surface(
        args.input, format=args.format, pixel_size=args.pixel_size, channel=args.channel
    )
    if args.units is not None:
        surface = dataclasses.replace(surface, units=args.units)
    maps = extract(
        surface,
        cutoff=args.cutoff,
        sigma=args.sigma,
        window=args.window,
        resolution=args.resolution,
    )
    report = parameter_report(maps, s=args.acf_threshold)
    if args.output is None:
        print(json.dumps(report, indent=2))
        return 0
    out = write_parameter_report(report, args.output, overwrite=args.overwrite)
    if not args.quiet:
        print(f"parameters written to {out}")
    return 0
