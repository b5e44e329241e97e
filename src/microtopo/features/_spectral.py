"""The paper's proposed features: GHS (DCT of the value histogram) and SF (2D DCT).

DCT-II with orthonormal scaling (``scipy.fft.dct(x, type=2, norm="ortho")``):
``X_k = sqrt(2/N) c_k sum_n x_n cos(pi k (2n + 1) / (2N))``, ``c_0 = 1/sqrt(2)``, else 1.
Both features apply it as a matrix product to all blocks at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import _kernels
from ._base import ChannelBlocks, Feature, check_int

__all__ = ["GHS", "SF", "area_resampling_matrix", "dct_matrix"]


@lru_cache(maxsize=32)
def dct_matrix(n: int) -> NDArray[np.float64]:
    """The (n, n) orthonormal DCT-II matrix: ``dct(x, norm="ortho") == dct_matrix(n) @ x``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.fft import dct
    >>> x = np.arange(5.0)
    >>> bool(np.allclose(dct_matrix(5) @ x, dct(x, type=2, norm="ortho")))
    True
    """
    k = np.arange(n)[:, None]
    i = np.arange(n)[None, :]
    m = np.sqrt(2.0 / n) * np.cos(np.pi * k * (2 * i + 1) / (2 * n))
    m[0] /= np.sqrt(2.0)
    m.setflags(write=False)
    return m


@lru_cache(maxsize=32)
def area_resampling_matrix(out_size: int, in_size: int) -> NDArray[np.float64]:
    """(out, in) matrix of area-weighted (box) resampling; rows sum to 1.

    Output pixel k covers ``[k, k + 1) * in/out`` of the input; each input pixel counts by
    the length it shares with that interval. ``A @ X @ A.T`` resamples a square block.

    Examples
    --------
    >>> area_resampling_matrix(2, 4)
    array([[0.5, 0.5, 0. , 0. ],
           [0. , 0. , 0.5, 0.5]])
    """
    if out_size == in_size:
        m = np.eye(out_size)
    else:
        scale = in_size / out_size
        lo = np.arange(out_size)[:, None] * scale
        hi = lo + scale
        left = np.arange(in_size)[None, :]
        overlap = np.clip(np.minimum(hi, left + 1) - np.maximum(lo, left), 0.0, None)
        m = overlap / scale
    m.setflags(write=False)
    return m


@dataclass(frozen=True)
class GHS(Feature):
    """Global histogram shape: the first DCT-II coefficients of the block's value histogram.

    The histogram of the block's finite values has ``bins`` equal bins on the channel's
    fixed value range (the same for the whole data set, see
    :func:`~microtopo.features.value_ranges`); values beyond the range count in the end
    bins, so every histogram sums to 1. Default 64 bins: at least the 30 coefficients kept,
    and on a 43 x 43 block (3 mm at 0.07 mm) about 29 pixels per bin on average. The first
    coefficient is the constant ``1/sqrt(bins)`` (it is kept, as in the paper).

    Parameters
    ----------
    bins : int
        Histogram bins (>= ``coefficients``).
    coefficients : int
        Coefficients kept, from the lowest frequency (the paper: 30).

    Examples
    --------
    >>> GHS().n_values
    30
    """

    name = "ghs"
    bins: int = 64
    coefficients: int = 30

    def __post_init__(self) -> None:
        check_int("GHS coefficients", self.coefficients, 1)
        check_int("GHS bins", self.bins, self.coefficients, 65536)

    @property
    def uses_range(self) -> bool:
        return True

    def value_names(self) -> list[str]:
        return [f"ghs[{k}]" for k in range(self.coefficients)]

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        hist = self.histograms(blocks)
        return hist @ dct_matrix(self.bins)[: self.coefficients].T

    def histograms(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        """The normalised value histograms, shape (n_blocks, bins)."""
        lo, hi = blocks.value_range
        out = np.empty((blocks.n, self.bins), dtype=np.float64)
        _kernels.value_histograms(blocks.values, blocks.origins, blocks.size, lo, hi, out)
        return out


@dataclass(frozen=True)
class SF(Feature):
    """Spatial frequencies: the top-left DCT-II coefficients of the block.

    The block (gaps filled, see :mod:`microtopo.features`) is resampled to ``size`` x
    ``size`` pixels by area averaging when it has another size, so the coefficients are
    comparable across surfaces whose resolutions differ; then ``C = D X D^T`` with the
    orthonormal DCT-II matrix D, and the top-left ``coefficients`` x ``coefficients``
    square is kept in C order (index ``8u + v``, u the vertical frequency). The DC term
    ``C[0, 0] = size x mean`` is kept, as in the paper (on ``depth`` it carries the
    block's mean depth). Resampling and DCT are one matrix product per side.

    Parameters
    ----------
    size : int
        Side the block is resampled to, pixels.
    coefficients : int
        Side of the kept square (the paper: 8, so 64 values).

    Examples
    --------
    >>> SF().n_values
    64
    """

    name = "sf"
    size: int = 32
    coefficients: int = 8

    def __post_init__(self) -> None:
        check_int("SF coefficients", self.coefficients, 1)
        check_int("SF size", self.size, self.coefficients, 4096)

    def value_names(self) -> list[str]:
        k = self.coefficients
        return [f"sf[{u},{v}]" for u in range(k) for v in range(k)]

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        k = self.coefficients
        op = dct_matrix(self.size)[:k] @ area_resampling_matrix(self.size, blocks.size)
        out = np.empty((blocks.n, k * k), dtype=np.float64)
        for part in blocks.chunks():
            x = blocks.patches(part)
            out[part] = np.matmul(np.matmul(op, x), op.T).reshape(-1, k * k)
        return out

    def check(self, block_px: int, representation: str) -> None:
        if block_px < self.coefficients:
            raise InputError(
                f"SF keeps {self.coefficients} x {self.coefficients} coefficients but the "
                f"block is only {block_px} pixels; use a larger block"
            )
