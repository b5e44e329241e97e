"""Fuzzing: whatever the bytes, the readers raise only MicrotopoError subclasses (no timing
assertion here: timings flake on a shared CI machine)."""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plyfactory import faces, make_ply, vertex

from microtopo.errors import MicrotopoError
from microtopo.io import read_npz, read_ply, read_xyz, write_npz
from microtopo.io.ply import parse_ply_header

SETTINGS = settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)


def _valid_ply(fmt: str) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        rng = np.random.default_rng(0)
        props = {k: ("float", rng.random(6)) for k in "xyz"}
        props["red"] = ("uchar", np.arange(6))
        props["label"] = ("int", np.arange(6) % 2)
        els = [faces([[0, 1, 2], [1, 2, 3, 4]]), vertex(**props), faces([[0, 1, 2]], name="f2")]
        return make_ply(Path(tmp) / "a.ply", els, fmt=fmt).read_bytes()


VALID = {fmt: _valid_ply(fmt) for fmt in ("ascii", "binary_little_endian", "binary_big_endian")}


def _read_bytes(reader, data: bytes, suffix: str) -> None:  # type: ignore[no-untyped-def]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"f{suffix}"
        path.write_bytes(data)
        with contextlib.suppress(MicrotopoError):
            reader(path)


HEADER_LINES = st.one_of(
    st.sampled_from([
        "format ascii 1.0", "format binary_little_endian 1.0", "format binary_big_endian 1.0",
        "element vertex 3", "element face 2", "element vertex -1", "element vertex 1e9",
        "element vertex 99999999999999", "property float x", "property float y",
        "property double z", "property uchar red", "property list uchar int vertex_indices",
        "property list float int bad", "property list int uchar v", "property int8 label",
        "comment units mm", "obj_info x", "end_header", "property", "element", "format",
    ]),
    st.text(alphabet=st.characters(codec="latin-1"), max_size=40),
)  # fmt: skip


@SETTINGS
@given(lines=st.lists(HEADER_LINES, max_size=12), body=st.binary(max_size=200))
def test_random_ply_headers(lines: list[str], body: bytes) -> None:
    data = ("ply\n" + "\n".join(lines) + "\nend_header\n").encode("latin-1") + body
    with contextlib.suppress(MicrotopoError):
        parse_ply_header(data)
    _read_bytes(read_ply, data, ".ply")


@SETTINGS
@given(
    fmt=st.sampled_from(sorted(VALID)),
    edits=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1,
                   max_size=8),
    cut=st.one_of(st.none(), st.integers(0, 10_000)),
)  # fmt: skip
def test_mutated_ply_files(fmt: str, edits: list[tuple[int, int]], cut: int | None) -> None:
    data = bytearray(VALID[fmt])
    for pos, value in edits:
        data[pos % len(data)] = value
    if cut is not None:
        data = data[: cut % (len(data) + 1)]
    _read_bytes(read_ply, bytes(data), ".ply")


@SETTINGS
@given(data=st.binary(max_size=300))
def test_random_bytes_as_ply(data: bytes) -> None:
    _read_bytes(read_ply, b"ply\n" + data, ".ply")


TEXT_TOKENS = st.sampled_from(
    ["1", "-2.5", "3e4", "nan", "inf", "255", "0", "x", "y", "z", "red", "label", "#", "//",
     ",", ";", " ", "\t", "\n", "\r\n", "abc", "1,5", "", "\x00", "é"]
)  # fmt: skip


@SETTINGS
@given(tokens=st.lists(TEXT_TOKENS, max_size=80), suffix=st.sampled_from([".xyz", ".pts", ".csv"]))
def test_random_text_tokens(tokens: list[str], suffix: str) -> None:
    _read_bytes(read_xyz, "".join(tokens).encode("utf-8"), suffix)


@SETTINGS
@given(data=st.binary(max_size=400))
def test_random_bytes_as_text(data: bytes) -> None:
    _read_bytes(read_xyz, data, ".xyz")


@SETTINGS
@given(
    lines=st.lists(
        st.lists(st.one_of(st.floats(allow_nan=True), st.integers(-300, 300)), min_size=0,
                 max_size=8),
        max_size=20,
    ),
    sep=st.sampled_from([" ", ",", ";", "\t"]),
    header=st.booleans(),
)  # fmt: skip
def test_random_numeric_tables(lines: list[list[float]], sep: str, header: bool) -> None:
    text = "".join(sep.join(str(v) for v in row) + "\n" for row in lines)
    if header:
        text = "x y z a b c d e\n" + text
    _read_bytes(read_xyz, text.encode(), ".txt")


def _valid_npz() -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        cloud = np.random.default_rng(0).random((5, 3))
        return write_npz(Path(tmp) / "a.npz", cloud, fields={"q": np.arange(5)}).read_bytes()


VALID_NPZ = _valid_npz()


@settings(max_examples=100, deadline=None, database=None)
@given(edits=st.lists(st.tuples(st.integers(0, 5000), st.integers(0, 255)), min_size=1,
                      max_size=6))  # fmt: skip
def test_mutated_npz(edits: list[tuple[int, int]]) -> None:
    data = bytearray(VALID_NPZ)
    for pos, value in edits:
        data[pos % len(data)] = value
    _read_bytes(read_npz, bytes(data), ".npz")
