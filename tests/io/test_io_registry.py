"""Format registry and the dispatching read_points."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import microtopo
from microtopo import PointCloud
from microtopo.errors import FileFormatError, MicrotopoIOError
from microtopo.io import (
    format_for_path,
    get_format,
    read_points,
    register_format,
    supported_formats,
    unregister_format,
    write_points,
)


@pytest.mark.parametrize(
    ("name", "fmt"),
    [("a.ply", "ply"), ("A.PLY", "ply"), ("a.xyz", "xyz"), ("a.TXT", "xyz"), ("a.asc", "xyz"),
     ("a.pts", "xyz"), ("a.csv", "csv"), ("a.xyz.gz", "xyz"), ("a.Csv.Gz", "csv"),
     ("a.npy", "npy"), ("a.npz", "npz"), ("my.scan.v2.ply", "ply")],
)  # fmt: skip
def test_suffix_dispatch(name: str, fmt: str) -> None:
    assert format_for_path(name).name == fmt


@pytest.mark.parametrize("name", ["a.dxf", "a", "a.ply.gz", "a.npz.gz", "a.gz"])
def test_unknown_suffix(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(b"1 2 3\n")
    with pytest.raises(FileFormatError) as info:
        read_points(path)
    message = str(info.value)
    assert ".ply" in message and ".xyz.gz" in message and "format=" in message


def test_format_override(tmp_path: Path) -> None:
    path = tmp_path / "points.dat"
    path.write_text("1 2 3\n4 5 6\n")
    assert len(read_points(path, format="xyz")) == 2
    assert len(read_points(path, format="TXT")) == 2  # a suffix works as a name
    assert len(read_points(path, format=".csv")) == 2
    with pytest.raises(FileFormatError, match="unknown format 'foo'"):
        read_points(path, format="foo")
    with pytest.raises(FileFormatError, match="not a PLY file"):
        read_points(path, format="ply")
    assert get_format("PLY").name == "ply"


def test_missing_directory_unreadable(tmp_path: Path) -> None:
    with pytest.raises(MicrotopoIOError, match="does not exist"):
        read_points(tmp_path / "nope.ply")
    with pytest.raises(MicrotopoIOError, match="folder"):
        read_points(tmp_path)
    locked = tmp_path / "locked.ply"
    locked.write_bytes(b"ply\n")
    locked.chmod(0)
    try:
        if os.access(locked, os.R_OK):
            pytest.skip("running as a user that can read any file (root)")
        with pytest.raises(MicrotopoIOError, match="not readable"):
            read_points(locked)
    finally:
        locked.chmod(0o644)


def test_oserror_subclass_is_caught_as_oserror(tmp_path: Path) -> None:
    with pytest.raises(OSError):
        read_points(tmp_path / "nope.xyz")
    (tmp_path / "a.foo").write_text("1 2 3\n")
    with pytest.raises(ValueError):
        read_points(tmp_path / "a.foo", format="bar")


def test_register_a_new_format(tmp_path: Path) -> None:
    calls: list[Path] = []

    def reader(path: Path, *, label_column: object = None) -> PointCloud:
        calls.append(path)
        return PointCloud(np.zeros((1, 3)), meta={"source": str(path), "format": "demo"})

    register_format("demo", suffixes=["DEMO", ".dm"], reader=reader, description="test")
    try:
        assert supported_formats()["demo"].suffixes == (".demo", ".dm")
        path = tmp_path / "x.dm"
        path.write_bytes(b"")
        assert read_points(path).meta["format"] == "demo"
        assert calls == [path]
        with pytest.raises(FileFormatError, match="can be read but not written"):
            write_points(tmp_path / "y.dm", np.zeros((1, 3)))
        with pytest.raises(ValueError, match="already registered"):
            register_format("demo", suffixes=[".demo2"])
        with pytest.raises(ValueError, match="already belong"):
            register_format("other", suffixes=[".ply"])
    finally:
        unregister_format("demo")
    assert "demo" not in supported_formats()


def test_top_level_api() -> None:
    assert microtopo.read_points is read_points
    assert microtopo.write_points is write_points
