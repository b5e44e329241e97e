"""Delimited text reader: delimiters, headers, heuristics, gzip and errors."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from microtopo import PointCloud
from microtopo.errors import FileFormatError, InputError
from microtopo.io import read_points, read_xyz, write_xyz


def _write(tmp_path: Path, text: str, name: str = "p.xyz") -> Path:
    path = tmp_path / name
    if name.lower().endswith(".gz"):
        path.write_bytes(gzip.compress(text.encode(), mtime=0))
    else:
        path.write_bytes(text.encode())
    return path


@pytest.mark.parametrize(
    "text",
    [
        "1 2 3\n4 5 6\n",
        "1,2,3\n4,5,6\n",
        "1, 2, 3\n4 ,5 , 6\n",
        "1;2;3\n4;5;6\n",
        "1\t2\t3\n4\t5 6\n",
        "  1   2 3  \r\n4 5 6\r\n",
        "# comment\n// another\n\n1 2 3\n# middle comment\n4 5 6\n",
        "1 2 3 # inline comment\n4 5 6\n",
        "1.0e0 2 +3\n4 5E0 6.000\n",
    ],
)
def test_delimiters_and_comments(tmp_path: Path, text: str) -> None:
    cloud = read_xyz(_write(tmp_path, text))
    np.testing.assert_array_equal(cloud.xyz, [[1, 2, 3], [4, 5, 6]])
    assert cloud.fields == {} and cloud.rgb is None


def test_header_names_map_to_attributes(tmp_path: Path) -> None:
    text = (
        "X Y Z Red Green Blue Nx Ny Nz Classification Intensity\n"
        "0 0 0 255 0 0 0 0 1 1 10\n"
        "1 1 1 0 0 255 0 1 0 0 20\n"
    )
    cloud = read_xyz(_write(tmp_path, text))
    np.testing.assert_array_equal(cloud.rgb, [[255, 0, 0], [0, 0, 255]])
    np.testing.assert_array_equal(cloud.normals, [[0, 0, 1], [0, 1, 0]])
    np.testing.assert_array_equal(cloud.labels, [1, 0])
    assert list(cloud.fields) == ["Intensity"]
    assert cloud.meta["header"] is True
    assert cloud.meta["columns"][0] == "X"


def test_cloudcompare_comment_header(tmp_path: Path) -> None:
    text = "//X,Y,Z,R,G,B,Scalar field\n1,2,3,10,20,30,0.5\n4,5,6,1,1,1,0.25\n"
    cloud = read_xyz(_write(tmp_path, text, "cc.txt"))
    np.testing.assert_array_equal(cloud.rgb, [[10, 20, 30], [1, 1, 1]])  # not scaled as floats
    np.testing.assert_allclose(cloud.fields["Scalar field"], [0.5, 0.25])
    assert cloud.meta["delimiter"] == ","


def test_header_with_comments_before_and_semicolons(tmp_path: Path) -> None:
    text = "# exported\n# units: mm\nx;y;z;label\n1;2;3;1\n4;5;6;0\n"
    cloud = read_xyz(_write(tmp_path, text, "s.csv"))
    np.testing.assert_array_equal(cloud.labels, [1, 0])
    assert cloud.units == "mm" and cloud.meta["format"] == "csv"


def test_rgb_heuristic_without_header(tmp_path: Path) -> None:
    cloud = read_xyz(_write(tmp_path, "0 0 0 255 128 0 7.5\n1 1 1 0 0 0 8.5\n"))
    np.testing.assert_array_equal(cloud.rgb, [[255, 128, 0], [0, 0, 0]])
    np.testing.assert_allclose(cloud.fields["col6"], [7.5, 8.5])
    assert cloud.meta["rgb_from_columns_3_to_5"] is True


@pytest.mark.parametrize(
    "text",
    [
        "0 0 0 0.0 0.0 1.0\n1 1 1 0.0 1.0 0.0\n",  # normals written with decimals
        "0 0 0 255 300 0\n1 1 1 0 0 0\n",  # beyond 255
        "0 0 0 1 2 3\n1 1 1 0.5 0 0\n",  # a fraction further down
        "0 0 0 -1 2 3\n1 1 1 0 0 0\n",  # negative
        "0 0 0 1 2\n1 1 1 0 0\n",  # only 5 columns
    ],
)
def test_rgb_heuristic_rejects_non_colours(tmp_path: Path, text: str) -> None:
    cloud = read_xyz(_write(tmp_path, text))
    assert cloud.rgb is None
    assert "col3" in cloud.fields


def test_label_column_without_header(tmp_path: Path) -> None:
    path = _write(tmp_path, "0 0 0 255 255 255 1\n1 1 1 0 0 0 0\n")
    cloud = read_xyz(path, label_column=6)
    np.testing.assert_array_equal(cloud.labels, [1, 0])
    assert cloud.rgb is not None
    by_name = read_points(path, label_column="col6")
    np.testing.assert_array_equal(by_name.labels, [1, 0])
    negative = read_points(path, label_column=-1)
    np.testing.assert_array_equal(negative.labels, [1, 0])
    picks_rgb_column = read_points(path, label_column=3)  # then no rgb guess
    assert picks_rgb_column.rgb is None
    np.testing.assert_array_equal(picks_rgb_column.labels, [255, 0])
    with pytest.raises(InputError, match="out of range"):
        read_xyz(path, label_column=7)
    with pytest.raises(InputError, match="coordinate"):
        read_xyz(path, label_column=1)
    with pytest.raises(InputError, match="no header"):
        read_xyz(path, label_column="label")


def test_label_column_with_header(tmp_path: Path) -> None:
    path = _write(tmp_path, "x y z truth label\n0 0 0 1 5\n1 1 1 0 5\n")
    cloud = read_xyz(path, label_column="TRUTH")
    np.testing.assert_array_equal(cloud.labels, [1, 0])
    assert "label" in cloud.fields
    with pytest.raises(FileFormatError, match="non-integer"):
        read_xyz(_write(tmp_path, "x y z p\n0 0 0 0.5\n", "q.xyz"), label_column="p")


def test_nan_labels_are_unlabelled(tmp_path: Path) -> None:
    cloud = read_xyz(_write(tmp_path, "x y z label\n0 0 0 1\n1 1 1 nan\n"))
    np.testing.assert_array_equal(cloud.labels, [1, -1])


def test_pts_count_line_and_intensity(tmp_path: Path) -> None:
    text = "2\n0 0 0 -120 10 20 30\n1 1 1 15 40 50 60\n"
    cloud = read_points(_write(tmp_path, text, "scan.pts"))
    np.testing.assert_array_equal(cloud.rgb, [[10, 20, 30], [40, 50, 60]])
    np.testing.assert_array_equal(cloud.fields["intensity"], [-120, 15])
    assert cloud.meta["declared_count"] == 2


@pytest.mark.parametrize("name", ["p.xyz.gz", "p.CSV.GZ", "p.txt.gz", "p.asc.gz"])
def test_gzip(tmp_path: Path, name: str) -> None:
    cloud = read_points(_write(tmp_path, "x,y,z\n1,2,3\n4,5,6\n", name))
    np.testing.assert_array_equal(cloud.xyz, [[1, 2, 3], [4, 5, 6]])
    assert cloud.meta["compressed"] is True


def test_empty_and_header_only_files(tmp_path: Path) -> None:
    assert read_xyz(_write(tmp_path, "", "a.xyz")).xyz.shape == (0, 3)
    assert read_xyz(_write(tmp_path, "# nothing\n\n", "b.xyz")).xyz.shape == (0, 3)
    cloud = read_xyz(_write(tmp_path, "x y z q\n", "c.xyz"))
    assert cloud.xyz.shape == (0, 3) and cloud.fields["q"].shape == (0,)


@pytest.mark.parametrize(
    ("text", "phrase"),
    [
        ("1 2 3\n4 5 6\n7 8\n", "line 3 has 2 values but line 1 has 3"),
        ("# c\n\n1 2 3\n4 5 6 7\n", "line 4 has 4 values but line 3 has 3"),
        ("1 2 3\n4 5 x\n", "line 2, column 3: 'x' is not a number"),
        ("x y z\n1 2 3\n4 5 6\n1 2 abc\n", "line 4, column 3: 'abc' is not a number"),
        ("1;2,5;3\n", "decimal commas"),
        ("1 2\n3 4\n", "line 1 has 2 value(s); a point file needs at least 3 columns"),
        ("1,2,3\n4,,6\n", "line 2, column 2: '' is not a number"),
        ("a b c\n1 2 3\n", "no x/y/z column"),
        ("x y z w\n1 2 3\n", "header line 1 names 4 columns"),
        ("1 2 3\x00\x00\n", "binary file"),
        ("x y z\nfoo bar baz\n", "'foo' is not a number"),
    ],
)
def test_bad_text(tmp_path: Path, text: str, phrase: str) -> None:
    with pytest.raises(FileFormatError) as info:
        read_xyz(_write(tmp_path, text, "bad.xyz"))
    assert phrase in str(info.value)
    assert "bad.xyz" in str(info.value)


def test_corrupt_gzip(tmp_path: Path) -> None:
    data = gzip.compress(b"1 2 3\n" * 10_000, mtime=0)
    path = tmp_path / "c.xyz.gz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError, match="gzip"):
        read_xyz(path)


def test_very_long_line_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "long.xyz"
    path.write_bytes(b"1" * (1 << 21))
    with pytest.raises(FileFormatError, match="longer than"):
        read_xyz(path)


def test_text_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    cloud = PointCloud(
        rng.normal(size=(50, 3)) * 1e3,
        rgb=rng.integers(0, 256, (50, 3)),
        normals=rng.normal(size=(50, 3)),
        labels=rng.integers(-1, 3, 50),
        fields={"f32": rng.random(50).astype(np.float32), "flag": rng.random(50) > 0.5,
                "i64": rng.integers(-(10**12), 10**12, 50)},
    )  # fmt: skip
    for name, delim in [("a.xyz", " "), ("a.csv", ","), ("a.txt.gz", " ")]:
        back = read_points(write_xyz(tmp_path / name, cloud))
        assert back.meta["delimiter"] == (delim if delim != " " else "whitespace")
        np.testing.assert_array_equal(back.xyz, cloud.xyz)
        np.testing.assert_array_equal(back.rgb, cloud.rgb)
        np.testing.assert_array_equal(back.normals, cloud.normals)
        np.testing.assert_array_equal(back.labels, cloud.labels)
        np.testing.assert_array_equal(back.fields["f32"].astype(np.float32), cloud.fields["f32"])
        np.testing.assert_array_equal(back.fields["flag"], cloud.fields["flag"])
        np.testing.assert_array_equal(back.fields["i64"], cloud.fields["i64"])
    headerless = read_xyz(write_xyz(tmp_path / "n.xyz", cloud, header=False))
    np.testing.assert_array_equal(headerless.xyz, cloud.xyz)
    np.testing.assert_array_equal(headerless.rgb, cloud.rgb)  # via the heuristic


def test_reading_a_large_file(tmp_path: Path) -> None:
    # its speed is not asserted: timings flake on a shared CI machine
    n = 400_000
    rng = np.random.default_rng(0)
    cloud = PointCloud(rng.random((n, 3)) * 100, rgb=rng.integers(0, 256, (n, 3)))
    path = write_xyz(tmp_path / "big.xyz", cloud, header=False)
    back = read_xyz(path)
    assert len(back) == n and back.rgb is not None
