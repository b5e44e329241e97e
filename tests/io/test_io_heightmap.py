"""Height maps through the one registry; 2D arrays that are not points are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import tifffile

import microtopo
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
