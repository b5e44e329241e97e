"""Each hand-written reader against a maintained library, on files the library wrote:
microtopo and the library read the same file and must give the same values (issue 18
item 4; why the readers are hand-written is in DESIGN.md, "File formats"). Each test skips
with a reason where its library is missing (they are in the ``test`` extra)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tests.conftest import REAL_DATA

from microtopo import PointCloud
from microtopo.io import read_points, write_las
from microtopo.io.las import read_las_header


def _lib(name: str) -> Any:
    return pytest.importorskip(name, reason=f"{name} is not installed (it is in the test extra)")


def _scan(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "xyz": (rng.random((n, 3)) * [40.0, 30.0, 2.0]).astype(np.float32),
        "rgb": rng.integers(0, 256, (n, 3)).astype(np.uint8),
        "normals": rng.standard_normal((n, 3)).astype(np.float32),
        "labels": rng.integers(0, 7, n).astype(np.int32),
        "intensity": rng.random(n).astype(np.float64),
    }


def _mesh(side: int = 12) -> tuple[np.ndarray, np.ndarray]:
    g = np.mgrid[0:side, 0:side].reshape(2, -1).T.astype(np.float64)
    xyz = np.c_[g * 0.5, np.sin(g[:, 0]) * np.cos(g[:, 1] / 2.0)].astype(np.float32)
    r, c = np.mgrid[0 : side - 1, 0 : side - 1].reshape(2, -1)
    a = r * side + c
    faces = np.r_[np.c_[a, a + 1, a + side], np.c_[a + 1, a + side + 1, a + side]]
    return xyz.astype(np.float64), faces


def _corners(cloud: PointCloud) -> np.ndarray:
    assert cloud.faces is not None
    return cloud.xyz[cloud.faces]


# ----------------------------------------------------------------------------- PLY


@pytest.mark.parametrize("byte_order", ["<", ">", "="])
def test_ply_written_by_plyfile(tmp_path: Path, byte_order: str) -> None:
    """Every byte order and ascii ('='), float and integer properties, a face list with
    a uchar count and uint indices, triangles and quads, and a second element."""
    plyfile = _lib("plyfile")
    d = _scan(500)
    vertex = np.empty(
        500,
        [
            ("x", "f4"), ("y", "f4"), ("z", "f4"),
            ("red", "u1"), ("green", "u1"), ("blue", "u1"),
            ("nx", "f4"), ("ny", "f4"), ("nz", "f4"),
            ("label", "i4"), ("intensity", "f8"),
        ],
    )  # fmt: skip
    for k, name in enumerate("xyz"):
        vertex[name] = d["xyz"][:, k]
        vertex["n" + name] = d["normals"][:, k]
    for k, name in enumerate(("red", "green", "blue")):
        vertex[name] = d["rgb"][:, k]
    vertex["label"], vertex["intensity"] = d["labels"], d["intensity"]
    polys = [np.array([i, i + 1, i + 2], "u4") for i in range(0, 300, 3)]
    polys += [np.array([i, i + 1, i + 2, i + 3], "u4") for i in range(300, 496, 4)]
    face = np.empty(len(polys), [("vertex_indices", "O")])
    face["vertex_indices"] = polys
    cams = np.zeros(2, [("view_px", "f4")])
    elements = [
        plyfile.PlyElement.describe(vertex, "vertex"),
        plyfile.PlyElement.describe(
            face, "face", val_types={"vertex_indices": "u4"}, len_types={"vertex_indices": "u1"}
        ),
        plyfile.PlyElement.describe(cams, "camera"),
    ]
    path = tmp_path / "lib.ply"
    plyfile.PlyData(
        elements, text=byte_order == "=", byte_order=byte_order, comments=["units mm"]
    ).write(str(path))

    cloud = read_points(path)
    back = plyfile.PlyData.read(str(path))
    v = back["vertex"].data
    np.testing.assert_array_equal(cloud.xyz, np.c_[v["x"], v["y"], v["z"]].astype(np.float64))
    assert cloud.rgb is not None and cloud.normals is not None and cloud.labels is not None
    np.testing.assert_array_equal(cloud.rgb, np.c_[v["red"], v["green"], v["blue"]])
    np.testing.assert_array_equal(cloud.normals, np.c_[v["nx"], v["ny"], v["nz"]])
    np.testing.assert_array_equal(cloud.labels, v["label"])
    np.testing.assert_array_equal(cloud.fields["intensity"], v["intensity"])
    fans = [
        p[[0, k, k + 1]] for p in back["face"].data["vertex_indices"] for k in range(1, len(p) - 1)
    ]
    np.testing.assert_array_equal(cloud.faces, np.array(fans, dtype=np.int64))
    assert cloud.units == "mm" and cloud.meta["elements"]["camera"] == 2


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_ply_mesh_written_by_trimesh(tmp_path: Path, encoding: str) -> None:
    trimesh = _lib("trimesh")
    xyz, faces = _mesh()
    path = tmp_path / "lib.ply"
    path.write_bytes(
        trimesh.Trimesh(xyz, faces, process=False).export(file_type="ply", encoding=encoding)
    )
    cloud = read_points(path)
    lib = trimesh.load(str(path), process=False)
    np.testing.assert_array_equal(cloud.xyz, lib.vertices)
    np.testing.assert_array_equal(cloud.faces, lib.faces)


REAL_PLY = [
    "classic-scans-3dhop/gargo.ply",
    "classic-scans-3dhop/laurana.ply",
    "lithic-usewear-confocal/lithic_tool_cf_confocal_mesh.ply",
    "lithic-usewear-confocal/lithic_tool_model_laser_mesh.ply",
    "lithic-usewear-confocal/lithic_tool_roi.ply",
    "montbego-rockart-3dhop/7_1_8_original_textured_uv.ply",
    "montbego-rockart-3dhop/7_1_8_sphere.ply",
]


def _real(name: str) -> Path:
    path = REAL_DATA / name
    if not path.is_file():
        pytest.skip(f"real data file {path} is not available")
    return path


@pytest.mark.realdata
@pytest.mark.parametrize("name", REAL_PLY)
def test_real_ply_equals_plyfile(name: str) -> None:
    """Scans and meshes written by other tools (VCGLIB/MeshLab, scanners' software)."""
    plyfile = _lib("plyfile")
    path = _real(name)
    cloud = read_points(path)
    lib = plyfile.PlyData.read(str(path))
    v = lib["vertex"].data
    np.testing.assert_array_equal(cloud.xyz, np.c_[v["x"], v["y"], v["z"]].astype(np.float64))
    names = v.dtype.names
    if "red" in names:
        assert cloud.rgb is not None
        np.testing.assert_array_equal(cloud.rgb, np.c_[v["red"], v["green"], v["blue"]])
    if "nx" in names:
        assert cloud.normals is not None
        np.testing.assert_array_equal(cloud.normals, np.c_[v["nx"], v["ny"], v["nz"]])
    assert cloud.meta["comments"] == list(lib.comments)
    if "face" in lib:
        lists = lib["face"].data["vertex_indices"]
        assert {len(f) for f in lists} == {3}  # these meshes are triangles
        np.testing.assert_array_equal(cloud.faces, np.stack(lists).astype(np.int64))
        if "texcoord" in lib["face"].data.dtype.names:
            assert cloud.texcoords is not None
            np.testing.assert_array_equal(cloud.texcoords, np.stack(lib["face"].data["texcoord"]))


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["autzen_trim.laz", "simple.las", "vegetation_1_3.las"])
def test_real_las_header_equals_laspy(name: str) -> None:
    laspy = _lib("laspy")
    path = _real(f"lidar-laspy-testdata/{name}")
    ours = read_las_header(path)
    with laspy.open(path) as f:
        lib = f.header
    assert (ours["version"], ours["point_format"]) == (str(lib.version), lib.point_format.id)
    assert ours["point_count"] == lib.point_count and ours["n_vlrs"] == len(lib.vlrs)
    for key in ("scales", "offsets", "mins", "maxs"):
        np.testing.assert_array_equal(ours[key], getattr(lib, key), err_msg=key)


