"""in_bands: every band run, errors handed back, workers that never hold up the exit."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from microtopo import _jit


def test_every_band_is_run_once(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_jit, "threads", lambda: 3)
    monkeypatch.setattr(_jit, "_pool", None)
    hits = np.zeros(100, dtype=np.int64)

    def band(out: np.ndarray, lo: int, hi: int) -> None:
        out[lo:hi] += 1

    _jit.in_bands(band, 100, hits)
    assert (hits == 1).all()


def test_a_bands_error_reaches_the_caller(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_jit, "threads", lambda: 2)
    monkeypatch.setattr(_jit, "_pool", None)

    def band(lo: int, hi: int) -> None:
        if lo > 0:  # the band a worker runs
            raise ValueError(f"band {lo}:{hi}")

    with pytest.raises(ValueError, match="band 5:10"):
        _jit.in_bands(band, 10)


def test_the_workers_are_daemons(monkeypatch: pytest.MonkeyPatch) -> None:
    # an executor's workers are joined at exit: one stuck behind a lock an interrupted
    # main thread held (llvmlite's) hung an interrupted command at exit
    monkeypatch.setattr(_jit, "threads", lambda: 2)
    monkeypatch.setattr(_jit, "_pool", None)
    seen: list[threading.Thread] = []
    _jit.in_bands(lambda lo, hi: seen.append(threading.current_thread()), 2)
    workers = [t for t in seen if t is not threading.main_thread()]
    assert len(workers) == 1 and workers[0].daemon
