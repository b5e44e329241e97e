"""``microtopo evaluate DATASET -o REPORT``: the paper's evaluation protocol, end to end."""

from __future__ import annotations

import argparse
import logging
from typing import Any

from ._common import add_verbosity, positive_float, positive_int, resolution_value

log = logging.getLogger("microtopo")


#: The line of ``microtopo --help``.
HELP = "the paper's evaluation: representations x features, grouped CV, significance"


def nonnegative_float(text: str) -> float:
    """Parse a finite number >= 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value >= 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def jobs(text: str) -> int:
    """Parse ``--jobs``: an integer >= 1, or -1 for every core (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1 and value != -1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1 or -1, got {text!r}")
    return value


def add_classifier_options(
    parser: argparse.ArgumentParser, default: str | None = "rusboost", note: str = ""
) -> None:
    """``--classifier`` and its parameters (shared by ``evaluate`` and ``train``)."""
    group = parser.add_argument_group("classifier")
    group.add_argument(
        "--classifier",
        default=default,
        metavar="NAME",
        help="rusboost (default: RUSBoost of depth-3 trees without early termination), "
        "imblearn-rusboost, hgb (gradient boosting with balanced class weights), "
        "balanced-rf" + note,
    )
    group.add_argument(
        "--n-estimators",
        type=positive_int,
        metavar="N",
        help="boosting rounds / trees (default: the classifier's, 50 for rusboost)",
    )
    group.add_argument(
        "--learning-rate",
        type=positive_float,
        metavar="LR",
        help="learning rate of the boosting classifiers (default: 0.5 for rusboost)",
    )
    group.add_argument(
        "--max-depth",
        type=positive_int,
        metavar="D",
        help="depth of the trees (default: 3 for rusboost)",
    )
    group.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default: 0)")


def classifier_params(args: argparse.Namespace, *, hgb: bool = False) -> dict[str, Any]:
    """The classifier parameters given on the command line (``hgb``: the classifier is
    gradient boosting whatever ``--classifier`` says, as in the dense model)."""
    params: dict[str, Any] = {}
    if args.n_estimators is not None:
        key = "max_iter" if hgb or args.classifier == "hgb" else "n_estimators"
        params[key] = args.n_estimators
    if args.learning_rate is not None:
        params["learning_rate"] = args.learning_rate
    if args.max_depth is not None:
        # imbalanced-learn's RUSBoost takes the depth of its trees through its estimator
        key = "estimator__max_depth" if args.classifier == "imblearn-rusboost" else "max_depth"
        params[key] = args.max_depth
    return params


def scales_value(text: str) -> str | list[float]:
    """``--scales``: ``auto`` or comma-separated lengths > 0."""
    if text.strip().lower() == "auto":
        return "auto"
    return [positive_float(t) for t in text.split(",")]


def add_dense_options(parser: argparse.ArgumentParser, title: str) -> None:
    """``--scales``, ``--pixels``, ``--no-colour`` of the dense model (``train``, and the
    method ``dense`` of ``evaluate``)."""
    from ..learn.dense import DEFAULT_PIXELS, MIN_TOTAL_PIXELS

    dense = parser.add_argument_group(title)
    dense.add_argument(
        "--scales",
        type=scales_value,
        default="auto",
        metavar="S1,S2,...",
        help="Gaussian sigmas of the filter bank in the clouds' unit, or 'auto' (default): "
        "a set chosen by cross-validation grouped by surface",
    )
    dense.add_argument(
        "--pixels",
        type=positive_int,
        metavar="N",
        help=f"labelled pixels sampled per class and surface (default: {DEFAULT_PIXELS}, "
        f"more with few surfaces, so that each class has {MIN_TOTAL_PIXELS} in all)",
    )
    dense.add_argument(
        "--no-colour",
        action="store_true",
        help="do not use the colours (default: use them when the scans have them)",
    )


