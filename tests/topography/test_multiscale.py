"""Multi-scale maps: equal to single-scale extraction, the cascade, multi-band outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

import microtopo
from microtopo import InputError, PointCloud
from microtopo.cli import main
from microtopo.features import read_representation
from microtopo.io.tiff import read_tiff
from microtopo.topography import DEFAULT_WINDOWS_PX, SCALE_MAPS, multiscale
from microtopo.viz import multiscale_figure
from tests.conftest import grid_cloud

SPACING = 0.1
SIGMAS = [0.3, 0.6, 1.2, 2.4]


def shaped(x, y):
    return (
        0.2 * x
        - 0.1 * y
        + 0.003 * (x - 10) ** 2
        + 0.02 * np.sin(2 * np.pi * x / 1.6) * np.cos(2 * np.pi * y / 2.2)
    )


@pytest.fixture(scope="module")
def cloud():
    xyz = grid_cloud(250, SPACING, shaped, jitter=0.2)
    return xyz[np.hypot(xyz[:, 0] - 12, xyz[:, 1] - 12) > 2]  # with an occlusion hole


def test_multiscale_at_one_sigma_equals_the_single_scale_maps(cloud):
    single = microtopo.extract(cloud, resolution=SPACING, sigma=1.0)
    ms = multiscale(cloud, resolution=SPACING, sigmas=[1.0])
    assert ms.n_scales == 1 and ms.sigmas == (1.0,)
    for name in SCALE_MAPS:
        assert np.array_equal(getattr(ms, name)[0], getattr(single, name), equal_nan=True)
    one = ms.scale(0)
    assert one.metadata()["sigma"] == single.metadata()["sigma"]
    assert np.array_equal(one.at_points()["valleys"], single.at_points()["valleys"], equal_nan=True)


def test_every_scale_equals_extract_at_that_sigma(cloud):
    ms = multiscale(cloud, resolution=SPACING, sigmas=SIGMAS[::-1])  # sorted in the result
    assert ms.sigmas == tuple(SIGMAS)
    for k, sigma in enumerate(SIGMAS):
        single = microtopo.extract(cloud, resolution=SPACING, sigma=sigma)
        assert ms.gaussian_methods[k] == single.gaussian_method
        for name in SCALE_MAPS:
            assert np.array_equal(getattr(ms, name)[k], getattr(single, name), equal_nan=True)
    # a raster works as the source too
    again = multiscale(ms.raster, sigmas=SIGMAS)
    assert np.array_equal(again.valleys, ms.valleys, equal_nan=True)


def test_the_cascade_agrees_with_direct_filtering(cloud):
    direct = multiscale(cloud, resolution=SPACING, sigmas=SIGMAS)
    cascade = multiscale(cloud, resolution=SPACING, sigmas=SIGMAS, cascade=True)
    assert cascade.cascade and cascade.metadata()["cascade"] is True
    depth = float(np.nanmax(np.abs(direct.depth)))  # the filters' errors scale with the data
    for k in range(len(SIGMAS)):
        for name, tol in (
            ("smoothed", 5e-4 * depth),
            ("topography", 5e-4 * depth),
            ("coverage", 5e-4),
            ("valleys", 0.03),
            ("peaks", 0.03),
        ):
            a, b = getattr(direct, name)[k], getattr(cascade, name)[k]
            both = np.isfinite(a) & np.isfinite(b)
            assert both.sum() > 0.99 * np.isfinite(a).sum()
            # measured: D^ and T within 1.6e-4 of max |D| (1.7e-3 of max |T|), coverage
            # 2.0e-4, Ev and Ep 0.017 (log units); the recursive filter itself is within
            # 7e-4 of max |D| of the exact Gaussian
            assert np.abs(a[both] - b[both]).max() <= tol, (k, name)
    # the first scale is extract's own result in both modes
    assert np.array_equal(direct.valleys[0], cascade.valleys[0], equal_nan=True)


def test_default_scales_and_validation(cloud):
    ms = multiscale(cloud, resolution=SPACING)
    assert ms.windows_px == pytest.approx(DEFAULT_WINDOWS_PX)
    assert ms.sigmas_px == pytest.approx([w / 6 for w in DEFAULT_WINDOWS_PX])
    per_point = ms.at_points()
    assert per_point["topography"].shape == (len(cloud), 4)
    with pytest.raises(InputError, match="distinct"):
        multiscale(cloud, resolution=SPACING, sigmas=[1.0, 1.0])
    with pytest.raises(InputError, match="not both"):
        multiscale(cloud, resolution=SPACING, sigmas=[1.0], windows=[30.0])
    with pytest.raises(InputError, match="half a pixel"):
        multiscale(cloud, resolution=SPACING, sigmas=[0.01, 1.0])
    with pytest.raises(InputError, match="scale index"):
        ms.scale(4)
    # one scale of a stack by name (the per-point field and PNG names)
    assert np.array_equal(ms.map("valleys_s2"), ms.valleys[2], equal_nan=True)
    assert np.array_equal(ms.map("peaks_raw_s1"), np.maximum(-ms.topography[1], 0), equal_nan=True)
    with pytest.raises(InputError, match="only 4 scales"):
        ms.map("valleys_s4")


def test_multiscale_on_a_curved_support():
    rng = np.random.default_rng(0)
    t, x = rng.uniform(-0.6, 0.6, 30_000), rng.uniform(0, 30, 30_000)
    r = 50 + 0.1 * np.sin(2 * np.pi * x / 3.0)
    xyz = np.c_[x, r * np.sin(t), r * np.cos(t)]
    ms = multiscale(xyz, support="cylinder", resolution=0.3, sigmas=[0.9, 1.8])
    assert ms.raster.support.kind == "cylinder"
    single = microtopo.extract(xyz, support="cylinder", resolution=0.3, sigma=1.8)
    assert np.array_equal(ms.topography[1], single.topography, equal_nan=True)


def test_write_multiscale_writes_multi_band_tiffs(cloud, tmp_path):
    src = tmp_path / "scan.ply"
    microtopo.write_points(src, PointCloud(cloud, units="mm"))
    out = tmp_path / "ms"
    assert (
        main(
            [
                "extract",
                str(src),
                "-o",
                str(out),
                "--resolution",
                "0.1",
                "--sigma",
                "0.3,0.6,1.2",
                "--points",
                "--npz",
                "-q",
            ]
        )
        == 0
    )
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scales"] == 3 and meta["sigma"] == [0.3, 0.6, 1.2]
    assert meta["window_px"] == pytest.approx([18.0, 36.0, 72.0])
    valleys, desc = read_tiff(out / "valleys.tif")
    depth, _ = read_tiff(out / "depth.tif")
    assert valleys.shape == (3, *depth.shape) and desc["bands_sigma"] == [0.3, 0.6, 1.2]
    single = microtopo.extract(microtopo.read_points(src), resolution=0.1, sigma=0.6)
    assert np.array_equal(valleys[1], single.valleys, equal_nan=True)
    with np.load(out / "maps.npz") as npz:
        assert npz["topography"].shape == (3, *depth.shape)
        assert list(npz["sigmas"]) == [0.3, 0.6, 1.2]
    pts = microtopo.read_points(out / "points.ply")
    assert {"valleys_s0", "valleys_s2", "peaks_s1", "topography_s2"} <= set(pts.fields)
    # the bands of the stacks are the channels of the multi-scale ETM representation
    with pytest.raises(InputError, match="valleys_s3"):  # three scales written, four needed
        read_representation(out, "etm_ms")
    for name in ("valleys_s0.png", "topography_s2.png", "count.png"):
        assert (out / name).is_file()
    out2 = tmp_path / "ms2"
    assert (
        main(["extract", str(src), "-o", str(out2), "--resolution", "0.1", "--multiscale", "-q"])
        == 0
    )
    assert json.loads((out2 / "metadata.json").read_text())["window_px"] == list(DEFAULT_WINDOWS_PX)


def test_the_multi_scale_overview_figure(cloud, tmp_path):
    src = tmp_path / "scan.ply"
    microtopo.write_points(src, PointCloud(cloud[::4], units="mm"))
    out = tmp_path / "ms"
    argv = ["extract", str(src), "-o", str(out), "--resolution", "0.2", "--sigma", "0.6,1.2,2.4",
            "--figure", "-q"]  # fmt: skip
    assert main(argv) == 0
    with Image.open(out / "overview.png") as img:
        assert img.size[0] > 1000 and img.size[1] > 300
    assert "overview.png" in json.loads((out / "metadata.json").read_text())["files"]
    ms = multiscale(cloud, resolution=0.2, sigmas=[0.6, 1.2, 2.4])
    fig = multiscale_figure(ms)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert len(titles) == 4 and titles[0] == "shaded relief"
    assert [t.split("(W = ")[1] for t in titles[1:]] == ["18 px)", "36 px)", "72 px)"]
