"""Out-of-core extraction: combinable summaries, and equality with the in-memory path."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import microtopo
from microtopo.errors import InputError, MissingDependencyError, ResourceError
from microtopo.io import read_points, write_points
from microtopo.io.tiff import read_tiff
from microtopo.pipeline import ExtractOptions, extract_to_folder
from microtopo.raster import estimate_spacing, grid_for
from microtopo.scale import Moments, ScaleOptions, Survey, extract_streaming, plane_of
from microtopo.scale._survey import resolution_of
from microtopo.scale._tiles import halo_pixels, kernel_radius
from microtopo.types import Aggregate, GaussianMethod

MAPS = ("depth", "smoothed", "topography", "valleys", "peaks", "coverage", "count")
WINDOW = 20.0  # px: sigma 3.3 px, kernel radius 13 px, halo 26 px (> the 16-px tiles)
TOLERANCE = 1e-6


def scan(n: int = 16_000, seed: int = 0, *, rgb: bool = False, labels: bool = False):
    """A tilted, bent scan far from the origin, with a hole and ragged borders."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 12.0, (n, 2))
    hole = (xy[:, 0] - 7.0) ** 2 + (xy[:, 1] - 5.0) ** 2 < 2.0
    notch = (xy[:, 0] < 2.0) & (xy[:, 1] > 9.0)
    xy = xy[~(hole | notch)]
    z = 0.3 * np.sin(xy[:, 0] / 2.0) + 0.05 * np.sin(6.0 * xy[:, 1]) + 0.1 * xy[:, 0]
    z += 0.01 * rng.standard_normal(len(xy))
    xyz = np.c_[xy, z] + np.array([3.0e5, 5.0e6, 120.0])
    extra = {}
    if rgb:
        extra["rgb"] = rng.integers(0, 256, (len(xyz), 3)).astype(np.uint8)
    if labels:
        extra["labels"] = (rng.random(len(xyz)) < 0.2).astype(np.int32)
    return microtopo.PointCloud(xyz, units="mm", **extra)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def ply(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_points(tmp_path_factory.mktemp("scan") / "scan.ply", scan())


@pytest.fixture(scope="module")
def in_memory(ply: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """In-memory outputs for each aggregate (exact Gaussian), and with the default filter
    (``auto``: recursive here), computed once."""
    base = tmp_path_factory.mktemp("inmem")
    outs = {}
    for agg in ("mean", "median"):
        options = ExtractOptions(window=WINDOW, gaussian_method="exact", aggregate=agg)
        outs[agg] = extract_to_folder(ply, base / agg, options, quiet=True)
    outs["default"] = extract_to_folder(ply, base / "default", ExtractOptions(window=WINDOW))
    return outs


def assert_same_maps(a: Path, b: Path, names=MAPS, tol: float = TOLERANCE) -> dict[str, float]:
    """Same NaN layout and max |a - b| <= tol x the range of each map; returns the ratios."""
    ratios = {}
    for name in names:
        x, meta_x = read_tiff(a / f"{name}.tif")
        y, meta_y = read_tiff(b / f"{name}.tif")
        assert x.shape == y.shape and x.dtype == y.dtype, name
        same_grid(meta_x["grid"], meta_y["grid"])
        x, y = x.astype(np.float64), y.astype(np.float64)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        span = float(np.nanmax(y) - np.nanmin(y)) or 1.0
        ratios[name] = float(np.nanmax(np.abs(x - y))) / span
        assert ratios[name] <= tol, (name, ratios[name])
    return ratios


def same_grid(a: dict, b: dict) -> None:
    """Same pixels; origin and resolution equal to the last bits of the plane (chunked
    moments are summed in another order than the in-memory fit)."""
    assert (a["rows"], a["cols"]) == (b["rows"], b["cols"])
    np.testing.assert_allclose(a["origin"], b["origin"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a["resolution"], b["resolution"], rtol=1e-12)


# --------------------------------------------------------------- combinable summaries


def test_moments_merge_is_chan_and_precise_far_from_origin() -> None:
    rng = np.random.default_rng(3)
    xyz = rng.normal(0.0, 1e-2, (5000, 3)) + np.array([1e6, -2e6, 3e5])
    parts = np.array_split(xyz, 7)
    merged = Moments.empty()
    for p in parts:
        merged = merged.merge(Moments.of(p))
    tree = (
        Moments.of(parts[0])
        .merge(Moments.of(parts[1]))
        .merge(Moments.of(parts[2]).merge(Moments.of(np.concatenate(parts[3:]))))
    )
    ref = np.cov((xyz - xyz.mean(axis=0)).T, bias=True)
    for m in (merged, tree):
        assert m.n == len(xyz)
        np.testing.assert_allclose(m.mean, xyz.mean(axis=0), rtol=0, atol=1e-8)
        np.testing.assert_allclose(m.cov, ref, rtol=1e-9, atol=1e-9 * float(ref.max()))


def test_one_chunk_plane_is_fit_plane_exactly() -> None:
    cloud = scan(4000)
    survey = Survey.of(cloud, start=0, n_expected=len(cloud), order=0)
    a, b = plane_of(survey), microtopo.fit_plane(cloud)
    for name in ("origin", "e1", "e2", "normal"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # streamed: the smallest eigenvalue of the merged moments; in memory: summed residuals
    assert a.rms == pytest.approx(b.rms, rel=1e-9)


@pytest.mark.parametrize("n", [5000, 250_000])
def test_index_sample_gives_the_in_memory_resolution(n: int) -> None:
    cloud = scan(n, seed=1)
    plane = microtopo.fit_plane(cloud)
    survey = Survey()
    step = math.ceil(len(cloud) / 3)
    for k, start in enumerate(range(0, len(cloud), step)):
        chunk = cloud.subset(np.arange(start, min(len(cloud), start + step)))
        survey = survey.merge(Survey.of(chunk, start=start, n_expected=len(cloud), order=k))
    assert resolution_of(survey, plane) == estimate_spacing(cloud, plane=plane)


def test_the_out_of_core_grid_is_the_in_memory_one_without_the_memory_check(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cases = (((-1.23, 4.56, 0.5, 7.89), 0.07), ((1e5, 1e5 + 3, -2.0, -1.0), 0.01))
    grids = [grid_for(bounds, res) for bounds, res in cases]
    monkeypatch.setenv("MICROTOPO_MEMORY_LIMIT", "1K")
    for (bounds, res), grid in zip(cases, grids, strict=True):
        assert grid_for(bounds, res, in_memory=False) == grid
        with pytest.raises(ResourceError, match="does not fit"):
            grid_for(bounds, res)


def test_halo_is_twice_the_radius() -> None:
    assert kernel_radius(10.0) == 40
    assert halo_pixels(10.0) == 80
    assert halo_pixels(WINDOW / 6) == 26


# ------------------------------------------------------------------ streaming equality


@pytest.mark.parametrize("windows", ["whole rows", "tile-wide"])
@pytest.mark.parametrize("method", ["exact", "auto"])
@pytest.mark.parametrize("n_chunks", [1, 2, 4])
def test_streaming_equals_in_memory(
    ply: Path,
    in_memory: dict[str, Path],
    tmp_path: Path,
    n_chunks: int,
    method: GaussianMethod,
    windows: str,
) -> None:
    """The same filter as in memory (issue 18): the exact one gives the same numbers, the
    default (recursive) one the same to its weights beyond the tiles' reach; whether a
    tile row is filtered as one window or as tile-wide windows (16 px, under the halo)."""
    n = len(read_points(ply))
    options = ScaleOptions(
        window=WINDOW,
        chunk_size=math.ceil(n / n_chunks),
        tile_size=16,
        gaussian_method=method,
        window_pixels=1 if windows == "tile-wide" else ScaleOptions.window_pixels,
    )
    out = extract_streaming(ply, tmp_path / "out", options)
    reference = in_memory["mean" if method == "exact" else "default"]
    ratios = assert_same_maps(out, reference)
    if n_chunks == 1 and method == "exact":  # same plane, same sums: the same numbers
        assert max(ratios.values()) == 0.0
    meta = json.loads((out / "metadata.json").read_text())
    ref = json.loads((reference / "metadata.json").read_text())
    contract = {"microtopo_version", "input", "n_points", "plane", "resolution", "sigma"}
    contract |= {"window_px", "grid", "units", "aggregate", "log_floor", "timings", "files"}
    assert contract <= set(meta)
    for key in ("n_points", "pixels_with_data", "units", "aggregate", "min_coverage"):
        assert meta[key] == ref[key], key
    same_grid(meta["grid"], ref["grid"])
    np.testing.assert_allclose(meta["sigma_px"], ref["sigma_px"], rtol=1e-12)
    want = "exact" if method == "exact" else "recursive"  # sigma 3.3 px: auto is recursive
    assert meta["gaussian_method"] == ref["gaussian_method"] == want
    assert meta["scale"]["halo_px"] == (26 if method == "exact" else 68)
    assert meta["scale"]["tile_size"] == 16
    assert sorted(meta["files"]) == sorted(ref["files"])


def test_streaming_many_bands_and_median(
    ply: Path, in_memory: dict[str, Path], tmp_path: Path
) -> None:
    """The median is exact per band; tiny bands and tiles still give the same maps."""
    options = ScaleOptions(
        window=WINDOW,
        aggregate="median",
        chunk_size=3000,
        tile_size=16,
        band_budget=1,
        gaussian_method="exact",
    )
    out = extract_streaming(ply, tmp_path / "out", options)
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scale"]["row_bands"] > 4
    assert_same_maps(out, in_memory["median"])


@pytest.mark.parametrize("aggregate", ["min", "max", "count"])
def test_streaming_other_aggregates(tmp_path: Path, aggregate: Aggregate) -> None:
    cloud = scan(6000, seed=2, rgb=True, labels=True)
    path = write_points(tmp_path / "c.ply", cloud)
    options = ExtractOptions(window=WINDOW, gaussian_method="exact", aggregate=aggregate)
    ref = extract_to_folder(path, tmp_path / "ref", options, quiet=True)
    out = extract_to_folder(path, tmp_path / "out", options, chunk_size=1700, tile_size=32)
    assert_same_maps(out, ref, names=(*MAPS, "labels"))
    for png in ("color.png", "labels.png"):
        assert (out / png).read_bytes() == (ref / png).read_bytes()


def test_streaming_text_file_with_given_resolution(tmp_path: Path) -> None:
    """No point count in the header: a reservoir sample; a given resolution, same grid."""
    cloud = scan(5000, seed=4)
    path = write_points(tmp_path / "c.xyz", cloud)
    options = ExtractOptions(window=WINDOW, gaussian_method="exact", resolution=0.1)
    ref = extract_to_folder(path, tmp_path / "ref", options, quiet=True)
    out = extract_to_folder(path, tmp_path / "out", options, chunk_size=1200, tile_size=16)
    assert_same_maps(out, ref)


def test_large_files_are_streamed_by_default(
    ply: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # as if every point needed 10 MB in memory: the in-memory path cannot hold the file
    monkeypatch.setattr("microtopo.pipeline.IN_MEMORY_BYTES_PER_POINT", 10 * 2**20)
    out = extract_to_folder(ply, tmp_path / "out", ExtractOptions(window=WINDOW), quiet=True)
    assert json.loads((out / "metadata.json").read_text())["scale"]["mode"] == "streaming"


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"gaussian_method": "iir"}, "'auto', 'recursive', 'exact'"),
        ({"plane_method": "robust"}, "many passes"),
        ({"resolution": "nn"}, "windows"),
        ({"tile_size": 20}, "multiple of 16"),
        ({"mesh_mode": "faces"}, "triangles"),
        ({"window": (31.0, 62.0)}, "several scales"),
    ],
)
def test_refusals(ply: Path, tmp_path: Path, options: dict[str, Any], match: str) -> None:
    with pytest.raises(InputError, match=match):  # when made, or when the job starts
        extract_streaming(ply, tmp_path / "out", ScaleOptions(**options))
    assert not (tmp_path / "out").exists()


def test_points_output_and_meshes_are_refused(ply: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--points"):
        extract_to_folder(ply, tmp_path / "o", points=True, chunk_size=1000)
    mesh = microtopo.PointCloud(
        np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.1]]),
        faces=np.array([[0, 1, 2], [0, 2, 3]]),
    )
    path = write_points(tmp_path / "m.ply", mesh)
    with pytest.raises(InputError, match="mesh"):
        extract_streaming(path, tmp_path / "o2", ScaleOptions())


