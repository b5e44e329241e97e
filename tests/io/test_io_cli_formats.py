"""The command line with the new formats: extract --mesh-mode / --points-format, info."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import REAL_DATA

from microtopo import PointCloud
from microtopo.cli import main
from microtopo.io import read_points, write_points


def _mesh(n: int = 40) -> PointCloud:
    """A gently curved square mesh, 2 triangles per cell, vertices on a coarse grid."""
    ij = np.mgrid[0:n, 0:n].reshape(2, -1).T
    z = 0.05 * np.sin(ij[:, 0] / 4.0)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    return PointCloud(np.c_[ij * 1.0, z], faces=tris, units="mm")


def test_extract_mesh_faces_and_vertices(tmp_path: Path, capsys) -> None:
    path = write_points(tmp_path / "m.ply", _mesh())
    args = ["extract", str(path), "--resolution", "0.25", "--sigma", "2", "-q"]
    assert main([*args, "-o", str(tmp_path / "f"), "--points"]) == 0
    assert main([*args, "-o", str(tmp_path / "v"), "--mesh-mode", "vertices"]) == 0
    faces = json.loads((tmp_path / "f" / "metadata.json").read_text())
    verts = json.loads((tmp_path / "v" / "metadata.json").read_text())
    assert faces["mesh_mode"] == "faces" and faces["aggregate"] == "nearest"
    assert verts["mesh_mode"] == "vertices"
    assert faces["pixels_with_data"] > 10 * verts["pixels_with_data"]
    back = read_points(tmp_path / "f" / "points.ply")
    assert back.n_faces == _mesh().n_faces and "topography" in back.fields


def test_points_format_laz_implies_points(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    g = np.mgrid[0:50, 0:50].reshape(2, -1).T * 0.1
    cloud = PointCloud(np.c_[g, 0.01 * rng.normal(size=len(g))], labels=rng.integers(0, 2, len(g)))
    path = write_points(tmp_path / "c.las", cloud)
    out = tmp_path / "o"
    assert (
        main(
            [
                "extract",
                str(path),
                "-o",
                str(out),
                "--points-format",
                "laz",
                "-q",
                "--resolution",
                "0.1",
                "--sigma",
                "0.5",
            ]
        )
        == 0
    )
    back = read_points(out / "points.laz")
    assert {"topography", "valleys", "peaks"} <= set(back.fields)
    assert back.labels is not None and np.array_equal(back.labels, cloud.labels)
    assert "points.laz" in json.loads((out / "metadata.json").read_text())["files"]


def test_faces_mode_without_faces_is_a_clear_error(tmp_path: Path, capsys) -> None:
    g = np.mgrid[0:20, 0:20].reshape(2, -1).T * 0.1
    path = write_points(tmp_path / "p.ply", np.c_[g, np.zeros(len(g))])
    code = main(["extract", str(path), "-o", str(tmp_path / "o"), "--mesh-mode", "faces", "-q"])
    assert code == 2 and "needs a mesh" in capsys.readouterr().err


def test_info_reports_faces_and_crs(tmp_path: Path, capsys) -> None:
    path = write_points(tmp_path / "m.ply", _mesh(10))
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_faces"] == 162 and info["n_points"] == 100
    cloud = PointCloud(
        np.random.default_rng(0).random((20, 3)),
        meta={"format": "las", "crs": {"epsg": 2056, "name": "CH1903+"}},
    )
    las = write_points(tmp_path / "g.laz", cloud)
    assert main(["info", str(las)]) == 0
    out = capsys.readouterr().out
    assert "crs:" in out and "EPSG:2056" in out and "laz" in out
    assert main(["info", str(las), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["crs"]["epsg"] == 2056


@pytest.mark.realdata
def test_info_on_a_vertical_mesh_orients_the_plane_by_its_faces(capsys) -> None:
    path = REAL_DATA / "montbego-rockart-3dhop/ply_decoded/7_1_8.ply"
    if not path.is_file():
        pytest.skip("Mont Bego data not available")
    # the panel is vertical (edge-on from +z): the face winding gives the scanner's side
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "89,838 faces" in out and "plane:" in out and "spacing:" in out
    assert main(["info", str(path), "--up", "0,1,0", "--json"]) == 0
    assert "spacing" in json.loads(capsys.readouterr().out)
