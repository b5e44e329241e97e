"""The one place where numba JIT options are chosen.

Kernels are compiled lazily on first call and cached on disk (``cache=True``); ``parallel``
is requested only for kernels where it was measured to help. Set ``NUMBA_DISABLE_JIT=1`` to
run every kernel as plain Python (slow, but with ordinary tracebacks).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def jit(*, parallel: bool = False) -> Callable[[F], F]:
    """Decorator compiling a kernel in nopython mode with the project's options."""

    def wrap(func: F) -> F:
        compiled = numba.njit(cache=True, nogil=True, fastmath=False, parallel=parallel)(func)
        return cast(F, compiled)

    return wrap


prange = numba.prange
