"""iter_points: the chunks, concatenated, equal read_points."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import REAL_DATA

from microtopo import PointCloud
from microtopo.errors import FileFormatError, InputError
from microtopo.io import iter_points, read_points, write_points

REAL = REAL_DATA


def _same(chunks: list[PointCloud], whole: PointCloud) -> None:
    assert sum(len(c) for c in chunks) == len(whole)
    np.testing.assert_array_equal(np.concatenate([c.xyz for c in chunks]), whole.xyz)
    for attr in ("rgb", "labels", "normals"):
        ref = getattr(whole, attr)
        if ref is None:
            assert all(getattr(c, attr) is None for c in chunks)
        else:
            got = np.concatenate([getattr(c, attr) for c in chunks])
            assert got.dtype == ref.dtype
            np.testing.assert_array_equal(got, ref)
    assert all(list(c.fields) == list(whole.fields) for c in chunks)
    for k, v in whole.fields.items():
        got = np.concatenate([c.fields[k] for c in chunks])
        assert got.dtype == v.dtype
        np.testing.assert_array_equal(got, v)
    assert all(c.faces is None for c in chunks)
    assert all(c.units == whole.units for c in chunks)


def _cloud(n: int = 1000) -> PointCloud:
    rng = np.random.default_rng(0)
    return PointCloud(
        rng.random((n, 3)),
        rgb=rng.integers(0, 256, (n, 3)),
        labels=rng.integers(0, 2, n),
        normals=rng.normal(size=(n, 3)),
        fields={"q": rng.random(n).astype(np.float32)},
        units="mm",
    )


@pytest.mark.parametrize("name", ["a.ply", "a.las", "a.laz", "a.xyz", "a.csv", "a.txt.gz", "a.npz"])
@pytest.mark.parametrize("chunk", [7, 333, 1000, 5000])
def test_chunks_equal_whole(tmp_path: Path, name: str, chunk: int) -> None:
    path = write_points(tmp_path / name, _cloud())
    _same(list(iter_points(path, chunk_size=chunk)), read_points(path))


def test_one_point_chunks(tmp_path: Path) -> None:
    path = write_points(tmp_path / "a.ply", _cloud(50))
    chunks = list(iter_points(path, chunk_size=1))
    assert len(chunks) == 50
    _same(chunks, read_points(path))


def test_ascii_ply_and_mesh_ply(tmp_path: Path) -> None:
    from microtopo.io.ply import write_ply

    mesh = PointCloud(np.random.default_rng(1).random((30, 3)), faces=[[0, 1, 2], [2, 3, 4]])
    for binary in (True, False):
        path = write_ply(tmp_path / f"m{binary}.ply", mesh, binary=binary)
        whole = read_points(path)
        chunks = list(iter_points(path, chunk_size=8))
        assert [len(c) for c in chunks] == [8, 8, 8, 6]
        _same(chunks, whole.subset(np.arange(len(whole))))


def test_sixteen_bit_colours_decided_by_the_first_chunk(tmp_path: Path) -> None:
    rgb = np.full((10, 3), 40000, dtype=np.uint16)
    ply = tmp_path / "u.ply"
    head = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty double x\n"
        b"property double y\nproperty double z\nproperty ushort red\nproperty ushort green\n"
        b"property ushort blue\nend_header\n"
    )
    table = np.zeros(
        10,
        dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("r", "<u2"), ("g", "<u2"), ("b", "<u2")],
    )
    table["x"] = np.arange(10)
    rgb[5:] = 100  # the later chunk is dark: still 16-bit, as the first chunk said
    table["r"], table["g"], table["b"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    ply.write_bytes(head + table.tobytes())
    _same(list(iter_points(ply, chunk_size=5)), read_points(ply))
    rgb[:5], rgb[5:] = 100, 40000  # 8-bit-looking first chunk, 16-bit later: refused
    table["r"], table["g"], table["b"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    ply.write_bytes(head + table.tobytes())
    with pytest.raises(FileFormatError, match="first chunk"):
        list(iter_points(ply, chunk_size=5))


def test_headerless_text_guesses_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "g.xyz"
    lines = [f"{i} 0 0 10 20 30" for i in range(6)] + ["6 0 0 1.5 2 3"]
    path.write_text("\n".join(lines) + "\n")
    whole = read_points(path)
    assert whole.rgb is None
    with pytest.raises(FileFormatError, match="colours from the first chunk"):
        list(iter_points(path, chunk_size=3))
    assert len(list(iter_points(path, chunk_size=10))) == 1
    path.write_text("x y z label\n0 0 0 1\n1 0 0 0\n2 0 0 0.5\n")
    with pytest.raises(FileFormatError, match="integer labels in the first chunk"):
        list(iter_points(path, chunk_size=2))
    path.write_text("x y z label\n0 0 0 0.5\n1 0 0 0\n2 0 0 1\n")
    _same(list(iter_points(path, chunk_size=2)), read_points(path))


def test_comments_blank_lines_and_gzip(tmp_path: Path) -> None:
    text = "# units mm\n//X Y Z\n1 2 3\n\n# mid\n4 5 6 // tail\n7 8 9\n"
    path = tmp_path / "c.txt.gz"
    path.write_bytes(gzip.compress(text.encode()))
    chunks = list(iter_points(path, chunk_size=2))
    _same(chunks, read_points(path))
    assert chunks[0].units == "mm"


@pytest.mark.realdata
def test_real_files(tmp_path: Path) -> None:
    for rel in (
        "lidar-laspy-testdata/autzen_trim.laz",
        "lithic-usewear-confocal/confoc_3d.xyz.gz",
        "classic-scans-3dhop/gargo.ply",
    ):
        path = REAL / rel
        if not path.is_file():
            pytest.skip(f"{path} not available")
        whole = read_points(path)
        _same(list(iter_points(path, chunk_size=20_000)), whole.subset(np.arange(len(whole))))


def test_bad_chunk_size(tmp_path: Path) -> None:
    path = write_points(tmp_path / "a.ply", _cloud(10))
    for bad in (0, -1, 2.5, True):
        with pytest.raises(InputError, match="chunk_size"):
            iter_points(path, chunk_size=bad)  # type: ignore[arg-type]
