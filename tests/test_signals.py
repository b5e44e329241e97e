"""Interruptions within ``interrupts_raise`` (the command line's whole run): a signal that
lands while a finalizer runs lets it finish, then ends the run."""

from __future__ import annotations

import importlib
import signal
import sys
import time
import weakref
from pathlib import Path
from typing import Any

import pytest

from microtopo import _signals
from microtopo._signals import Interrupted, interrupts_raise

SIGNALS = pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])


class _SignalledWhileFreed:
    """Its ``__del__`` receives ``signum`` (its handler runs there), then notes that it
    ran to its end."""

    def __init__(self, signum: int, finished: list[bool]) -> None:
        self.signum, self.finished = signum, finished

    def __del__(self) -> None:
        signal.raise_signal(self.signum)
        self.finished.append(True)


class _Freed:
    pass


@SIGNALS
def test_an_interruption_in_a_del_lets_it_finish_then_interrupts(signum: int) -> None:
    finished: list[bool] = []
    started = time.monotonic()
    with pytest.raises(Interrupted) as info, interrupts_raise():
        obj = _SignalledWhileFreed(signum, finished)
        del obj
        assert finished == [True]  # not cut short
        time.sleep(20)  # the signal, sent again, ends this at once
    assert info.value.signum == signum
    assert time.monotonic() - started < 15  # not the end of the sleep


@SIGNALS
def test_an_interruption_in_numbas_code_waits_until_it_returns(
    signum: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A library of :data:`WAIT_IN` (here a stand-in: numba's code cannot be paused at a
    known instruction) is not cut short; the interruption comes once it returns."""
    (tmp_path / "fakelib").mkdir()
    (tmp_path / "fakelib" / "__init__.py").write_text(
        "import signal\n"
        "def load(signum, steps):\n"
        "    signal.raise_signal(signum)\n"
        "    steps.append('after the signal')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(_signals, "WAIT_IN", ("fakelib",))
    fakelib = importlib.import_module("fakelib")
    steps: list[str] = []
    started = time.monotonic()
    with pytest.raises(Interrupted) as info, interrupts_raise():
        fakelib.load(signum, steps)
        steps.append("returned")
        time.sleep(20)
    assert steps == ["after the signal", "returned"] and info.value.signum == signum
    assert time.monotonic() - started < 15
    monkeypatch.delitem(sys.modules, "fakelib")


@SIGNALS
def test_an_interruption_dropped_by_a_weakref_callback_still_interrupts(signum: int) -> None:
    started = time.monotonic()
    with pytest.raises(Interrupted) as info, interrupts_raise():
        obj = _Freed()
        weakref.finalize(obj, signal.raise_signal, signum)
        del obj  # Python drops the Interrupted its callback raises
        time.sleep(20)
    assert info.value.signum == signum
    assert time.monotonic() - started < 15


def test_other_exceptions_of_finalizers_go_to_the_previous_hook(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[Any] = []

    def hook(unraisable: Any) -> None:
        seen.append(type(unraisable.exc_value))

    def fail() -> None:
        raise ValueError("freed badly")

    monkeypatch.setattr(sys, "unraisablehook", hook)
    with interrupts_raise():
        obj = _Freed()
        weakref.finalize(obj, fail)
        del obj
    assert seen == [ValueError]
    assert sys.unraisablehook is hook  # given back
