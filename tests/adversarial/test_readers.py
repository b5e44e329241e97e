"""Every reader against hostile files: random byte mutations and truncations of real and
generated files (hypothesis), wrong and contradictory headers, non-finite values.

Whatever the bytes: a cloud, or a MicrotopoError -- never another exception, never a
hang -- and the file is left exactly as it was.
"""

from __future__ import annotations

import os
import struct
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from microtopo import extract
from microtopo.errors import FileFormatError, InputError, MicrotopoError
from microtopo.io import iter_points, read_points

from ._helpers import examples, mutate, no_hang, real_samples, write_samples

_TMP = tempfile.TemporaryDirectory(prefix="microtopo-adversarial-")
GENERATED = {name: p.read_bytes() for name, p in write_samples(Path(_TMP.name)).items()}
SAMPLES = {**GENERATED, **{f"real-{k}": v for k, v in real_samples().items()}}


def _suffix(name: str) -> str:
    return ".xyz.gz" if name.endswith(".xyz.gz") else Path(name).suffix


def read_hostile(data: bytes, name: str, reader: Callable[[Path], object] = read_points) -> None:
    """Read ``data`` as a file called like ``name``: a cloud or a MicrotopoError only; the
    file is not modified."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"hostile{_suffix(name)}"
        path.write_bytes(data)
        try:
            with no_hang():
                cloud = reader(path)
        except MicrotopoError as exc:
            assert "\n" not in str(exc).strip() or str(exc), exc
        else:
            xyz = getattr(cloud, "xyz", None)
            assert xyz is None or np.isfinite(xyz).all()
        assert path.read_bytes() == data


def test_every_sample_reads() -> None:
    assert {".ply", ".xyz", ".csv", ".npz", ".npy", ".las", ".laz", ".pcd", ".obj", ".stl"} <= {
        _suffix(n) for n in SAMPLES
    }
    for name, data in SAMPLES.items():
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"f{_suffix(name)}"
            path.write_bytes(data)
            assert len(read_points(path)) > 0, name


@pytest.mark.parametrize("name", sorted(SAMPLES))
@examples(40)
@given(
    edits=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), max_size=6),
    cut=st.one_of(st.none(), st.floats(0, 1)),
    head=st.booleans(),
)
def test_mutated_and_truncated_files(
    name: str, edits: list[tuple[float, int]], cut: float | None, head: bool
) -> None:
    read_hostile(mutate(SAMPLES[name], edits, cut, head), name)


@pytest.mark.parametrize("name", ["scan.ply", "scan.xyz", "scan.las", "scan.laz", "scan.csv"])
@examples(10)
@given(
    edits=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), max_size=4),
    cut=st.one_of(st.none(), st.floats(0, 1)),
)
def test_mutated_files_read_in_chunks(
    name: str, edits: list[tuple[float, int]], cut: float | None
) -> None:
    """The chunked readers (the out-of-core path) keep the same promise."""
    read_hostile(
        mutate(SAMPLES[name], edits, cut, True),
        name,
        lambda p: [len(c) for c in iter_points(p, chunk_size=50)],
    )


def _ply(header: str, body: bytes = b"") -> bytes:
    return f"ply\n{header.strip()}\nend_header\n".encode() + body


XYZ3 = "property float x\nproperty float y\nproperty float z\n"
BODY = np.arange(30, dtype="<f4").tobytes()  # 10 points

#: name -> (file name, bytes, what the message must say)
HOSTILE_HEADERS: dict[str, tuple[str, bytes, str]] = {
    "ply: more vertices declared than present": (
        "a.ply",
        _ply(f"format binary_little_endian 1.0\nelement vertex 11\n{XYZ3}", BODY),
        "truncated|bytes|declares",
    ),
    "ply: 10^12 vertices declared": (
        "a.ply",
        _ply(f"format binary_little_endian 1.0\nelement vertex 1000000000000\n{XYZ3}", BODY),
        "truncated|bytes|declares",
    ),
    "ply: ascii declared, binary body": (
        "a.ply",
        _ply(f"format ascii 1.0\nelement vertex 10\n{XYZ3}", BODY),
        "ascii|value|number",
    ),
    "ply: binary declared, ascii body": (
        "a.ply",
        _ply(f"format binary_big_endian 1.0\nelement vertex 10\n{XYZ3}", b"0 0 0\n" * 10),
        "truncated|bytes|declares",
    ),
    "ply: property declared twice": (
        "a.ply",
        _ply(f"format binary_little_endian 1.0\nelement vertex 10\n{XYZ3}property float x\n"),
        "twice",
    ),
    "ply: no z": (
        "a.ply",
        _ply("format ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y", b"0 0\n"),
        "z",
    ),
    "ply: unknown type": (
        "a.ply",
        _ply("format ascii 1.0\nelement vertex 1\nproperty float128 x\n", b"0\n"),
        "type",
    ),
    "ply: negative count": (
        "a.ply",
        _ply(f"format ascii 1.0\nelement vertex -3\n{XYZ3}"),
        "negative",
    ),
    "ply: faces beyond the vertices": (
        "a.ply",
        _ply(
            f"format ascii 1.0\nelement vertex 3\n{XYZ3}element face 1\n"
            "property list uchar int vertex_indices",
            b"0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
        ),
        "vert|index",
    ),
    "pcd: POINTS disagrees with WIDTH x HEIGHT": (
        "a.pcd",
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 2\n"
        b"POINTS 7\nDATA ascii\n" + b"0 0 0\n" * 7,
        "points|width|height",
    ),
    "pcd: SIZE and FIELDS disagree": (
        "a.pcd",
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
        b"POINTS 1\nDATA ascii\n0 0 0\n",
        "size|fields",
    ),
    "pcd: binary body shorter than declared": (
        "a.pcd",
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 100\n"
        b"HEIGHT 1\nPOINTS 100\nDATA binary\n" + BODY,
        "truncated|bytes|short",
    ),
    "stl: binary triangle count beyond the file": (
        "a.stl",
        b"x".ljust(80, b"\0") + struct.pack("<I", 1000) + bytes(50),
        "triangle|truncated|bytes",
    ),
    "obj: face index beyond the vertices": (
        "a.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
        "vert|index",
    ),
    "npy: two columns": ("a.npy", b"", "3"),
    "npy: object array": ("a.npy", b"", "object|pickle|numeric|dtype"),
    "xyz: ragged rows": ("a.xyz", b"0 0 0\n1 0\n0 1 0 5 6\n", "column|value|line"),
    "xyz: words in numeric columns": ("a.xyz", b"0 0 0\n1 zero 0\n0 1 0\n", "line|number|value"),
    "las: point count beyond the file": ("a.las", b"", "point|truncat|bytes|count"),
    "las: point data offset beyond the file": ("a.las", b"", "offset|point|truncat|bytes"),
}


def _npy(array: np.ndarray) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        np.save(Path(tmp) / "a.npy", array, allow_pickle=True)
        return (Path(tmp) / "a.npy").read_bytes()


def _las(edit: Callable[[bytearray], None]) -> bytes:
    data = bytearray(GENERATED["scan.las"])
    edit(data)
    return bytes(data)


def _lie_count(data: bytearray) -> None:
    struct.pack_into("<I", data, 107, 10**6)  # legacy point count
    if struct.unpack_from("<B", data, 25)[0] >= 4:  # LAS 1.4: the 64-bit count too
        struct.pack_into("<Q", data, 247, 10**6)


def _lie_offset(data: bytearray) -> None:
    struct.pack_into("<I", data, 96, len(data) + 10**6)


BUILT = {
    "npy: two columns": lambda: _npy(np.zeros((5, 2))),
    "npy: object array": lambda: _npy(np.array([[1, "a", None]] * 3, dtype=object)),
    "las: point count beyond the file": lambda: _las(_lie_count),
    "las: point data offset beyond the file": lambda: _las(_lie_offset),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_HEADERS))
def test_wrong_and_contradictory_headers(case: str, tmp_path: Path) -> None:
    name, data, phrase = HOSTILE_HEADERS[case]
    data = BUILT[case]() if case in BUILT else data
    path = tmp_path / name
    path.write_bytes(data)
    with no_hang(), pytest.raises(MicrotopoError, match=f"(?i){phrase}"):
        read_points(path)
    assert path.read_bytes() == data


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("fmt", ["xyz", "ply", "npy", "pcd"])
def test_non_finite_coordinates(fmt: str, value: str, tmp_path: Path) -> None:
    """Refused with the count and the fix -- except in PCD, where NaN marks the missing
    points of an organised cloud and those points are dropped."""
    xyz = np.random.default_rng(0).random((20, 3))
    xyz[3, 1] = float(value)
    path = tmp_path / f"a.{fmt}"
    if fmt == "xyz":
        path.write_text("".join(f"{x} {y} {z}\n" for x, y, z in xyz.tolist()))
    elif fmt == "npy":
        np.save(path, xyz)
    elif fmt == "ply":
        path.write_bytes(
            _ply(
                f"format binary_little_endian 1.0\nelement vertex 20\n{XYZ3}",
                xyz.astype("<f4").tobytes(),
            )
        )
    else:
        path.write_text(
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 20\nHEIGHT 1\n"
            "POINTS 20\nDATA ascii\n" + "".join(f"{x} {y} {z}\n" for x, y, z in xyz.tolist())
        )
    try:
        cloud = read_points(path)
    except InputError as exc:
        assert "1 of 20 points" in str(exc) and "NaN or infinite" in str(exc)
    else:
        assert fmt == "pcd" and len(cloud) == 19 and np.isfinite(cloud.xyz).all()


def test_empty_and_header_only_files(tmp_path: Path) -> None:
    """Unreadable, or an empty cloud that extraction refuses."""
    for name, data in {
        "a.ply": b"",
        "b.ply": _ply(f"format ascii 1.0\nelement vertex 0\n{XYZ3}"),
        "c.xyz": b"",
        "d.csv": b"x,y,z\n",
        "e.las": GENERATED["scan.las"][:227],
        "f.pcd": b"",
        "g.stl": b"",
        "h.obj": b"# nothing\n",
        "i.npz": b"",
    }.items():
        path = tmp_path / name
        path.write_bytes(data)
        try:
            cloud = read_points(path)
        except FileFormatError:
            continue
        assert len(cloud) == 0, name  # an empty cloud, which extraction refuses
        with pytest.raises(InputError, match="empty"):
            extract(cloud)


def test_data_beyond_the_declared_count_is_reported(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A header declaring fewer vertices than the file holds: read as declared, with a
    warning saying how much was left unread."""
    path = tmp_path / "a.ply"
    path.write_bytes(_ply(f"format binary_little_endian 1.0\nelement vertex 9\n{XYZ3}", BODY))
    with caplog.at_level("WARNING", logger="microtopo"):
        assert len(read_points(path)) == 9
    assert "12 bytes (1 vertices) follow the 9 vertices" in caplog.text


