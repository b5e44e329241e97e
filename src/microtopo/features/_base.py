"""What every block feature shares: the blocks of one channel, the feature base class.

The handling of missing values (the package docstring of :mod:`microtopo.features`) is
implemented here: :attr:`ChannelBlocks.filled` (the 8-neighbour gap fill),
:attr:`ChannelBlocks.means` (the block-mean fill) and :meth:`ChannelBlocks.patches`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import _kernels

__all__ = ["CHUNK_BLOCKS", "ChannelBlocks", "Feature"]

#: Blocks processed at once by the patch-based features (bounds their scratch memory).
CHUNK_BLOCKS = 2048


class ChannelBlocks:
    """The kept blocks of one channel of a representation, and derived maps, cached."""

    def __init__(
        self,
        representation: str,
        channel: str,
        values: NDArray[np.float64],
        origins: NDArray[np.int64],
        size: int,
        value_range: tuple[float, float] | None,
    ) -> None:
        self.representation = representation
        self.channel = channel
        self.values = values
        self.origins = origins
        self.size = size
        self._range = value_range

    @property
    def n(self) -> int:
        """Number of blocks."""
        return int(self.origins.shape[0])

    @property
    def value_range(self) -> tuple[float, float]:
        """The fixed (lo, hi) of the channel (for binning and quantisation)."""
        if self._range is None:  # pragma: no cover - block_features always sets it
            raise InputError("this feature needs a value range")
        return self._range

    @cached_property
    def filled(self) -> NDArray[np.float64]:
        """The channel with every missing pixel that has finite 8-neighbours filled."""
        out = np.empty_like(self.values)
        _kernels.fill_gaps(self.values, out)
        return out

    @cached_property
    def means(self) -> NDArray[np.float64]:
        """Mean of the finite values of every block."""
        return block_means(self.values, self.origins, self.size)

    def chunks(self) -> Iterator[slice]:
        """Slices of at most :data:`CHUNK_BLOCKS` blocks."""
        for start in range(0, self.n, CHUNK_BLOCKS):
            yield slice(start, min(self.n, start + CHUNK_BLOCKS))

    def patches(
        self,
        part: slice,
        *,
        margin: int = 0,
        source: NDArray[np.float64] | None = None,
        fill: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Blocks ``part`` of ``source`` (default: :attr:`filled`) with ``margin`` pixels.

        Missing and off-map pixels take ``fill`` (default: the block means).
        """
        src = self.filled if source is None else source
        fills = self.means if fill is None else fill
        origins = np.ascontiguousarray(self.origins[part])
        side = self.size + 2 * margin
        out = np.empty((origins.shape[0], side, side), dtype=np.float64)
        _kernels.patches(src, origins, self.size, margin, np.ascontiguousarray(fills[part]), out)
        return out


def block_means(
    values: NDArray[np.float64], origins: NDArray[np.int64], size: int
) -> NDArray[np.float64]:
    """Mean of the finite values of every block (NaN where there are none)."""
    counts = np.empty(origins.shape[0], dtype=np.int64)
    means = np.empty(origins.shape[0], dtype=np.float64)
    _kernels.block_finite(values, origins, size, counts, means)
    return means


@dataclass(frozen=True)
class Feature:
    """Base class of the block features; subclasses are frozen dataclasses of parameters.

    A subclass sets ``name`` and implements :meth:`value_names` and :meth:`compute`.
    """

    name: ClassVar[str] = ""

    @property
    def uses_range(self) -> bool:
        """True when the feature bins or quantises values on a fixed range."""
        return False

    def value_names(self) -> list[str]:
        """Names of the output columns (without the channel prefix)."""
        raise NotImplementedError

    @property
    def n_values(self) -> int:
        """Number of output columns per channel."""
        return len(self.value_names())

    def check(self, block_px: int, representation: str) -> None:
        """Raise :class:`InputError` if the feature cannot run on these blocks."""

    def compute(self, blocks: ChannelBlocks) -> NDArray[np.float64]:
        """Feature matrix of shape (n_blocks, n_values)."""
        raise NotImplementedError

    def params(self) -> dict[str, Any]:
        """The parameters, JSON-ready."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


def check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    """``value`` as an int within [low, high], else an :class:`InputError`."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
    if ok:
        value = int(value)
        ok = value >= low and (high is None or value <= high)
    if not ok:
        span = f">= {low}" if high is None else f"between {low} and {high}"
        raise InputError(f"{name} must be an integer {span}, got {value!r}")
    return int(value)


def check_float(name: str, value: Any, *, positive: bool = True) -> float:
    """``value`` as a finite float (> 0 if ``positive``), else an :class:`InputError`."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(x) or (positive and x <= 0):
        raise InputError(f"{name} must be a finite number{' > 0' if positive else ''}, got {x}")
    return x