# ----------------------------------------------------------------------------- PCD


@pytest.mark.parametrize("encoding", ["ASCII", "BINARY", "BINARY_COMPRESSED"])
def test_pcd_written_by_pypcd4(tmp_path: Path, encoding: str) -> None:
    """pypcd4 compresses with liblzf (python-neo-lzf): microtopo's LZF kernel decodes it.
    Colours packed in a float in binary data, in an unsigned int in ascii (pypcd4 writes
    floats as "%.10f", which turns the packed float, a subnormal, into 0)."""
    pypcd4 = _lib("pypcd4")
    d = _scan(3000)
    rgb = pypcd4.PointCloud.encode_rgb(d["rgb"])
    rgb_type = np.uint32 if encoding == "ASCII" else np.float32
    rgb = rgb.view(rgb_type)
    data = [
        *d["xyz"].T,
        rgb,
        *d["normals"].T,
        d["intensity"].astype(np.float32),
        d["labels"].astype(np.uint32),
    ]
    names = ("x", "y", "z", "rgb", "normal_x", "normal_y", "normal_z", "intensity", "label")
    types = [np.float32] * 3 + [rgb_type] + [np.float32] * 4 + [np.uint32]
    pc = pypcd4.PointCloud.from_points(data, names, types)
    path = tmp_path / "lib.pcd"
    pc.save(path, encoding=getattr(pypcd4.Encoding, encoding))

    cloud = read_points(path)
    lib = pypcd4.PointCloud.from_path(path).pc_data
    np.testing.assert_array_equal(cloud.xyz, np.c_[lib["x"], lib["y"], lib["z"]].astype(np.float64))
    assert cloud.rgb is not None and cloud.normals is not None and cloud.labels is not None
    np.testing.assert_array_equal(cloud.rgb, pypcd4.PointCloud.decode_rgb(lib["rgb"]))
    np.testing.assert_array_equal(cloud.rgb, d["rgb"])
    np.testing.assert_array_equal(
        cloud.normals, np.c_[lib["normal_x"], lib["normal_y"], lib["normal_z"]]
    )
    np.testing.assert_array_equal(cloud.labels, lib["label"])
    np.testing.assert_array_equal(cloud.fields["intensity"], lib["intensity"])
    assert cloud.meta["pcd_data"] == encoding.lower()


