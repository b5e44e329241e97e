"""The per-pixel filter bank: analytic answers, band invariance, refusals."""

from __future__ import annotations

import numpy as np
import pytest

import microtopo
from microtopo.errors import InputError
from microtopo.features.pixels import (
    SCALE_FEATURES,
    check_scales,
    iter_pixel_features,
    pixel_feature_names,
    pixel_features,
)
from tests.conftest import grid_cloud

RES = 0.1


def _col(name: str, n_scales: int) -> int:
    return pixel_feature_names(n_scales).index(name)


def _waves(amplitude: float = 0.05, wavelength: float = 2.0, side: int = 200, seed: int = 0):
    k = 2 * np.pi / wavelength
    xyz = grid_cloud(side, RES, lambda x, y: amplitude * np.sin(k * x), seed=seed)
    # large sigma: T keeps almost all of the waves
    return microtopo.extract(xyz, resolution=RES, sigma=3.0), k


@pytest.mark.parametrize("sigma", [0.15, 0.5])  # 1.5 px: the full grid; 5 px: a pyramid level
def test_hessian_of_sinusoidal_waves_matches_the_analytic_curvature(sigma: float) -> None:
    maps, k = _waves()
    X = pixel_features(maps, scales=[sigma]).reshape(*maps.grid.shape, -1)
    inner = X[40:-40, 40:-40]
    t = inner[..., _col("t", 1)]
    # depth = -height; T and its local mean follow -A sin(kx) attenuated by both Gaussians
    gain = np.exp(-0.5 * (k * sigma) ** 2) * (1 - np.exp(-0.5 * (k * 3.0) ** 2))
    mean_t = t - inner[..., _col("t_0", 1)]
    amp = 0.05 * gain
    assert np.percentile(np.abs(mean_t), 99.5) == pytest.approx(amp, rel=0.05)
    # curvature of the local mean along x: k^2 * amplitude (times sigma^2), none along y
    curv = np.maximum(np.abs(inner[..., _col("hmax_0", 1)]), np.abs(inner[..., _col("hmin_0", 1)]))
    expected = amp * k**2 * sigma**2
    assert np.percentile(curv, 99.5) == pytest.approx(expected, rel=0.1)
    small = np.minimum(np.abs(inner[..., _col("hmax_0", 1)]), np.abs(inner[..., _col("hmin_0", 1)]))
    assert np.percentile(small, 99) < 0.05 * expected
    grad = inner[..., _col("grad_0", 1)]
    assert np.percentile(grad, 99.5) == pytest.approx(amp * k * sigma, rel=0.1)


def test_a_plane_has_no_relief_features() -> None:
    xyz = grid_cloud(80, RES, lambda x, y: 0.2 * x - 0.1 * y, jitter=0.2)
    maps = microtopo.extract(xyz, resolution=RES, sigma=0.8)
    X = pixel_features(maps, scales=[0.1, 0.4])
    names = pixel_feature_names(2)
    inner = X.reshape(*maps.grid.shape, -1)[15:-15, 15:-15]
    for f in ("t_0", "t_1", "std_0", "std_1", "hmax_1", "hmin_1"):
        assert np.nanmax(np.abs(inner[..., names.index(f)])) < 1e-3, f
    # valleys and peaks sit at the log floor
    assert np.nanmax(inner[..., names.index("ev_1")]) < np.log(maps.log_floor) + 3


def test_bands_give_the_whole_map_result() -> None:
    rng = np.random.default_rng(1)
    xyz = grid_cloud(150, RES, lambda x, y: 0.03 * np.sin(3 * x) * np.cos(2 * y), jitter=0.3)
    xyz[:, 2] += rng.normal(0, 0.002, len(xyz))
    maps = microtopo.extract(xyz, resolution=RES, sigma=1.0)
    scales = [0.1, 0.3, 0.8]
    whole = pixel_features(maps, scales=scales)
    bands = [X.copy() for *_, X in iter_pixel_features(maps, scales=scales, band_bytes=2**20)]
    assert len(bands) > 3
    banded = np.concatenate(bands)
    scale = np.nanpercentile(np.abs(whole), 99, axis=0)
    assert np.array_equal(np.isnan(whole), np.isnan(banded))
    assert np.nanmax(np.abs(whole - banded) / scale) < 1e-4


