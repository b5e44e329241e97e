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


def test_meshlab_sees_the_texture_of_a_textured_mesh(tmp_path: Path) -> None:
    from PIL import Image

    from microtopo.io import read_points, write_points

    scan = tmp_path / "scan"
    scan.mkdir()
    Image.new("RGB", (8, 8), (200, 120, 40)).save(scan / "bark.png")
    g = np.mgrid[0:30, 0:30].reshape(2, -1).T.astype(float)
    quads = [
        (r * 30 + c, r * 30 + c + 1, (r + 1) * 30 + c + 1) for r in range(29) for c in range(29)
    ]
    faces = np.array(quads + [(a, c, c - 1) for a, _, c in quads])
    uv = (g[faces.ravel()] / 29.0).reshape(-1, 6).astype(np.float32)
    mesh = microtopo.PointCloud(np.c_[g, 0.1 * np.sin(g[:, 0])], faces=faces, texcoords=uv)
    src = write_points(scan / "mesh.ply", mesh)
    text = src.read_bytes().replace(
        b"comment generated", b"comment TextureFile bark.png\ncomment generated", 1
    )
    src.write_bytes(text)
    cloud = read_points(src)
    np.testing.assert_array_equal(cloud.texcoords, uv)
    out = microtopo.extract(cloud, resolution=0.5, sigma=2.0).save(tmp_path / "maps", cloud=cloud)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(out / "points.ply"))
    got = ms.current_mesh()
    assert got.face_number() == len(faces) and got.has_wedge_tex_coord()
    np.testing.assert_allclose(got.wedge_tex_coord_matrix().reshape(-1, 6), uv, atol=1e-6)
    textures = got.textures()  # found from the output folder (a relative path), not a dummy
    assert list(textures) == ["../scan/bark.png"] and textures["../scan/bark.png"].width() == 8
