"""``microtopo classify MODEL INPUT -o OUTDIR``: engraving probability maps of a new scan."""

from __future__ import annotations

import argparse

from ._common import add_verbosity, join_warm_up, positive_float, start_warm_up, vector3

#: The line of ``microtopo --help``.
HELP = "find engravings on a scan with a trained model"


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a probability between 0 and 1, got {text!r}")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "classify",
        help=HELP,
        description="Extract the scan at the model's resolution and sigma, classify every "
        "pixel (dense model) or blocks placed every STRIDE (block model), and write "
        "per-pixel engraving probability and label maps "
        "(probability.tif, labels.tif, PNG renders, overlay.png on the shaded relief, "
        "metadata.json; points.ply with --points). A scan the model cannot describe (other "
        "unit, point spacing, no colours for a colour model) is refused. Model files hold data, "
        "not code: one naming other types, or an old pickle model, is refused unless --trust.",
    )
    parser.add_argument("model", metavar="MODEL", help="a model written by 'microtopo train'")
    parser.add_argument("input", metavar="INPUT", help="the scan (any point-cloud format)")
    parser.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="output folder")
    parser.add_argument(
        "--points",
        action="store_true",
        help="also write points.ply: every point with its probability and label",
    )
    parser.add_argument(
        "--threshold",
        type=_probability,
        metavar="P",
        help="label a pixel engraved where its probability is at least P (default: the "
        "model's: 0.5, or the cross-validated f1-optimal one for a dense model of one surface)",
    )
    parser.add_argument(
        "--stride",
        type=positive_float,
        metavar="S",
        help="block model: step between blocks in the cloud's unit (default: half the "
        "model's block)",
    )
    parser.add_argument(
        "--up",
        type=vector3,
        metavar="X,Y,Z",
        help="direction out of the surface, toward the scanner (default: the scanner position "
        "the file records, else the mean of its point or face normals when they agree, else +z)",
    )
    parser.add_argument("--units", help="length unit of the scan's coordinates, if not stored")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing OUTDIR")
    parser.add_argument(
        "--trust",
        action="store_true",
        help="also load a model file that can run code when loaded (a pickle model of "
        "microtopo 0.1, or one naming types that are not model data): only a file you made "
        "or whose maker you trust",
    )
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..learn import classify_to_folder, warm_up

    if getattr(args, "own_process", False):  # the kernels load while the input is read
        start_warm_up(warm_up())
    try:
        out = classify_to_folder(
            args.model,
            args.input,
            args.output,
            points=args.points,
            stride=args.stride,
            threshold=args.threshold,
            up=args.up,
            units=args.units,
            overwrite=args.overwrite,
            quiet=args.quiet,
            trust=args.trust,
        )
    finally:
        join_warm_up()  # no thread left in a kernel as the interpreter exits
    if not args.quiet:
        print(f"maps written to {out}")
    return 0
