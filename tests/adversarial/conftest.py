"""Fixtures of the adversarial suite shared by several modules."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture(scope="session")
def process_cluster() -> Iterator[Any]:
    """A client of a local Dask cluster of two worker *processes* (as ``--workers 2``),
    which can be killed."""
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed (pip install '.[scale]')"
    )
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    )
    with distributed.Client(cluster) as client:
        yield client
    cluster.close()
