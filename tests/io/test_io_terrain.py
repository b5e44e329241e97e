"""GIS-shaped outputs as GIS tools read them (rasterio = GDAL, rioxarray): terrain mode
(``--plane-method horizontal``) gives north-up GeoTIFFs in the input's CRS through every
path, ``height.tif`` / ``hillshade.tif`` / ``--fill``; streamed equals in memory."""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path

import numpy as np
import pytest
import tifffile
from tests.conftest import REAL_DATA, rotation

import microtopo
from microtopo import PointCloud
from microtopo.io import read_points
from microtopo.outputs.maps import OutputOptions
from microtopo.pipeline import ExtractOptions, extract_to_folder

rasterio = pytest.importorskip("rasterio", reason="rasterio (GDAL) is not installed")

UTM = {"epsg": 32632, "name": "WGS 84 / UTM zone 32N", "wkt": None, "units": "m"}
AUTZEN = REAL_DATA / "lidar-laspy-testdata" / "autzen_trim.laz"


def _hillside(tilt: float = 3.0, n: int = 70, seed: int = 0) -> PointCloud:
    """A 5 % hillside (3 degrees) with ripples, in UTM coordinates."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 35, (n * n, 2))
    z = 0.2 * np.sin(xy[:, 0]) + 0.05 * rng.normal(size=len(xy))
    local = np.c_[xy, z] @ rotation(np.array([1.0, 0.4, 0.0]), np.radians(tilt)).T
    xyz = local + np.array([500_000.0, 5_000_000.0, 250.0])
    return PointCloud(xyz, units="m", meta={"format": "las", "crs": UTM, "source": "h.las"})


def _open(path: Path) -> tuple[object, object, np.ndarray, float | None]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a NotGeoreferencedWarning would fail the test
        with rasterio.open(path) as ds:
            return ds.crs, ds.transform, ds.read(1), ds.nodata


def test_horizontal_plane_is_the_level_frame() -> None:
    cloud = _hillside()
    plane = microtopo.fit_plane(cloud, method="horizontal")
    assert plane.e1.tolist() == [1, 0, 0] and plane.normal.tolist() == [0, 0, 1]
    np.testing.assert_allclose(plane.origin, cloud.xyz.mean(axis=0), rtol=0, atol=1e-6)
    assert plane.rms == pytest.approx(float(cloud.xyz[:, 2].std()), rel=1e-9)
    assert plane.method == "horizontal"


def test_horizontal_plane_refuses_what_it_cannot_map() -> None:
    cloud = _hillside()
    with pytest.raises(microtopo.InputError, match="from above"):
        microtopo.fit_plane(cloud, method="horizontal", up=[0, 0, -1])
    wall = np.c_[np.linspace(0, 1, 400), np.zeros(400), np.tile(np.linspace(0, 1, 20), 20)]
    with pytest.raises(microtopo.InputError, match="on a line"):
        microtopo.fit_plane(wall, method="horizontal", up=[0, -1, 0.5])
    with pytest.raises(microtopo.InputError, match="one of lstsq, robust, horizontal"):
        microtopo.fit_plane(cloud, method="level")  # type: ignore[arg-type]


def test_a_tilted_hillside_gets_a_north_up_geotiff(tmp_path: Path) -> None:
    cloud = _hillside()
    tilted = extract_to_folder(
        cloud, tmp_path / "t", ExtractOptions(resolution=0.5, sigma=3.0), quiet=True
    )
    assert not json.loads((tilted / "metadata.json").read_text())["georeferencing"]["geotiff"]
    out = extract_to_folder(
        cloud,
        tmp_path / "h",
        ExtractOptions(resolution=0.5, sigma=3.0, plane_method="horizontal"),
        quiet=True,
    )
    for name in ("depth", "height", "topography", "valleys", "hillshade", "count"):
        crs, transform, _, _ = _open(out / f"{name}.tif")
        assert crs.to_epsg() == 32632
        assert (transform.a, transform.b, transform.d, transform.e) == (0.5, 0.0, 0.0, -0.5)
    # the top-left corner is the north-west corner of the points
    assert transform.c == pytest.approx(cloud.xyz[:, 0].min(), abs=0.5)
    assert transform.f == pytest.approx(cloud.xyz[:, 1].max(), abs=0.5)
    # each point falls in the pixel GDAL puts it in, and its height is the map's
    _, _, height, _ = _open(out / "height.tif")
    rows, cols = rasterio.transform.rowcol(transform, cloud.xyz[:, 0], cloud.xyz[:, 1])
    plane = microtopo.Plane.from_dict(json.loads((out / "metadata.json").read_text())["plane"])
    dz = cloud.xyz[:, 2] - plane.origin[2]
    one = np.bincount(np.ravel_multi_index((rows, cols), height.shape), minlength=height.size)
    single = one[np.ravel_multi_index((rows, cols), height.shape)] == 1
    np.testing.assert_allclose(height[rows, cols][single], dz[single], atol=1e-5)


@pytest.mark.realdata
def test_autzen_north_up_in_its_crs(tmp_path: Path) -> None:
    if not AUTZEN.is_file():
        pytest.skip("autzen not available")
    out = extract_to_folder(
        AUTZEN,
        tmp_path / "a",
        ExtractOptions(resolution=3.0, sigma=30.0, plane_method="horizontal"),
        quiet=True,
    )
    crs, transform, _, _ = _open(out / "topography.tif")
    assert crs is not None and crs.linear_units in ("US survey foot", "foot", "international foot")
    assert (transform.a, transform.b, transform.d, transform.e) == (3.0, 0.0, 0.0, -3.0)
    cloud = read_points(AUTZEN)
    assert transform.c == pytest.approx(cloud.xyz[:, 0].min(), abs=3.0)
    assert transform.f == pytest.approx(cloud.xyz[:, 1].max(), abs=3.0)


def test_the_crs_travels_through_save_and_multiscale(tmp_path: Path) -> None:
    cloud = _hillside()
    maps = microtopo.extract(cloud, resolution=0.5, sigma=3.0, plane_method="horizontal")
    assert maps.crs == UTM
    saved = maps.save(tmp_path / "s")
    crs, transform, _, _ = _open(saved / "valleys.tif")
    assert crs.to_epsg() == 32632 and transform.b == 0.0
    ms = extract_to_folder(
        cloud,
        tmp_path / "m",
        ExtractOptions(resolution=0.5, sigma=(2.0, 4.0), plane_method="horizontal"),
        quiet=True,
    )
    with rasterio.open(ms / "valleys.tif") as ds:
        assert ds.count == 2 and ds.crs.to_epsg() == 32632 and ds.transform == transform
        assert ds.descriptions == ("valleys sigma=2", "valleys sigma=4")
    assert json.loads((ms / "metadata.json").read_text())["georeferencing"]["geotiff"]


def test_a_curved_support_says_why_it_is_not_georeferenced(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="microtopo"):
        out = extract_to_folder(
            _hillside(),
            tmp_path / "q",
            ExtractOptions(resolution=0.5, sigma=3.0, support="quadric"),
            quiet=True,
        )
    geo = json.loads((out / "metadata.json").read_text())["georeferencing"]
    assert not geo["geotiff"] and "curved support" in geo["reason"]
    assert geo["crs"]["epsg"] == 32632
    assert sum("not georeferenced" in r.getMessage() for r in caplog.records) == 1
    with tifffile.TiffFile(out / "depth.tif") as tif:
        assert "ProjectedCSTypeGeoKey" not in (tif.pages[0].geotiff_tags or {})


def test_to_xarray_round_trips_through_rioxarray(tmp_path: Path) -> None:
    pytest.importorskip("rioxarray", reason="rioxarray is not installed")
    maps = microtopo.extract(_hillside(), resolution=0.5, sigma=3.0, plane_method="horizontal")
    out = maps.save(tmp_path / "x")
    crs, transform, valleys, _ = _open(out / "valleys.tif")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)  # rioxarray's affine use
        ds = maps.to_xarray()
        assert ds.rio.crs.to_epsg() == 32632 == crs.to_epsg()
        np.testing.assert_allclose(tuple(ds.rio.transform())[:6], tuple(transform)[:6])
        np.testing.assert_array_equal(ds["valleys"].values, valleys)
        ds["valleys"].rio.to_raster(tmp_path / "from_xarray.tif")  # back out as a GeoTIFF
    crs2, transform2, back, _ = _open(tmp_path / "from_xarray.tif")
    assert crs2.to_epsg() == 32632
    np.testing.assert_allclose(tuple(transform2)[:6], tuple(transform)[:6])
    np.testing.assert_array_equal(back, valleys)


def test_height_hillshade_and_fill(tmp_path: Path) -> None:
    cloud = _hillside(tilt=0.0)
    opts = ExtractOptions(resolution=0.5, sigma=2.0, plane_method="horizontal")
    plain = extract_to_folder(cloud, tmp_path / "p", opts, quiet=True)
    _, _, depth, _ = _open(plain / "depth.tif")
    _, _, height, _ = _open(plain / "height.tif")
    np.testing.assert_array_equal(height, -depth)  # NaN where no point fell, in both
    assert np.isnan(depth).mean() > 0.2  # speckled: about one point per pixel
    _, _, shade, nodata = _open(plain / "hillshade.tif")
    assert shade.dtype == np.uint8 and nodata == 0
    assert np.array_equal(shade == 0, np.isnan(depth))
    filled = extract_to_folder(
        cloud, tmp_path / "f", opts, quiet=True, outputs=OutputOptions(fill=2)
    )
    meta = json.loads((filled / "metadata.json").read_text())
    _, _, depth_f, _ = _open(filled / "depth.tif")
    _, _, topo_f, _ = _open(filled / "topography.tif")
    _, _, smoothed, _ = _open(filled / "smoothed.tif")
    _, _, shade_f, _ = _open(filled / "hillshade.tif")
    was = ~np.isnan(depth)
    np.testing.assert_array_equal(depth_f[was], depth[was])  # data unchanged
    new = np.isnan(depth) & ~np.isnan(depth_f)
    assert meta["fill"]["pixels_filled"] == int(new.sum())
    inner = (slice(3, -3), slice(3, -3))  # the scan covers the whole grid but its rim
    assert new[inner].sum() > 0.9 * np.isnan(depth[inner]).sum()
    np.testing.assert_allclose(topo_f[new], depth_f[new] - smoothed[new], atol=1e-6)
    assert (shade_f > 0).mean() > (shade > 0).mean()
    # the filled values follow the surface: within the noise of the points
    assert float(np.nanstd(topo_f[new])) < 3 * float(np.nanstd(topo_f[was]))


def test_streamed_terrain_outputs_equal_in_memory(tmp_path: Path) -> None:
    from microtopo.io import write_points

    src = write_points(tmp_path / "h.laz", _hillside())
    opts = dict(resolution=0.4, sigma=2.0, plane_method="horizontal", gaussian_method="exact")
    fill = OutputOptions(fill=3)
    mem = extract_to_folder(src, tmp_path / "m", ExtractOptions(**opts), quiet=True, outputs=fill)
    st = extract_to_folder(
        src, tmp_path / "s", ExtractOptions(**opts), quiet=True, outputs=fill, chunk_size=1000
    )
    for name in ("depth", "height", "topography", "hillshade", "valleys"):
        a, b = tifffile.imread(mem / f"{name}.tif"), tifffile.imread(st / f"{name}.tif")
        np.testing.assert_array_equal(a, b, err_msg=name)
    metas = [json.loads((d / "metadata.json").read_text()) for d in (mem, st)]
    assert metas[0]["fill"] == metas[1]["fill"]
    assert metas[1]["georeferencing"]["geotiff"]


def test_fill_reaches_every_band_of_a_multi_scale_output(tmp_path: Path) -> None:
    opts = ExtractOptions(resolution=0.5, sigma=(2.0, 4.0), plane_method="horizontal")
    cloud = _hillside(tilt=0.0)
    plain = extract_to_folder(cloud, tmp_path / "p", opts, quiet=True)
    filled = extract_to_folder(
        cloud, tmp_path / "f", opts, quiet=True, outputs=OutputOptions(fill=2)
    )
    before, after = (
        tifffile.imread(plain / "topography.tif"),
        tifffile.imread(filled / "topography.tif"),
    )
    depth = tifffile.imread(filled / "depth.tif")
    smoothed = tifffile.imread(filled / "smoothed.tif")
    assert before.shape == after.shape == (2, *depth.shape)
    new = np.isnan(before[0]) & ~np.isnan(depth)
    assert new.sum() > 0
    for k in range(2):  # T = D_filled - D^ at that scale, on the filled pixels of each band
        np.testing.assert_allclose(after[k][new], depth[new] - smoothed[k][new], atol=1e-6)
    meta = json.loads((filled / "metadata.json").read_text())
    assert meta["fill"]["pixels_filled"] == int(new.sum())