# ------------------------------------------------------------------------------ CLI


def test_cli_streaming(ply: Path, in_memory: dict[str, Path], tmp_path: Path) -> None:
    from microtopo.cli import main

    out = tmp_path / "cli"
    argv = [
        "extract", str(ply), "-o", str(out), "--window", str(WINDOW), "--gaussian", "exact",
        "--chunk-size", "5000", "--tile-size", "32", "--quiet",
    ]  # fmt: skip
    assert main(argv) == 0
    assert_same_maps(out, in_memory["mean"])
    import tifffile

    with tifffile.TiffFile(out / "depth.tif") as tif:  # the TIFF layout is that of every TIFF
        assert tif.pages.first.is_tiled and tif.pages.first.tilewidth == 512


def test_cli_workers_and_scheduler_exclusive(ply: Path, tmp_path: Path) -> None:
    from microtopo.cli import main

    argv = ["extract", str(ply), "-o", str(tmp_path / "o"), "--workers", "2"]
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--scheduler", "tcp://127.0.0.1:1"])
    assert exc.value.code == 2


# ------------------------------------------------------------------------------ Dask


def test_dask_missing_gives_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    from microtopo.scale import _dask

    real = builtins.__import__

    def fake(name: str, *args, **kwargs):
        if name.split(".")[0] in ("dask", "distributed"):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(MissingDependencyError, match=r"microtopo\[scale\]"):
        _dask._import_dask()


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("dask", reason="the Dask backend needs dask (pip install '.[scale]')")
    distributed = pytest.importorskip("distributed", reason="needs dask.distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    )
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


@pytest.mark.parametrize(
    ("n_chunks", "tile", "method"), [(1, 64, "exact"), (4, 16, "exact"), (4, 16, "auto")]
)
def test_dask_equals_in_memory(
    client,
    ply: Path,
    in_memory: dict[str, Path],
    tmp_path: Path,
    n_chunks: int,
    tile: int,
    method: GaussianMethod,
) -> None:
    from microtopo.scale import extract_dask

    n = len(read_points(ply))
    options = ScaleOptions(
        window=WINDOW, chunk_size=math.ceil(n / n_chunks), tile_size=tile, gaussian_method=method
    )
    out = extract_dask(ply, tmp_path / "out", options, client=client)
    assert_same_maps(out, in_memory["mean" if method == "exact" else "default"])
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scale"]["mode"] == "dask" and meta["scale"]["dask_workers"] == 2


def test_dask_median_and_spilled_text_chunks(client, tmp_path: Path) -> None:
    """Text input (no random access): read once by the client into the spill, whose
    ranges the workers read."""
    from microtopo.scale import extract_dask

    cloud = scan(5000, seed=5)
    path = write_points(tmp_path / "c.xyz", cloud)
    options = ExtractOptions(
        window=WINDOW, gaussian_method="exact", resolution=0.1, aggregate="median"
    )
    ref = extract_to_folder(path, tmp_path / "ref", options, quiet=True)
    scale = ScaleOptions(
        window=WINDOW,
        resolution=0.1,
        aggregate="median",
        chunk_size=1500,
        tile_size=32,
        gaussian_method="exact",
    )
    out = extract_dask(path, tmp_path / "out", scale, client=client)
    assert_same_maps(out, ref)


def test_zarr_store_holds_the_maps(ply: Path, tmp_path: Path) -> None:
    zarr = pytest.importorskip("zarr", reason="maps.zarr needs zarr (pip install '.[scale]')")
    options = ScaleOptions(window=WINDOW, chunk_size=6000, tile_size=32, zarr=True)
    out = extract_streaming(ply, tmp_path / "out", options)
    group = zarr.open_group(str(out / "maps.zarr"), mode="r")
    assert group.attrs["grid"] == json.loads((out / "metadata.json").read_text())["grid"]
    for name in ("depth", "count", "topography", "valleys"):
        want, _ = read_tiff(out / f"{name}.tif")
        got = np.asarray(group[name][:])
        assert group[name].chunks == (32, 32)
        np.testing.assert_array_equal(got.astype(want.dtype), want)


@pytest.mark.parametrize("suffix", ["ply", "las", "laz"])
def test_partitions_read_by_range_equal_the_chunks(tmp_path: Path, suffix: str) -> None:
    from microtopo.io import iter_points
    from microtopo.scale._source import first_rgb_mode, random_access, read_range

    rng = np.random.default_rng(0)
    xyz = np.c_[rng.uniform(0, 10, (3000, 2)), rng.uniform(0, 0.1, 3000)]
    rgb = rng.integers(0, 65535, (3000, 3)).astype(np.uint16)
    labels = (rng.random(3000) < 0.3).astype(np.int32)
    cloud = microtopo.PointCloud(xyz, rgb=rgb, labels=labels)  # type: ignore[arg-type]
    path = write_points(tmp_path / f"c.{suffix}", cloud)
    assert random_access(path)
    mode = first_rgb_mode(path, 700, None)
    for k, chunk in enumerate(iter_points(path, chunk_size=700)):
        part = read_range(path, 700 * k, 700 * k + len(chunk), rgb_mode=mode)
        np.testing.assert_array_equal(part.xyz, chunk.xyz)
        np.testing.assert_array_equal(part.rgb, chunk.rgb)
        np.testing.assert_array_equal(part.labels, chunk.labels)
        assert sorted(part.fields) == sorted(chunk.fields)


def test_scratch_space_is_checked_before_writing(
    ply: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from microtopo.errors import ResourceError

    monkeypatch.setattr("microtopo.scale._stream.disk_free", lambda _path: 1000)
    with pytest.raises(ResourceError, match="scratch"):
        extract_streaming(ply, tmp_path / "out", ScaleOptions(window=WINDOW))
    assert not list(tmp_path.iterdir())


def test_cli_scheduler_address(
    client, ply: Path, in_memory: dict[str, Path], tmp_path: Path
) -> None:
    from microtopo.cli import main

    out = tmp_path / "cli"
    address = client.scheduler.address
    argv = ["extract", str(ply), "-o", str(out), "--window", str(WINDOW), "--quiet"]
    assert main([*argv, "--scheduler", address, "--chunk-size", "6000"]) == 0
    assert_same_maps(out, in_memory["default"])  # the default filter, as in memory
    assert json.loads((out / "metadata.json").read_text())["scale"]["mode"] == "dask"


def test_compressed_input_is_decoded_once(tmp_path: Path) -> None:
    """LAZ is decoded by pass 1 only: passes 2 and 3 read its points from the spill."""
    from microtopo.scale._source import spills

    cloud = scan(6000, seed=4, rgb=True, labels=True)
    path = write_points(tmp_path / "c.laz", cloud)
    assert spills(path) and not spills(write_points(tmp_path / "c.las", cloud))
    options = ExtractOptions(window=WINDOW, gaussian_method="exact")
    ref = extract_to_folder(path, tmp_path / "ref", options, quiet=True)
    out = extract_streaming(
        path,
        tmp_path / "out",
        ScaleOptions(window=WINDOW, chunk_size=1700, tile_size=32, gaussian_method="exact"),
    )
    assert_same_maps(out, ref, names=(*MAPS, "labels"))
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scale"]["spill_bytes"] == meta["n_points"] * (24 + 3 + 4)
    assert not list(tmp_path.glob(".microtopo-scratch-*"))


@pytest.mark.parametrize("tile_size", [16, 1024])
def test_dask_worker_processes_equal_streaming(client, tmp_path: Path, tile_size: int) -> None:
    """A LocalCluster of separate processes: the shuffle and the grids go through the
    scratch folder, and the maps are the streamed ones, number for number. Another
    client (the thread cluster's) is the current one meanwhile: waiting for the job's
    tasks on that client's loop lost results and hung about one run in two. Tiles of
    16 px: the chain's maps through scratch grids; of 1024 (the default): encoded by the
    workers as they are made."""
    from distributed import default_client

    from microtopo.scale import extract_dask

    assert default_client() is client
    options = ScaleOptions(window=WINDOW, chunk_size=1000, tile_size=tile_size)
    ply = write_points(tmp_path / "c.ply", scan(rgb=True, labels=True))
    ref = extract_streaming(ply, tmp_path / "stream", options)
    out = extract_dask(ply, tmp_path / "dask", options, workers=2)
    ratios = assert_same_maps(out, ref, names=(*MAPS, "height", "hillshade"))
    assert max(ratios.values()) == 0.0
    # the workers encoded the tiles, the client copied them: the streamed files, byte
    # for byte
    tifs = sorted(p.name for p in ref.glob("*.tif"))
    assert tifs == sorted(p.name for p in out.glob("*.tif")) and len(tifs) == 11
    for name in tifs:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scale"]["dask_workers"] == 2 and meta["scale"]["row_bands"] >= 1
    assert not list(tmp_path.glob(".microtopo-scratch-*"))


def test_a_stuck_cluster_is_an_error_not_a_wait(
    ply: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A scheduler whose workers never run the job's tasks (here: it has none) gives a
    ResourceError naming the stage, and nothing is written."""
    distributed = pytest.importorskip("distributed", reason="needs dask.distributed")
    from microtopo.scale import _dask, extract_dask

    monkeypatch.setattr(_dask, "STALL_SECONDS", 1.0)
    monkeypatch.setattr(_dask, "STALL_POLL_SECONDS", 0.2)
    cluster = distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0")
    with (
        distributed.Client(cluster) as empty,
        pytest.raises(ResourceError, match=r"stuck in pass 1/3 on dask.*0 workers"),
    ):
        extract_dask(ply, tmp_path / "out", ScaleOptions(window=WINDOW), client=empty)
    cluster.close()
    assert not list(tmp_path.iterdir())


def test_the_spill_is_refused_before_the_disk_fills(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from microtopo.errors import ResourceError

    (tmp_path / "in").mkdir()
    path = write_points(tmp_path / "in" / "c.laz", scan(3000, seed=6))
    monkeypatch.setattr("microtopo.scale._store.disk_free", lambda _path: 1000)
    with pytest.raises(ResourceError, match=r"decoded points.*nearly full"):
        extract_streaming(path, tmp_path / "out", ScaleOptions(window=WINDOW, chunk_size=1000))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


def test_a_failure_in_the_grid_passes_stops_the_early_outputs(
    ply: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The maps of pass 3 are written on a thread beside the grid passes: when those
    fail, the thread stops, the error is the grid passes' and nothing is left."""
    import threading

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise InputError("broken chain")

    monkeypatch.setattr("microtopo.scale._stream.chain_rows", broken)
    with pytest.raises(InputError, match="broken chain"):
        extract_streaming(ply, tmp_path / "out", ScaleOptions(window=WINDOW, tile_size=16))
    assert not list(tmp_path.iterdir())
    assert "microtopo-outputs" not in [t.name for t in threading.enumerate()]


def _slow_or_failing(i: int, folder: str) -> int:
    """Task 0 fails at once; the others take a while, then leave a file."""
    import time

    if i == 0:
        raise InputError("task 0 failed")
    time.sleep(0.5)
    (Path(folder) / f"{i}.done").touch()
    return i


def test_a_failed_task_cancels_the_tasks_not_run(client, tmp_path: Path) -> None:
    """When a task fails, the job's other tasks are cancelled: they used to run on against
    the scratch folder the failed job removes (FileNotFoundError in the workers' logs),
    as long as the error (its traceback, holding the futures) was alive."""
    import time

    from microtopo.scale._dask import DaskBackend

    backend = DaskBackend(client=client)
    calls = [(i, str(tmp_path)) for i in range(30)]
    with pytest.raises(InputError, match="task 0 failed") as failure:
        backend._run(_slow_or_failing, calls, "test", quiet=True)
    # not cancelled, the 29 tasks of 0.5 s on 2 worker threads run for 7 s or more; cancelled,
    # only those begun before the cancellation reached the workers (a few on a loaded
    # machine: the bound leaves it 3 s)
    deadline = time.monotonic() + 30.0
    while any(client.processing().values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # a task that was running has left its file
    assert failure.value is not None  # the traceback is still held
    assert len(list(tmp_path.glob("*.done"))) <= 15
    assert not any(client.processing().values())


def _square(i: int) -> int:
    return i * i


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 30])
def test_calls_in_groups_give_every_result_in_call_order(
    client, monkeypatch: pytest.MonkeyPatch, n: int
) -> None:
    """The passes over the partitions and the TIFF rows run their calls grouped into
    TASKS_PER_THREAD tasks per worker thread (Dask's own cost is per task), and give each
    call's result in call order; no call, no task."""
    from microtopo.scale._dask import TASKS_PER_THREAD, DaskBackend

    backend = DaskBackend(client=client)
    submitted: list[int] = []
    real = client.submit

    def submit(func: Any, *args: Any, **kwargs: Any) -> Any:
        submitted.append(len(args[1]))  # the calls of the group
        return real(func, *args, **kwargs)

    monkeypatch.setattr(client, "submit", submit)
    results = list(backend._in_groups(_square, [(i,) for i in range(n)], "test", True))
    assert results == [i * i for i in range(n)]
    size = max(1, -(-n // (TASKS_PER_THREAD * 2)))  # the fixture's 2 workers of 1 thread
    assert submitted == [min(size, n - k) for k in range(0, n, size)]
    assert len(submitted) <= TASKS_PER_THREAD * 2


@pytest.mark.parametrize("npz", [False, True])
def test_the_chain_grids_are_removed_once_their_tiffs_are_written(
    ply: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, npz: bool
) -> None:
    """Each map of the chain leaves the scratch as soon as its TIFF is written (the
    billion-point run's disk), unless maps.npz reads it again."""
    from microtopo.outputs.maps import OutputOptions
    from microtopo.scale._store import RawGrid

    removed: list[str] = []
    real = RawGrid.remove

    def remove(self: RawGrid) -> None:
        assert (tmp_path / "out").exists() is False  # still writing into the temporary folder
        removed.append(self.path.name)
        real(self)

    monkeypatch.setattr(RawGrid, "remove", remove)
    options = ScaleOptions(window=WINDOW, tile_size=16, outputs=OutputOptions(npz=npz))
    out = extract_streaming(ply, tmp_path / "out", options)
    assert sorted(removed) == ([] if npz else sorted(f"{m}.f32" for m in MAPS[1:6]))
    assert (out / "maps.npz").exists() is npz


# ------------------------------------------------- the chain's maps encoded as made


def _outputs_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.suffix in (".tif", ".png")}


@pytest.mark.parametrize("backend", ["streaming", "dask"])
def test_the_chain_maps_encoded_as_made_are_the_files_of_the_scratch_grids(
    client, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, backend: str
) -> None:
    """With nothing reading them again, the chain's maps are encoded into TIFF tiles as
    each window of a tile row is made (no float32 scratch grid, issue 19's billion-point
    disk): every TIFF and PNG is byte for byte that of the scratch-grid path (the raw
    grids of the seven chain maps: 28 B a pixel). TIFF tiles
    of 16 px here (the real 512 need grids of thousands of pixels), so that tile rows
    hold two rows of tiles and windows several tiles each."""
    import microtopo.io.tiff
    from microtopo.scale import extract_dask
    from microtopo.scale._output import StreamedOutputs
    from microtopo.scale._store import BandedGrid, RawGrid

    monkeypatch.setattr(microtopo.io.tiff, "TILE", 16)
    ply = write_points(tmp_path / "c.ply", scan(rgb=True, labels=True))
    options = ScaleOptions(window=WINDOW, chunk_size=3000, tile_size=32, window_pixels=3000)

    def run(out: Path) -> Path:
        if backend == "dask":
            return extract_dask(ply, out, options, client=client)
        return extract_streaming(ply, out, options)

    made: list[str] = []
    for cls in (RawGrid, BandedGrid):  # the scratch grids of streaming and of Dask

        def init(self: Any, path: Path, *args: Any, real: Any = cls.__init__, **kw: Any) -> None:
            made.append(Path(path).name)
            real(self, path, *args, **kw)

        monkeypatch.setattr(cls, "__init__", init)
    chain = {f"{m}.f32" for m in MAPS[1:6]}
    encoded = run(tmp_path / "encoded")
    assert not chain & set(made), made  # no scratch grid of the chain
    monkeypatch.setattr(StreamedOutputs, "chain_encoding", lambda *_a: None)
    made.clear()
    grids = run(tmp_path / "grids")
    assert chain <= set(made), made
    a, b = _outputs_bytes(encoded), _outputs_bytes(grids)
    assert sorted(a) == sorted(b) and len(a) == 22
    for name in a:
        assert a[name] == b[name], name
    assert not list(tmp_path.glob(".microtopo-scratch-*"))


def _chain_counting_rows(monkeypatch: pytest.MonkeyPatch, on_row: Any) -> None:
    """``chain_rows`` of streaming, calling ``on_row(r0)`` before each tile row."""
    import microtopo.scale._stream as stream

    real = stream.chain_rows

    def chain(depth: Any, count: Any, r0: int, *args: Any) -> Any:
        on_row(r0)
        return real(depth, count, r0, *args)

    monkeypatch.setattr(stream, "chain_rows", chain)


def test_the_chain_maps_tiffs_are_written_while_the_chain_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each of the chain's TIFFs takes its rows of tiles as the chain makes them, on a
    thread of its own, so that no copy is left for the end of the job (issue 19: 2.3 s
    of the client's time after the last Dask task on 200 M points): the last tile row is
    made only once a TIFF has taken the first one (it would wait for ever if the TIFFs
    were written after the chain)."""
    import threading

    import microtopo.io.tiff
    from microtopo.scale._output import EncodedGrid

    monkeypatch.setattr(microtopo.io.tiff, "TILE", 16)
    taken = threading.Event()
    real_made = EncodedGrid.made

    def made(self: EncodedGrid, stop: threading.Event) -> Any:
        for row in real_made(self, stop):
            taken.set()
            yield row

    monkeypatch.setattr(EncodedGrid, "made", made)
    grid_rows: list[int] = []
    real_grids = microtopo.scale._stream.chain_grids

    def grids(raws: Any, scratch: Any, grid: Any, encoding: Any) -> None:
        assert encoding is not None  # the chain's maps are encoded as they are made
        grid_rows.append(grid.rows)
        real_grids(raws, scratch, grid, encoding)

    monkeypatch.setattr(microtopo.scale._stream, "chain_grids", grids)
    rows: list[int] = []
    waited: list[bool] = []

    def on_row(r0: int) -> None:
        rows.append(r0)
        if r0 + 32 >= grid_rows[0]:  # the last tile row
            waited.append(taken.wait(timeout=20.0))

    _chain_counting_rows(monkeypatch, on_row)
    options = ScaleOptions(window=WINDOW, chunk_size=3000, tile_size=32, window_pixels=3000)
    extract_streaming(write_points(tmp_path / "c.ply", scan()), tmp_path / "out", options)
    assert len(rows) > 3 and waited == [True]


def test_a_failure_in_the_chain_stops_the_tiffs_taking_its_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The chain fails after its first tile row: the TIFFs waiting for the next rows give
    up, the error is the chain's and nothing is left (no folder, no thread)."""
    import threading

    import microtopo.io.tiff

    monkeypatch.setattr(microtopo.io.tiff, "TILE", 16)

    def on_row(r0: int) -> None:
        if r0 > 0:
            raise InputError("broken chain")

    _chain_counting_rows(monkeypatch, on_row)
    options = ScaleOptions(window=WINDOW, chunk_size=3000, tile_size=32, window_pixels=3000)
    ply = write_points(tmp_path / "c.ply", scan())
    (tmp_path / "job").mkdir()
    with pytest.raises(InputError, match="broken chain"):
        extract_streaming(ply, tmp_path / "job" / "out", options)
    assert not list((tmp_path / "job").iterdir())
    assert not [t.name for t in threading.enumerate() if t.name.startswith("microtopo-")]


def test_the_chain_maps_go_to_scratch_grids_where_they_are_read_again() -> None:
    """maps.npz, maps.zarr and --fill read the chain's grids again, and TIFF rows of
    tiles must lie within a tile row: the scratch-grid path then."""
    from microtopo.outputs.maps import OutputOptions
    from microtopo.scale._output import encodes_chain

    grid = grid_for((0.0, 99.0, 0.0, 99.0), 1.0)
    assert encodes_chain(OutputOptions(), grid, 10**9, False, 1024)
    assert encodes_chain(OutputOptions(), grid, 10**9, False, 512)
    assert not encodes_chain(OutputOptions(), grid, 10**9, False, 256)
    assert not encodes_chain(OutputOptions(npz=True), grid, 10**9, False, 1024)
    assert encodes_chain(OutputOptions(npz=True), grid, 100, False, 1024)  # npz left out
    assert not encodes_chain(OutputOptions(), grid, 10**9, True, 1024)
    assert not encodes_chain(OutputOptions(fill=3), grid, 10**9, False, 1024)


def test_the_scratch_check_counts_the_chain_grids_only_where_they_are_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The chain's maps encoded as they are made need no scratch grids (a billion points
    at 0.05 mm: 1.3 G pixels x 28 B = 37 GB less disk); the buckets are gone before the
    outputs are written."""
    from types import SimpleNamespace

    from microtopo.outputs.maps import OutputOptions
    from microtopo.scale._stream import check_scratch_space

    survey = SimpleNamespace(first=None, n_points=1000)
    grid = SimpleNamespace(size=1000)
    outputs = OutputOptions(maps=("topography", "hillshade"), compression="none")
    # 12 B a point of buckets; a pixel: 12 B of depth and count, 5 of outputs (4 + 1), and
    # 28 of the chain's float32 grids where they are made
    for free, chain, fits in [
        (12_000 + 12_000, False, True),
        (12_000 + 12_000 - 1, False, False),
        (12_000 + 40_000, True, True),
        (12_000 + 40_000 - 1, True, False),
    ]:
        monkeypatch.setattr("microtopo.scale._stream.disk_free", lambda _path, f=free: f)
        if fits:
            check_scratch_space(tmp_path, survey, grid, chain=chain, outputs=outputs)
        else:
            with pytest.raises(ResourceError, match="scratch"):
                check_scratch_space(tmp_path, survey, grid, chain=chain, outputs=outputs)
    # the outputs, not the buckets, when they are the larger: 8 maps of 4 B and the
    # hillshade, at 0.6 of their size compressed
    few = SimpleNamespace(first=None, n_points=10)
    need = 12_000 + int(1000 * 0.6 * 33)
    monkeypatch.setattr("microtopo.scale._stream.disk_free", lambda _path: need)
    check_scratch_space(tmp_path, few, grid, chain=False, outputs=OutputOptions())
    monkeypatch.setattr("microtopo.scale._stream.disk_free", lambda _path: need - 1)
    with pytest.raises(ResourceError, match="scratch"):
        check_scratch_space(tmp_path, few, grid, chain=False, outputs=OutputOptions())


def _heap_of_a_task() -> dict[str, Any]:
    """The environment of the worker running this task, and glibc's view of its heap
    (``mallinfo2``, every arena) while a 128 MB array made on the task's thread is alive
    and once it is freed."""
    import ctypes
    import os

    class Info(ctypes.Structure):
        _fields_ = [
            (n, ctypes.c_size_t)
            for n in [
                "arena",
                "ordblks",
                "smblks",
                "hblks",
                "hblkhd",
                "usmblks",
                "fsmblks",
                "uordblks",
                "fordblks",
                "keepcost",
            ]
        ]

    mallinfo2 = ctypes.CDLL(None).mallinfo2
    mallinfo2.restype = Info
    a = np.ones(2**24)
    mapped = mallinfo2().hblkhd
    del a
    return {"env": dict(os.environ), "mapped": mapped, "heap_after": mallinfo2().arena}


def test_local_workers_reuse_their_heap(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The local workers' malloc reuses its heap (``HEAP_REUSE``, issue 19): a task's large
    array comes from the heap, not a fresh mmap (a task runs on a thread, whose arena maps
    such blocks whatever ``MALLOC_MMAP_MAX_`` says), and stays there once freed (Dask's own
    trim threshold, 64 KB, would give it back); the rest of Dask's environment is kept."""
    pytest.importorskip("distributed", reason="needs dask.distributed")
    import ctypes
    import platform

    from microtopo.scale._dask import HEAP_REUSE, DaskBackend

    if platform.libc_ver()[0] != "glibc" or not hasattr(ctypes.CDLL(None), "mallinfo2"):
        pytest.skip("the settings are glibc's (mallinfo2: glibc >= 2.33)")
    # what any earlier local cluster of the process leaves in its environment (Dask's
    # nanny writes its defaults there), which would win over the config
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    before = dict(os.environ)
    backend = DaskBackend(workers=1)
    try:
        assert dict(os.environ) == before  # the caller's environment as it was
        seen = backend.client.submit(_heap_of_a_task, pure=False).result()
    finally:
        backend.close()
    env = seen["env"]
    assert {k: env[k] for k in HEAP_REUSE} == HEAP_REUSE
    assert seen["mapped"] < 2**27 <= seen["heap_after"]
    assert env["NUMBA_NUM_THREADS"] == "1" and env["OMP_NUM_THREADS"] == "1"


def _dask_settings(keys: list[str]) -> dict[str, Any]:
    import dask

    return {k: dask.config.get(k) for k in keys}


def test_local_clusters_start_with_the_jobs_dask_settings() -> None:
    """A job's local cluster runs its workers with ``LOCAL_CLUSTER_CONFIG`` (the periodic
    work of an idle cluster: 12-14 % of a core with 2 workers under Dask's defaults,
    under 2 % with these; ``benchmarks/bench_dask_overhead.py``), and the caller's Dask
    config is Dask's again once the cluster runs."""
    pytest.importorskip("distributed", reason="needs dask.distributed")
    from microtopo.scale._dask import LOCAL_CLUSTER_CONFIG, DaskBackend

    keys = list(LOCAL_CLUSTER_CONFIG)
    before = _dask_settings(keys)
    assert before != LOCAL_CLUSTER_CONFIG  # else this test tells nothing
    backend = DaskBackend(workers=1)
    try:
        assert _dask_settings(keys) == before
        seen = backend.client.submit(_dask_settings, keys, pure=False).result()
    finally:
        backend.close()
    assert seen == LOCAL_CLUSTER_CONFIG


_NUMBA_THREADS_SCRIPT = """
import microtopo.scale  # at the top, as a user's script would: numba is imported here


def threads():
    import numba

    from microtopo._jit import threads

    return numba.config.NUMBA_NUM_THREADS, threads()


if __name__ == "__main__":
    from microtopo.scale._dask import DaskBackend

    backend = DaskBackend(workers=1, threads_per_worker={threads})
    try:
        print(*backend.client.submit(threads, pure=False).result())
    finally:
        backend.close()
"""


@pytest.mark.parametrize("threads", [1, 2])
def test_local_workers_use_their_threads_from_a_script(tmp_path: Path, threads: int) -> None:
    """A local worker's kernels use ``threads_per_worker`` threads also when the script
    that starts the cluster imports microtopo (and so numba) at its top: ``spawn``
    imports that main module in the worker before the nanny's ``env`` would apply, so
    the count goes in before the process starts (each worker ran on every core), and
    whatever this process's own environment says (an earlier cluster's count stayed there)."""
    pytest.importorskip("distributed", reason="needs dask.distributed")
    import subprocess
    import sys

    script = tmp_path / "job.py"
    script.write_text(_NUMBA_THREADS_SCRIPT.replace("{threads}", str(threads)))
    run = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == [str(threads)] * 2
