"""The one place where numba JIT options are chosen.

Kernels are compiled lazily on first call and cached on disk (``cache=True``): beside the
package (``__pycache__``) where that folder is writable, else in the per-user cache folder
numba falls back to (``~/.cache/numba``; or ``NUMBA_CACHE_DIR``), so a system-wide or
container install compiles once per user, not on every run. ``parallel`` is requested only
for kernels where it was measured to help (compiling a parallel loop costs several seconds
on the first run; see ``DESIGN.md``, "First run"). Set ``NUMBA_DISABLE_JIT=1`` to run every
kernel as plain Python (slow, but with ordinary tracebacks).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

#: About how long the first run of ``microtopo demo`` / ``extract`` compiles (measured on
#: 2 cores, ``benchmarks/bench_cli.py``), for the one-time notice.
FIRST_COMPILE_SECONDS = 20


def jit(*, parallel: bool = False) -> Callable[[F], F]:
    """Decorator compiling a kernel in nopython mode with the project's options."""

    def wrap(func: F) -> F:
        compiled = numba.njit(cache=True, nogil=True, fastmath=False, parallel=parallel)(func)
        return cast(F, compiled)

    return wrap


prange = numba.prange


def is_cached(kernel: Any) -> bool:
    """Whether ``kernel`` (a dispatcher of :func:`jit`) has been compiled into the on-disk
    cache before (by any process); True where that cannot be told."""
    try:
        return bool(os.path.exists(kernel._cache._cache_file._index_path))
    except AttributeError:  # JIT disabled, or numba's cache internals changed
        return True


_announced = False


def announce_first_compile(kernel: Any, *, quiet: bool = False) -> None:
    """On a terminal, say once that the kernels are being compiled, when ``kernel`` (one the
    job uses) is not in the cache yet: the first run after an install is slower."""
    global _announced
    if _announced or quiet or not sys.stderr.isatty() or is_cached(kernel):
        return
    _announced = True
    sys.stderr.write(
        f"compiling microtopo's kernels: once per installation, about "
        f"{FIRST_COMPILE_SECONDS} s; later runs start at once\n"
    )
    sys.stderr.flush()
