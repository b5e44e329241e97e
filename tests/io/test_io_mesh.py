"""Meshes: faces in PointCloud, PLY faces, OBJ, STL, NPZ faces."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from plyfactory import Element, faces, make_ply, vertex

from microtopo import PointCloud
from microtopo.errors import FileFormatError, InputError
from microtopo.io import read_points, write_points
from microtopo.io.obj import read_obj
from microtopo.io.ply import read_ply, write_ply
from microtopo.io.stl import _merge, read_stl

FORMATS = ["ascii", "binary_little_endian", "binary_big_endian"]


def _xyz(n: int, seed: int = 0) -> dict[str, tuple[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return {k: ("double", rng.random(n)) for k in "xyz"}


# ----------------------------------------------------------------------------- the type


def test_cloud_faces_are_validated_and_dropped_by_subset() -> None:
    mesh = PointCloud(np.eye(3), faces=np.array([[0, 1, 2]], dtype=np.uint16))
    assert mesh.faces is not None and mesh.faces.dtype == np.int64 and mesh.n_faces == 1
    assert mesh.subset([0, 1]).faces is None
    assert PointCloud(np.eye(3)).n_faces == 0
    with pytest.raises(InputError, match=r"face 1 refers to vertex \[0, 1, 3\]"):
        PointCloud(np.eye(3), faces=[[0, 1, 2], [0, 1, 3]])
    with pytest.raises(InputError, match=r"shape \(F, 3\)"):
        PointCloud(np.eye(3), faces=[[0, 1, 2, 0]])
    with pytest.raises(InputError, match="integer"):
        PointCloud(np.eye(3), faces=[[0.5, 1, 2]])


# ------------------------------------------------------------------------------ PLY


QUADS = [[0, 1, 2, 3], [1, 2, 3, 4]]
MIXED = [[0, 1, 2], [0, 1, 2, 3], [4, 3, 2, 1, 0], [1, 2], []]
FANNED_MIXED = [[0, 1, 2], [0, 1, 2], [0, 2, 3], [4, 3, 2], [4, 2, 1], [4, 1, 0]]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize(
    ("polys", "expected"),
    [(QUADS, [[0, 1, 2], [0, 2, 3], [1, 2, 3], [1, 3, 4]]), (MIXED, FANNED_MIXED)],
    ids=["quads", "mixed"],
)
@pytest.mark.parametrize("before", [False, True], ids=["after", "before"])
def test_ply_faces_are_read_and_fanned(
    tmp_path: Path, fmt: str, polys: list, expected: list, before: bool
) -> None:
    els = [vertex(**_xyz(5)), faces(polys, index_type="uint")]
    if before:
        els.reverse()
    cloud = read_ply(make_ply(tmp_path / "m.ply", els, fmt=fmt))
    assert cloud.faces is not None
    assert cloud.faces.tolist() == expected
    assert cloud.meta["n_faces"] == len(polys)
    if polys is MIXED:
        assert cloud.meta["degenerate_faces_dropped"] == 2
    assert read_ply(tmp_path / "m.ply", faces=False).faces is None


def test_ply_face_with_other_properties_and_vertex_index_name(tmp_path: Path) -> None:
    face = Element(
        "face",
        2,
        lists=[
            ("texcoord", "uchar", "float", [[0.1] * 6, [0.2] * 6]),
            ("vertex_index", "ushort", "int", [[0, 1, 2], [2, 1, 0]]),
        ],
        scalars=[("flags", "int", [7, 8])],
    )
    for fmt in FORMATS:
        cloud = read_ply(make_ply(tmp_path / f"{fmt}.ply", [vertex(**_xyz(3)), face], fmt=fmt))
        assert cloud.faces is not None and cloud.faces.tolist() == [[0, 1, 2], [2, 1, 0]]


@pytest.mark.parametrize("fmt", FORMATS)
def test_ply_faces_referring_to_missing_vertices(tmp_path: Path, fmt: str) -> None:
    path = make_ply(tmp_path / "m.ply", [vertex(**_xyz(3)), faces([[0, 1, 2], [0, 1, 3]])], fmt=fmt)
    with pytest.raises(FileFormatError, match="face 1 refers to vertex 3 but there are only 3"):
        read_ply(path)


def test_ply_unsupported_index_list_type(tmp_path: Path) -> None:
    path = make_ply(tmp_path / "m.ply", [vertex(**_xyz(3)), faces([[0, 1, 2]], index_type="float")])
    with pytest.raises(FileFormatError, match="vertex indices must be integers"):
        read_ply(path)


def test_ply_face_element_without_indices_is_ignored(tmp_path: Path) -> None:
    face = Element("face", 1, scalars=[("area", "float", [1.0])])
    cloud = read_ply(make_ply(tmp_path / "m.ply", [vertex(**_xyz(3)), face]))
    assert cloud.faces is None and "faces_ignored" in cloud.meta


def test_ply_truncated_face_block(tmp_path: Path) -> None:
    path = make_ply(tmp_path / "m.ply", [vertex(**_xyz(4)), faces([[0, 1, 2, 3]] * 50)])
    path.write_bytes(path.read_bytes()[:-30])
    with pytest.raises(FileFormatError, match="truncated"):
        read_ply(path)
    path = make_ply(tmp_path / "a.ply", [vertex(**_xyz(4)), faces([[0, 1, 2]] * 5)], fmt="ascii")
    path.write_bytes(path.read_bytes()[:-8])
    with pytest.raises(FileFormatError):
        read_ply(path)


@pytest.mark.parametrize("binary", [True, False])
def test_ply_mesh_round_trip(tmp_path: Path, binary: bool) -> None:
    rng = np.random.default_rng(3)
    mesh = PointCloud(
        rng.random((20, 3)), rgb=rng.integers(0, 256, (20, 3)), faces=rng.integers(0, 20, (30, 3))
    )
    path = write_ply(tmp_path / "m.ply", mesh, binary=binary, fields={"t": np.arange(20.0)})
    back = read_ply(path)
    assert back.faces is not None and np.array_equal(back.faces, mesh.faces)
    assert np.array_equal(back.xyz, mesh.xyz) and np.array_equal(back.fields["t"], np.arange(20.0))
    again = write_ply(tmp_path / "m2.ply", mesh, binary=binary, fields={"t": np.arange(20.0)})
    assert again.read_bytes() == path.read_bytes()
    assert b"element face 30" in write_ply(tmp_path / "p.ply", mesh, faces=True).read_bytes()
    assert b"element face" not in write_ply(tmp_path / "q.ply", mesh, faces=False).read_bytes()


def test_npz_faces_round_trip_and_validation(tmp_path: Path) -> None:
    mesh = PointCloud(np.eye(3), faces=[[0, 1, 2]])
    back = read_points(write_points(tmp_path / "m.npz", mesh))
    assert back.faces is not None and back.faces.tolist() == [[0, 1, 2]]
    np.savez(tmp_path / "bad.npz", xyz=np.eye(3), faces=np.array([[0, 1, 5]]))
    with pytest.raises(FileFormatError, match="refers to vertex 5"):
        read_points(tmp_path / "bad.npz")
    np.savez(tmp_path / "bad2.npz", xyz=np.eye(3), faces=np.array([[0.0, 1, 2]]))
    with pytest.raises(FileFormatError, match="integer"):
        read_points(tmp_path / "bad2.npz")


# ------------------------------------------------------------------------------ OBJ


OBJ = """# exported by a test
# units mm
o thing
v 0 0 0 1 0 0
v 1 0 0 0 1 0
v 1 1 0 0 0 1
v 0 1 0 1 1 1
vt 0 0
vn 0 0 1
usemtl stone
f 1/1/1 2/1/1 3/1/1 4/1/1
f 1//1 3//1 4//1
g second
v 2 0 0.5 0.5 0.5 0.5
f -1 -4 -3
l 1 2
"""


def test_obj_forms_negative_indices_polygons_and_colours(tmp_path: Path) -> None:
    path = tmp_path / "m.obj"
    path.write_text(OBJ)
    mesh = read_points(path)
    assert mesh.meta["format"] == "obj" and mesh.n_points == 5 and mesh.units == "mm"
    assert mesh.faces is not None
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 3], [4, 1, 2]]
    assert mesh.rgb is not None and mesh.rgb[0].tolist() == [255, 0, 0]
    assert mesh.rgb[4].tolist() == [128, 128, 128]


def test_obj_negative_indices_count_from_the_vertices_so_far(tmp_path: Path) -> None:
    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 1 1 1\nf -3 -2 -1\n")
    assert read_obj(path).faces.tolist() == [[0, 1, 2], [1, 2, 3]]  # type: ignore[union-attr]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "face 0 refers to vertex 3"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index 0"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "not an integer"),
        ("v 0 0 0\nv 1 0 zz\n", "not a number"),
        ("f 1 2 3\n", "no vertex"),
        ("", "no vertex"),
        ("v 0 0\nv 1 1\n", "at least 3"),
        ("\x00\x01binary", "NUL"),
        ("v 0 0 nan\n", "NaN"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -5 1 2\n", "refers to vertex -"),
    ],
)
def test_obj_bad_input(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=match):
        read_obj(path)


# ------------------------------------------------------------------------------ STL


def _binary_stl(tris: np.ndarray, header: bytes = b"binary stl") -> bytes:
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("c", "<f4", 9), ("a", "<u2")])
    rec["c"] = tris.reshape(len(tris), 9)
    return header.ljust(80, b"\x00") + struct.pack("<I", len(tris)) + rec.tobytes()


def _ascii_stl(tris: np.ndarray) -> str:
    lines = ["solid test"]
    for t in tris:
        lines += ["facet normal 0 0 1", " outer loop"]
        lines += [f"  vertex {x!r} {y!r} {z!r}" for x, y, z in t.tolist()]
        lines += [" endloop", "endfacet"]
    return "\n".join([*lines, "endsolid test", ""])


SQUARE = np.array(
    [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]]], dtype=np.float32
)


@pytest.mark.parametrize("kind", ["binary", "binary_solid_header", "ascii"])
def test_stl_vertices_are_merged_deterministically(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "sq.stl"
    if kind == "ascii":
        path.write_text(_ascii_stl(SQUARE))
    else:
        header = b"solid but binary" if kind == "binary_solid_header" else b"x"
        path.write_bytes(_binary_stl(SQUARE, header))
    mesh = read_points(path)
    assert mesh.meta["stl_format"] == ("ascii" if kind == "ascii" else "binary")
    assert mesh.n_points == 4 and mesh.n_faces == 2
    assert mesh.xyz.tolist() == [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0]]
    assert np.array_equal(mesh.xyz[mesh.faces], SQUARE.astype(np.float64))
    # the triangle order does not change the vertices
    path.write_bytes(_binary_stl(SQUARE[::-1]))
    assert np.array_equal(read_stl(path).xyz, mesh.xyz)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stl_merge_equals_numpy_unique_on_rows(seed: int) -> None:
    """The lexsort merge gives what numpy.unique(axis=0) gives (which it replaced)."""
    rng = np.random.default_rng(seed)
    corners = rng.integers(-3, 4, (3000, 3)).astype(np.float32) * np.float32(0.5)
    corners[::7] = rng.standard_normal((len(corners[::7]), 3)).astype(np.float32)
    xyz, inverse = _merge(corners)
    expected, expected_inverse = np.unique(corners, axis=0, return_inverse=True)
    np.testing.assert_array_equal(xyz, expected)
    np.testing.assert_array_equal(inverse, expected_inverse.ravel())
    assert _merge(corners[:0])[0].shape == (0, 3)


def test_stl_negative_zero_merges(tmp_path: Path) -> None:
    tris = SQUARE.copy()
    tris[1, 2, 0] = -0.0
    path = tmp_path / "z.stl"
    path.write_bytes(_binary_stl(tris))
    assert read_stl(path).n_points == 4


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (_binary_stl(SQUARE)[:-10], "truncated"),
        (b"not an stl", "not an STL"),
        (_ascii_stl(SQUARE).replace("  vertex 0.0 1.0 0.0\n", "", 1).encode(), "exactly 3"),
        (_ascii_stl(SQUARE).replace("1.0", "one", 1).encode(), "not a number"),
        (b"solid x\nendsolid x\n", "none found"),
        (_binary_stl(SQUARE * np.float32(np.nan)), "NaN"),
    ],
)
def test_stl_bad_input(tmp_path: Path, data: bytes, match: str) -> None:
    path = tmp_path / "bad.stl"
    path.write_bytes(data)
    with pytest.raises(FileFormatError, match=match):
        read_stl(path)


def test_binary_stl_with_more_triangles_than_declared_warns(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    tri = np.random.default_rng(0).random((10, 12)).astype("<f4")
    body = b"".join(t.tobytes() + b"\0\0" for t in tri)
    path = tmp_path / "extra.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 9) + body)  # declares 9 of 10
    with caplog.at_level("WARNING", logger="microtopo"):
        mesh = read_stl(path)
    assert mesh.faces is not None and len(mesh.faces) == 9
    assert "50 bytes (1 triangles) follow the 9 triangles" in caplog.text
