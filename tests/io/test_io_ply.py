"""PLY reader: every format, property type, attribute mapping, element layout and error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from plyfactory import TYPE_CODES, Element, faces, make_ply, vertex

from microtopo.errors import FileFormatError, InputError, MicrotopoIOError
from microtopo.io import read_ply, read_ply_header, read_points
from microtopo.io.ply import HEADER_LIMIT, parse_ply_header

FORMATS = ["ascii", "binary_little_endian", "binary_big_endian"]
RNG = np.random.default_rng(42)


def _xyz(n: int = 5) -> dict[str, tuple[str, np.ndarray]]:
    pts = RNG.normal(size=(n, 3))
    return {"x": ("double", pts[:, 0]), "y": ("double", pts[:, 1]), "z": ("double", pts[:, 2])}


def _extremes(type_name: str) -> np.ndarray:
    dt = np.dtype(TYPE_CODES[type_name])
    if dt.kind == "f":
        return np.array([-1.5, 0.0, 0.25, 3.0e5, np.finfo(dt).max / 2], dtype=dt)
    info = np.iinfo(dt)
    return np.array([info.min, 0, 1, info.max - 1, info.max], dtype=dt)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("type_name", sorted(TYPE_CODES))
def test_every_property_type_round_trips(tmp_path: Path, fmt: str, type_name: str) -> None:
    values = _extremes(type_name)
    props = _xyz(len(values))
    props["value"] = (type_name, values)
    path = make_ply(tmp_path / "t.ply", [vertex(**props)], fmt=fmt)
    cloud = read_ply(path)
    got = cloud.fields["value"]
    assert got.dtype == np.dtype(TYPE_CODES[type_name])  # native byte order, declared type
    assert got.dtype.isnative
    np.testing.assert_array_equal(got, values)
    np.testing.assert_allclose(cloud.xyz[:, 0], props["x"][1])
    assert cloud.meta["ply_format"] == fmt
    assert cloud.meta["format"] == "ply"


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("type_name", ["char", "uchar", "short", "int", "uint", "float"])
def test_coordinates_of_any_numeric_type(tmp_path: Path, fmt: str, type_name: str) -> None:
    v = np.array([0, 1, 2, 100], dtype=TYPE_CODES[type_name])
    path = make_ply(
        tmp_path / "t.ply", [vertex(x=(type_name, v), y=(type_name, v), z=(type_name, v))], fmt=fmt
    )
    cloud = read_ply(path)
    assert cloud.xyz.dtype == np.float64
    np.testing.assert_array_equal(cloud.xyz, np.stack([v, v, v], axis=1).astype(float))


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize(
    ("names", "type_name", "values", "expected"),
    [
        (("red", "green", "blue"), "uchar", [0, 128, 255], [0, 128, 255]),
        (("r", "g", "b"), "uchar", [0, 7, 255], [0, 7, 255]),
        (("diffuse_red", "diffuse_green", "diffuse_blue"), "uchar", [1, 2, 3], [1, 2, 3]),
        (("red", "green", "blue"), "ushort", [0, 32768, 65535], [0, 128, 255]),
        (("red", "green", "blue"), "float", [0.0, 0.5, 1.0], [0, 128, 255]),
        (("Red", "Green", "Blue"), "double", [0.0, 0.25, 1.0], [0, 64, 255]),
    ],
)
def test_colours(
    tmp_path: Path, fmt: str, names: tuple[str, ...], type_name: str, values: list, expected: list
) -> None:
    props = _xyz(3)
    arr = np.array(values, dtype=TYPE_CODES[type_name])
    for name, shift in zip(names, range(3), strict=True):
        props[name] = (type_name, np.roll(arr, shift))
    cloud = read_ply(make_ply(tmp_path / "c.ply", [vertex(**props)], fmt=fmt))
    assert cloud.rgb is not None and cloud.rgb.dtype == np.uint8
    np.testing.assert_array_equal(cloud.rgb[:, 0], expected)
    np.testing.assert_array_equal(cloud.rgb[:, 2], np.roll(np.array(expected), 2))
    assert not set(cloud.fields) & {n for n in names}


@pytest.mark.parametrize("fmt", FORMATS)
def test_normals_labels_alpha_and_fields(tmp_path: Path, fmt: str) -> None:
    n = 6
    props = _xyz(n)
    nrm = RNG.normal(size=(n, 3)).astype(np.float32)
    props.update(
        nx=("float", nrm[:, 0]), ny=("float", nrm[:, 1]), nz=("float", nrm[:, 2]),
        red=("uchar", np.arange(n)), green=("uchar", np.arange(n)), blue=("uchar", np.arange(n)),
        alpha=("uchar", np.full(n, 200)),
        Classification=("uchar", [0, 1, 1, 0, 2, 0]),
        intensity=("ushort", np.arange(n) * 1000),
        quality=("float", np.linspace(0, 1, n)),
    )  # fmt: skip
    cloud = read_ply(make_ply(tmp_path / "a.ply", [vertex(**props)], fmt=fmt))
    np.testing.assert_allclose(cloud.normals, nrm)
    np.testing.assert_array_equal(cloud.labels, [0, 1, 1, 0, 2, 0])
    assert cloud.labels.dtype == np.int32
    assert set(cloud.fields) == {"alpha", "intensity", "quality"}
    assert cloud.fields["intensity"].dtype == np.uint16
    assert cloud.meta["label_column"] == "Classification"
    assert cloud.meta["vertex_properties"]["nx"] == "float"


@pytest.mark.parametrize("name", ["label", "CLASS", "classification", "scalar_label"])
def test_label_property_names(tmp_path: Path, name: str) -> None:
    props = _xyz(3)
    props[name] = ("int", [3, -1, 0])
    cloud = read_ply(make_ply(tmp_path / "l.ply", [vertex(**props)]))
    np.testing.assert_array_equal(cloud.labels, [3, -1, 0])
    assert cloud.fields == {}


def test_float_labels_with_nan_are_unlabelled(tmp_path: Path) -> None:
    props = _xyz(3)
    props["scalar_label"] = ("float", [1.0, np.nan, 0.0])
    cloud = read_ply(make_ply(tmp_path / "l.ply", [vertex(**props)]))
    np.testing.assert_array_equal(cloud.labels, [1, -1, 0])


def test_non_integer_auto_label_is_kept_as_field(tmp_path: Path) -> None:
    props = _xyz(3)
    props["class"] = ("float", [0.5, 0.25, 1.0])
    cloud = read_ply(make_ply(tmp_path / "l.ply", [vertex(**props)]))
    assert cloud.labels is None
    np.testing.assert_allclose(cloud.fields["class"], [0.5, 0.25, 1.0])


def test_label_column_by_name_and_index(tmp_path: Path) -> None:
    props = _xyz(3)
    props["label"] = ("int", [0, 0, 0])
    props["truth"] = ("uchar", [1, 0, 1])
    path = make_ply(tmp_path / "l.ply", [vertex(**props)])
    by_name = read_points(path, label_column="Truth")
    np.testing.assert_array_equal(by_name.labels, [1, 0, 1])
    assert "label" in by_name.fields  # the default label property became a field
    by_index = read_points(path, label_column=4)
    np.testing.assert_array_equal(by_index.labels, [1, 0, 1])
    with pytest.raises(InputError, match="not among"):
        read_points(path, label_column="nope")
    with pytest.raises(InputError, match="out of range"):
        read_points(path, label_column=9)
    with pytest.raises(InputError, match="coordinate"):
        read_points(path, label_column="x")


def test_explicit_non_integer_label_column_is_an_error(tmp_path: Path) -> None:
    props = _xyz(3)
    props["p"] = ("float", [0.5, 0.25, 1.0])
    path = make_ply(tmp_path / "l.ply", [vertex(**props)])
    with pytest.raises(FileFormatError, match="non-integer"):
        read_ply(path, label_column="p")


# ----------------------------------------------------------------------- element layouts


TRIS = [[0, 1, 2], [2, 3, 0], [1, 2, 3]]
MIXED = [[0, 1, 2], [0, 1, 2, 3], [3, 2, 1, 0, 4], []]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("polys", [TRIS, MIXED], ids=["fixed", "variable"])
@pytest.mark.parametrize("count_type", ["uchar", "int", "ushort"])
def test_faces_before_vertex_are_skipped(
    tmp_path: Path, fmt: str, polys: list, count_type: str
) -> None:
    props = _xyz(5)
    els = [faces(polys, count_type=count_type), vertex(**props)]
    cloud = read_ply(make_ply(tmp_path / "f.ply", els, fmt=fmt))
    np.testing.assert_allclose(cloud.xyz[:, 1], props["y"][1])
    assert cloud.meta["n_faces"] == len(polys)
    assert cloud.meta["elements"] == {"face": len(polys), "vertex": 5}


@pytest.mark.parametrize("fmt", FORMATS)
def test_faces_after_vertex_and_other_elements(tmp_path: Path, fmt: str) -> None:
    props = _xyz(4)
    edge = Element("edge", 2, scalars=[("vertex1", "int", [0, 1]), ("vertex2", "int", [1, 2])])
    texc = [[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]] * 3
    face = faces(TRIS, index_type="uint")
    face.lists.append(("texcoord", "uchar", "float", texc))
    info = Element("camera", 1, scalars=[("view_px", "float", [1.0])])
    els = [info, edge, face, vertex(**props), faces(MIXED, name="face2")]
    cloud = read_ply(make_ply(tmp_path / "f.ply", els, fmt=fmt))
    np.testing.assert_allclose(cloud.xyz[:, 2], props["z"][1])
    assert cloud.meta["elements"] == {"camera": 1, "edge": 2, "face": 3, "vertex": 4, "face2": 4}
    assert cloud.meta["n_faces"] == 3


def test_many_variable_faces_before_vertex_use_the_compiled_scan(tmp_path: Path) -> None:
    # 20k polygons of 3..6 vertices, written directly (vectorised) as binary big endian.
    rng = np.random.default_rng(1)
    k = rng.integers(3, 7, size=20_000)
    n_vert = 10
    body = bytearray()
    for c in k:  # small enough for a test helper loop
        body += np.uint8(c).tobytes() + np.arange(c, dtype=">i4").tobytes()
    xyz = rng.normal(size=(n_vert, 3))
    head = (
        b"ply\nformat binary_big_endian 1.0\nelement face 20000\n"
        b"property list uchar int vertex_indices\nelement vertex 10\n"
        b"property double x\nproperty double y\nproperty double z\nend_header\n"
    )
    path = tmp_path / "v.ply"
    path.write_bytes(head + bytes(body) + xyz.astype(">f8").tobytes())
    cloud = read_ply(path)
    np.testing.assert_array_equal(cloud.xyz, xyz)


def test_fixed_length_list_in_vertex_element(tmp_path: Path) -> None:
    props = _xyz(3)
    el = vertex(**props)
    el.lists.append(("uv", "uchar", "float", [[0.1, 0.2]] * 3))
    el.lists_first = False
    cloud = read_ply(make_ply(tmp_path / "u.ply", [el]))
    np.testing.assert_allclose(cloud.xyz[:, 0], props["x"][1])
    assert cloud.meta["ignored_properties"] == ["uv"]
    el.lists[0] = ("uv", "uchar", "float", [[0.1, 0.2], [0.1], [0.1, 0.2]])
    with pytest.raises(FileFormatError, match="varying length"):
        read_ply(make_ply(tmp_path / "u2.ply", [el]))


@pytest.mark.parametrize("fmt", FORMATS)
def test_zero_vertices_give_an_empty_cloud(tmp_path: Path, fmt: str) -> None:
    props = {k: ("float", np.zeros(0)) for k in "xyz"}
    props["red"] = ("uchar", np.zeros(0))
    cloud = read_ply(make_ply(tmp_path / "e.ply", [vertex(**props), faces([])], fmt=fmt))
    assert cloud.xyz.shape == (0, 3)
    assert cloud.meta["n_faces"] == 0


@pytest.mark.parametrize(
    ("comment", "units"),
    [("units mm", "mm"), ("unit: mm", "mm"), ("Units = um", "um"), ("units µm", "um"),
     ("unit test", None), ("length_unit m", "m"), ("made by hand", None)],
)  # fmt: skip
def test_units_from_comments(tmp_path: Path, comment: str, units: str | None) -> None:
    path = make_ply(tmp_path / "u.ply", [vertex(**_xyz(2))], comments=["VCGLIB", comment])
    cloud = read_ply(path)
    assert cloud.units == units
    assert cloud.meta.get("units") == units
    assert cloud.meta["comments"] == ["VCGLIB", comment]


def test_crlf_header_and_obj_info(tmp_path: Path) -> None:
    xyz = np.arange(6, dtype="<f4").reshape(2, 3)
    head = (
        "ply\r\nformat binary_little_endian 1.0\r\nobj_info scanner X\r\n"
        "element vertex 2\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\n"
        "end_header\r\n"
    )
    path = tmp_path / "crlf.ply"
    path.write_bytes(head.encode() + xyz.tobytes())
    cloud = read_ply(path)
    np.testing.assert_array_equal(cloud.xyz, xyz)
    assert cloud.meta["obj_info"] == ["scanner X"]


def test_header_object_and_suffix_dispatch(tmp_path: Path) -> None:
    path = make_ply(tmp_path / "SCAN.PLY", [faces(TRIS), vertex(**_xyz(4))])
    header = read_ply_header(path)
    assert [e.name for e in header.elements] == ["face", "vertex"]
    assert header.element("VERTEX") is not None and header.element("edge") is None
    assert header.elements[0].properties[0].describe() == "list uchar int"
    assert len(read_points(path)) == 4


# ------------------------------------------------------------------------------- errors

MINIMAL = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n" \
    "property float z\nend_header\n1 2 3\n"  # fmt: skip


def _bad(tmp_path: Path, data: bytes | str, name: str = "bad.ply") -> Path:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


@pytest.mark.parametrize(
    ("data", "phrase"),
    [
        (b"PLY\nformat ascii 1.0\n", "must start with the line 'ply'"),
        (b"\x00\x01binary junk" * 10, "not a PLY file"),
        (b"", "not a PLY file"),
        (MINIMAL.replace("format ascii 1.0\n", ""), "no 'format' line"),
        (MINIMAL.replace("format ascii", "format binary_middle_endian"), "unknown PLY format"),
        (MINIMAL.replace("format ascii 1.0", "format"), "unknown PLY format"),
        (MINIMAL.replace("property float y", "property real y"), "unknown PLY property type"),
        (MINIMAL.replace("end_header\n", ""), "no 'end_header' line"),
        (MINIMAL.replace("element vertex 1", "element point 1"), "no vertex element"),
        (MINIMAL.replace("property float x\n", ""), "no x column"),
        (MINIMAL.replace("vertex 1", "vertex -5"), "negative count"),
        (MINIMAL.replace("vertex 1", "vertex 99999999999999999"), "absurd count"),
        (MINIMAL.replace("vertex 1", "vertex 1.5"), "not a whole number"),
        (MINIMAL.replace("vertex 1", "vertex 2"), "only 1 ascii vertex lines"),
        (MINIMAL.replace("1 2 3", "1 two 3"), "non-numeric value 'two'"),
        (MINIMAL.replace("1 2 3", "1 2 3 4"), "4 values"),
        (MINIMAL.replace("1 2 3", "1 2"), "2 values"),
        (MINIMAL.replace("element vertex 1\n", ""), "before any 'element'"),
        (MINIMAL.replace("property float z", "property float x"), "declares property 'x' twice"),
        (MINIMAL.replace("property float z", "property float"), "malformed property line"),
        (MINIMAL.replace("element vertex 1", "element vertex"), "malformed element line"),
        (MINIMAL.replace("element vertex 1", "element vertex 1\nproperty list uchar vi"),
         "malformed list property"),
        (MINIMAL.replace("end_header", "property list float int vertex_indices\nend_header"),
         "count type of a list must be an integer type"),
        (MINIMAL.replace("end_header", "blah blah\nend_header"), "unexpected PLY header line"),
        (MINIMAL.replace("format ascii 1.0", "format ascii 1.0\nformat ascii 1.0"),
         "second 'format' line"),
        (MINIMAL.replace("float x", "uchar x").replace("1 2 3", "300 2 3"),
         "not an integer in [0, 255]"),
    ],
)  # fmt: skip
def test_bad_headers_and_bodies(tmp_path: Path, data: bytes | str, phrase: str) -> None:
    with pytest.raises(FileFormatError) as info:
        read_ply(_bad(tmp_path, data))
    assert phrase in str(info.value)
    assert "bad.ply" in str(info.value)  # messages name the file


def test_truncated_binary_vertices(tmp_path: Path) -> None:
    props = {k: ("float", np.zeros(1000)) for k in ("x", "y", "z", "nx", "ny", "nz", "q")}
    path = make_ply(tmp_path / "t.ply", [vertex(**props)])
    data = path.read_bytes()
    path.write_bytes(data[:-50])
    with pytest.raises(FileFormatError, match=r"header declares 1000 vertices \(28000 bytes\) "
                       r"but only 27950 bytes follow"):  # fmt: skip
        read_ply(path)


@pytest.mark.parametrize("polys", [TRIS, MIXED], ids=["fixed", "variable"])
def test_truncated_faces_before_vertex(tmp_path: Path, polys: list) -> None:
    path = make_ply(tmp_path / "t.ply", [faces(polys), vertex(**_xyz(2))])
    header = read_ply_header(path)
    path.write_bytes(path.read_bytes()[: header.body_offset + 20])
    with pytest.raises(FileFormatError, match="truncated"):
        read_ply(path)


def test_negative_list_count_is_reported(tmp_path: Path) -> None:
    body = np.int8(3).tobytes() + np.arange(3, dtype="<i4").tobytes()
    body += np.int8(-2).tobytes() + np.zeros(40, np.uint8).tobytes()
    head = (
        b"ply\nformat binary_little_endian 1.0\nelement face 2\n"
        b"property list char int vertex_indices\nelement vertex 1\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n"
    )
    path = _bad(tmp_path, head + body)
    with pytest.raises(FileFormatError, match="negative list length"):
        read_ply(path)


def test_too_many_face_items_for_the_file(tmp_path: Path) -> None:
    path = make_ply(tmp_path / "t.ply", [faces(TRIS), vertex(**_xyz(2))])
    data = path.read_bytes().replace(b"element face 3", b"element face 3000000")
    path.write_bytes(data)
    with pytest.raises(FileFormatError, match="3000000 'face' items"):
        read_ply(path)


def test_header_too_long(tmp_path: Path) -> None:
    data = b"ply\nformat ascii 1.0\n" + b"comment " + b"x" * 100 + b"\n"
    data = data * (HEADER_LIMIT // 100 + 10)
    with pytest.raises(FileFormatError, match="too long"):
        read_ply(_bad(tmp_path, b"ply\nformat ascii 1.0\n" + data))


def test_parse_header_bytes_directly() -> None:
    h = parse_ply_header(MINIMAL.encode())
    assert h.format == "ascii" and h.byte_order == ""
    assert h.elements[0].scalar_itemsize() == 12
    with pytest.raises(FileFormatError, match="PLY data"):
        parse_ply_header(b"nope")


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(MicrotopoIOError, match="does not exist"):
        read_ply(tmp_path / "none.ply")
    with pytest.raises(MicrotopoIOError, match="folder"):
        read_ply(tmp_path)


def test_a_textured_mesh_keeps_its_texture_file_and_coordinates(tmp_path: Path) -> None:
    from microtopo.io import write_points

    src = tmp_path / "scan" / "mesh.ply"
    src.parent.mkdir()
    src.write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile bark.png\nelement vertex 4\n"
        "property float x\nproperty float y\nproperty float z\nproperty float texture_u\n"
        "property float texture_v\nelement face 2\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0 0 0\n1 0 0 1 0\n1 1 0.1 1 1\n0 1 0 0 1\n3 0 1 2\n3 0 2 3\n"
    )
    (tmp_path / "maps").mkdir()
    out = write_points(tmp_path / "maps" / "points.ply", read_points(src))
    header = read_ply_header(out)
    assert "TextureFile ../scan/bark.png" in header.comments  # found from the new folder
    back = read_points(out)
    np.testing.assert_array_equal(back.fields["texture_u"], [0, 1, 1, 0])
    assert back.faces is not None and len(back.faces) == 2
