"""Write PLY test files independently of microtopo's writer (any format, type, element)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

TYPE_CODES = {
    "char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
    "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1", "int16": "i2",
    "uint16": "u2", "int32": "i4", "uint32": "u4", "float32": "f4", "float64": "f8",
}  # fmt: skip


@dataclass
class Element:
    """An element: scalar properties (name, type, values) and optional list properties.

    ``lists`` holds (name, count type, item type, list of sequences).
    """

    name: str
    count: int
    scalars: list[tuple[str, str, Any]] = field(default_factory=list)
    lists: list[tuple[str, str, str, Sequence[Sequence[float]]]] = field(default_factory=list)
    lists_first: bool = True


def vertex(**props: tuple[str, Any]) -> Element:
    """``vertex(x=("float", xs), ...)``."""
    items = [(k, t, np.asarray(v)) for k, (t, v) in props.items()]
    n = len(items[0][2]) if items else 0
    return Element("vertex", n, items)


def faces(tris: Sequence[Sequence[int]], *, count_type: str = "uchar", index_type: str = "int",
          name: str = "face") -> Element:  # fmt: skip
    return Element(name, len(tris), lists=[("vertex_indices", count_type, index_type, tris)])


def _header(fmt: str, elements: Sequence[Element], comments: Sequence[str]) -> str:
    lines = ["ply", f"format {fmt} 1.0", *(f"comment {c}" for c in comments)]
    for el in elements:
        lines.append(f"element {el.name} {el.count}")
        props = []
        for name, ct, it, _ in el.lists:
            props.append(f"property list {ct} {it} {name}")
        scal = [f"property {t} {name}" for name, t, _ in el.scalars]
        lines += (props + scal) if el.lists_first else (scal + props)
    lines.append("end_header")
    return "\n".join(lines) + "\n"


def _binary_item_bytes(el: Element, i: int, bo: str) -> bytes:
    parts = []
    lists = [
        np.asarray([len(v[i])], dtype=bo + TYPE_CODES[ct]).tobytes()
        + np.asarray(v[i], dtype=bo + TYPE_CODES[it]).tobytes()
        for _, ct, it, v in el.lists
    ]
    scal = [np.asarray(v[i], dtype=bo + TYPE_CODES[t]).tobytes() for _, t, v in el.scalars]
    parts = (lists + scal) if el.lists_first else (scal + lists)
    return b"".join(parts)


def _binary_body(el: Element, bo: str) -> bytes:
    if not el.lists:
        dt = np.dtype([(name, bo + TYPE_CODES[t]) for name, t, _ in el.scalars])
        arr = np.empty(el.count, dtype=dt)
        for name, _, v in el.scalars:
            arr[name] = v
        return arr.tobytes()
    return b"".join(_binary_item_bytes(el, i, bo) for i in range(el.count))


def _fmt(v: Any) -> str:
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return str(int(v))


def _ascii_body(el: Element) -> str:
    rows = []
    for i in range(el.count):
        toks = []
        lists = []
        for _, _, _, v in el.lists:
            lists += [str(len(v[i])), *(_fmt(x) for x in v[i])]
        scal = [_fmt(v[i]) for _, _, v in el.scalars]
        toks = (lists + scal) if el.lists_first else (scal + lists)
        rows.append(" ".join(toks) + "\n")
    return "".join(rows)


def make_ply(
    path: Path,
    elements: Sequence[Element],
    *,
    fmt: str = "binary_little_endian",
    comments: Sequence[str] = (),
) -> Path:
    """Write ``elements`` as a PLY file in ``fmt`` and return ``path``."""
    head = _header(fmt, elements, comments).encode()
    if fmt == "ascii":
        body = "".join(_ascii_body(el) for el in elements).encode()
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        body = b"".join(_binary_body(el, bo) for el in elements)
    path.write_bytes(head + body)
    return path
