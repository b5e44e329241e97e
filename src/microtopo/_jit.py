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
import queue
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

# The few parallel kernels left prefer OpenMP: numba's default order tries TBB first, and a
# package that bundles an older libtbb (pymeshlab does) then makes every run warn "The TBB
# threading layer requires TBB version 2021 update 6 or later". A user's own choice
# (NUMBA_THREADING_LAYER, NUMBA_THREADING_LAYER_PRIORITY) is kept.
if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]  # type: ignore[attr-defined]

#: About how long the first run of ``microtopo demo`` / ``extract`` compiles (measured on
#: 2 cores, ``benchmarks/bench_cli.py``), for the one-time notice.
FIRST_COMPILE_SECONDS = 20


def jit(*, parallel: bool = False) -> Callable[[F], F]:
    """Decorator compiling a kernel in nopython mode with the project's options: cached,
    releasing the GIL, IEEE arithmetic (no fast-math), and numpy's error model (x / 0 is
    inf or NaN, as in a ``parallel=True`` loop, not a Python ZeroDivisionError)."""

    def wrap(func: F) -> F:
        compiled = numba.njit(
            cache=True, nogil=True, fastmath=False, parallel=parallel, error_model="numpy"
        )(func)
        return cast(F, compiled)

    return wrap


prange = numba.prange


def compiled() -> bool:
    """Whether kernels run compiled (False under ``NUMBA_DISABLE_JIT=1``), for a wrapper
    that has a compiled library's function to fall back on."""
    return not numba.config.DISABLE_JIT  # type: ignore[attr-defined]


class _BandPool:
    """Daemon threads that run the bands of :func:`in_bands` after the first.

    Not a ``ThreadPoolExecutor``: the interpreter joins an executor's workers at exit. A
    signal turned into an exception (``_signals.interrupts_raise``) can land while the main
    thread holds a library's lock, llvmlite's while numba loads a cached kernel, and a
    worker then waits on that lock forever: the interrupted command printed its message
    and hung at exit (seen in CI, ``tests/adversarial/test_signals.py``). Daemons do not
    hold the exit up.
    """

    def __init__(self, workers: int) -> None:
        self._tasks: queue.SimpleQueue[tuple[Future[Any], Callable[..., Any], tuple[Any, ...]]]
        self._tasks = queue.SimpleQueue()
        for k in range(workers):
            threading.Thread(target=self._work, name=f"microtopo_{k}", daemon=True).start()

    def submit(self, func: Callable[..., Any], *args: Any) -> Future[Any]:
        future: Future[Any] = Future()
        self._tasks.put((future, func, args))
        return future

    def _work(self) -> None:
        while True:
            future, func, args = self._tasks.get()
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(func(*args))
            except BaseException as exc:  # handed to the caller of in_bands
                future.set_exception(exc)


_pool: _BandPool | None = None
_pool_lock = threading.Lock()


def threads() -> int:
    """Threads a job uses: ``NUMBA_NUM_THREADS`` (default: the number of cores)."""
    return max(1, int(numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def in_bands(kernel: Callable[..., Any], n: int, *args: Any) -> None:
    """Run ``kernel(*args, lo, hi)`` over ``0 <= i < n`` in one band per thread.

    For serial kernels of independent lines (the filters, the map chain): they release the
    GIL, so Python threads run them on all cores, at the speed of a ``parallel=True`` loop
    and without its compile time. The calling thread runs the first band.
    """
    global _pool
    bands = min(threads(), n)
    if bands <= 1:
        kernel(*args, 0, n)
        return
    with _pool_lock:
        if _pool is None:
            _pool = _BandPool(threads() - 1)
        pool = _pool
    edges = [n * k // bands for k in range(bands + 1)]
    futures = [pool.submit(kernel, *args, edges[k], edges[k + 1]) for k in range(1, bands)]
    kernel(*args, edges[0], edges[1])
    for future in futures:
        future.result()


def is_cached(kernel: Any) -> bool:
    """Whether ``kernel`` (a dispatcher of :func:`jit`) has been compiled into the on-disk
    cache before (by any process); True where that cannot be told."""
    try:
        return bool(os.path.exists(kernel._cache._cache_file._index_path))
    except AttributeError:  # JIT disabled, or numba's cache internals changed
        return True


_announced = False


def announce_first_compile(cached: bool, *, quiet: bool = False) -> None:
    """On a terminal, say once that the kernels are being compiled, when the job's kernels
    are not ``cached`` yet (a package's ``kernels_cached()``): the first run after an
    install is slower."""
    global _announced
    if _announced or quiet or not sys.stderr.isatty() or cached:
        return
    _announced = True
    sys.stderr.write(
        f"compiling microtopo's kernels: once per installation, about "
        f"{FIRST_COMPILE_SECONDS} s; later runs start at once\n"
    )
    sys.stderr.flush()
