"""Numba kernels of the readers (validated and dispatched by :mod:`microtopo.io.ply`)."""

from __future__ import annotations

import numpy as np

from .._jit import jit

SCAN_TRUNCATED = -1
SCAN_NEGATIVE_COUNT = -2


@jit()
def scan_binary_element(
    buf: np.ndarray,
    start: int,
    count: int,
    is_list: np.ndarray,
    sizes: np.ndarray,
    item_sizes: np.ndarray,
    signed: np.ndarray,
    big_endian: bool,
) -> int:  # pragma: no cover - compiled
    """Byte offset just past ``count`` items of a binary PLY element with list properties.

    Property ``k`` is a scalar of ``sizes[k]`` bytes, or (``is_list[k]``) a list whose count
    is an integer of ``sizes[k]`` bytes (signed if ``signed[k]``) followed by that many
    items of ``item_sizes[k]`` bytes. Returns ``SCAN_TRUNCATED`` if the items run past the
    end of ``buf`` and ``SCAN_NEGATIVE_COUNT`` for a negative list count.
    """
    end = buf.shape[0]
    pos = start
    nprop = sizes.shape[0]
    for _ in range(count):
        for k in range(nprop):
            size = sizes[k]
            if pos + size > end:
                return SCAN_TRUNCATED
            if is_list[k]:
                value = np.int64(0)
                if big_endian:
                    for b in range(size):
                        value = (value << 8) | np.int64(buf[pos + b])
                else:
                    for b in range(size):
                        value = value | (np.int64(buf[pos + b]) << (8 * b))
                if signed[k] and value >= (np.int64(1) << (8 * size - 1)):
                    value -= np.int64(1) << (8 * size)
                if value < 0:
                    return SCAN_NEGATIVE_COUNT
                pos += size + value * item_sizes[k]
                if pos > end:
                    return SCAN_TRUNCATED
            else:
                pos += size
    return pos
