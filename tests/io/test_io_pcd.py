"""PCD: ascii, binary, binary_compressed; header validation; LZF."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pcdfactory import lzf_compress, make_pcd, pack_rgb

from microtopo.errors import FileFormatError, MicrotopoError
from microtopo.io import read_points
from microtopo.io._kernels import LZF_CORRUPT, lzf_decompress
from microtopo.io.pcd import parse_pcd_header, read_pcd

KINDS = ["ascii", "binary", "binary_compressed"]


def _fields(n: int = 40, seed: int = 0):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    xyz = rng.random((n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    return (
        xyz,
        rgb,
        [
            ("x", "F", 4, xyz[:, 0]),
            ("y", "F", 4, xyz[:, 1]),
            ("z", "F", 4, xyz[:, 2]),
            ("rgb", "F", 4, pack_rgb(rgb)),
            ("normal_x", "F", 4, np.ones(n)),
            ("normal_y", "F", 4, np.zeros(n)),
            ("normal_z", "F", 4, np.zeros(n)),
            ("intensity", "F", 8, np.arange(n) * 0.5),
            ("label", "U", 4, np.arange(n) % 2),
            ("_", "U", 1, np.zeros(n)),
            ("hist", "F", 4, np.tile(np.arange(3.0), (n, 1))),
        ],
    )


@pytest.mark.parametrize("kind", KINDS)
def test_read_all_data_kinds(tmp_path: Path, kind: str) -> None:
    xyz, rgb, fields = _fields()
    cloud = read_points(make_pcd(tmp_path / "a.pcd", fields, data=kind, viewpoint="1 2 30 1 0 0 0"))
    assert cloud.meta["format"] == "pcd" and cloud.meta["pcd_data"] == kind
    np.testing.assert_array_equal(cloud.xyz, xyz.astype(np.float64))
    assert cloud.rgb is not None and np.array_equal(cloud.rgb, rgb)
    assert cloud.normals is not None and np.array_equal(cloud.normals[:, 0], np.ones(40))
    assert cloud.labels is not None and cloud.labels.tolist() == (np.arange(40) % 2).tolist()
    np.testing.assert_array_equal(cloud.fields["intensity"], np.arange(40) * 0.5)
    assert list(cloud.fields) == ["intensity", "hist_0", "hist_1", "hist_2"]
    np.testing.assert_array_equal(cloud.fields["hist_2"], np.full(40, 2.0))
    assert cloud.meta["scanner_position"] == [1.0, 2.0, 30.0]


@pytest.mark.parametrize("kind", KINDS)
def test_organized_cloud_with_nan_points_and_uint_rgba(tmp_path: Path, kind: str) -> None:
    xyz = np.arange(12, dtype=np.float32).reshape(4, 3)
    xyz[1] = np.nan
    rgba = pack_rgb(np.array([[1, 2, 3]] * 4, np.uint8), as_float=False) | np.uint32(200 << 24)
    fields = [
        ("x", "F", 4, xyz[:, 0]),
        ("y", "F", 4, xyz[:, 1]),
        ("z", "F", 4, xyz[:, 2]),
        ("rgba", "U", 4, rgba),
    ]
    cloud = read_pcd(make_pcd(tmp_path / "o.pcd", fields, data=kind, width=2, height=2))
    assert len(cloud) == 3 and cloud.meta["n_invalid_dropped"] == 1
    assert cloud.meta["height"] == 2
    assert cloud.rgb is not None and cloud.rgb[0].tolist() == [1, 2, 3]
    assert cloud.fields["alpha"].tolist() == [200, 200, 200]


GOOD = (
    "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n0 0 0\n1 1 1\n"
)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("VERSION 0.7", "PLY 0.7", "not a PCD file"),
        ("SIZE 4 4 4", "SIZE 4 4", "SIZE on header line 3 has 2 entries"),
        ("TYPE F F F", "TYPE F F Q", "TYPE 'Q'"),
        ("SIZE 4 4 4", "SIZE 4 4 3", "SIZE '3'"),
        ("COUNT 1 1 1", "COUNT 1 1 0", "COUNT 0"),
        ("WIDTH 2", "WIDTH -2", "not a whole number"),
        ("POINTS 2", "POINTS 3", "not WIDTH x HEIGHT"),
        ("DATA ascii", "DATA zip", "expected ascii"),
        ("DATA ascii\n", "", "unexpected PCD header line 10"),
        ("DATA ascii\n0 0 0\n1 1 1\n", "", "no complete 'DATA"),
        ("FIELDS x y z", "FIELDS x x z", "twice"),
        ("VIEWPOINT 0 0 0 1 0 0 0", "VIEWPOINT 0 0", "7 numbers"),
        ("HEIGHT 1\n", "HEIGHT 1\nHEIGHT 1\n", "repeats HEIGHT"),
        ("WIDTH 2\n", "WIDTH 2\nCOLOUR 3\n", "unexpected PCD header line"),
        ("WIDTH 2\n", "", "no WIDTH"),
        ("0 0 0\n1 1 1\n", "0 0 0\n", "truncated"),
        ("0 0 0\n1 1 1\n", "0 0 0\n1 1\n", "ascii point lines"),
        ("0 0 0\n1 1 1\n", "0 0 0\n1 x 1\n", "cannot parse"),
    ],
)
def test_bad_headers_and_data(tmp_path: Path, old: str, new: str, match: str) -> None:
    path = tmp_path / "bad.pcd"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(FileFormatError, match=match):
        read_pcd(path)


def test_truncated_binary_and_corrupt_compressed(tmp_path: Path) -> None:
    _, _, fields = _fields()
    path = make_pcd(tmp_path / "b.pcd", fields, data="binary")
    path.write_bytes(path.read_bytes()[:-5])
    with pytest.raises(FileFormatError, match="truncated"):
        read_pcd(path)
    path = make_pcd(tmp_path / "c.pcd", fields, data="binary_compressed")
    data = bytearray(path.read_bytes())
    data[-40:] = b"\xff" * 40  # back-references before the start of the output
    path.write_bytes(bytes(data))
    with pytest.raises(FileFormatError, match="LZF"):
        read_pcd(path)
    path.write_bytes(path.read_bytes()[: len(data) // 2])
    with pytest.raises(FileFormatError, match="truncated"):
        read_pcd(path)


def test_lzf_kernel_round_trip_and_bounds() -> None:
    rng = np.random.default_rng(0)
    for raw in (b"", b"a", b"abcabcabcabc" * 50, rng.integers(0, 4, 5000, np.uint8).tobytes()):
        comp = np.frombuffer(lzf_compress(raw), np.uint8)
        out = np.zeros(len(raw), np.uint8)
        assert lzf_decompress(comp, out) == len(raw)
        assert out.tobytes() == raw
    assert lzf_decompress(np.array([5, 1], np.uint8), np.zeros(10, np.uint8)) == LZF_CORRUPT
    assert lzf_decompress(np.array([0x20, 0x00], np.uint8), np.zeros(10, np.uint8)) == LZF_CORRUPT


HEADER_LINES = st.one_of(
    st.sampled_from(
        [
            "VERSION 0.7",
            "FIELDS x y z",
            "FIELDS x y z rgb",
            "SIZE 4 4 4",
            "SIZE 4 4 4 4",
            "TYPE F F F",
            "TYPE F F F U",
            "COUNT 1 1 1",
            "COUNT 1 1 1 1",
            "COUNT 0 1 1",
            "WIDTH 3",
            "WIDTH 99999999999",
            "HEIGHT 1",
            "HEIGHT 0",
            "POINTS 3",
            "POINTS -1",
            "VIEWPOINT 0 0 0 1 0 0 0",
            "VIEWPOINT nan",
            "DATA ascii",
            "DATA binary",
            "DATA binary_compressed",
            "# comment",
            "",
            "SIZE 8 8 8",
            "TYPE I U F",
        ]
    ),
    st.text(alphabet=st.characters(codec="latin-1"), max_size=30),
)


@settings(
    max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)
@given(lines=st.lists(HEADER_LINES, max_size=12), body=st.binary(max_size=120))
def test_fuzz_pcd_header_parser(
    tmp_path_factory: pytest.TempPathFactory, lines: list[str], body: bytes
) -> None:
    data = ("\n".join(lines) + "\n").encode("latin-1") + body
    with contextlib.suppress(MicrotopoError):
        parse_pcd_header(data)
    path = tmp_path_factory.mktemp("pcd") / "f.pcd"
    path.write_bytes(data)
    with contextlib.suppress(MicrotopoError):
        read_pcd(path)
