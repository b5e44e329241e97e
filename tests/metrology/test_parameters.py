"""ISO cutoff and areal parameters on surfaces with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import microtopo
from microtopo.errors import InputError
from microtopo.features import _kernels as feature_kernels
from microtopo.metrology import SIGMA_PER_CUTOFF, areal_parameters, sigma_from_cutoff
from microtopo.raster import height_map_raster


def test_sigma_per_cutoff_gives_half_transmission_at_the_cutoff() -> None:
    assert pytest.approx(0.18739, abs=1e-5) == SIGMA_PER_CUTOFF
    # Gaussian transfer exp(-2 pi^2 sigma^2 / lambda^2) = 1/2 at lambda = lambda_c
    assert math.exp(-2 * math.pi**2 * SIGMA_PER_CUTOFF**2) == pytest.approx(0.5)
    assert sigma_from_cutoff("0.8mm", "um") == pytest.approx(800 * SIGMA_PER_CUTOFF)
    with pytest.raises(InputError, match="unit"):
        sigma_from_cutoff("0.8mm", None)


@pytest.mark.parametrize("method", ["recursive", "exact"])
def test_a_wave_at_the_cutoff_keeps_half_its_amplitude(method: str) -> None:
    x = np.arange(600) * 1.0
    z = np.tile(np.sin(2 * np.pi * x / 60.0), (400, 1))
    maps = microtopo.extract(
        microtopo.HeightMap(z, pixel_size=1.0), cutoff=60.0, gaussian_method=method
    )
    core = maps.sl_surface[150:250, 150:450]
    amplitude = np.sqrt(2) * core.std()
    assert amplitude == pytest.approx(0.5, abs=0.002)


def test_sinusoid_parameters() -> None:
    x = np.arange(480) * 0.25
    z = np.tile(0.3 * np.sin(2 * np.pi * x / 12.0), (200, 1))  # whole periods
    p = areal_parameters(z, pixel_size=0.25)
    assert p["Sq"] == pytest.approx(0.3 / math.sqrt(2), rel=1e-9)
    assert p["Sa"] == pytest.approx(2 * 0.3 / math.pi, rel=2e-3)
    assert p["Ssk"] == pytest.approx(0.0, abs=1e-9)
    assert p["Sku"] == pytest.approx(1.5, rel=1e-6)
    assert p["Sz"] == pytest.approx(0.6, rel=1e-3)
    assert p["Sdq"] == pytest.approx(0.3 * 2 * math.pi / 12 / math.sqrt(2), rel=2e-3)
    # ACF of a wave along x: cos(2 pi t / 12) = 0.2 at t = 12 acos(0.2) / (2 pi)
    assert p["Sal"] == pytest.approx(12 * math.acos(0.2) / (2 * math.pi), rel=0.02)
    assert math.isnan(p["Str"])  # no decay along the lay


def test_sdr_of_a_tilted_plane_and_isotropic_noise() -> None:
    x = np.mgrid[0:50, 0:60][1] * 0.5
    p = areal_parameters(0.2 * x, pixel_size=0.5)
    assert p["Sdr"] == pytest.approx((math.sqrt(1 + 0.04) - 1) * 100, rel=1e-9)
    noise = np.random.default_rng(1).standard_normal((256, 256))
    from scipy.ndimage import gaussian_filter

    q = areal_parameters(gaussian_filter(noise, 4.0), pixel_size=1.0)
    assert 0.8 < q["Str"] <= 1.0  # isotropic


def test_holes_are_left_out() -> None:
    rng = np.random.default_rng(2)
    z = rng.standard_normal((80, 90))
    holed = z.copy()
    holed[rng.random(z.shape) < 0.2] = np.nan
    p = areal_parameters(holed, pixel_size=1.0)
    v = holed[np.isfinite(holed)]
    v = v - v.mean()
    assert p["Sq"] == pytest.approx(np.sqrt(np.mean(v**2)), rel=1e-12)
    assert p["Sa"] == pytest.approx(np.mean(np.abs(v)), rel=1e-12)
    assert p["n_measured"] == v.size


def test_block_feature_and_whole_surface_share_the_height_kernel() -> None:
    t = np.random.default_rng(3).standard_normal((32, 32))
    block = np.empty((1, 7))
    feature_kernels.areal_parameters(t, np.array([[0, 0]]), 32, block)
    whole = areal_parameters(-t, pixel_size=1.0)  # the block feature reads depths
    names = ["Sa", "Sq", "Ssk", "Sku", "Sp", "Sv", "Sz"]
    np.testing.assert_allclose(block[0], [whole[k] for k in names], rtol=1e-12)


def test_height_map_raster_levels_a_tilt_and_keeps_the_grid() -> None:
    y, x = np.mgrid[0:30, 0:40] * 0.1
    relief = 0.01 * np.cos(x * 5) * np.cos(y * 4)
    z = 5.0 + 0.3 * x - 0.2 * y[::-1] + relief  # row 0 at the top
    z[3:6, 7:9] = np.nan
    raster, level = height_map_raster(microtopo.HeightMap(z, pixel_size=0.1))
    assert raster.grid.shape == z.shape and raster.count.sum() == np.isfinite(z).sum()
    assert level["dz_dx"] == pytest.approx(0.3, abs=2e-3)
    assert level["dz_dy"] == pytest.approx(-0.2, abs=2e-3)  # y grows up the image
    assert np.nanstd(raster.depth) < 0.012
    world = raster.pixel_to_world(0, 0)
    assert world[:2].tolist() == pytest.approx([0.05, 2.95])
