"""Interruptions within ``interrupts_raise`` (the command line's whole run): a signal that
lands while a finalizer runs still ends the run."""

from __future__ import annotations

import signal
import sys
import time
from typing import Any

import pytest

from microtopo._signals import Interrupted, interrupts_raise


class _SignalledWhileFreed:
    """Its finalizer receives ``signum``: the handler runs inside ``__del__``, where Python
    prints and drops what it raises."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        signal.raise_signal(self.signum)


class _FailsWhileFreed:
    def __del__(self) -> None:
        raise ValueError("freed badly")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interruption_inside_a_finalizer_still_interrupts(signum: int) -> None:
    started = time.monotonic()
    with pytest.raises(Interrupted) as info, interrupts_raise():
        obj = _SignalledWhileFreed(signum)
        del obj
        time.sleep(20)  # the signal sent again ends this at once
    assert info.value.signum == signum
    assert time.monotonic() - started < 15  # not the end of the sleep


def test_other_exceptions_of_finalizers_go_to_the_previous_hook(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[Any] = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(type(u.exc_value)))
    with interrupts_raise():
        obj = _FailsWhileFreed()
        del obj
    assert seen == [ValueError]
    assert sys.unraisablehook is not None and sys.unraisablehook.__name__ == "<lambda>"
