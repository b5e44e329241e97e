"""Gradient features: HOG (scikit-image) and SIFT descriptors at the block centres."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, MissingDependencyError
from . import _kernels
from ._base import ChannelBlocks, Feature, block_means, check_float, check_int

__all__ = ["HOG", "SIFT"]

_BLOCK_NORMS = ("L1", "L1-sqrt", "L2", "L2-Hys")


@dataclass(frozen=True)
class HOG(Feature):
    """Histogram of oriented gradients of the block (Dalal & Triggs 2005).

    ``skimage.feature.hog`` on the gap-filled block with ``cells`` x ``cells`` cells of
    ``B // cells`` pixels (the central ``cells * (B // cells)`` pixels of the block; the at
    most ``cells - 1`` left over are split between the two sides), ``cells_per_block`` x
    ``cells_per_block`` cells per normalisation block, ``orientations`` unsigned
    orientation bins. Defaults: 4 x 4 cells, 2 x 2 per block (Dalal-Triggs), 9 bins,
    L2-Hys: (4 - 2 + 1)^2 x 2 x 2 x 9 = 324 values.

    Examples
    --------
    >>> HOG().n_values
    324
    """

    name = "hog"
    orientations: int = 9
    cells: int = 4
    cells_per_block: int = 2
    block_norm: str = "L2-Hys"

    def __post_init__(self) -> None:
        check_int("HOG orientations", self.orientations, 1, 360)
        check_int("HOG cells", self.cells, 1, 64)
        check_int("HOG cells_per_block", self.cells_per_block, 1, self.cells)
        if self.block_norm not in _BLOCK_NORMS:
            raise InputError(
                f"HOG block_norm must be one of {', '.join(_BLOCK_NORMS)}, got {self.block_norm!r}"
            )

    def value_names(self) -> list[str]:
        nb = self.cells - self.cells_per_block + 1
        n = nb * nb * self.cells_per_block**2 * self.orientations
        return [f"hog[{k}]" for k in range(n)]

    def check(self, block_px: int, representation: str) -> None:
        if block_px < 2 * self.cells:
            raise InputError(
                f"HOG with {self.cells} x {self.cells} cells needs a block of at least "
                f"{2 * self.cells} pixels, got {block_px}; use a larger block or fewer cells"
            )

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        from skimage.feature import hog

        ppc = blocks.size // self.cells
        used = ppc * self.cells
        start = (blocks.size - used) // 2
        out = np.empty((blocks.n, self.n_values), dtype=np.float64)
        for part in blocks.chunks():
            x = blocks.patches(part)[:, start : start + used, start : start + used]
            for i, patch in enumerate(x):
                out[part.start + i] = hog(
                    patch,
                    orientations=self.orientations,
                    pixels_per_cell=(ppc, ppc),
                    cells_per_block=(self.cells_per_block, self.cells_per_block),
                    block_norm=self.block_norm,
                    feature_vector=True,
                )
        return out


@dataclass(frozen=True)
class SIFT(Feature):
    """SIFT descriptor (Lowe 2004) at every block centre, with a block-sized scale.

    One upright (orientation 0) descriptor per block, its window the block: ``cells`` x
    ``cells`` cells of B/cells pixels, ``orientations`` bins, Gaussian weight sigma = B/2,
    trilinear votes (samples up to half a cell beyond the window vote too), L2 norm,
    clipping at 0.2, L2 norm again (128 values by default, unit length). As in SIFT, the
    gradients are taken on the channel smoothed at the keypoint scale, where a cell is
    3 sigma wide: sigma = B / (3 cells) pixels, with a normalised Gaussian that ignores
    missing pixels (:func:`~microtopo.masked_gaussian`); what is still missing takes the
    block mean. A block without any gradient gives the zero vector.

    Checked against OpenCV 5.1 (``SIFT.compute`` at the same centres, ``size = B/6``,
    angle 0) on a smooth random texture: with ``smoothing=1.6`` -- what OpenCV does for
    keypoints of octave 0, whatever their size -- the descriptors agree to a cosine of
    0.997 on average for B = 48 (0.988 for B = 24); at the default block scale they differ
    by design (cosine 0.92 for B = 48).

    ``backend="opencv"`` uses OpenCV's ``SIFT.compute`` instead, at the same centres with
    ``size = B / 6`` (its cells are 1.5 x size wide) and angle 0, on the channel scaled to
    8 bits on its fixed value range (missing pixels: the channel's median). It needs the
    optional ``opencv-python-headless``; its descriptors are scaled to a norm of about 512.

    Parameters
    ----------
    cells : int
        Cells per side (4: 4 x 4 x 8 = 128 values).
    orientations : int
        Orientation bins per cell.
    smoothing : float, optional
        Gaussian sigma in pixels applied before the gradients; default ``B / (3 cells)``.
    backend : {"numba", "opencv"}

    Examples
    --------
    >>> SIFT().n_values
    128
    """

    name = "sift"
    cells: int = 4
    orientations: int = 8
    smoothing: float | None = None
    backend: str = "numba"

    def __post_init__(self) -> None:
        check_int("SIFT cells", self.cells, 1, 16)
        check_int("SIFT orientations", self.orientations, 2, 64)
        if self.smoothing is not None:
            check_float("SIFT smoothing", self.smoothing)
        if self.backend not in ("numba", "opencv"):
            raise InputError(f"SIFT backend must be 'numba' or 'opencv', got {self.backend!r}")
        if self.backend == "opencv" and (self.cells, self.orientations) != (4, 8):
            raise InputError("the OpenCV SIFT backend has 4 x 4 cells and 8 orientations only")

    @property
    def uses_range(self) -> bool:
        return self.backend == "opencv"

    def value_names(self) -> list[str]:
        return [
            f"sift[{i},{j},{o}]"
            for i in range(self.cells)
            for j in range(self.cells)
            for o in range(self.orientations)
        ]

    def check(self, block_px: int, representation: str) -> None:
        if block_px < 2 * self.cells:
            raise InputError(
                f"SIFT with {self.cells} x {self.cells} cells needs a block of at least "
                f"{2 * self.cells} pixels, got {block_px}"
            )

    def sigma_px(self, block_px: int) -> float:
        """Smoothing scale in pixels: a cell is 3 sigma wide (unless ``smoothing``)."""
        if self.smoothing is not None:
            return float(self.smoothing)
        return block_px / (3.0 * self.cells)

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        if self.backend == "opencv":
            return self._opencv(blocks)
        from ..topography import masked_gaussian

        smoothed = masked_gaussian(blocks.values, self.sigma_px(blocks.size))
        fill = block_means(smoothed, blocks.origins, blocks.size)
        fill = np.where(np.isfinite(fill), fill, blocks.means)
        margin = math.ceil(blocks.size / (2 * self.cells)) + 1
        out = np.empty((blocks.n, self.n_values), dtype=np.float64)
        for part in blocks.chunks():
            x = blocks.patches(part, margin=margin, source=smoothed, fill=fill)
            _kernels.sift_descriptors(x, blocks.size, self.cells, self.orientations, out[part])
        return out

    def _opencv(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        cv2 = _import_cv2()
        lo, hi = blocks.value_range
        values = blocks.filled
        finite = np.isfinite(values)
        fill = float(np.median(values[finite])) if finite.any() else lo
        img = np.where(finite, values, fill)
        img8 = np.clip(np.rint((img - lo) / (hi - lo) * 255.0), 0, 255).astype(np.uint8)
        half = blocks.size / 2.0 - 0.5
        kps = [
            cv2.KeyPoint(float(c + half), float(r + half), blocks.size / 6.0, 0.0)
            for r, c in blocks.origins
        ]
        kps_out, des = cv2.SIFT_create().compute(img8, kps)
        if des is None or len(kps_out) != len(kps):
            raise InputError("OpenCV dropped some keypoints; use the numba backend")
        return np.asarray(des, dtype=np.float64)


def _import_cv2() -> Any:
    try:
        import cv2
    except ImportError:
        raise MissingDependencyError(
            "SIFT backend 'opencv' needs OpenCV: pip install opencv-python-headless "
            "(or use the default backend 'numba')"
        ) from None
    return cv2
