"""Command-line start-up: the kernels' warm-up thread and the garbage collector."""

from __future__ import annotations

import argparse
import gc
import logging

import pytest

from microtopo.cli import GC_THRESHOLDS, _setup_logging, main
from microtopo.cli._common import WARM_UP_THREAD, join_warm_up, warm_extraction
from tests.conftest import kernels_in_a_fresh_process


@pytest.mark.parametrize("figure", [False, True])
def test_warm_up_loads_the_kernels_quietly(capsys, figure) -> None:
    thread = warm_extraction(figure=figure)
    assert thread.name == WARM_UP_THREAD and thread.daemon
    join_warm_up()  # what the command does before it exits
    assert not thread.is_alive()
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


def test_the_warm_up_loads_the_float_tiffs_predictor() -> None:
    """In a fresh process (no kernel loaded yet): the writing's first float TIFF does not
    wait for its predictor's kernel."""
    code = (
        "import microtopo.topography as t\n"
        "t.kernels_cached = lambda: True  # compile them if this checkout has not yet\n"
        "from microtopo.cli._common import join_warm_up, warm_extraction\n"
        "from microtopo.io._kernels import float_predictor\n"
        "assert not float_predictor.signatures\n"
        "warm_extraction()\n"
        "join_warm_up()\n"
        "print(len(float_predictor.signatures))\n"
    )
    assert kernels_in_a_fresh_process(code).split() == ["1"]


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


@pytest.mark.parametrize("own_process", [False, True])
def test_only_the_command_itself_warms_up(tmp_path, monkeypatch, own_process) -> None:
    # a thread that outlives main([...]) would run kernels beside the caller's next work
    # (a test's tracemalloc or memory limits: a segfault in CI once)
    import sys

    import numpy as np

    import microtopo.cli.extract as extract_cli
    from microtopo import PointCloud
    from microtopo.io import write_points

    calls: list[int] = []
    monkeypatch.setattr(extract_cli, "warm_extraction", lambda **_: calls.append(1))
    g = np.mgrid[0:30, 0:30].reshape(2, -1).T * 0.1
    scan = write_points(tmp_path / "s.ply", PointCloud(np.c_[g, 0.01 * np.sin(9 * g[:, 0])]))
    argv = ["extract", str(scan), "-o", str(tmp_path / "m"), "-q", "--sigma", "0.4"]
    if own_process:
        monkeypatch.setattr(sys, "argv", ["microtopo", *argv])
        before = gc.get_threshold()
        try:
            assert main() == 0
        finally:
            gc.set_threshold(*before)
    else:
        assert main(argv) == 0
    assert calls == ([1] if own_process else [])


@pytest.mark.parametrize("preset", [None, "2"])
def test_the_command_gives_blas_one_thread_unless_told(preset) -> None:
    import os
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from microtopo.cli import main\n"
        "sys.argv = ['microtopo', 'synth', '--help']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "import numpy, threadpoolctl\n"
        "print(sorted({p['num_threads'] for p in threadpoolctl.threadpool_info()\n"
        "              if p['user_api'] == 'blas'}))\n"
    )
    env = {
        k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == f"[{preset or 1}]"
