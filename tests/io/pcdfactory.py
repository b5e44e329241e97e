"""Write PCD test files independently of microtopo (ascii, binary, binary_compressed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def lzf_compress(data: bytes) -> bytes:
    """A small greedy LZF compressor (liblzf format) for test files."""
    out = bytearray()
    lit = bytearray()
    table: dict[bytes, int] = {}
    i, n = 0, len(data)

    def flush() -> None:
        while lit:
            run = lit[:32]
            out.append(len(run) - 1)
            out.extend(run)
            del lit[:32]

    while i < n:
        ref = table.get(data[i : i + 3]) if i + 3 <= n else None
        if i + 3 <= n:
            table[data[i : i + 3]] = i
        if ref is not None and 0 < i - ref <= 8192:
            length = 3
            while i + length < n and length < 264 and data[ref + length] == data[i + length]:
                length += 1
            flush()
            off = i - ref - 1
            ln = length - 2
            if ln < 7:
                out.append((ln << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(ln - 7)
            out.append(off & 0xFF)
            i += length
        else:
            lit.append(data[i])
            i += 1
    flush()
    return bytes(out)


def make_pcd(
    path: Path,
    fields: Sequence[tuple[str, str, int, Any]],
    *,
    data: str = "ascii",
    width: int | None = None,
    height: int = 1,
    viewpoint: str = "0 0 0 1 0 0 0",
) -> Path:
    """``fields``: (name, TYPE, SIZE, values of shape (n,) or (n, count))."""
    arrays = [np.asarray(v) for *_, v in fields]
    n = len(arrays[0])
    counts = [1 if a.ndim == 1 else a.shape[1] for a in arrays]
    codes = {
        ("F", 4): "<f4",
        ("F", 8): "<f8",
        ("U", 1): "u1",
        ("U", 2): "<u2",
        ("U", 4): "<u4",
        ("I", 1): "i1",
        ("I", 2): "<i2",
        ("I", 4): "<i4",
    }
    typed = [a.astype(codes[(t, s)]) for (_, t, s, _), a in zip(fields, arrays, strict=True)]
    head = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(f[0] for f in fields),
        "SIZE " + " ".join(str(f[2]) for f in fields),
        "TYPE " + " ".join(f[1] for f in fields),
        "COUNT " + " ".join(map(str, counts)),
        f"WIDTH {n if width is None else width}",
        f"HEIGHT {height}",
        f"VIEWPOINT {viewpoint}",
        f"POINTS {n}",
        f"DATA {data}",
    ]
    body = b""
    if data == "ascii":
        rows = []
        for i in range(n):
            vals = []
            for a in typed:
                vals += [
                    repr(v) if isinstance(v, float) else str(v)
                    for v in np.atleast_1d(a[i]).tolist()
                ]
            rows.append(" ".join(vals))
        body = ("\n".join(rows) + "\n").encode()
    elif data == "binary":
        dt = np.dtype(
            [(f"f{k}", a.dtype, (c,)) for k, (a, c) in enumerate(zip(typed, counts, strict=True))]
        )
        table = np.zeros(n, dtype=dt)
        for k, a in enumerate(typed):
            table[f"f{k}"] = a.reshape(n, -1)
        body = table.tobytes()
    else:
        raw = b"".join(np.ascontiguousarray(a).tobytes() for a in typed)
        comp = lzf_compress(raw)
        body = np.array([len(comp), len(raw)], "<u4").tobytes() + comp
    path.write_bytes(("\n".join(head) + "\n").encode() + body)
    return path


def pack_rgb(rgb: np.ndarray, as_float: bool = True) -> np.ndarray:
    packed = (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2]
    return packed.view(np.float32) if as_float else packed
