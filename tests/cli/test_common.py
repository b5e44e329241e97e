"""Command-line start-up: the kernels' warm-up thread and the garbage collector."""

from __future__ import annotations

import argparse
import gc
import logging

import pytest

from microtopo.cli import GC_THRESHOLDS, _setup_logging, main
from microtopo.cli._common import WARM_UP_THREAD, warm_extraction


def test_warm_up_loads_the_kernels_quietly(capsys) -> None:
    thread = warm_extraction()
    assert thread.name == WARM_UP_THREAD and thread.daemon
    thread.join(120)
    assert not thread.is_alive()
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


def test_the_warm_up_threads_log_records_are_not_shown(capsys) -> None:
    _setup_logging(argparse.Namespace(quiet=False, verbose=True))
    log = logging.getLogger("microtopo.test")
    log.info("from the job")
    record = log.makeRecord(log.name, logging.INFO, __file__, 1, "from the warm-up", (), None)
    record.threadName = WARM_UP_THREAD
    log.handle(record)
    err = capsys.readouterr().err
    assert "from the job" in err and "from the warm-up" not in err


def test_in_process_callers_keep_their_gc_thresholds(capsys) -> None:
    before = gc.get_threshold()
    with pytest.raises(SystemExit):
        main(["extract", "--help"])
    assert gc.get_threshold() == before != GC_THRESHOLDS
