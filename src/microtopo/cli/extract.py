"""``microtopo extract INPUT -o OUTDIR``: topography maps of a scan."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ._common import (
    add_verbosity,
    join_warm_up,
    positive_float,
    positive_int,
    resolution_value,
    vector3,
    warm_extraction,
)
from ._surface import add_cutoff_option, add_height_map_options

if TYPE_CHECKING:
    from pathlib import Path

    from ..outputs.maps import OutputOptions
    from ..topography import ExtractOptions


#: The line of ``microtopo --help``.
HELP = "topography and enhanced topography maps of a scan"


def add_extract_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``extract`` and ``demo``: resolution, smoothing, plane."""
    from ..types import PLANE_METHODS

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
        type=positive_floats,
        metavar="S[,S2,...]",
        help="Gaussian standard deviation in the cloud's unit; several, comma-separated, give "
        "multi-scale maps (multi-band TIFFs, one band per sigma)",
    )
    scale.add_argument(
        "--window",
        type=positive_floats,
        metavar="W[,W2,...]",
        help="Gaussian support in pixels, the paper's W (sigma = W/6); default 62; several, "
        "comma-separated, give multi-scale maps",
    )
    add_cutoff_option(scale)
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
        help="direction out of the surface, toward the scanner (default: the scanner position "
        "the file records, else the mean of its point or face normals when they agree, else +z)",
    )
    parser.add_argument(
        "--plane-method",
        choices=PLANE_METHODS,
        default="lstsq",
        help="support plane: least squares (default), robust to outliers, or horizontal "
        "(terrain mode: the level plane of the coordinates, maps north-up with columns east; "
        "lidar/DEM inputs with a CRS then get GeoTIFFs GIS tools read without rotation)",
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
    add_output_options(parser)


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """``--outputs``, ``--npz``, ``--compression``, ``--preview-size``: which files, and how."""
    from ..io.tiff import COMPRESSIONS, DEFAULT_COMPRESSION
    from ..outputs.maps import OUTPUT_NAMES
    from ..viz import PREVIEW_MAX_SIDE

    group = parser.add_argument_group("outputs")
    group.add_argument(
        "--outputs",
        type=names_list,
        metavar="MAP[,MAP,...]",
        help=f"the maps to write as TIFF and PNG, from {','.join(OUTPUT_NAMES)} (default: "
        "all; color and labels where the scan has them)",
    )
    group.add_argument(
        "--npz",
        action="store_true",
        help="also write maps.npz, every map again in one NumPy file (the TIFFs hold the same "
        "maps; microtopo features reads either)",
    )
    group.add_argument(
        "--x3p",
        action="store_true",
        help="also write topography.x3p (the ISO S-L surface, heights up) and height.x3p (the "
        "levelled heights): X3P, ISO 25178-72, lengths in metres",
    )
    group.add_argument(
        "--compression",
        choices=COMPRESSIONS,
        default=DEFAULT_COMPRESSION,
        help=f"TIFF codec (default: {DEFAULT_COMPRESSION}, level 1 with a predictor; deflate "
        "is read by every TIFF reader, zstd by GDAL/QGIS/rasterio/tifffile and is 2x faster)",
    )
    group.add_argument(
        "--preview-size",
        type=preview_size,
        default=PREVIEW_MAX_SIDE,
        metavar="PX|full",
        help=f"longest side of the PNG renders in pixels, or 'full' (default: {PREVIEW_MAX_SIDE}; "
        "larger maps are shown by every k-th row and column, the TIFFs are full size)",
    )
    group.add_argument(
        "--fill",
        type=positive_int,
        metavar="R",
        help="fill the scattered empty pixels of depth, height, topography and hillshade "
        "within R pixels (normalised convolution; holes wider than about R stay empty; "
        "default: no filling)",
    )


def names_list(text: str) -> tuple[str, ...]:
    """Parse ``A[,B,...]`` into names (argparse type; checked by OutputOptions)."""
    names = tuple(part for part in text.replace(" ", "").split(",") if part)
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def preview_size(text: str) -> int | None:
    """Parse ``--preview-size``: a whole number of pixels, or 'full' (None)."""
    if text.strip().lower() == "full":
        return None
    return positive_int(text)


def output_options_from(args: argparse.Namespace) -> OutputOptions:
    """The :class:`~microtopo.outputs.maps.OutputOptions` of parsed arguments."""
    from ..outputs.maps import OUTPUT_NAMES, OutputOptions

    return OutputOptions(
        maps=args.outputs or OUTPUT_NAMES,
        npz=args.npz,
        x3p=args.x3p,
        compression=args.compression,
        preview_size=args.preview_size,
        fill=args.fill,
    )


def positive_floats(text: str) -> tuple[float, ...]:
    """Parse ``X[,Y,...]``: one or more finite numbers > 0 (argparse type)."""
    return tuple(positive_float(part) for part in text.replace(" ", "").split(","))


def add_curved_options(parser: argparse.ArgumentParser) -> None:
    """``--support``, ``--patches``, ``--multiscale``: curved surfaces and several scales."""
    group = parser.add_argument_group("curved surfaces and scales")
    group.add_argument(
        "--support",
        choices=("plane", "cylinder", "quadric"),
        default="plane",
        help="surface the relief is measured from: the plane (default), a fitted cylinder "
        "unrolled (arc length x axial length) or a quadric height field unrolled along its "
        "principal axes; writes area_scale.tif and length_scale.tif (the distortion)",
    )
    group.add_argument(
        "--patches",
        choices=("auto",),
        default=None,
        help="split the surface into quasi-planar patches (normal spread <= 15 degrees), "
        "each with its own support, and write their maps side by side (patch_id.tif says "
        "which pixel belongs to which patch)",
    )
    group.add_argument(
        "--multiscale",
        action="store_true",
        help="maps at several scales (default W = 15.5, 31, 62, 124 px, or the --sigma / "
        "--window list) as multi-band TIFFs",
    )


def options_from(args: argparse.Namespace) -> ExtractOptions:
    """The :class:`~microtopo.topography.ExtractOptions` of parsed arguments."""
    from ..topography import ExtractOptions

    return ExtractOptions(
        resolution=args.resolution,
        sigma=None if args.sigma is None else tuple(args.sigma),
        window=None if args.window is None else tuple(args.window),
        multiscale=bool(getattr(args, "multiscale", False)),
        support=getattr(args, "support", "plane"),
        patches=getattr(args, "patches", None),
        aggregate=args.aggregate,
        up=args.up,
        plane_method=args.plane_method,
        gaussian_method=args.gaussian_method,
        mesh_mode=getattr(args, "mesh_mode", None),
        cutoff=getattr(args, "cutoff", None),
    )


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "extract",
        help=HELP,
        description="Fit the support plane, project the points to a depth map, remove the "
        "global shape with a Gaussian and write the topography, valley and peak maps.",
    )
    parser.add_argument(
        "input",
        help="point cloud or mesh (PLY, LAS/LAZ, E57, PCD, OBJ, STL, XYZ/TXT/CSV[.gz], NPY/NPZ), "
        "or height map (X3P, SUR, PLU, AL3D, DATX, SDF, MNT, FRT, TIFF, 2D NPY/NPZ)",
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
    add_curved_options(parser)
    add_height_map_options(parser)
    add_scale_options(parser)
    add_verbosity(parser)
    parser.set_defaults(func=run)


def add_scale_options(parser: argparse.ArgumentParser) -> None:
    """Out-of-core options: streaming in bounded memory, or Dask."""
    group = parser.add_argument_group(
        "out of core",
        "stream the file in bounded memory (any of these options; also chosen by itself for "
        "a file too large for memory); the maps equal the in-memory ones (same --gaussian)",
    )
    group.add_argument(
        "--chunk-size",
        type=positive_int,
        metavar="N",
        help="points read at a time (default 2000000)",
    )
    group.add_argument(
        "--tile-size",
        type=positive_int,
        metavar="PX",
        help="tile side in pixels for filtering, a multiple of 16 (default 1024)",
    )
    group.add_argument(
        "--zarr",
        action="store_true",
        help="also write maps.zarr, every map as a Zarr array chunked by tile (needs zarr)",
    )
    group.add_argument(
        "--scratch-dir",
        metavar="DIR",
        help="where an out-of-core run keeps its band files (default: beside the output "
        "folder); with --scheduler, a folder on storage every worker reaches",
    )
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="run on Dask: start a local cluster of N worker processes",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on Dask: use the dask.distributed scheduler at ADDRESS (tcp://host:8786)",
    )


def run(args: argparse.Namespace) -> int:
    streamed = args.chunk_size or args.tile_size or args.workers or args.scheduler
    if getattr(args, "own_process", False) and not streamed:
        warm_extraction(figure=args.figure)  # the kernels load while the input is read
    try:
        out = _extract(args)
    finally:
        join_warm_up()  # no thread left in a kernel as the interpreter exits
    if not args.quiet:
        print(f"maps written to {out}")
    return 0


def _extract(args: argparse.Namespace) -> Path:
    from ..pipeline import extract_to_folder

    return extract_to_folder(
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
        chunk_size=args.chunk_size,
        tile_size=args.tile_size,
        workers=args.workers,
        scheduler=args.scheduler,
        zarr=args.zarr,
        scratch_dir=args.scratch_dir,
        outputs=output_options_from(args),
        pixel_size=args.pixel_size,
        channel=args.channel,
    )