# ------------------------------------------------------------------------- OBJ, STL


@pytest.mark.parametrize("writer", ["trimesh", "meshio"])
def test_obj_written_by_a_library(tmp_path: Path, writer: str) -> None:
    """trimesh writes ``f a/b/c`` with texture coordinates and normals; meshio plain ``f``."""
    trimesh = _lib("trimesh")
    xyz, faces = _mesh()
    path = tmp_path / "lib.obj"
    if writer == "trimesh":
        mesh = trimesh.Trimesh(xyz, faces, process=False)
        mesh.visual = trimesh.visual.TextureVisuals(uv=xyz[:, :2] / xyz[:, :2].max())
        path.write_text(mesh.export(file_type="obj", include_normals=True, include_texture=True))
        assert "vt " in path.read_text() and "vn " in path.read_text()
    else:
        meshio = _lib("meshio")
        meshio.write(path, meshio.Mesh(xyz, [("triangle", faces)]))
    cloud = read_points(path)
    lib = trimesh.load(str(path), process=False, maintain_order=True)
    np.testing.assert_allclose(_corners(cloud), lib.vertices[lib.faces], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_corners(cloud), xyz[faces], rtol=0, atol=1e-6)


@pytest.mark.parametrize("binary", [True, False])
def test_stl_written_by_meshio_and_trimesh(tmp_path: Path, binary: bool) -> None:
    """Corner coordinates equal those both libraries read (microtopo merges the corners,
    trimesh with process=False does not, meshio merges them in another order)."""
    trimesh, meshio = _lib("trimesh"), _lib("meshio")
    xyz, faces = _mesh()
    path = tmp_path / "lib.stl"
    meshio.write(path, meshio.Mesh(xyz, [("triangle", faces)]), binary=binary)
    cloud = read_points(path)
    assert cloud.meta["stl_format"] == ("binary" if binary else "ascii")
    assert cloud.n_points == len(xyz)  # shared corners merged back into the grid's vertices
    by_trimesh = trimesh.load(str(path), process=False)
    with warnings.catch_warnings():  # meshio 5.3 multiplies an ascii file's bytes 80-84
        warnings.simplefilter("ignore", RuntimeWarning)  # as a uint32 count (overflow)
        by_meshio = meshio.read(path)
    corners = _corners(cloud)
    np.testing.assert_array_equal(corners, xyz.astype(np.float32)[faces])
    # ascii: "%.16e" of a float32 value read as float64 is that value, so all three agree
    np.testing.assert_array_equal(corners, by_trimesh.vertices[by_trimesh.faces])
    np.testing.assert_array_equal(corners, by_meshio.points[by_meshio.cells_dict["triangle"]])


