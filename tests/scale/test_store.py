"""Scratch storage of the out-of-core paths (``scale/_store.py``): band sorting, banded
grids, the spill."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import microtopo
from microtopo.scale._store import (
    BandedGrid,
    Bands,
    Spill,
    read_spill,
    record_dtype,
    split_by_band,
)
from microtopo.types import GridSpec


def test_split_by_band_is_a_stable_sort_by_band() -> None:
    rng = np.random.default_rng(0)
    grid = GridSpec(0.0, 0.0, 1.0, 50, 7)
    bands = Bands([0, 3, 4, 20, 50])
    # scan order with jumps back and forth, as a chunk of a real scan
    pix = np.concatenate([np.sort(rng.integers(0, grid.size, 500)), rng.integers(0, 350, 80)])
    depth = rng.normal(size=pix.size)
    rgb = rng.integers(0, 256, (pix.size, 3)).astype(np.uint8)
    labels = rng.integers(-1, 3, pix.size).astype(np.int32)
    dtype = record_dtype(rgb=True, labels=True)
    got = dict(split_by_band(pix, depth, rgb, labels, grid, bands, dtype))
    band = np.searchsorted(bands.starts, pix // grid.cols, side="right") - 1
    for b in range(bands.count):
        sel = np.flatnonzero(band == b)  # input order
        if sel.size == 0:
            assert b not in got
            continue
        rec = got[b]
        np.testing.assert_array_equal(rec["pix"], pix[sel] - bands.starts[b] * grid.cols)
        np.testing.assert_array_equal(rec["depth"], depth[sel])
        np.testing.assert_array_equal(rec["rgb"], rgb[sel])
        np.testing.assert_array_equal(rec["label"], labels[sel])


def test_banded_grid_reads_across_bands_and_fills_what_is_missing(tmp_path: Path) -> None:
    values = np.arange(10 * 4 * 3, dtype=np.uint8).reshape(10, 4, 3)
    grid = BandedGrid(tmp_path / "rgb.u8", [0, 3, 7, 10], 4, np.uint8, channels=3, fill=9)
    grid.write(0, values[0:3])
    grid.write(7, values[7:10])
    got = grid.read(2, 9)
    np.testing.assert_array_equal(got[[0, 5, 6]], values[[2, 7, 8]])
    assert (got[1:5] == 9).all()  # band 1 not written
    grid.write(3, values[3:7])
    np.testing.assert_array_equal(grid.read(0, 10), values)
    np.testing.assert_array_equal(grid.read_strided(3), values[::3, ::3])
    with pytest.raises(ValueError, match="other rows"):
        grid.write(3, values[3:6])
    grid.remove()
    assert not list(tmp_path.iterdir())


def test_spill_gives_the_chunks_back(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    clouds = [
        microtopo.PointCloud(
            rng.normal(size=(n, 3)),
            rgb=rng.integers(0, 256, (n, 3)).astype(np.uint8),
            labels=rng.integers(0, 2, n).astype(np.int32),
            units="mm",
        )
        for n in (5, 7, 3)
    ]
    spill = Spill(tmp_path / "points.raw", rgb=True, labels=True)
    for cloud in clouds:
        spill.append(cloud)
    back = list(spill.chunks(4))
    assert [len(c) for c in back] == [4, 4, 4, 3]
    for name in ("xyz", "rgb", "labels"):
        want = np.concatenate([getattr(c, name) for c in clouds])
        np.testing.assert_array_equal(np.concatenate([getattr(c, name) for c in back]), want)
    assert back[0].units == "mm"
    part = read_spill(spill.path, spill.dtype, 13, 99, "mm")  # clipped at the end
    np.testing.assert_array_equal(part.xyz, clouds[2].xyz[-2:])


def test_bands_split_a_tile_row_whose_points_exceed_the_budget() -> None:
    """A band is sized by its points and pixels, not rounded to whole tile rows: dense
    rows (a billion points on a few tile rows) give bands of a few rows, each within the
    budget."""
    from microtopo.scale._store import Bands

    grid = GridSpec(u0=0.0, v0=0.0, resolution=1.0, rows=300, cols=100)
    per_row = np.full(300, 1000.0)  # 40 kB of points + 2.4 kB of pixels a row
    bands = Bands.plan(grid, per_row, budget=500_000, bytes_per_point=40, bytes_per_pixel=24)
    sizes = np.diff(bands.starts)
    assert bands.starts[0] == 0 and bands.starts[-1] == 300 and sizes.min() >= 1
    assert ((sizes * 42_400) <= 500_000).all() and bands.count == 28  # 11 rows a band
    one = Bands.plan(grid, per_row * 1e6, budget=1, bytes_per_point=40, bytes_per_pixel=24)
    assert one.count == 300  # a row over the budget is a band of its own


def test_release_gives_back_whole_pages_of_the_range_only(tmp_path: Path) -> None:
    import mmap
    import sys

    from microtopo.scale._store import release

    if not sys.platform.startswith("linux"):
        pytest.skip("fallocate's holes are Linux's")
    if mmap.PAGESIZE != 4096:
        pytest.skip(f"the ranges below are of 4 KB pages, this system's are {mmap.PAGESIZE} B")
    data = np.arange(5 * 4096, dtype=np.uint8) % 251 + 1  # no zero byte
    path = tmp_path / "part.bin"
    path.write_bytes(data.tobytes())
    before = path.stat().st_blocks
    # bytes 100 .. 4 * 4096 + 7: only pages 1, 2 and 3 lie wholly inside
    assert release(path, 100, 4 * 4096 - 93)
    got = np.frombuffer(path.read_bytes(), dtype=np.uint8)
    assert len(got) == len(data)  # the size is kept
    assert (got[4096 : 4 * 4096] == 0).all()
    np.testing.assert_array_equal(got[:4096], data[:4096])
    np.testing.assert_array_equal(got[4 * 4096 :], data[4 * 4096 :])
    assert path.stat().st_blocks < before  # the blocks are free
    assert release(path, 10, 4000) is False  # no whole page: nothing to give back


def _one_band_task(tmp_path: Path, pix: list[int], depth: list[float]) -> tuple[Any, ...]:
    """The arguments of a Dask band task (rows 0-1 of a 4-column grid) whose records,
    ``pix`` and ``depth``, are one partition file; its note is ``band0.done``."""
    dtype = record_dtype(rgb=False, labels=False)
    records = np.zeros(len(pix), dtype=dtype)
    records["pix"], records["depth"] = pix, depth
    part = tmp_path / "part.bin"
    part.write_bytes(records.tobytes())
    starts = [0, 2]
    raws = {
        "depth": BandedGrid(tmp_path / "depth.f64", starts, 4, np.float64),
        "count": BandedGrid(tmp_path / "count.i32", starts, 4, np.int32),
    }
    done = str(tmp_path / "band0.done")
    return (0, 0, 2, "mean", dtype, [(str(part), 0, len(pix))], raws, done)


def test_a_rerun_band_task_reads_nothing(tmp_path: Path) -> None:
    """A band task notes its rows as written before it frees its records: a rerun (its
    worker died after that) takes the note and never reads the freed, zeroed, records."""
    from microtopo.scale._dask import _band_task

    args = _one_band_task(tmp_path, [0, 1, 5], [1.0, 2.0, 3.0])
    raws = args[6]
    assert _band_task(*args) == 3
    depth = raws["depth"].read(0, 2)
    (tmp_path / "part.bin").unlink()  # a rerun must not read it
    assert _band_task(*args) == 3
    np.testing.assert_array_equal(raws["depth"].read(0, 2), depth)
    np.testing.assert_array_equal(depth.ravel()[[0, 1, 5]], [1.0, 2.0, 3.0])


def test_a_band_task_beside_a_finished_one_writes_nothing(tmp_path: Path, monkeypatch) -> None:
    """The same band run twice at once (a worker taken for lost but still running): the
    run that finds the other's note once it has read (its records may be zeros already)
    leaves the other's rows as they are."""
    import microtopo.scale._source as source
    from microtopo.scale._dask import _band_task

    args = _one_band_task(tmp_path, [0, 0, 0], [0.0, 0.0, 0.0])  # read as zeros: freed
    done = tmp_path / "band0.done"
    read_into = source.read_into

    def read_while_the_other_finishes(f, buffer):  # the other run notes its rows meanwhile
        done.write_text("3")
        return read_into(f, buffer)

    monkeypatch.setattr(source, "read_into", read_while_the_other_finishes)
    assert _band_task(*args) == 3
    assert not list(tmp_path.glob("depth.f64*"))  # nothing written over the other's rows
