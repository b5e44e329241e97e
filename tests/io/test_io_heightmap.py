"""Height maps through the one registry; 2D arrays that are not points are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import tifffile

import microtopo
from microtopo.cli import main
from microtopo.errors import FileFormatError, InputError
from microtopo.io import read_height_map, read_points, read_surface


def test_a_height_map_npy_is_not_read_as_points(tmp_path: Path) -> None:
    path = tmp_path / "map.npy"
    np.save(path, np.zeros((200, 296), np.float32))
    with pytest.raises(FileFormatError, match=r"not a point cloud.*--pixel-size"):
        read_points(path)


def test_a_transposed_point_array_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pts.npy"
    np.save(path, np.zeros((3, 500)))
    with pytest.raises(FileFormatError, match="transposed"):
        read_points(path)


def test_points_with_attribute_columns_still_read(tmp_path: Path) -> None:
    path = tmp_path / "pts.npy"
    np.save(path, np.zeros((50, 7)))
    assert read_points(path).n_points == 50


def test_npz_without_points_points_to_the_height_map_path(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    np.savez(path, surface=np.zeros((64, 80)))
    with pytest.raises(FileFormatError, match="height map"):
        read_points(path)
    hm = read_height_map(path, pixel_size=2.0)
    assert hm.shape == (64, 80) and hm.pixel_size == 2.0


def test_npy_height_map_is_an_image_and_needs_a_pixel_size(tmp_path: Path) -> None:
    z = np.arange(12.0).reshape(3, 4)
    z[1, 2] = np.inf
    path = tmp_path / "m.npy"
    np.save(path, z)
    with pytest.raises(InputError, match="pixel size"):
        read_height_map(path)
    hm = read_surface(path, pixel_size=0.5)
    assert isinstance(hm, microtopo.HeightMap)
    assert hm.heights[0, 0] == 0.0 and np.isnan(hm.heights[1, 2]) and hm.n_measured == 11


def test_npz_with_stored_pixel_size_is_a_height_map(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    np.savez(path, heights=np.ones((10, 12)), pixel_size=np.array(0.25), units=np.array("um"))
    hm = read_surface(path)
    assert isinstance(hm, microtopo.HeightMap)
    assert (hm.pixel_size, hm.units) == (0.25, "um")


def test_geotiff_pixel_scale_and_nodata(tmp_path: Path) -> None:
    z = np.ones((6, 7), np.float32)
    z[0, 0] = -9999
    path = tmp_path / "dem.tif"
    tags = [(33550, "d", 3, (0.5, 0.5, 0.0), True), (42113, "s", 0, "-9999", True)]
    tifffile.imwrite(path, z, extratags=tags)
    hm = read_height_map(path)
    assert hm.pixel_size == 0.5 and np.isnan(hm.heights[0, 0]) and hm.n_measured == 41


def test_non_square_geotiff_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "dem.tif"
    tifffile.imwrite(
        path, np.ones((4, 4), np.float32), extratags=[(33550, "d", 3, (1, 2, 0), True)]
    )
    with pytest.raises(FileFormatError, match="not square"):
        read_height_map(path)


def test_a_depth_map_of_microtopo_reads_back_as_heights(tmp_path: Path) -> None:
    y, x = np.mgrid[0:40, 0:50] * 0.1
    z = 0.02 * np.sin(x * 3) + 0.01 * y
    maps = microtopo.extract(microtopo.HeightMap(z, pixel_size=0.1, units="mm"), sigma=0.5)
    maps.save(tmp_path / "out")
    back = read_height_map(tmp_path / "out" / "depth.tif")
    assert back.pixel_size == pytest.approx(0.1) and back.units == "mm"
    np.testing.assert_allclose(back.heights, -maps.depth.astype(np.float32))


def test_instrument_suffix_is_a_height_map_not_points(tmp_path: Path) -> None:
    path = tmp_path / "a.x3p"
    path.write_bytes(b"not a zip")
    with pytest.raises(FileFormatError, match="height maps"):
        read_points(path)


def test_height_map_validation() -> None:
    with pytest.raises(InputError, match="2D"):
        microtopo.HeightMap(np.zeros(5), pixel_size=1.0)
    with pytest.raises(InputError, match="no measured"):
        microtopo.HeightMap(np.full((3, 3), np.nan), pixel_size=1.0)
    with pytest.raises(InputError, match="pixel_size"):
        microtopo.HeightMap(np.zeros((3, 3)), pixel_size=0.0)


def _matrix_text(z: np.ndarray, header: bool) -> str:
    rows = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in z)
    if not header:
        return rows + "\n"
    lines = [
        f"h={z.shape[0]} w={z.shape[1]}",
        "pixel size=2.5e-07 m",
        "data unit=m",
        "height conversion factor (-> m)=1e-06",
    ]
    return "\n".join(lines) + "\n" + rows + "\n"


def test_gzipped_text_matrix_is_a_height_map(tmp_path: Path) -> None:
    """A MountainsMap/Gwyddion text matrix (``.txt.gz``): read by SurfaceTopography's ASC
    reader after decompression, not as points."""
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    import gzip

    z = np.random.default_rng(5).standard_normal((12, 30))
    path = tmp_path / "matrix.txt.gz"
    path.write_bytes(gzip.compress(_matrix_text(z, header=True).encode()))
    hm = read_surface(path)
    assert isinstance(hm, microtopo.HeightMap)
    assert hm.shape == z.shape and hm.units == "m"
    assert hm.pixel_size == pytest.approx(2.5e-7)
    # the first line is y = 0, the bottom row of the image, as SurfaceTopography reads it
    assert np.allclose(hm.heights, np.round(z, 6)[::-1] * 1e-6, rtol=1e-9, atol=0)
    assert main(["info", str(path)]) == 0


def test_headerless_text_matrix_needs_a_pixel_size(tmp_path: Path) -> None:
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    z = np.random.default_rng(6).standard_normal((8, 20))
    path = tmp_path / "matrix.txt"
    path.write_text(_matrix_text(z, header=False))
    with pytest.raises(InputError, match="pixel size"):
        read_surface(path)
    hm = read_surface(path, pixel_size=0.5)
    assert isinstance(hm, microtopo.HeightMap)
    assert hm.shape == z.shape and hm.pixel_size == 0.5
    assert np.allclose(hm.heights, np.round(z, 6)[::-1])
    # points with few columns stay points
    pts = tmp_path / "points.txt"
    pts.write_text("0 0 0\n1 0 0\n0 1 1\n")
    assert isinstance(read_surface(pts), microtopo.PointCloud)


def test_gzipped_matrix_expanding_past_the_memory_budget_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("SurfaceTopography", reason="SurfaceTopography not installed")
    import gzip

    from microtopo.errors import ResourceError

    path = tmp_path / "big.txt.gz"
    path.write_bytes(gzip.compress(_matrix_text(np.zeros((400, 400)), header=True).encode()))
    monkeypatch.setenv("MICROTOPO_MEMORY_LIMIT", "200K")
    with pytest.raises(ResourceError, match="expands"):
        read_surface(path)


def test_non_square_pixels_are_resampled_onto_the_finer_pitch() -> None:
    from microtopo.io.heightmap import resample_square

    rows, cols = 7, 5
    y = np.arange(rows)[::-1, None] * 3.0  # pixels 1 wide, 3 high: a ramp up the rows
    z = np.broadcast_to(2.0 * y + 0.0 * np.arange(cols), (rows, cols)).copy()
    z[2, 1] = np.nan
    out, size, info = resample_square(z, 1.0, 3.0)
    assert size == 1.0 and info["axis"] == "rows" and info["shape"] == [rows, cols]
    assert out.shape == (1 + (rows - 1) * 3, cols)
    yy = 18.0 - np.arange(out.shape[0])[:, None]  # the new row centres, from the top
    finite = np.isfinite(out)
    assert np.allclose(out[finite], np.broadcast_to(2.0 * yy, out.shape)[finite])
    assert np.array_equal(out[::3], z, equal_nan=True)  # the old rows are kept as they are
    # a new row is measured only where both of its neighbours are
    assert np.isnan(out[4:9, 1]).all() and np.isfinite(out[3, 1]) and np.isfinite(out[9, 1])
    wide, size, info = resample_square(z.T.copy(), 3.0, 1.0)
    assert info["axis"] == "columns" and np.array_equal(wide, out.T, equal_nan=True)
