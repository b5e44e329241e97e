"""FPFH against Open3D's ``compute_fpfh_feature`` (runs only where ``open3d`` imports).

Open3D computes FPFH like PCL, in double precision, except that it adds the point's own SPFH
after normalising, so each 11-bin block sums to 200 instead of 100:
Open3D FPFH = PCL FPFH + SPFH(p). It skips the first search result as the query itself; with
``KDTreeSearchParamRadius`` the results are sorted and uncapped, like PCL's radius search.
A duplicate of the query found first makes no difference: the query paired with itself is the
same zero pair as the query paired with its duplicate, and zero distances are not weighted.

Open3D's ``indices=`` argument returns rows in sorted index order, so these tests compute the
whole cloud and pick rows.

Install with ``pip install 'microtopo[open3d]'``; on Debian, ``import open3d`` also needs the
``libusb-1.0-0`` package.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest

# Open3D bundles an old libtbb (TBB_INTERFACE_VERSION 12050). Once it is loaded, numba's
# threading layer, if it is chosen after that (at the first parallel kernel of the session),
# finds that libtbb, warns that it is too old and falls back; the warning is an error in this
# suite. Trying OpenMP and the workqueue first (what numba falls back to anyway) avoids it.
# Collection imports this module before any test runs, so normally before any kernel.
if importlib.util.find_spec("open3d") is not None:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

# Skip on any ImportError (e.g. a missing libusb), not only on a missing module. pytest >= 8.2
# needs exc_type for that; older pytest has no exc_type and skips on any ImportError anyway.
_SKIP_ANY_IMPORT_ERROR: dict[str, Any] = (
    {"exc_type": ImportError} if pytest.version_tuple >= (8, 2) else {}
)
o3d = pytest.importorskip(
    "open3d",
    reason="open3d is not importable (optional: pip install 'microtopo[open3d]'; "
    "on Debian it also needs libusb-1.0-0); the Open3D FPFH cross-check is skipped",
    **_SKIP_ANY_IMPORT_ERROR,
)

from microtopo import descriptors3d  # noqa: E402

DATA = Path(__file__).parent / "data"
FIXTURES = ["pcl_heightfield", "pcl_plane"]

#: On the 0-200 scale: PCL's float32 output against Open3D's float64 (measured: 7.2e-5).
ATOL_PCL = 5e-4
#: microtopo and Open3D both compute in float64 (measured: 1.4e-13).
ATOL = 1e-9


def load(name: str) -> dict[str, np.ndarray]:
    with np.load(DATA / f"{name}.npz") as f:
        return {k: f[k] for k in f.files}


def open3d_fpfh(points: np.ndarray, normals: np.ndarray, radius: float) -> np.ndarray:
    """Open3D FPFH of every point, (N, 33) float64."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    param = o3d.geometry.KDTreeSearchParamRadius(radius)
    return np.asarray(o3d.pipelines.registration.compute_fpfh_feature(pcd, param).data).T


@pytest.mark.parametrize("name", FIXTURES)
def test_open3d_is_pcl_fpfh_plus_own_spfh(name: str) -> None:
    """The relation itself, on PCL's output in the fixture (no microtopo code involved)."""
    fx = load(name)
    ours = open3d_fpfh(fx["xyz"], fx["normals"], float(fx["radius"]))[fx["query"]]
    pcl = fx["fpfh"].astype(np.float64) + fx["spfh"]
    np.testing.assert_allclose(ours, pcl, rtol=0, atol=ATOL_PCL)


@pytest.mark.parametrize("name", FIXTURES)
def test_fpfh_plus_spfh_equals_open3d_at_queries(name: str) -> None:
    fx = load(name)
    points, normals, radius, query = fx["xyz"], fx["normals"], float(fx["radius"]), fx["query"]
    fpfh = descriptors3d.fpfh(points, normals, radius=radius, indices=query)
    spfh = descriptors3d.spfh(points, normals, radius=radius, indices=query)
    assert fpfh.shape == spfh.shape == (len(query), 33)
    expected = open3d_fpfh(points, normals, radius)[query]
    np.testing.assert_allclose(np.asarray(fpfh) + spfh, expected, rtol=0, atol=ATOL)


def test_fpfh_plus_spfh_equals_open3d_whole_cloud() -> None:
    """indices=None (every point), on a fresh tilted wavy cloud with Open3D's own normals."""
    rng = np.random.default_rng(7)
    ij = np.mgrid[0:30, 0:30].reshape(2, -1).T.astype(np.float64)
    xy = ij + rng.normal(0.0, 0.08, ij.shape)
    z = 0.3 * xy[:, 0] + np.sin(xy[:, 1] / 3.0) + rng.normal(0.0, 0.05, len(xy))
    points = np.c_[xy, z]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(2.0))
    pcd.orient_normals_to_align_with_direction([0.0, 0.0, 1.0])
    normals = np.asarray(pcd.normals)
    radius = 3.3
    fpfh = descriptors3d.fpfh(points, normals, radius=radius)
    spfh = descriptors3d.spfh(points, normals, radius=radius)
    assert fpfh.shape == (len(points), 33)
    expected = open3d_fpfh(points, normals, radius)
    np.testing.assert_allclose(np.asarray(fpfh) + spfh, expected, rtol=0, atol=ATOL)
