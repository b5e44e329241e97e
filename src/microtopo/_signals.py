"""Interruptions: SIGINT and SIGTERM become an exception, so that cleanup code runs.

Python turns SIGINT into :class:`KeyboardInterrupt`, but SIGTERM (what ``kill``, a batch
scheduler or a container runtime sends) ends the process at once: no ``finally`` block
runs, and a job dies with its temporary output folder and scratch files on disk.
:func:`interrupts_raise` (installed by the command line for the whole run) makes both
signals raise :class:`Interrupted`, so the temporary outputs are removed on the way out and
the previous outputs are left as they were. :func:`signals_deferred` holds the signals for
the few instructions that swap a finished output into place, so an interruption never
falls between the two renames.

A process killed outright (SIGKILL, the out-of-memory killer, a power cut) runs no code;
the temporary names it leaves carry the host and process id, and the next run that writes
beside them removes them (:func:`microtopo._atomic.remove_stale`).
"""

from __future__ import annotations

import contextlib
import signal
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


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def interrupts_raise() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (main thread only;
    elsewhere the block runs unchanged). The previous handlers come back afterwards."""
    if not _in_main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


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
