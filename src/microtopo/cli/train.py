"""``microtopo train DATASET -o MODEL``: fit an engraving classifier on labelled scans."""

from __future__ import annotations

import argparse

from ._common import add_verbosity
from .evaluate import (
    add_classifier_options,
    add_dense_options,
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
        "Gaussian and fit a classifier: by default a dense model (a probability for every "
        "pixel from a multi-scale filter bank and gradient boosting, the scales chosen by "
        "cross-validation grouped by surface), or with --model blocks the paper's block "
        "model (one method's block features). The model file stores the fitted classifier "
        "and every parameter needed to classify a new scan the same way, in the skops "
        "format: data, not code, so it can be shared.",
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
        "--model",
        choices=("dense", "blocks"),
        default="dense",
        help="dense (default): per-pixel classification; blocks: the paper's block model",
    )
    add_dense_options(parser, "dense model")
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
    add_classifier_options(parser, default=None, note=" (--model blocks; the dense model uses hgb)")
    add_extraction_options(parser, block_auto=True)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing MODEL")
    add_verbosity(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_file
    from ..learn import train

    out = check_output_file(args.output, overwrite=args.overwrite)
    dense = args.model == "dense"
    if dense:
        given = [f"--{k}" for k, v in (("block", args.block), ("method", args.method)) if v]
        given += ["--representation"] if args.representation != "etm" else []
        given += ["--feature"] if args.feature != "ghs+sf" else []
        if given:
            from ..errors import InputError

            raise InputError(f"{', '.join(given)} belong(s) to the block model; add --model blocks")
    model = train(
        args.dataset,
        model=args.model,
        representation=args.representation,
        feature=args.feature,
        method=args.method,
        surfaces=args.surfaces,
        classifier=args.classifier,
        classifier_params=classifier_params(args, hgb=dense),
        block=args.block,
        scales=args.scales,
        pixels=args.pixels,
        colour=False if args.no_colour else None,
        extract_options=extract_options(args),
        seed=args.seed,
        quiet=args.quiet,
    )
    model.save(out, overwrite=args.overwrite)
    if not args.quiet:
        t = model.training
        if dense:
            print(
                f"dense model (scales {', '.join(f'{s:.4g}' for s in model.params['scales'])}"
                f" {model.units or 'units'}) trained on {t['n_pixels']} pixels of "
                f"{len(t['surfaces'])} surface(s) written to {out}"
            )
        else:
            print(
                f"model {model.params['method']} trained on {t['n_blocks']} blocks of "
                f"{len(t['surfaces'])} surface(s) ({t['n_estimators']} estimators) written "
                f"to {out}"
            )
    return 0
