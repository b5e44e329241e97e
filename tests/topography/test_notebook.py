"""TopographyMaps in a notebook: a short repr, an HTML thumbnail, an xarray bridge."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pytest

import microtopo


@pytest.fixture(scope="module")
def maps() -> microtopo.TopographyMaps:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.0, 12.0, (30_000, 2))
    cloud = microtopo.PointCloud(np.c_[xy, 0.05 * np.sin(3 * xy[:, 0])], units="mm")
    return microtopo.extract(cloud, resolution=0.1, sigma=0.5)


def test_repr_is_one_short_line(maps: microtopo.TopographyMaps) -> None:
    text = repr(maps)
    assert "\n" not in text and len(text) < 200
    assert text.startswith("TopographyMaps(") and "mm" in text and "30,000 points" in text


def test_html_shows_a_thumbnail(maps: microtopo.TopographyMaps) -> None:
    from PIL import Image

    html = maps._repr_html_()
    data = re.search(r'src="data:image/png;base64,([^"]+)"', html)
    assert data is not None
    import io

    with Image.open(io.BytesIO(base64.b64decode(data.group(1)))) as png:
        assert max(png.size) <= 256 and png.mode == "P"


def test_to_xarray_holds_the_maps_on_plane_coordinates(
    maps: microtopo.TopographyMaps, tmp_path: Path
) -> None:
    pytest.importorskip("xarray", reason="xarray is not installed")
    ds = maps.to_xarray()
    assert ds["valleys"].dims == ("y", "x") and ds.sizes == {
        "y": maps.grid.rows,
        "x": maps.grid.cols,
    }
    np.testing.assert_array_equal(ds["topography"].values, maps.topography)
    np.testing.assert_array_equal(ds["count"].values, maps.count)
    assert ds.attrs["units"] == "mm" and ds.attrs["sigma"] == pytest.approx(0.5)
    rioxarray = pytest.importorskip("rioxarray", reason="rioxarray is not installed")
    rasterio = pytest.importorskip("rasterio", reason="rasterio is not installed")
    del rioxarray
    out = maps.save(tmp_path / "maps")
    import warnings

    with warnings.catch_warnings():  # affine's deprecation of `*`, inside rioxarray
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        transform = tuple(ds["valleys"].rio.transform())[:6]
    with rasterio.open(out / "valleys.tif") as tif:  # the TIFF's frame = the dataset's
        assert transform == pytest.approx(tuple(tif.transform)[:6])
