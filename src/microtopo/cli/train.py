"""``microtopo train DATASET -o MODEL``: fit an engraving classifier on labelled scans."""

from __future__ import annotations

import argparse

from ._common import add_verbosity
from .evaluate import (
    add_classifier_options,
    add_extraction_options,
    classifier_params,
    extract_options,
)

#: The line of ``microtopo --help``.
HELP = "fit an engraving classifier on a labelled data set"


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "train",
        help=HELP,
        description="Extract every surface of a labelled data set with one resolution and "
        "Gaussian, compute one method's block features and fit a classifier; the model file "
        "stores the fitted classifier and every parameter needed to classify a new scan the "
        "same way (resolution, sigma, block, features, value ranges). Model files are "
        "pickles: load only files you trust.",
    )
    parser.add_argument(
        "dataset",
        metavar="DATASET",
        help="a data set folder ('microtopo synth' output or labelled clouds), or one "
        "labelled point cloud",
    )
    parser.add_argument(
        "-o", "--output", required=True, metavar="MODEL", help="model file (e.g. model.joblib)"
    )
    parser.add_argument(
        "--representation",
        default="etm",
        metavar="R",
        help="color, depth, dgm, etm, etm_valleys, etm_peaks or topography (default: etm)",
    )
    parser.add_argument(
        "--feature",
        default="ghs+sf",
        metavar="F",
        help="lbp, sift, hog, glcm, ghs, sf, areal or several joined by + (default: ghs+sf)",
    )
    parser.add_argument(
        "--method",
        metavar="M",
        help="instead of --representation/--feature: REP:FEATURE[,REP:FEATURE...], e.g. "
        "etm:ghs+sf,topography:areal",
    )
    parser.add_argument(
        "--surfaces",
        nargs="+",
        metavar="SURFACE",
        help="train on these surfaces only (name, file name or index; default: all)",
    )
    add_classifier_options(parser)
    add_extraction_options(parser)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing MODEL")
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..io._atomic import check_output_file
    from ..learn import train

    out = check_output_file(args.output, overwrite=args.overwrite)
    model = train(
        args.dataset,
        representation=args.representation,
        feature=args.feature,
        method=args.method,
        surfaces=args.surfaces,
        classifier=args.classifier,
        classifier_params=classifier_params(args),
        block=args.block,
        extract_options=extract_options(args),
        seed=args.seed,
        quiet=args.quiet,
    )
    model.save(out, overwrite=args.overwrite)
    if not args.quiet:
        t = model.training
        print(
            f"model {model.params['method']} trained on {t['n_blocks']} blocks of "
            f"{len(t['surfaces'])} surface(s) ({t['n_estimators']} estimators) written to {out}"
        )
    return 0
