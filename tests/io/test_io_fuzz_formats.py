"""Fuzzing the new formats: whatever the bytes, only MicrotopoError escapes, quickly.

Byte mutations of real files (the lidar samples, meshes cut from the 3DHOP scans and
written as OBJ/STL/PLY, PCD files of a real scan) and random OBJ text; the PCD header
parser is fuzzed in test_io_pcd.py.
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pcdfactory import make_pcd, pack_rgb
from tests.conftest import REAL_DATA

from microtopo.errors import MicrotopoError
from microtopo.io import read_points
from microtopo.io.las import write_laz
from microtopo.io.ply import write_ply

REAL = REAL_DATA
SETTINGS = settings(
    derandomize=True,
    max_examples=100,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def _real_mesh() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, triangles, colours) of a 300-triangle piece of a real scan (or synthetic)."""
    path = REAL / "classic-scans-3dhop" / "gargo.ply"
    if path.is_file():
        mesh = read_points(path)
        assert mesh.faces is not None and mesh.rgb is not None
        tris = mesh.faces[:300]
        used, inverse = np.unique(tris, return_inverse=True)
        return mesh.xyz[used], inverse.reshape(-1, 3), mesh.rgb[used]
    rng = np.random.default_rng(0)
    return rng.random((200, 3)), rng.integers(0, 200, (300, 3)), rng.integers(0, 256, (200, 3))


