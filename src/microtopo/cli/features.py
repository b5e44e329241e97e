"""``microtopo features INPUT -o FEATURES.npz``: block features of a scan's representation."""

from __future__ import annotations

import argparse

from ._common import add_verbosity, positive_float, resolution_value

#: The line of ``microtopo --help``.
HELP = "block-wise features (LBP, SIFT, HOG, GLCM, GHS, SF, ISO 25178) of a scan"


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a fraction between 0 and 1, got {text!r}")
    return value


def _pair(text: str) -> tuple[float, float]:
    parts = text.replace(" ", "").split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected two comma-separated numbers LO,HI, got {text!r}"
        ) from None
    if not lo < hi:
        raise argparse.ArgumentTypeError(f"expected LO < HI, got {text!r}")
    return (lo, hi)


def add_parser(sub: argparse._SubParsersAction) -> None:
    from ..features.representations import REPRESENTATIONS

    parser = sub.add_parser(
        "features",
        help=HELP,
        description="Cut a 2D representation of a scan (its maps) into square blocks and "
        "write one feature vector per block, with the block's label, centre and data "
        "fraction, to an .npz file (X, labels, centres, groups, valid_fraction, ..., and "
        "'metadata' as JSON text). Representation 3d describes the same blocks with dense "
        "3D descriptors of the points (PFH, FPFH, SHOT, 3DSC).",
    )
    parser.add_argument(
        "input",
        help="a folder written by 'microtopo extract', or a point cloud (extracted first "
        "with the default options)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="FEATURES.npz")
    parser.add_argument(
        "--representation",
        default="etm",
        choices=tuple(REPRESENTATIONS),
        help="which map the features describe (default: etm, the valleys and peaks maps)",
    )
    parser.add_argument(
        "--feature",
        default="ghs+sf",
        metavar="F",
        help="lbp, sift, hog, glcm, ghs, sf, areal, or several joined by + (default: ghs+sf); "
        "with --representation 3d (a point cloud input): pfh, fpfh, shot, 3dsc",
    )
    parser.add_argument(
        "--block",
        type=positive_float,
        metavar="L",
        help="block side in the cloud's unit (default: 3 mm in the scan's unit)",
    )
    parser.add_argument(
        "--stride",
        type=positive_float,
        metavar="L",
        help="step between blocks in the cloud's unit (default: the block side)",
    )
    parser.add_argument(
        "--min-valid",
        type=_fraction,
        default=0.5,
        metavar="F",
        help="skip blocks where less than this fraction of pixels holds data (default 0.5)",
    )
    parser.add_argument(
        "--value-range",
        type=_pair,
        metavar="LO,HI",
        help="fixed value range for GHS bins and GLCM levels, the same for every surface of "
        "a data set (default: the 0.5th-99.5th percentiles of this scan; 0,255 for color)",
    )
    parser.add_argument(
        "--group", type=int, default=0, help="surface id stored with every block (default 0)"
    )
    parser.add_argument(
        "--resolution",
        type=resolution_value,
        metavar="R",
        help="for a point cloud input: pixel size (default: the mean point spacing)",
    )
    parser.add_argument(
        "--window",
        type=positive_float,
        metavar="W",
        help="for a point cloud input: Gaussian support in pixels (default 62)",
    )
    parser.add_argument("--format", help="input format of a point cloud, overriding its suffix")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output")
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .._atomic import atomic_file, check_inputs_kept, check_output_file
    from ..errors import InputError
    from ..features import (
        CLOUD_REPRESENTATION,
        CloudRepresentation,
        Representation,
        block_features,
        cloud_representation,
        read_representation,
        representation,
    )

    out = Path(args.output)
    if out.suffix != ".npz":
        out = out.with_name(out.name + ".npz")
    check_output_file(out, overwrite=args.overwrite)
    check_inputs_kept(out, [args.input])
    src = Path(args.input)
    rep: Representation | CloudRepresentation
    if src.is_dir():
        if args.representation == CLOUD_REPRESENTATION:
            raise InputError(
                f"representation {CLOUD_REPRESENTATION!r} describes the points: give the point "
                f"cloud, not the folder of its maps ({src})"
            )
        rep = read_representation(src, args.representation)
    else:
        from ..io import read_points
        from ..topography import extract

        cloud = read_points(src, format=args.format)
        maps = extract(cloud, resolution=args.resolution, window=args.window)
        if args.representation == CLOUD_REPRESENTATION:
            rep = cloud_representation(cloud, maps)
        else:
            rep = representation(maps, args.representation)
    bf = block_features(
        rep,
        feature=args.feature,
        block=args.block,
        stride=args.stride,
        min_valid=args.min_valid,
        group=args.group,
        value_range=args.value_range,
    )
    with atomic_file(out, overwrite=args.overwrite) as tmp:
        bf.save(tmp)
    if not args.quiet:
        print(
            f"{len(bf)} blocks x {bf.X.shape[1]} features ({bf.representation}, {bf.feature}; "
            f"{bf.n_skipped} of {bf.n_blocks} skipped) written to {out}"
        )
    return 0
