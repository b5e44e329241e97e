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


SCAN_BAD_VALUE = -3


@jit()
def _read_int(buf, pos, size, signed, big_endian):  # pragma: no cover - compiled
    """The integer of ``size`` bytes at ``buf[pos]``."""
    value = np.int64(0)
    if big_endian:
        for b in range(size):
            value = (value << 8) | np.int64(buf[pos + b])
    else:
        for b in range(size):
            value = value | (np.int64(buf[pos + b]) << (8 * b))
    if signed and size < 8 and value >= (np.int64(1) << (8 * size - 1)):
        value -= np.int64(1) << (8 * size)
    return value


@jit()
def ply_list_scan(
    buf,
    start,
    count,
    is_list,
    sizes,
    item_sizes,
    signed,
    big_endian,
    which,
    item_signed,
    counts,
    flat,
    fill,
):  # pragma: no cover - compiled
    """Walk ``count`` items of a binary PLY element, collecting list property ``which``.

    Same layout arguments as :func:`scan_binary_element`. The length of the list in item
    ``i`` goes to ``counts[i]``; with ``fill`` its integer items (``item_sizes[which]``
    bytes, signed if ``item_signed``) are also written one after the other into ``flat``
    (sized ``counts.sum()`` by a first pass without ``fill``). Returns the offset past the
    element, or ``SCAN_TRUNCATED`` / ``SCAN_NEGATIVE_COUNT``.
    """
    end = buf.shape[0]
    pos = start
    nprop = sizes.shape[0]
    k = 0
    isz = item_sizes[which]
    for i in range(count):
        for p in range(nprop):
            size = sizes[p]
            if pos + size > end:
                return SCAN_TRUNCATED
            if is_list[p]:
                n = _read_int(buf, pos, size, signed[p], big_endian)
                if n < 0:
                    return SCAN_NEGATIVE_COUNT
                pos += size
                nbytes = n * item_sizes[p]
                if pos + nbytes > end:
                    return SCAN_TRUNCATED
                if p == which:
                    counts[i] = n
                    if fill:
                        for j in range(n):
                            flat[k] = _read_int(buf, pos + j * isz, isz, item_signed, big_endian)
                            k += 1
                pos += nbytes
            else:
                pos += size
    return pos


@jit()
def ascii_list_scan(
    tokens,
    count,
    is_list,
    which,
    counts,
    flat,
    fill,
):  # pragma: no cover - compiled
    """Like :func:`ply_list_scan` over the numbers of an ascii PLY element.

    Returns the number of tokens used, ``SCAN_TRUNCATED`` if they run out,
    ``SCAN_NEGATIVE_COUNT`` for a negative list length and ``SCAN_BAD_VALUE`` for a list
    length or index that is not a whole number.
    """
    end = tokens.shape[0]
    pos = np.int64(0)
    k = 0
    for i in range(count):
        for p in range(is_list.shape[0]):
            if pos >= end:
                return SCAN_TRUNCATED
            if is_list[p]:
                value = tokens[pos]
                if value != np.floor(value) or abs(value) > 2.0**53:
                    return SCAN_BAD_VALUE
                n = np.int64(value)
                if n < 0:
                    return SCAN_NEGATIVE_COUNT
                pos += 1
                if pos + n > end:
                    return SCAN_TRUNCATED
                if p == which:
                    counts[i] = n
                    if fill:
                        for j in range(n):
                            x = tokens[pos + j]
                            if x != np.floor(x) or abs(x) > 2.0**62:
                                return SCAN_BAD_VALUE
                            flat[k] = np.int64(x)
                            k += 1
                pos += n
            else:
                pos += 1
    return pos


LZF_CORRUPT = -1


@jit()
def lzf_decompress(src, dst):  # pragma: no cover - compiled
    """Decompress LZF data (the codec of PCD ``binary_compressed``) into ``dst``.

    Returns the number of bytes written, or ``LZF_CORRUPT`` if a literal run or a
    back-reference falls outside ``src`` or ``dst`` (corrupt data never reads or writes
    out of bounds).
    """
    ip = np.int64(0)
    op = np.int64(0)
    n_in = src.shape[0]
    n_out = dst.shape[0]
    while ip < n_in:
        ctrl = np.int64(src[ip])
        ip += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            run = ctrl + 1
            if ip + run > n_in or op + run > n_out:
                return LZF_CORRUPT
            for j in range(run):
                dst[op + j] = src[ip + j]
            ip += run
            op += run
        else:  # back-reference
            length = ctrl >> 5
            if length == 7:
                if ip >= n_in:
                    return LZF_CORRUPT
                length += np.int64(src[ip])
                ip += 1
            if ip >= n_in:
                return LZF_CORRUPT
            ref = op - ((ctrl & 0x1F) << 8) - np.int64(src[ip]) - 1
            ip += 1
            length += 2
            if ref < 0 or op + length > n_out:
                return LZF_CORRUPT
            for j in range(length):  # byte by byte: the source may overlap the output
                dst[op + j] = dst[ref + j]
            op += length
    return op


@jit()
def float_predictor(values: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """TIFF's floating-point predictor (Predictor 3, Adobe Photoshop TIFF Technical Note 3)
    of a tile of little-endian 4-byte floats, one sample a pixel: ``values`` is the tile's
    bytes, (rows, 4 * cols) uint8; each row of ``out`` (the same shape) gets the row's
    most significant bytes first, then the next ones (the bytes of every value in
    big-endian order, one plane after the other), then the difference of each byte from
    the one before it (mod 256). The bytes ``imagecodecs.floatpred_encode`` gives, about
    ten times faster (measured: ``DESIGN.md``, "Outputs")."""
    rows, width = values.shape
    cols = width // 4
    for r in range(rows):
        src = values[r]
        dst = out[r]
        for plane in range(4):
            byte = 3 - plane
            base = plane * cols
            for c in range(cols):
                dst[base + c] = src[4 * c + byte]
        for i in range(width - 1, 0, -1):
            dst[i] = (np.int32(dst[i]) - np.int32(dst[i - 1])) & 0xFF
