"""The objects of the libraries users hold their scans in give the same maps as the files
they came from (Open3D, trimesh, laspy; each skipped with a reason where it is missing)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import microtopo
from microtopo.io import read_points, write_las, write_ply


def _scan(n: int = 8000, seed: int = 0) -> microtopo.PointCloud:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 9.0, (n, 2))
    z = 0.05 * np.sin(2 * xy[:, 0]) + 0.01 * xy[:, 1]
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    return microtopo.PointCloud(np.c_[xy, z], rgb=rgb, labels=(xy[:, 0] > 4).astype(int))


def _same_maps(a: microtopo.PointCloud, b: microtopo.PointCloud) -> None:
    ma = microtopo.extract(a, resolution=0.1, sigma=0.5)
    mb = microtopo.extract(b, resolution=0.1, sigma=0.5)
    for name in ("depth", "topography", "valleys", "peaks"):
        np.testing.assert_array_equal(ma.map(name), mb.map(name), err_msg=name)
    if a.rgb is not None:
        np.testing.assert_array_equal(ma.raster.rgb, mb.raster.rgb)


def test_laspy_lasdata(tmp_path: Path) -> None:
    laspy = pytest.importorskip("laspy", reason="laspy is not installed")
    path = write_las(tmp_path / "scan.las", _scan())
    from_file = read_points(path)
    las = laspy.read(path)
    cloud = microtopo.as_cloud(las)
    np.testing.assert_array_equal(cloud.labels, from_file.labels)
    assert read_points(las).n_points == from_file.n_points  # read_points takes it too
    _same_maps(cloud, from_file)


def test_trimesh_mesh_and_point_cloud(tmp_path: Path) -> None:
    trimesh = pytest.importorskip("trimesh", reason="trimesh is not installed")
    g = np.mgrid[0:40, 0:30].reshape(2, -1).T * 0.1
    xyz = np.c_[g, 0.02 * np.sin(3 * g[:, 0])]
    cols = 30
    quads = [
        (r * cols + c, r * cols + c + 1, (r + 1) * cols + c) for r in range(39) for c in range(29)
    ]
    faces = np.array(quads)
    path = write_ply(tmp_path / "mesh.ply", microtopo.PointCloud(xyz, faces=faces))
    mesh = trimesh.load(path, process=False)
    from_file = read_points(path)
    got = microtopo.as_cloud(mesh)
    assert got.faces is not None and got.n_faces == from_file.n_faces
    _same_maps(got, from_file)
    points = trimesh.PointCloud(xyz)
    assert microtopo.as_cloud(points).n_points == len(xyz)


def test_open3d_point_cloud(tmp_path: Path) -> None:
    o3d = pytest.importorskip(
        "open3d", reason="open3d is not importable (optional: pip install 'microtopo[open3d]')"
    )
    scan = _scan()
    path = write_ply(tmp_path / "scan.ply", microtopo.PointCloud(scan.xyz, rgb=scan.rgb))
    pcd = o3d.io.read_point_cloud(str(path))
    _same_maps(microtopo.as_cloud(pcd), read_points(path))
