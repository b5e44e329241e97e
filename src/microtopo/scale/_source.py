"""Point sources for the out-of-core paths: ranges, read-ahead, the spill.

Streaming and Dask workers read binary PLY and LAS/LAZ by ranges
(:mod:`microtopo.io.ranges`), every other format through :func:`microtopo.io.iter_points`;
streaming reads each chunk ahead on a thread (:func:`prefetched`), and keeps the decoded
points of an input that is slow to decode (:func:`spills`) for its later passes.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TypeVar

from ..io.ranges import (
    first_rgb_mode,
    is_mesh_file,
    point_count,
    random_access,
    read_into,
    read_range,
)

__all__ = [
    "first_rgb_mode",
    "is_mesh_file",
    "point_count",
    "prefetched",
    "random_access",
    "read_into",
    "read_range",
    "spills",
]

T = TypeVar("T")


def _format_name(path: Path, format: str | None) -> str:
    from ..io import format_for_path, get_format

    fmt = get_format(format) if format is not None else format_for_path(path)
    return fmt.name


def spills(path: str | os.PathLike[str], format: str | None = None) -> bool:
    """Whether streaming keeps the decoded points of pass 1 for the later passes: every
    input but binary PLY and uncompressed LAS (read at disk speed as they are)."""
    p = Path(path)
    name = _format_name(p, format)
    if name == "ply":
        return not random_access(p, format)
    if name in ("las", "laz"):
        from ..io.las import read_las_header

        return bool(read_las_header(p)["compressed"])
    return True


def prefetched(items: Iterator[T]) -> Iterator[T]:
    """``items``, each produced by a thread while the caller works on the one before.

    Reading (file reads, decompression, the readers' column copies) releases the GIL, so
    the next chunk is read while the kernels run on this one: one chunk more in memory.
    The producing thread runs every step of ``items`` (generators holding a file open are
    fine) and stops when the caller does; its exceptions are raised in the caller.
    """
    import queue
    import threading

    q: queue.Queue[tuple[int, Any]] = queue.Queue(maxsize=1)
    stop = threading.Event()

    def put(item: tuple[int, Any]) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put((0, item)):
                    return
            put((1, None))
        except BaseException as exc:  # handed to the caller
            put((2, exc))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=produce, name="microtopo-read", daemon=True)
    thread.start()
    try:
        while True:
            kind, value = q.get()
            if kind == 1:
                return
            if kind == 2:
                raise value
            yield value
    finally:
        stop.set()
        thread.join()
