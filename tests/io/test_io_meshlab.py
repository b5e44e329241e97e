"""points.ply as MeshLab reads it (pymeshlab, MeshLab's own reader): the per-vertex quality
is the topography (issue 17)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import microtopo

pymeshlab = pytest.importorskip("pymeshlab", reason="pymeshlab (MeshLab) is not installed")


def test_meshlab_sees_the_topography_as_vertex_quality(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.0, 20.0, (20_000, 2))
    cloud = microtopo.PointCloud(np.c_[xy, 0.1 * np.sin(xy[:, 0]) + 0.01 * xy[:, 1]])
    maps = microtopo.extract(cloud, resolution=0.2, sigma=1.0)
    out = maps.save(tmp_path / "maps", cloud=cloud)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(out / "points.ply"))
    mesh = ms.current_mesh()
    assert mesh.vertex_number() == len(cloud)
    quality = mesh.vertex_scalar_array()
    want = maps.at_points()["topography"].astype(np.float32)
    np.testing.assert_allclose(quality, want, rtol=1e-6, atol=1e-9)