@pytest.mark.parametrize("fmt", ["ply", "pcd", "npy"])
def test_signalling_nan_coordinates(fmt: str, tmp_path: Path) -> None:
    """A signalling NaN (a flipped bit of a float32 in a binary file) is a NaN like any
    other: no 'invalid value' warning from the float32 -> float64 cast."""
    xyz = np.random.default_rng(0).random((20, 3)).astype("<f4")
    xyz.view("<u4")[3, 1] = 0x7F800001  # exponent all ones, quiet bit clear
    path = tmp_path / f"a.{fmt}"
    if fmt == "npy":
        np.save(path, xyz)
    elif fmt == "ply":
        path.write_bytes(
            _ply(f"format binary_little_endian 1.0\nelement vertex 20\n{XYZ3}", xyz.tobytes())
        )
    else:
        head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 20\n"
        path.write_bytes((head + "HEIGHT 1\nPOINTS 20\nDATA binary\n").encode() + xyz.tobytes())
    try:
        cloud = read_points(path)
    except InputError as exc:
        assert "1 of 20 points" in str(exc)
    else:
        assert fmt == "pcd" and len(cloud) == 19


@pytest.mark.parametrize("command", ["info", "extract"])
def test_a_fifo_is_refused_not_waited_on(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Reading a named pipe blocks until a writer comes: refused up front (issue 21)."""
    from ._helpers import cli

    fifo = tmp_path / "f.xyz"
    os.mkfifo(fifo)
    argv = [command, fifo] + (["-o", tmp_path / "out"] if command == "extract" else [])
    result = cli(argv, capsys)
    assert result.code == 2 and "not a regular file" in result.err
    assert not (tmp_path / "out").exists()
