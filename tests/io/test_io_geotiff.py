"""GeoTIFF maps of georeferenced inputs, and per-point fields written back."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tifffile
from tests.conftest import REAL_DATA, rotation

from microtopo import GridSpec, Plane, PointCloud
from microtopo.io import read_points, write_points
from microtopo.io.geotiff import georeferencing, plane_to_crs
from microtopo.pipeline import ExtractOptions, extract_to_folder

UTM = {"epsg": 32632, "name": "WGS 84 / UTM zone 32N", "wkt": None, "units": "m"}


def _terrain(n: int = 60, tilt: float = 0.0, seed: int = 0) -> PointCloud:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 30, (n * n, 2))
    z = 0.2 * np.sin(xy[:, 0]) + 0.1 * rng.normal(size=len(xy))
    local = np.c_[xy, z]
    if tilt:
        local = local @ rotation(np.array([1.0, 0.3, 0]), np.radians(tilt)).T
    xyz = local + np.array([500_000.0, 5_000_000.0, 250.0])
    return PointCloud(xyz, units="m", meta={"format": "las", "crs": UTM, "source": "t.las"})


def _geo(path: Path) -> dict:
    with tifffile.TiffFile(path) as tif:
        return dict(tif.pages.first.geotiff_tags or {})


def test_plane_to_crs_inverts_the_projection() -> None:
    plane = Plane(origin=[1, 2, 3], e1=[0, 0, 1], e2=[1, 0, 0], normal=[0, 1, 0])
    xyz = np.random.default_rng(0).random((5, 3))
    u, v, h = plane.project(xyz)
    back = (plane_to_crs(plane) @ np.c_[u, v, h, np.ones(5)].T).T[:, :3]
    np.testing.assert_allclose(back, xyz)


def test_geotiff_pixels_land_on_their_points(tmp_path: Path) -> None:
    cloud = _terrain()
    out = extract_to_folder(
        cloud,
        tmp_path / "o",
        ExtractOptions(resolution=1.0, sigma=5.0),
        quiet=True,
        points=True,
        points_format="las",
    )
    meta = json.loads((out / "metadata.json").read_text())
    geo = meta["georeferencing"]
    assert geo["geotiff"] and geo["crs"]["epsg"] == 32632 and geo["tilt_deg"] < 1
    for name in ("depth", "topography", "valleys", "count"):
        tags = _geo(out / f"{name}.tif")
        assert int(tags["ProjectedCSTypeGeoKey"]) == 32632
        assert int(tags["GTRasterTypeGeoKey"]) == 1  # PixelIsArea
    tags = _geo(out / "depth.tif")
    (a, b, _, c), (d, e, _, f) = np.asarray(tags["ModelTransformation"])[:2]
    assert np.allclose([a, b, c, d, e, f], np.ravel(geo["pixel_to_crs"]))
    # every point lies in the CRS footprint of its pixel (up to the neglected tilt shift)
    rows, cols = meta["grid"]["rows"], meta["grid"]["cols"]
    inv = np.linalg.inv(np.array([[a, b], [d, e]]))
    colrow = (cloud.xyz[:, :2] - [c, f]) @ inv.T
    assert colrow.min() >= -1e-6 and colrow[:, 0].max() <= cols and colrow[:, 1].max() <= rows
    plane = Plane.from_dict(meta["plane"])
    u, v, _ = plane.project(cloud.xyz)
    grid = GridSpec(*meta["grid"]["origin"], meta["resolution"], rows, cols)
    r, cc = grid.pixel_of(u, v)
    inside = np.abs(colrow - np.c_[cc + 0.5, r + 0.5]).max(axis=1)
    assert np.quantile(inside, 0.99) <= 0.5 + 0.05
    # the per-point fields written back equal the maps at the points' pixels
    back = read_points(out / "points.las")
    flat = r * cols + cc
    for name in ("topography", "valleys", "peaks"):
        tif = tifffile.imread(out / f"{name}.tif")
        np.testing.assert_array_equal(back.fields[name], tif.ravel()[flat])
    assert back.meta["crs"]["epsg"] == 32632


def test_tilted_plane_gets_no_geotiff_tags(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level("WARNING", logger="microtopo"):
        out = extract_to_folder(
            _terrain(tilt=20), tmp_path / "t", ExtractOptions(resolution=1.0, sigma=5.0), quiet=True
        )
    geo = json.loads((out / "metadata.json").read_text())["georeferencing"]
    assert not geo["geotiff"] and "tilted" in geo["reason"] and len(geo["plane_to_crs"]) == 4
    assert _geo(out / "depth.tif") == {}
    said = [r.getMessage() for r in caplog.records if "not georeferenced" in r.getMessage()]
    assert len(said) == 1 and "--plane-method horizontal" in said[0]  # once, with the fix


def test_axis_aligned_grid_uses_pixel_scale_and_tiepoint(tmp_path: Path) -> None:
    plane = Plane(origin=[500.0, 100.0, 2.0], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])
    grid = GridSpec(u0=-1.0, v0=1.0, resolution=0.5, rows=4, cols=4)
    _, tags = georeferencing(plane, grid, UTM)
    from microtopo.io.tiff import write_tiff

    write_tiff(tmp_path / "m.tif", np.zeros((4, 4)), extratags=tags)
    geo = _geo(tmp_path / "m.tif")
    assert geo["ModelPixelScale"][:2] == [0.5, 0.5]
    assert geo["ModelTiepoint"][3:5] == [499.0, 101.0]


@pytest.mark.realdata
def test_las_keys_are_copied(tmp_path: Path) -> None:
    path = REAL_DATA / "lidar-laspy-testdata"
    path = path / "autzen_trim.laz"
    if not path.is_file():
        pytest.skip("autzen not available")
    out = extract_to_folder(
        path,
        tmp_path / "a",
        ExtractOptions(resolution=3.0, sigma=30.0),
        quiet=True,
        points=True,
        points_format="laz",
    )
    tags = _geo(out / "depth.tif")
    assert int(tags["ProjLinearUnitsGeoKey"]) == 9002
    assert tags["ProjStdParallel1GeoKey"] == 43.0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["georeferencing"]["crs"]["units"] == "ft" and meta["units"] == "ft"
    back = read_points(out / "points.laz")
    assert back.meta["las"]["scales"] == [0.01, 0.01, 0.01]
    assert {"topography", "valleys", "peaks"} <= set(back.fields)


def test_no_crs_no_georeferencing(tmp_path: Path) -> None:
    cloud = PointCloud(_terrain().xyz - [500_000, 5_000_000, 0])
    out = extract_to_folder(
        cloud, tmp_path / "n", ExtractOptions(resolution=1.0, sigma=5.0), quiet=True, points=True
    )
    assert "georeferencing" not in json.loads((out / "metadata.json").read_text())
    assert (out / "points.ply").is_file()
    write_points(tmp_path / "x.laz", cloud)
