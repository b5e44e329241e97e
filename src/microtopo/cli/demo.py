"""``microtopo demo``: the whole job on a synthetic engraved rock surface."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ._common import add_verbosity, join_warm_up, positive_int, warm_extraction
from .extract import add_extract_options, options_from, output_options_from

DEFAULT_DIR = "microtopo-demo"
DEMO_POINTS = 1_000_000


#: The line of ``microtopo --help``.
HELP = "extract the maps of a synthetic engraved rock scan"


def _is_previous_demo(out: Path) -> bool:
    """Whether ``out`` holds a previous demo and nothing else (its own files only), which
    the demo replaces without ``--overwrite``."""
    try:
        meta = json.loads((out / "metadata.json").read_text())
        return bool(meta.get("demo")) and {p.name for p in out.iterdir()} <= set(meta["files"])
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        return False


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "demo",
        help=HELP,
        description="Generate a synthetic rock-art scan (about 1 million points, with "
        "engravings), extract its topography maps and write them with an overview figure.",
    )
    parser.add_argument(
        "-o",
        "--output",
        default=DEFAULT_DIR,
        metavar="DIR",
        help=f"output folder (default: ./{DEFAULT_DIR}; a previous demo there is replaced)",
    )
    parser.add_argument(
        "--n-points",
        type=positive_int,
        default=DEMO_POINTS,
        metavar="N",
        help=f"points of the synthetic scan (default: {DEMO_POINTS:,})",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic scan")
    add_extract_options(parser)
    add_verbosity(parser)
    parser.set_defaults(func=run, figure=True)


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_dir
    from .._jit import announce_first_compile
    from ..datasets import kernels_cached, synthetic_scan
    from ..pipeline import extract_to_folder

    out = Path(args.output)
    overwrite = args.overwrite or _is_previous_demo(out)
    check_output_dir(out, overwrite=overwrite)  # before generating the scan
    announce_first_compile(kernels_cached(), quiet=args.quiet)
    if getattr(args, "own_process", False):
        warm_extraction(figure=True)  # kernels and matplotlib load while the scan is made
    try:
        cloud = synthetic_scan(seed=args.seed, n_points=args.n_points)
        path = extract_to_folder(
            cloud,
            out,
            options_from(args),
            points=args.points,
            figure=True,
            overwrite=overwrite,
            quiet=args.quiet,
            extra_metadata={"demo": True, "input": f"synthetic_scan(seed={args.seed})"},
            outputs=output_options_from(args),
        )
    finally:
        join_warm_up()  # no thread left in a kernel as the interpreter exits
    if not args.quiet:
        print(f"demo maps of a synthetic {len(cloud):,}-point scan written to {path.resolve()}")
        print(f"  look at {path / 'overview.png'} first; metadata in {path / 'metadata.json'}")
    return 0
