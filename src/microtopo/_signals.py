"""Interruptions: SIGINT and SIGTERM become an exception, so that cleanup code runs.

Python turns SIGINT into :class:`KeyboardInterrupt`, but SIGTERM (what ``kill``, a batch
scheduler or a container runtime sends) ends the process at once: no ``finally`` block
runs, and a job dies with its temporary output folder and scratch files on disk.
:func:`interrupts_raise` (installed by the command line for the whole run) makes both
signals raise :class:`Interrupted`, so the temporary outputs are removed on the way out and
the previous outputs are left as they were. Python runs a signal's handler wherever the
main thread is: also inside a finalizer (``__del__``: llvmlite frees numba's compiled code
that way) or a callback from C (LLVM's object cache, while numba loads a kernel), where an
exception is printed and dropped (the job went on) after cutting the code short (LLVM's
state half-changed: the process crashed, SIGSEGV or a double free, in 1 run in 25-50 of
the interrupted streamed write). There the interruption waits: it is sent again,
from another thread, until it lands in the job's own code (:func:`_must_wait`); one
dropped by another kind of finalizer (a weakref callback) is sent again by
:func:`_redeliver`.
:func:`signals_deferred` holds the signals for the few instructions that swap a finished
output into place, so an interruption never falls between the two renames.

A process killed outright (SIGKILL, the out-of-memory killer, a power cut) runs no code;
the temporary names it leaves carry the host and process id, and the next run that writes
beside them removes them (:func:`microtopo._atomic.remove_stale`).
"""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

__all__ = ["SIGNALS", "Interrupted", "exit_status", "interrupts_raise", "signals_deferred"]

#: The signals a run is interrupted by.
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted by ``signum`` (a KeyboardInterrupt, so ``except Exception``
    blocks let it through)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


def exit_status(exc: KeyboardInterrupt) -> int:
    """The conventional exit status of a process ended by this interruption: 128 + signal
    number (130 for SIGINT, 143 for SIGTERM)."""
    return 128 + (exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT))


#: How long an interruption that came where it must wait (:func:`_must_wait`) waits before
#: it is sent again.
REDELIVER_SECONDS = 0.01


#: The libraries in whose code an interruption waits (numba compiling or loading a kernel,
#: llvmlite's calls into LLVM and LLVM's callbacks into Python: an exception there leaves
#: LLVM's state half-changed; seen: SIGSEGV, a double free).
WAIT_IN = ("numba", "llvmlite")


def _raise(signum: int, frame: FrameType | None) -> None:
    if _must_wait(frame):
        _send_later(signum)
        return
    raise Interrupted(signum)


def _must_wait(frame: FrameType | None) -> bool:
    """Whether the main thread is where an exception would be dropped or would leave a
    half-done change: in a ``__del__`` (it would cut the finalizer short, and Python drops
    what it raises), in :func:`_redeliver`, or in the code of :data:`WAIT_IN`."""
    libs = tuple(
        os.path.dirname(mod.__file__) + os.sep
        for name in WAIT_IN
        if (mod := sys.modules.get(name)) is not None and mod.__file__
    )
    while frame is not None:
        code = frame.f_code
        if (
            code.co_name == "__del__"
            or code is _redeliver.__code__
            or code.co_filename.startswith(libs)
        ):
            return True
        frame = frame.f_back
    return False


def _send_later(signum: int) -> None:
    """Send ``signum`` to this process from another thread, in :data:`REDELIVER_SECONDS`
    (the kernel gives a process's signal to its main thread, whose handler then runs)."""
    timer = threading.Timer(REDELIVER_SECONDS, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def _redeliver(previous: Any, unraisable: Any) -> None:
    """``sys.unraisablehook`` within :func:`interrupts_raise`: an :class:`Interrupted`
    raised in another kind of finalizer (a weakref callback), which Python drops, is sent
    again (:func:`_send_later`); anything else goes to the ``previous`` hook."""
    exc = unraisable.exc_value
    if isinstance(exc, Interrupted):
        _send_later(exc.signum)
    else:
        previous(unraisable)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def interrupts_raise() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (main thread only;
    elsewhere the block runs unchanged), also when they come while a finalizer runs. The
    previous handlers come back afterwards."""
    if not _in_main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise) for s in SIGNALS}
    previous_hook = sys.unraisablehook
    sys.unraisablehook = hook = functools.partial(_redeliver, previous_hook)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if sys.unraisablehook is hook:
            sys.unraisablehook = previous_hook


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM while the block runs, then deliver the first one that came
    to the handler that was in place (main thread only)."""
    if not _in_main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        held.append(signum)

    previous: dict[signal.Signals, Any] = {s: signal.signal(s, hold) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if held:
            signal.raise_signal(held[0])
