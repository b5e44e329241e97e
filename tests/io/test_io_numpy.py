"""NPY / NPZ readers and the NPZ writer."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from microtopo import PointCloud
from microtopo.errors import FileFormatError, InputError
from microtopo.io import read_npy, read_npz, read_points, write_npz, write_points


def test_npy_plain_and_extra_columns(tmp_path: Path) -> None:
    arr = np.arange(20.0).reshape(4, 5)
    np.save(tmp_path / "a.npy", arr)
    cloud = read_points(tmp_path / "a.npy")
    np.testing.assert_array_equal(cloud.xyz, arr[:, :3])
    assert list(cloud.fields) == ["col3", "col4"]
    assert cloud.meta["format"] == "npy" and cloud.meta["shape"] == [4, 5]
    labelled = read_npy(tmp_path / "a.npy", label_column=4)
    np.testing.assert_array_equal(labelled.labels, arr[:, 4])
    assert list(labelled.fields) == ["col3"]
    np.save(tmp_path / "i.npy", np.ones((3, 3), dtype=np.int16))
    assert read_npy(tmp_path / "i.npy").xyz.dtype == np.float64


def test_npy_structured(tmp_path: Path) -> None:
    dt = np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"),
                   ("blue", "u1"), ("class", "i2"), ("q", "f8")])  # fmt: skip
    arr = np.zeros(3, dtype=dt)
    arr["x"] = [1, 2, 3]
    arr["red"] = [255, 0, 1]
    arr["class"] = [0, 1, 0]
    np.save(tmp_path / "s.npy", arr)
    cloud = read_npy(tmp_path / "s.npy")
    np.testing.assert_array_equal(cloud.xyz[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(cloud.rgb[:, 0], [255, 0, 1])
    np.testing.assert_array_equal(cloud.labels, [0, 1, 0])
    assert list(cloud.fields) == ["q"]


@pytest.mark.parametrize(
    ("array", "phrase"),
    [
        (np.zeros((4, 2)), "shape (4, 2)"),
        (np.zeros(5), "shape (5,)"),
        (np.zeros((2, 3, 3)), "shape (2, 3, 3)"),
        (np.array([["a", "b", "c"]]), "dtype <U1"),
        (np.zeros((2, 3), dtype=complex), "dtype complex128"),
        (np.zeros(2, dtype=[("a", "f4"), ("b", "f4")]), "no x/y/z column"),
    ],
)
def test_npy_bad_shapes(tmp_path: Path, array: np.ndarray, phrase: str) -> None:
    np.save(tmp_path / "b.npy", array)
    with pytest.raises(FileFormatError) as info:
        read_npy(tmp_path / "b.npy")
    assert phrase in str(info.value)


def test_npy_pickles_and_junk_are_refused(tmp_path: Path) -> None:
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FileFormatError, match=r"not a valid \.npy"):
        read_npy(tmp_path / "o.npy")
    (tmp_path / "j.npy").write_bytes(b"\x93NUMPY junk")
    with pytest.raises(FileFormatError):
        read_npy(tmp_path / "j.npy")
    (tmp_path / "e.npy").write_bytes(b"")
    with pytest.raises(FileFormatError):
        read_npy(tmp_path / "e.npy")
    np.savez(tmp_path / "z.npz", xyz=np.zeros((1, 3)))
    with pytest.raises(FileFormatError, match="format='npz'"):
        read_points(tmp_path / "z.npz", format="npy")
    with pytest.raises(InputError, match="column index"):
        np.save(tmp_path / "a.npy", np.zeros((2, 4)))
        read_npy(tmp_path / "a.npy", label_column="col3")


def test_npz_keys(tmp_path: Path) -> None:
    n = 4
    np.savez(
        tmp_path / "a.npz",
        points=np.arange(12.0).reshape(n, 3),
        rgb=np.full((n, 3), 7, np.uint8),
        labels=np.array([0, 1, 1, 0]),
        normals=np.tile([0.0, 0, 1], (n, 1)),
        quality=np.linspace(0, 1, n),
        faces=np.array([[0, 1, 2]]),
        units=np.array("mm"),
    )
    cloud = read_points(tmp_path / "a.npz")
    assert cloud.units == "mm"
    np.testing.assert_array_equal(cloud.rgb, np.full((n, 3), 7))
    np.testing.assert_array_equal(cloud.labels, [0, 1, 1, 0])
    np.testing.assert_array_equal(cloud.normals[:, 2], 1)
    assert list(cloud.fields) == ["quality"]
    assert cloud.meta["other_keys"] == {"faces": [1, 3]}


def test_npz_label_column_key(tmp_path: Path) -> None:
    np.savez(tmp_path / "s.npz", vertices=np.zeros((3, 3)), vertex_labels=np.array([0, 3, 3]))
    cloud = read_npz(tmp_path / "s.npz")
    assert cloud.labels is None and "vertex_labels" in cloud.fields
    cloud = read_npz(tmp_path / "s.npz", label_column="vertex_labels")
    np.testing.assert_array_equal(cloud.labels, [0, 3, 3])
    with pytest.raises(InputError, match="not a key"):
        read_npz(tmp_path / "s.npz", label_column="nope")


@pytest.mark.parametrize(
    ("arrays", "phrase"),
    [
        ({"foo": np.zeros((2, 3))}, "no 'xyz' array"),
        ({"xyz": np.zeros((2, 2))}, "shape (2, 2)"),
        ({"xyz": np.zeros((2, 3)), "rgb": np.zeros((3, 3))}, "'rgb' must be numeric"),
        ({"xyz": np.zeros((2, 3)), "labels": np.zeros((2, 2))}, "'labels' must be numeric"),
        ({"xyz": np.zeros((2, 3)), "units": np.array([1, 2])}, "'units' must be a string"),
    ],
)
def test_npz_bad_contents(tmp_path: Path, arrays: dict, phrase: str) -> None:
    np.savez(tmp_path / "b.npz", **arrays)
    with pytest.raises(FileFormatError) as info:
        read_npz(tmp_path / "b.npz")
    assert phrase in str(info.value)


def test_npz_junk(tmp_path: Path) -> None:
    (tmp_path / "j.npz").write_bytes(b"PK\x03\x04 this is not a zip")
    with pytest.raises(FileFormatError):
        read_npz(tmp_path / "j.npz")
    np.save(tmp_path / "a.npy", np.zeros((2, 3)))
    with pytest.raises(FileFormatError, match="format='npy'"):
        read_npz(tmp_path / "a.npy")
    path = tmp_path / "p.npz"
    np.savez(path, xyz=np.array([None, 1], dtype=object))
    with pytest.raises(FileFormatError):
        read_npz(path)
    good = tmp_path / "g.npz"
    np.savez(good, xyz=np.zeros((1000, 3)))
    data = good.read_bytes()
    good.write_bytes(data[:100] + b"\x00" * 200 + data[300:])
    with pytest.raises(FileFormatError):
        read_npz(good)


def test_npz_round_trip_and_determinism(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    cloud = PointCloud(
        rng.normal(size=(30, 3)), rgb=rng.integers(0, 256, (30, 3)), labels=rng.integers(0, 2, 30),
        normals=rng.normal(size=(30, 3)), fields={"q": rng.random(30).astype(np.float32)},
        units="um",
    )  # fmt: skip
    for compress in (False, True):
        a = write_npz(tmp_path / f"a{compress}.npz", cloud, compress=compress,
                      fields={"extra": np.arange(30)})  # fmt: skip
        b = write_npz(tmp_path / f"b{compress}.npz", cloud, compress=compress,
                      fields={"extra": np.arange(30)})  # fmt: skip
        assert a.read_bytes() == b.read_bytes()
        back = read_npz(a)
        np.testing.assert_array_equal(back.xyz, cloud.xyz)
        np.testing.assert_array_equal(back.rgb, cloud.rgb)
        np.testing.assert_array_equal(back.labels, cloud.labels)
        np.testing.assert_array_equal(back.normals, cloud.normals)
        assert back.fields["q"].dtype == np.float32
        np.testing.assert_array_equal(back.fields["extra"], np.arange(30))
        assert back.units == "um"
        with zipfile.ZipFile(a) as zf:
            assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    via_dispatch = write_points(tmp_path / "c.npz", cloud)
    assert len(read_points(via_dispatch)) == 30


def test_npz_field_clashing_with_a_key(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="clashes"):
        write_npz(tmp_path / "x.npz", np.zeros((2, 3)), fields={"rgb": np.zeros(2)})
    assert not (tmp_path / "x.npz").exists()