def test_selected_pixels_and_names() -> None:
    maps, _ = _waves(side=60)
    X = pixel_features(maps, scales=[0.1, 0.2, 0.4])
    idx = np.array([5, 3000, 17, 3599])
    assert np.array_equal(pixel_features(maps, scales=[0.4, 0.1, 0.2], pixels=idx), X[idx],
                          equal_nan=True)  # fmt: skip
    assert X.shape[1] == 2 + 3 * len(SCALE_FEATURES) == len(pixel_feature_names(3))
    assert X.dtype == np.float32


def test_refusals() -> None:
    maps, _ = _waves(side=30)
    with pytest.raises(InputError, match="finite lengths > 0"):
        check_scales([0.1, -1.0])
    with pytest.raises(InputError, match="differ"):
        check_scales([0.1, 0.1])
    with pytest.raises(InputError, match="colours"):
        pixel_features(maps, scales=[0.1], colour=True)
    with pytest.raises(InputError, match="pixel indices"):
        pixel_features(maps, scales=[0.1], pixels=[10**9])


def test_relative_features_do_not_depend_on_the_depth_of_the_relief() -> None:
    xyz = grid_cloud(100, RES, lambda x, y: 0.05 * np.sin(3 * x) * np.cos(2 * y), jitter=0.2)
    deeper = xyz * np.array([1.0, 1.0, 3.0])
    a, b = (microtopo.extract(c, resolution=RES, sigma=1.0) for c in (xyz, deeper))
    Xa = pixel_features(a, scales=[0.1, 0.4], relative=True)
    Xb = pixel_features(b, scales=[0.1, 0.4], relative=True)
    names = pixel_feature_names(2)
    linear = [i for i, n in enumerate(names) if n != "dgm" and n[:2] not in ("ev", "ep")]
    scale = np.nanmax(np.abs(Xa[:, linear]))
    assert np.nanmax(np.abs(Xa[:, linear] - Xb[:, linear])) < 2e-3 * scale
    logs = [i for i, n in enumerate(names) if n[:2] in ("ev", "ep")]  # equal above the floor
    assert np.nanmedian(np.abs(Xa[:, logs] - Xb[:, logs])) < 1e-3
    absolute = pixel_features(b, scales=[0.1, 0.4])
    t = names.index("t_1")
    assert np.nanmax(np.abs(absolute[:, t])) > 2 * np.nanmax(
        np.abs(pixel_features(a, scales=[0.1, 0.4])[:, t])
    )


def test_features_of_the_mirrored_relief_are_mirrored_exactly() -> None:
    """Valleys and peaks, both eigenvalues: a model sees raised relief as it sees engraved."""
    import dataclasses

    xyz = grid_cloud(90, RES, lambda x, y: 0.03 * np.sin(3 * x) * np.cos(2 * y), jitter=0.3)
    maps = microtopo.extract(xyz, resolution=RES, sigma=1.0)
    raster = dataclasses.replace(maps.raster, depth=-maps.raster.depth)
    mirrored = dataclasses.replace(
        maps, topography=-maps.topography, smoothed=-maps.smoothed, raster=raster
    )
    scales = [0.1, 0.6]  # 1 px on the full grid, 6 px on a pyramid level
    a, b = pixel_features(maps, scales=scales), pixel_features(mirrored, scales=scales)
    names = pixel_feature_names(2)
    for k in range(2):
        for f, g, sign in (("t", "t", -1), ("std", "std", 1), ("ev", "ep", 1),
                           ("hmax", "hmin", -1), ("grad", "grad", 1)):  # fmt: skip
            assert np.array_equal(
                a[:, names.index(f"{f}_{k}")], sign * b[:, names.index(f"{g}_{k}")], equal_nan=True
            ), (f, k)


@pytest.mark.parametrize("sigma_px", [2.0, 6.0, 16.0])
def test_pyramid_scales_have_the_scale_s_variance(sigma_px: float) -> None:
    from microtopo.features.pixels import pyramid_level, smooth_maps

    img = np.zeros((257, 257), np.float32)
    img[128, 128] = 1.0
    (out,) = next(smooth_maps([img], [sigma_px]))
    assert out.sum() == pytest.approx(1.0, abs=1e-3)
    r = np.arange(257) - 128.0
    var = float((out.sum(axis=0) * r**2).sum() / out.sum())
    assert pyramid_level(sigma_px)[0] == (1 if sigma_px < 4 else 2 ** int(np.log2(sigma_px / 2)))
    assert np.sqrt(var) == pytest.approx(sigma_px, rel=0.05)
