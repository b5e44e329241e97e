"""Options of the height-map inputs and the ISO cutoff, shared by ``extract``, ``info`` and
``parameters``."""

from __future__ import annotations

import argparse
import re

from ._common import positive_float

_LENGTH = re.compile(r"^\s*(\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*[A-Za-zµμ]*\s*$")


def cutoff_value(text: str) -> str:
    """Parse ``--cutoff``: a length with an optional unit (``250um``, ``0.8mm``, ``2.5``);
    the conversion to the data's unit happens once its unit is known (argparse type)."""
    if not _LENGTH.match(text):
        raise argparse.ArgumentTypeError(
            f"expected a length such as 250um, 0.8mm or a number in the data's unit, got {text!r}"
        )
    return text.strip()


def add_cutoff_option(group: argparse._ActionsContainer) -> None:
    """``--cutoff`` (into the group of the other ways to set the Gaussian)."""
    group.add_argument(
        "--cutoff",
        type=cutoff_value,
        metavar="LC",
        help="ISO 16610-61 cutoff wavelength lambda_c of the Gaussian, with a unit (250um, "
        "0.8mm) or in the data's unit: sigma = 0.18739 lambda_c (the metrology way to set "
        "--sigma)",
    )


def add_height_map_options(parser: argparse.ArgumentParser) -> None:
    """``--pixel-size`` and ``--channel``."""
    group = parser.add_argument_group(
        "height maps",
        "X3P, SUR, PLU, AL3D, DATX, SDF, MNT, FRT, ... (microtopo[metrology]), TIFF/GeoTIFF "
        "DEMs and 2D NPY/NPZ arrays: the grid is the raster (no projection)",
    )
    group.add_argument(
        "--pixel-size",
        type=positive_float,
        metavar="P",
        help="pixel size of a height map, in the unit of its heights: needed for a 2D .npy "
        "array (read as an image, row 0 at the top) and a TIFF without GeoTIFF tags; "
        "replaces the file's own otherwise",
    )
    group.add_argument(
        "--channel",
        metavar="C",
        help="channel of an instrument file (index or name), page of a TIFF, array of an .npz",
    )
