"""Real scans from ../shared/data/real: vertex counts must match their SOURCE.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tests.conftest import REAL_DATA

from microtopo.io import read_points

REAL = REAL_DATA

pytestmark = pytest.mark.realdata

# (file relative to REAL, vertices, faces or None) as stated in the folder's SOURCE.md
CASES = [
    ("classic-scans-3dhop/gargo.ply", 25_002, 50_000),
    ("classic-scans-3dhop/laurana.ply", 25_160, 50_000),
    ("montbego-rockart-3dhop/ply_decoded/17_2_59@c.ply", 45_000, 89_592),
    ("montbego-rockart-3dhop/ply_decoded/18_1_28@a.ply", 45_000, 89_652),
    ("montbego-rockart-3dhop/ply_decoded/4_3_16D.ply", 44_989, 89_876),
    ("montbego-rockart-3dhop/ply_decoded/7_1_8.ply", 44_720, 89_838),
    ("montbego-rockart-3dhop/ply_decoded/8_2_34.ply", 45_000, 89_857),
    ("montbego-rockart-3dhop/7_1_8_original_textured_uv.ply", 45_000, 89_838),
    ("montbego-rockart-3dhop/7_1_8_sphere.ply", 642, None),
    ("montbego-rockart-3dhop/4_3_16D_sphere.ply", 642, None),
    ("lithic-usewear-confocal/lithic_tool_cf_confocal_mesh.ply", 63_425, 129_669),
    ("lithic-usewear-confocal/lithic_tool_model_laser_mesh.ply", 223_643, 447_280),
    ("lithic-usewear-confocal/lithic_tool_roi.ply", 894, None),
    ("lithic-usewear-confocal/confoc_3d.xyz.gz", 64_935, None),
    ("lithic-usewear-confocal/confoc_3d_old.xyz.gz", 64_935, None),
    ("shrec18-relief-patterns/Eyebrow.npz", 10_495, None),
    ("shrec18-relief-patterns/egyptFace2.npz", 55_480, None),
    ("shrec18-relief-patterns/egyptFaceDense.npz", 60_243, None),
    ("shrec18-relief-patterns/face.npz", 9_037, None),
    ("shrec18-relief-patterns/face3.npz", 15_282, None),
]


def _file(rel: str) -> Path:
    path = REAL / rel
    if not path.is_file():
        pytest.skip(f"real data file {path} is not available (shared data folder absent)")
    return path


@pytest.mark.parametrize(("rel", "n_vertices", "n_faces"), CASES, ids=[c[0] for c in CASES])
def test_real_file_counts(rel: str, n_vertices: int, n_faces: int | None) -> None:
    path = _file(rel)
    source_md = path.parent / "SOURCE.md"
    if not source_md.is_file():
        source_md = path.parent.parent / "SOURCE.md"
    # the count we check is the one the SOURCE.md states
    assert f"{n_vertices:,}" in source_md.read_text(encoding="utf-8")
    cloud = read_points(path)
    assert len(cloud) == n_vertices
    assert np.isfinite(cloud.xyz).all()
    assert float(np.ptp(cloud.xyz, axis=0).max()) > 0
    if n_faces is not None:
        assert cloud.meta["n_faces"] == n_faces


def test_real_colours_normals_and_labels() -> None:
    gargo = read_points(_file("classic-scans-3dhop/gargo.ply"))
    assert gargo.rgb is not None and gargo.normals is not None
    assert list(gargo.fields) == ["alpha"]
    assert (np.linalg.norm(gargo.normals, axis=1) > 0).mean() > 0.99  # VCG: not unit length
    confocal = read_points(_file("lithic-usewear-confocal/confoc_3d_old.xyz.gz"))
    assert list(confocal.fields) == ["col3", "col4", "col5"]  # normals-like floats, no header
    shrec = read_points(_file("shrec18-relief-patterns/Eyebrow.npz"), label_column="vertex_labels")
    assert set(np.unique(shrec.labels)) <= {0, 3}
    assert shrec.meta["other_keys"]["faces"] == [20_620, 3]
