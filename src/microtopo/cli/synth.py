"""``microtopo synth``: write a synthetic labelled rock-art data set (one PLY per surface)."""

from __future__ import annotations

import argparse
import logging

from ._common import add_verbosity

log = logging.getLogger("microtopo")

DEFAULT_SURFACES = 4
DEFAULT_POINTS = 12_300_000
DEFAULT_SPACING = 0.07
DEFAULT_LABEL_FRACTION = 0.166


#: The line of ``microtopo --help``.
HELP = "write a synthetic labelled rock-art data set"


def _count(text: str) -> int:
    """An integer, also as ``12_300_000`` or ``12.3e6`` (argparse type; range checked later)."""
    cleaned = text.strip().replace("_", "").replace(",", "")
    try:
        return int(cleaned)
    except ValueError:
        pass
    try:
        value = float(cleaned)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "synth",
        help=HELP,
        description="Generate synthetic high-resolution scans of engraved rock with ground "
        "truth (label 1 = engraving, 0 = natural rock, including natural cracks and pits) and "
        "write one binary PLY per surface (x y z red green blue label) plus dataset.json. The "
        "defaults reproduce the size of the ICIP 2015 paper's data set: 4 surfaces, 12.3 "
        "million points, 0.07 mm spacing, 16.6 % of the points engraved.",
    )
    parser.add_argument(
        "outdir", metavar="OUTDIR", help="output folder (must not exist, or be empty)"
    )
    parser.add_argument(
        "--surfaces",
        type=_count,
        default=DEFAULT_SURFACES,
        metavar="N",
        help=f"number of surfaces (default: {DEFAULT_SURFACES})",
    )
    parser.add_argument(
        "--points",
        type=_count,
        default=DEFAULT_POINTS,
        metavar="P",
        help=f"total number of points over all surfaces (default: {DEFAULT_POINTS:,}); "
        "each surface keeps the spacing, so fewer points give smaller patches",
    )
    parser.add_argument("--seed", type=_count, default=0, metavar="S", help="seed (default: 0)")
    parser.add_argument(
        "--difficulty",
        type=float,
        default=0.5,
        metavar="D",
        help="0 (easy) to 1 (hard): eroded figures, natural cracks and pits, noise, weaker "
        "colour cues (default: 0.5)",
    )
    parser.add_argument(
        "--spacing",
        type=float,
        default=DEFAULT_SPACING,
        metavar="MM",
        help=f"mean point spacing in mm (default: {DEFAULT_SPACING})",
    )
    parser.add_argument(
        "--label-fraction",
        type=float,
        default=DEFAULT_LABEL_FRACTION,
        metavar="F",
        help=f"fraction of engraved points over the data set (default: {DEFAULT_LABEL_FRACTION})",
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace OUTDIR if it exists and is not empty"
    )
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..datasets import write_synthetic_dataset

    info = write_synthetic_dataset(
        args.outdir,
        n_surfaces=args.surfaces,
        n_points=args.points,
        seed=args.seed,
        difficulty=args.difficulty,
        spacing=args.spacing,
        label_fraction=args.label_fraction,
        overwrite=args.overwrite,
        quiet=args.quiet,
    )
    log.info(
        "wrote %d surfaces, %s points, %.1f %% engraved, to %s",
        info["n_surfaces"],
        f"{info['n_points']:,}",
        100 * info["label_fraction"],
        args.outdir,
    )
    return 0