def _samples() -> dict[str, bytes]:
    xyz, tris, rgb = _real_mesh()
    out: dict[str, bytes] = {}
    lines = [
        f"v {x!r} {y!r} {z!r} {r / 255} {g / 255} {b / 255}"
        for (x, y, z), (r, g, b) in zip(xyz.tolist(), rgb.tolist(), strict=True)
    ]
    lines += [f"f {a + 1}/1/1 {b + 1}//2 {-(len(xyz) - c)}" for a, b, c in tris.tolist()]
    out[".obj"] = ("\n".join(lines) + "\n").encode()
    corners = xyz[tris].astype(np.float32)
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("c", "<f4", 9), ("a", "<u2")])
    rec["c"] = corners.reshape(len(tris), 9)
    out[".stl"] = b"solid binary".ljust(80, b"\0") + np.uint32(len(tris)).tobytes() + rec.tobytes()
    text = ["solid real"]
    for t in corners.tolist():
        text += [
            "facet normal 0 0 0",
            "outer loop",
            *(f"vertex {a} {b} {c}" for a, b, c in t),
            "endloop",
            "endfacet",
        ]
    out["ascii.stl"] = ("\n".join([*text, "endsolid real"]) + "\n").encode()
    fields = [
        ("x", "F", 4, xyz[:, 0]),
        ("y", "F", 4, xyz[:, 1]),
        ("z", "F", 4, xyz[:, 2]),
        ("rgb", "F", 4, pack_rgb(rgb.astype(np.uint8))),
        ("label", "U", 2, tris[:200, 0] % 3 if len(xyz) == 200 else np.zeros(len(xyz))),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        from microtopo import PointCloud

        for kind in ("ascii", "binary", "binary_compressed"):
            out[f"{kind}.pcd"] = make_pcd(Path(tmp) / "a.pcd", fields, data=kind).read_bytes()
        mesh = PointCloud(xyz, rgb=rgb, faces=tris)
        out["mesh.ply"] = write_ply(Path(tmp) / "m.ply", mesh).read_bytes()
        out["ascii_mesh.ply"] = write_ply(Path(tmp) / "a.ply", mesh, binary=False).read_bytes()
        # point format 3 (pointwise compression), like most airborne LAZ: a real sample's
        # header when available. Point formats 6-10 use layered compression, in which a
        # corrupt layer size makes lazrs allocate up to 4 GiB before it fails (slowly).
        autzen = REAL / "lidar-laspy-testdata" / "autzen_trim.laz"
        if autzen.is_file():
            src = read_points(autzen)
            part = src.subset(np.arange(300))
            part = PointCloud(
                part.xyz, rgb=part.rgb, labels=part.labels, fields=part.fields, meta=src.meta
            )
        else:
            part = PointCloud(
                xyz,
                rgb=rgb,
                meta={
                    "format": "las",
                    "las": {
                        "point_format": 3,
                        "version": "1.2",
                        "scales": [1e-6] * 3,
                        "offsets": [0.0] * 3,
                    },
                },
            )
        laz = write_laz(
            Path(tmp) / "a.laz", part, fields={"t": np.arange(len(part), dtype=np.float32)}
        )
        out[".laz"] = laz.read_bytes()
    las = REAL / "lidar-laspy-testdata" / "simple.las"
    if las.is_file():
        out[".las"] = las.read_bytes()
    return out


SAMPLES = _samples()


def _read(data: bytes, name: str) -> None:
    suffix = "." + name.rsplit(".", 1)[-1]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"f{suffix}"
        path.write_bytes(data)
        with contextlib.suppress(MicrotopoError):
            read_points(path)


def test_samples_are_valid() -> None:
    for name, data in SAMPLES.items():
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"f.{name.rsplit('.', 1)[-1]}"
            path.write_bytes(data)
            assert len(read_points(path)) > 0, name


@pytest.mark.parametrize("name", sorted(SAMPLES))
@SETTINGS
@given(
    edits=st.lists(
        st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8
    ),
    head=st.booleans(),
    cut=st.one_of(st.none(), st.floats(0, 1)),
)
def test_mutated_files(
    name: str, edits: list[tuple[float, int]], head: bool, cut: float | None
) -> None:
    data = bytearray(SAMPLES[name])
    span = min(len(data), 400) if head else len(data)  # headers are where parsing branches
    for where, value in edits:
        data[int(where * span)] = value
    if cut is not None:
        data = data[: int(cut * len(data))]
    _read(bytes(data), name)


E57_SAMPLE: bytes | None = None


def _e57() -> bytes:
    pye57 = pytest.importorskip("pye57", reason="pye57 (the e57 extra) is not installed")
    global E57_SAMPLE
    if E57_SAMPLE is None:
        with tempfile.TemporaryDirectory() as tmp:
            e57 = pye57.E57(str(Path(tmp) / "a.e57"), mode="w")
            xyz = np.random.default_rng(0).random((200, 3))
            e57.write_scan_raw(
                {"cartesianX": xyz[:, 0], "cartesianY": xyz[:, 1], "cartesianZ": xyz[:, 2]}
            )
            e57.close()
            E57_SAMPLE = (Path(tmp) / "a.e57").read_bytes()
    return E57_SAMPLE


@settings(max_examples=40, deadline=None, database=None)
@given(
    edits=st.lists(
        st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=6
    ),
    cut=st.one_of(st.none(), st.floats(0, 1)),
)
def test_mutated_e57(edits: list[tuple[float, int]], cut: float | None) -> None:
    data = bytearray(_e57())
    for where, value in edits:
        data[int(where * len(data))] = value
    if cut is not None:
        data = data[: max(8, int(cut * len(data)))]
    _read(bytes(data), ".e57")


OBJ_TOKENS = st.sampled_from(
    [
        "v",
        "f",
        "vt",
        "vn",
        "1",
        "2",
        "3",
        "-1",
        "-7",
        "0",
        "0.5",
        "nan",
        "1e308",
        "/",
        "//",
        "1/2/3",
        "2//1",
        " ",
        "\n",
        "\t",
        "#",
        "o x",
        "g",
        "x",
        "99999999999999999999",
        "\r\n",
    ]
)


@SETTINGS
@given(tokens=st.lists(OBJ_TOKENS, max_size=60))
def test_random_obj_text(tokens: list[str]) -> None:
    _read(" ".join(tokens).encode(), ".obj")


@SETTINGS
@given(data=st.binary(min_size=0, max_size=300), solid=st.booleans())
def test_random_bytes_as_stl(data: bytes, solid: bool) -> None:
    _read((b"solid " if solid else b"") + data, ".stl")