def add_descriptor_options(parser: argparse.ArgumentParser) -> None:
    """Radii and pooling of the dense 3D descriptors (representation ``3d``)."""
    group = parser.add_argument_group("dense 3D descriptors (3d:pfh, 3d:fpfh, 3d:shot, 3d:3dsc)")
    group.add_argument(
        "--descriptor-radius",
        type=positive_float,
        metavar="R",
        help="support radius in the clouds' unit (default: about 50 points, sqrt(50/pi) pixels)",
    )
    group.add_argument(
        "--normal-radius",
        type=positive_float,
        metavar="R",
        help="radius of the normal estimation (default: 0.63 x the descriptor radius)",
    )
    group.add_argument(
        "--pooling",
        choices=("centre", "mean"),
        default="centre",
        help="a block's descriptor: of the point nearest its centre (default), or the mean "
        "over its points (every point described: far slower)",
    )


def descriptor_params(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """``feature_params`` of the dense 3D descriptors given on the command line."""
    from ..learn import DENSE3D_FEATURES

    given = {"radius": args.descriptor_radius, "normal_radius": args.normal_radius}
    params = {k: v for k, v in given.items() if v is not None}
    if args.pooling != "centre":
        params["pooling"] = args.pooling
    return {name: params for name in DENSE3D_FEATURES} if params else {}


def block_value(text: str) -> float | str:
    """``--block`` of ``train``: a length > 0 or ``auto``."""
    if text.strip().lower() == "auto":
        return "auto"
    return positive_float(text)


def add_extraction_options(parser: argparse.ArgumentParser, *, block_auto: bool = False) -> None:
    """Resolution and Gaussian of the data set's extraction (shared with ``train``)."""
    group = parser.add_argument_group("extraction (the same for every surface)")
    group.add_argument(
        "--resolution",
        type=resolution_value,
        metavar="R",
        help="pixel size in the clouds' unit, or 'mean' / 'nn' (default: the median of the "
        "surfaces' estimated mean point spacings)",
    )
    scale = group.add_mutually_exclusive_group()
    scale.add_argument(
        "--sigma",
        type=positive_float,
        metavar="S",
        help="Gaussian standard deviation in the clouds' unit",
    )
    scale.add_argument(
        "--window",
        type=positive_float,
        metavar="W",
        help="Gaussian support in pixels, the paper's W (sigma = W/6); default 62",
    )
    group.add_argument(
        "--block",
        type=block_value if block_auto else positive_float,
        metavar="B",
        help="block side in the clouds' unit (default: 3 mm)"
        + (
            "; 'auto': chosen among 8, 16 and 32 pixels by cross-validation grouped by "
            "surface (--model blocks only)"
            if block_auto
            else ""
        ),
    )


def extract_options(args: argparse.Namespace) -> Any:
    """The :class:`~microtopo.topography.ExtractOptions` of the parsed arguments."""
    from ..topography import ExtractOptions

    return ExtractOptions(resolution=args.resolution, sigma=args.sigma, window=args.window)


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "evaluate",
        help=HELP,
        description="Run the ICIP 2015 paper's experiment on a labelled data set: extract "
        "every surface once, compute the block features of every method (by default the "
        "paper's grid: color, depth, dgm, etm x lbp, sift, hog, glcm; etm x ghs, sf, ghs+sf), "
        "cross-validate each on the training surfaces with spatially grouped folds, score it "
        "once on the test surfaces, and compare the best method with every other (Fisher's "
        "randomisation test and the paired t-test). Writes results.csv, summary.md, "
        "summary.csv, significance.csv, boxplot.png, folds.csv, timings.json and "
        "evaluation.json into REPORT.",
    )
    parser.add_argument(
        "dataset",
        metavar="DATASET",
        help="a folder written by 'microtopo synth' (dataset.json + surface_XX.ply), or a "
        "folder of labelled point clouds (one surface per file, sorted by name)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="REPORT", help="output folder")
    from ..features import FEATURES, REPRESENTATIONS

    grid = parser.add_argument_group("methods")
    grid.add_argument(
        "--methods",
        nargs="+",
        metavar="M",
        help="methods REP:FEATURE[,REP:FEATURE...] (parts concatenated), 'paper' for the "
        "paper's grid, '3d' for the dense 3D descriptors (3d:pfh 3d:fpfh 3d:shot 3d:3dsc, "
        "on the same blocks), 'dense' for the dense per-pixel model (train's default, on "
        "the same blocks and folds); e.g. --methods paper 3d dense etm:ghs+sf,topography:areal",
    )
    grid.add_argument(
        "--representations",
        nargs="+",
        metavar="R",
        help=f"restrict the grid to these representations ({' '.join(REPRESENTATIONS)})",
    )
    grid.add_argument(
        "--features",
        nargs="+",
        metavar="F",
        help=f"restrict the grid to these features ({' '.join(FEATURES)} and joins such as "
        "ghs+sf); with --representations too and no such pair in the grid: their product",
    )
    proto = parser.add_argument_group("protocol")
    proto.add_argument(
        "--folds",
        type=positive_int,
        default=10,
        metavar="K",
        help="cross-validation folds on the training surfaces (default: 10)",
    )
    proto.add_argument(
        "--test",
        nargs="+",
        metavar="SURFACE",
        help="test surfaces by name, file name or index (default: the last surface)",
    )
    proto.add_argument(
        "--tile",
        type=positive_float,
        metavar="T",
        help="side of the spatial tiles that group blocks into folds, in the clouds' unit "
        "(rounded to whole blocks; default: 8 blocks)",
    )
    proto.add_argument(
        "--buffer",
        type=nonnegative_float,
        default=0.0,
        metavar="G",
        help="drop training blocks within this gap of a test block (default: 0, the touching ones)",
    )
    proto.add_argument(
        "--stride",
        type=positive_float,
        metavar="S",
        help="step between blocks in the clouds' unit (default: the block, no overlap)",
    )
    proto.add_argument(
        "--jobs",
        type=jobs,
        default=1,
        metavar="N",
        help="parallel fits (processes; -1: every core; default: 1)",
    )
    add_classifier_options(parser, note=" (the block methods; the dense method uses hgb)")
    add_extraction_options(parser)
    add_dense_options(parser, "dense method (--methods dense)")
    add_descriptor_options(parser)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing REPORT")
    add_verbosity(parser)
    parser.set_defaults(func=run)


def dense_args(args: argparse.Namespace) -> dict[str, Any] | None:
    """The options of the method ``dense`` (None when it is not evaluated; then a dense
    option given is refused)."""
    given = {
        "scales": None if args.scales == "auto" else args.scales,
        "pixels": args.pixels,
        "colour": False if args.no_colour else None,
    }
    if not any(str(m).strip().lower() == "dense" for m in args.methods or ()):
        named = [f"--{k.replace('colour', 'no-colour')}" for k, v in given.items() if v is not None]
        if named:
            from ..errors import InputError

            raise InputError(
                f"{', '.join(named)} belong(s) to the method dense; add --methods dense"
            )
        return None
    return {k: v for k, v in given.items() if v is not None}


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_dir
    from ..learn import evaluate

    check_output_dir(args.output, overwrite=args.overwrite)
    if args.folds < 2:
        from ..errors import InputError

        raise InputError(f"--folds must be at least 2, got {args.folds}")
    ev = evaluate(
        args.dataset,
        methods=args.methods,
        representations=args.representations,
        features=args.features,
        n_folds=args.folds,
        test=args.test,
        classifier=args.classifier,
        classifier_params=classifier_params(args),
        feature_params=descriptor_params(args),
        block=args.block,
        stride=args.stride,
        tile=args.tile,
        buffer=args.buffer,
        extract_options=extract_options(args),
        dense=dense_args(args),
        seed=args.seed,
        n_jobs=args.jobs,
        quiet=args.quiet,
    )
    out = ev.save(args.output, overwrite=args.overwrite)
    if not args.quiet:
        best = ev.best
        f1 = ev.fold_scores(best)
        print(
            f"best: {best.name}, f1 {f1.mean():.3f} ± {f1.std(ddof=1):.3f} over {len(f1)} folds, "
            f"{ev.test_score(best):.3f} on {', '.join(ev.test_surfaces)}; "
            f"{ev.timings['total']:.0f} s"
        )
        print(f"report written to {out} (summary.md)")
    return 0
