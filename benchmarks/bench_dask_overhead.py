"""Benchmark: the CPU a local Dask cluster takes for itself (issue 19).

On a machine of few cores, whatever a ``LocalCluster`` spends on its own (the periodic
work of its event loops, and the cost of each task's messages) is taken from the
workers' tasks. This starts the cluster a job starts (``DaskBackend(workers=N)``), once
with the job's settings (``scale._dask.LOCAL_CLUSTER_CONFIG``) and once with Dask's
defaults for the same keys, and prints for each the CPU of every process of the cluster
(client and scheduler, nannies, workers) while it is idle, in per cent of one core, and
per task of a run of no-op tasks, with the ratio of the two:

    python benchmarks/bench_dask_overhead.py [--workers 2] [--idle 10] [--tasks 600]
"""

from __future__ import annotations

import argparse
import time
from typing import Any
from unittest import mock


def _noop(i: int) -> int:
    return i


def _cpu(procs: list[Any]) -> float:
    total = 0.0
    for p in procs:
        t = p.cpu_times()
        total += t.user + t.system
    return total


def measure(workers: int, idle: float, tasks: int, config: dict[str, Any]) -> tuple[float, float]:
    """(idle CPU in % of a core, CPU ms per no-op task) of a job's local cluster started
    with ``config`` as its settings."""
    import psutil

    from microtopo.scale import _dask

    with mock.patch.dict(_dask.LOCAL_CLUSTER_CONFIG, config):
        backend = _dask.DaskBackend(workers=workers)
    try:
        me = psutil.Process()
        procs = [me, *me.children(recursive=True)]
        time.sleep(2.0)  # the workers' start is over
        c0 = _cpu(procs)
        time.sleep(idle)
        idle_pct = (_cpu(procs) - c0) / idle * 100
        list(backend._submit(_noop, [(i,) for i in range(tasks)], "no-op", True))  # warm
        c0 = _cpu(procs)
        list(backend._submit(_noop, [(i,) for i in range(tasks)], "no-op", True))
        per_task = (_cpu(procs) - c0) / tasks * 1000
    finally:
        backend.close()
    return idle_pct, per_task


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--idle", type=float, default=10.0, help="seconds measured idle")
    ap.add_argument("--tasks", type=int, default=600)
    args = ap.parse_args()
    import dask
    import distributed  # noqa: F401  (its config keys)

    from microtopo.scale._dask import LOCAL_CLUSTER_CONFIG

    defaults = {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG}
    print(f"local Dask cluster, {args.workers} workers; settings compared: {list(defaults)}")
    rows = {}
    for label, config in (("Dask's defaults", defaults), ("the job's", dict(LOCAL_CLUSTER_CONFIG))):
        rows[label] = measure(args.workers, args.idle, args.tasks, config)
        idle_pct, per_task = rows[label]
        print(f"  {label:16s} idle {idle_pct:5.1f} % of a core, {per_task:5.2f} ms CPU per task")
    (i0, t0), (i1, t1) = rows.values()
    print(f"  ratio (job's / defaults): idle {i1 / i0:.2f}, per task {t1 / t0:.2f}")


if __name__ == "__main__":
    main()
