"""The hillshade against the closed form on planes, with true pixel sizes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from microtopo.viz import MULTIDIRECTIONAL, hillshade


def _lambert(gx: float, gy: float, azimuth: float, altitude: float) -> float:
    """cos(angle) between the normal of z = gx x + gy y (x east, y north) and the light."""
    n = np.array([-gx, -gy, 1.0]) / math.sqrt(1 + gx * gx + gy * gy)
    az, alt = math.radians(azimuth), math.radians(altitude)
    light = np.array([math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)])
    return max(0.0, float(n @ light))


@pytest.mark.parametrize("gx,gy", [(0.0, 0.0), (0.5, 0.0), (0.0, -0.3), (0.8, 0.4), (-2.0, 1.0)])
@pytest.mark.parametrize("resolution", [1.0, 0.05])
def test_a_plane_has_the_closed_form_shade(gx: float, gy: float, resolution: float) -> None:
    rows, cols = np.mgrid[0:9, 0:9]
    x, y = cols * resolution, -rows * resolution  # row 0 at the top: north
    height = gx * x + gy * y
    for az in (315.0, 90.0, 200.0):
        got = hillshade(height, resolution, azimuths=(az,), altitude=40.0)
        assert got[4, 4] == pytest.approx(_lambert(gx, gy, az, 40.0), abs=1e-5)
    # the four lights weighted by the squared gradient component along each
    lights = [_lambert(gx, gy, az, 45.0) for az in MULTIDIRECTIONAL]
    weights = [
        (math.sin(math.radians(a)) * gx + math.cos(math.radians(a)) * gy) ** 2
        for a in MULTIDIRECTIONAL
    ]
    want = (
        math.sin(math.radians(45.0))
        if sum(weights) == 0
        else float(np.dot(weights, lights) / sum(weights))
    )
    assert hillshade(height, resolution)[4, 4] == pytest.approx(want, abs=1e-5)


def test_empty_pixels_stay_empty_without_punching_holes() -> None:
    height = np.tile(np.arange(10.0), (10, 1))
    height[5, 5] = np.nan
    shade = hillshade(height, 1.0)
    assert np.isnan(shade[5, 5]) and np.isfinite(np.delete(shade.ravel(), 55)).all()