# ------------------------------------------------------------------- LAS/LAZ header


@pytest.mark.parametrize(
    ("version", "point_format", "suffix"),
    [("1.2", 0, ".las"), ("1.2", 3, ".laz"), ("1.3", 1, ".las"), ("1.4", 6, ".las"),
     ("1.4", 7, ".laz"), ("1.4", 8, ".laz")],
)  # fmt: skip
def test_las_header_equals_laspy(
    tmp_path: Path, version: str, point_format: int, suffix: str
) -> None:
    """read_las_header (the guard that runs before laspy) decodes what laspy's header API
    decodes; laspy wrote the file (EVLR and VLR chains, LAZ chunk tables and layers)."""
    laspy = _lib("laspy")
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = np.array([1e-3, 1e-3, 1e-4])
    header.offsets = np.array([1000.0, 5000.0, 10.0])
    header.add_extra_dims([laspy.ExtraBytesParams(name="w", type=np.float32)])
    las = laspy.LasData(header)
    rng = np.random.default_rng(point_format)
    n = 120_000  # LAZ: three chunks of 50 000
    las.x = rng.uniform(1000, 1010, n)
    las.y = rng.uniform(5000, 5020, n)
    las.z = rng.uniform(10, 12, n)
    path = tmp_path / f"lib{suffix}"
    las.write(path)

    ours = read_las_header(path)
    with laspy.open(path) as f:
        lib = f.header
    assert ours["version"] == str(lib.version)
    assert ours["point_format"] == lib.point_format.id
    assert ours["compressed"] == lib.are_points_compressed
    assert ours["point_count"] == lib.point_count == n
    assert ours["record_length"] == lib.point_format.size
    assert ours["offset_to_points"] == lib.offset_to_point_data
    assert ours["n_vlrs"] == len(lib.vlrs)
    np.testing.assert_array_equal(ours["scales"], lib.scales)
    np.testing.assert_array_equal(ours["offsets"], lib.offsets)
    np.testing.assert_array_equal(ours["mins"], lib.mins)
    np.testing.assert_array_equal(ours["maxs"], lib.maxs)


def test_las_header_of_microtopos_writer_equals_laspy(tmp_path: Path) -> None:
    laspy = _lib("laspy")
    d = _scan(2000)
    path = write_las(tmp_path / "mt.laz", PointCloud(d["xyz"] + 100.0, rgb=d["rgb"]))
    with laspy.open(path) as f:
        assert read_las_header(path)["point_count"] == f.header.point_count == 2000
