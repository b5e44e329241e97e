"""Texture features: local binary patterns (LBP) and grey-level co-occurrence (GLCM)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import _kernels
from ._base import ChannelBlocks, Feature, check_float, check_int

__all__ = ["GLCM", "GLCM_PROPERTIES", "LBP", "glcm_offsets"]

#: The GLCM properties, in output order.
GLCM_PROPERTIES = ("contrast", "dissimilarity", "homogeneity", "energy", "correlation", "ASM")


@dataclass(frozen=True)
class LBP(Feature):
    """Histogram of rotation-invariant uniform local binary patterns (Ojala et al. 2002).

    The codes are scikit-image's ``local_binary_pattern(image, P, R, method="uniform")``
    (riu2): P neighbours on a circle of radius R, bilinearly interpolated, compared with
    ``>=`` to the centre; a uniform pattern (at most two 0/1 transitions) is coded by its
    number of ones (0..P), every other pattern by P+1. They are computed directly on the
    float values (no quantisation) at every pixel of the block that has a value, with
    neighbours taken from the gap-filled map, beyond the block too (so a block's border
    pixels keep their real neighbours; a missing or off-map neighbour takes the block
    mean). The histogram of the P+2 codes sums to 1.

    Parameters
    ----------
    points : int
        P, neighbours on the circle (the paper: 8).
    radius : float
        R, in pixels (the paper: 1).

    Examples
    --------
    >>> LBP().n_values, LBP(points=16, radius=2).n_values
    (10, 18)
    """

    name = "lbp"
    points: int = 8
    radius: float = 1.0

    def __post_init__(self) -> None:
        check_int("LBP points", self.points, 1, 64)
        check_float("LBP radius", self.radius)

    def value_names(self) -> list[str]:
        return [f"lbp[{k}]" for k in range(self.points + 2)]

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        p = self.points
        angles = 2 * np.pi * np.arange(p) / p
        rp = np.round(-self.radius * np.sin(angles), 5)
        cp = np.round(self.radius * np.cos(angles), 5)
        margin = math.ceil(self.radius)
        out = np.empty((blocks.n, p + 2), dtype=np.float64)
        for part in blocks.chunks():
            x = blocks.patches(part, margin=margin)
            org = np.ascontiguousarray(blocks.origins[part])
            _kernels.lbp_histograms(blocks.values, x, org, blocks.size, margin, rp, cp, out[part])
        return out


def _round_half_away(x: float) -> int:
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def glcm_offsets(distances: tuple[int, ...], angles: tuple[float, ...]) -> NDArray[np.int64]:
    """(row, col) pixel offsets of every (angle, distance) pair, angle-major.

    As scikit-image's ``graycomatrix``: ``(round(sin(a) d), round(cos(a) d))``, rounding
    halves away from zero (so at 45° the distances 1 and 2 both give the offset (1, 1)).

    Examples
    --------
    >>> glcm_offsets((1,), (0.0, 90.0)).tolist()
    [[0, 1], [1, 0]]
    """
    out = []
    for a in angles:
        s, c = math.sin(math.radians(a)), math.cos(math.radians(a))
        out += [(_round_half_away(s * d), _round_half_away(c * d)) for d in distances]
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


@dataclass(frozen=True)
class GLCM(Feature):
    """Grey-level co-occurrence matrix properties (Haralick et al. 1973).

    Values are quantised to ``levels`` levels on the channel's fixed value range (the same
    for the whole data set; values beyond it go to the end levels). For every distance and
    angle, the symmetric, normalised co-occurrence matrix of the pixel pairs *inside the
    block* whose two pixels have a value gives six properties (scikit-image's
    ``graycoprops`` definitions): contrast, dissimilarity, homogeneity, energy,
    correlation, ASM. Output order: property, then angle, then distance (or property,
    distance with ``average_angles``).

    A constant block is degenerate: all its pairs fall in one diagonal cell, so contrast
    = dissimilarity = 0, homogeneity = energy = ASM = 1, and correlation (0/0) is set to 1,
    as scikit-image does. An offset with no valid pair in the block gives NaN.

    Parameters
    ----------
    levels : int
        Grey levels (2-256).
    distances : tuple of int
        Pixel distances.
    angles : tuple of float
        Angles in degrees (0 = along the rows, 90 = down the columns).
    average_angles : bool
        Average each property over the angles (rotation invariance).

    Examples
    --------
    >>> GLCM().n_values, GLCM(average_angles=True).n_values
    (72, 18)
    """

    name = "glcm"
    levels: int = 16
    distances: tuple[int, ...] = (1, 2, 4)
    angles: tuple[float, ...] = (0.0, 45.0, 90.0, 135.0)
    average_angles: bool = False

    def __post_init__(self) -> None:
        check_int("GLCM levels", self.levels, 2, 256)
        dist = tuple(self.distances)
        ang = tuple(float(a) for a in self.angles)
        if not dist or not ang:
            raise InputError("GLCM needs at least one distance and one angle")
        for d in dist:
            check_int("a GLCM distance", d, 1)
        for a in ang:
            check_float("a GLCM angle", a, positive=False)
        object.__setattr__(self, "distances", tuple(int(d) for d in dist))
        object.__setattr__(self, "angles", ang)

    @property
    def uses_range(self) -> bool:
        return True

    def value_names(self) -> list[str]:
        names = []
        for prop in GLCM_PROPERTIES:
            if self.average_angles:
                names += [f"glcm:{prop}:d{d}" for d in self.distances]
            else:
                names += [f"glcm:{prop}:a{a:g}:d{d}" for a in self.angles for d in self.distances]
        return names

    def check(self, block_px: int, representation: str) -> None:
        if max(self.distances) >= block_px:
            raise InputError(
                f"GLCM distance {max(self.distances)} is not smaller than the block "
                f"({block_px} pixels); use shorter distances or a larger block"
            )

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        lo, hi = blocks.value_range
        offsets = glcm_offsets(self.distances, self.angles)
        raw = np.empty((blocks.n, len(GLCM_PROPERTIES), offsets.shape[0]), dtype=np.float64)
        _kernels.glcm_properties(
            blocks.values, blocks.origins, blocks.size, lo, hi, self.levels, offsets, raw
        )
        if self.average_angles:
            shaped = raw.reshape(blocks.n, len(GLCM_PROPERTIES), len(self.angles), -1)
            return shaped.mean(axis=2).reshape(blocks.n, -1)
        return raw.reshape(blocks.n, -1)
