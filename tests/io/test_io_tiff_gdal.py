"""The TIFFs as GDAL reads them (rasterio's wheel carries GDAL): every codec, tiled,
float32 with NaN, the same numbers as tifffile reads and as were written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microtopo.io.tiff import COMPRESSIONS, TILE, write_tiff

rasterio = pytest.importorskip("rasterio", reason="rasterio (GDAL) is not installed")


@pytest.fixture(scope="module")
def maps() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    topo = rng.normal(0.0, 0.01, (700, 1100)).astype(np.float32)
    topo[:50, :80] = np.nan  # no data
    count = rng.integers(0, 5, topo.shape).astype(np.int32)
    rgb = rng.integers(0, 256, (*topo.shape, 3)).astype(np.uint8)
    return {"topography": topo, "count": count, "color": rgb}


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_gdal_reads_every_codec(
    compression: str, maps: dict[str, np.ndarray], tmp_path: Path
) -> None:
    import warnings

    for name, values in maps.items():
        path = tmp_path / f"{name}.tif"
        write_tiff(path, values, description={"map": name}, compression=compression)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NotGeoreferencedWarning: no CRS here
            with rasterio.open(path) as ds:
                assert ds.block_shapes[0] == (TILE, TILE)
                got = ds.read()
        want = np.moveaxis(values, -1, 0) if values.ndim == 3 else values[None]
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)


def test_gdal_sees_the_pixel_size_of_a_scan_without_crs(tmp_path: Path) -> None:
    """A close-range scan has no CRS: its TIFFs still carry the pixel size and the grid's
    corner in the plane frame, so GIS tools measure slopes in the scan's unit (issue 17)."""
    import json

    import microtopo

    rng = np.random.default_rng(1)
    xy = rng.uniform(0.0, 30.0, (40_000, 2))
    cloud = np.c_[xy, 0.05 * np.sin(xy[:, 0])]
    maps = microtopo.extract(cloud, resolution=0.2, sigma=1.0)
    out = maps.save(tmp_path / "maps")
    grid = json.loads((out / "metadata.json").read_text())["grid"]
    for name in ("depth", "topography", "valleys", "count", "coverage"):
        with rasterio.open(out / f"{name}.tif") as ds:  # no NotGeoreferencedWarning
            assert ds.crs is None
            assert ds.res == pytest.approx((0.2, 0.2))
            assert (ds.transform.c, ds.transform.f) == pytest.approx(tuple(grid["origin"]))
            assert ds.transform.e < 0  # row 0 at the top
            if name != "count":
                assert np.isnan(ds.nodata)


def test_gdal_names_the_bands_of_a_multiscale_stack(tmp_path: Path) -> None:
    from microtopo.topography import multiscale

    g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.1
    ms = multiscale(np.c_[g, 0.02 * np.sin(4 * g[:, 0])], resolution=0.1, sigmas=[0.3, 0.6])
    out = ms.save(tmp_path / "ms")
    with rasterio.open(out / "valleys.tif") as ds:
        assert ds.count == 2 and ds.descriptions == ("valleys sigma=0.3", "valleys sigma=0.6")
        assert ds.res == pytest.approx((0.1, 0.1))
