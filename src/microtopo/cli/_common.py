"""Option definitions shared by several subcommands."""

from __future__ import annotations

import argparse
import threading
from collections.abc import Callable


def add_verbosity(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` and ``--verbose``."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    group.add_argument("-v", "--verbose", action="store_true", help="print debugging details")


def vector3(text: str) -> tuple[float, float, float]:
    """Parse ``X,Y,Z`` into three floats (argparse type)."""
    parts = text.replace(" ", "").split(",")
    try:
        x, y, z = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected three comma-separated numbers such as 0,0,1, got {text!r}"
        ) from None
    return (x, y, z)


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """Parse an integer >= 1 (argparse type)."""
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def resolution_value(text: str) -> float | str:
    """Parse ``--resolution``: a length > 0, or ``mean`` / ``nn`` (argparse type)."""
    if text in ("mean", "nn"):
        return text
    try:
        return positive_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected a length > 0, 'mean' or 'nn', got {text!r}"
        ) from None


#: The name of the thread :func:`warm_extraction` loads kernels in (the command line does
#: not show that thread's log records).
WARM_UP_THREAD = "microtopo-warm-up"


def warm_extraction(*, figure: bool = False) -> threading.Thread:
    """Load the kernels of an in-memory extraction and of its writing on a daemon thread
    while the command reads or makes its input: a tiny extraction of a coloured, labelled
    cloud, the hillshade of its depth and a float TIFF tile of it; with ``figure``,
    matplotlib's figure and Agg canvas are imported too (0.3-0.6 s, otherwise at the start
    of the writing). Returns the thread.

    Loading a command's cached kernels takes 0.5-0.8 s, much of it in LLVM with the GIL
    released, and reading the input is mostly I/O and copies that release it too, so the
    two overlap. Not done before the first compile (the kernels not cached): compiling
    kernels the job may not need would then delay the ones it does. An error is dropped
    (the job meets it itself). The modules are imported here, before the thread starts:
    two threads importing modules that import each other can see them half-initialised.
    """
    import numpy as np

    from .. import PointCloud, extract
    from ..io.tiff import encode_tiles
    from ..topography import kernels_cached
    from ..viz import hillshade

    def task() -> None:
        if not kernels_cached():
            return
        rng = np.random.default_rng(0)
        n = 48
        g = np.mgrid[0:n, 0:n].reshape(2, -1).T.astype(np.float64)
        xyz = np.c_[g, 0.05 * rng.standard_normal(len(g))]
        rgb = rng.integers(0, 256, (len(g), 3), dtype=np.uint8)
        labels = (g[:, 0] > n / 2).astype(np.int32)
        try:
            maps = extract(PointCloud(xyz, rgb=rgb, labels=labels))
            hillshade(maps.depth, maps.resolution, z_factor=-1.0, as_bytes=True)
            encode_tiles(maps.depth[:1, :1])  # the float TIFFs' predictor
            if figure:  # imported by no other module of the job before the writing
                import matplotlib.backends.backend_agg
                import matplotlib.figure  # noqa: F401
        except Exception:  # a warm-up only: the job reports its own errors
            return

    return start_warm_up(task)


_warm_ups: list[threading.Thread] = []


def start_warm_up(task: Callable[[], None]) -> threading.Thread:
    """Run a command's warm-up ``task`` on a daemon thread named :data:`WARM_UP_THREAD`
    (its log records are not shown), to be waited for by :func:`join_warm_up`."""
    thread = threading.Thread(target=task, name=WARM_UP_THREAD, daemon=True)
    thread.start()
    _warm_ups.append(thread)
    return thread


def join_warm_up() -> None:
    """Wait for the warm-up threads started (at most a second or two: a tiny extraction):
    a daemon thread still inside a kernel when the interpreter exits can crash it."""
    while _warm_ups:
        _warm_ups.pop().join()
