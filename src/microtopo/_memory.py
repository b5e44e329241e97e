"""Memory: what this process may use, and byte counts in messages (the one home of both,
below every package: the readers, the rasterizer, the out-of-core paths and the features
all check their allocations against :func:`available_memory` before making them)."""

from __future__ import annotations

import math
import os

from .errors import InputError

__all__ = ["MEMORY_LIMIT_ENV", "available_memory", "human_bytes"]


#: Environment variable capping :func:`available_memory` (``4G``, ``500M``, bytes).
MEMORY_LIMIT_ENV = "MICROTOPO_MEMORY_LIMIT"


def available_memory() -> int:
    """Bytes of memory available to this process (MemAvailable on Linux), at most
    ``$MICROTOPO_MEMORY_LIMIT`` when set (a size such as ``4G``, ``500M`` or bytes): a cap
    for shared machines and containers, where MemAvailable shows the whole host."""
    limit = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if limit:
        return min(_parse_size(limit), _system_memory())
    return _system_memory()


def _parse_size(text: str) -> int:
    units = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
    body = text.upper().removesuffix("B").removesuffix("I")
    suffix = body[-1:] if body[-1:] in units else ""
    try:
        value = float(body[: len(body) - len(suffix)]) * units[suffix]
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InputError(
            f"{MEMORY_LIMIT_ENV} must be a size such as 4G, 500M or a number of bytes, got {text!r}"
        )
    return int(value)


def _system_memory() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 8 * 2**30


def human_bytes(nbytes: float) -> str:
    """A byte count for messages: ``1.5 GB``.

    Examples
    --------
    >>> human_bytes(1536), human_bytes(3 * 2**30)
    ('1.5 KB', '3.0 GB')
    """
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if nbytes < 1024 or unit == "PB":
            return f"{nbytes:.1f} {unit}"
        nbytes /= 1024
    raise AssertionError  # pragma: no cover
