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


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels() -> None:
    """Compile (or load) the extraction's kernels before a module's cases run: the hang
    guard of each case (``no_hang``) must time the case, not a first compile, which on a
    loaded machine with an empty numba cache takes longer than the guard allows."""
    import numpy as np

    import microtopo

    g = np.mgrid[0:40, 0:40].reshape(2, -1).T * 0.1
    xyz = np.c_[g, 0.01 * np.sin(7 * g[:, 0])]
    for method in ("recursive", "exact"):
        microtopo.extract(xyz, resolution=0.1, sigma=0.4, gaussian_method=method)
