"""Gap filling (``--fill``): exact on planes, never across large holes, data untouched."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtopo import InputError
from microtopo.topography import fill_depth, fill_gaps


def test_an_isolated_gap_on_a_plane_is_filled_exactly() -> None:
    z = np.add.outer(0.3 * np.arange(30.0), -0.7 * np.arange(40.0))
    gaps = z.copy()
    gaps[10, 10] = gaps[20, 31] = gaps[5, 5] = np.nan
    out = fill_gaps(gaps, 3)
    np.testing.assert_allclose(out, z, atol=1e-9)  # symmetric neighbourhoods: exact


def test_large_holes_keep_their_interior_and_straight_edges() -> None:
    z = np.ones((80, 80))
    z[20:60, 25:55] = np.nan
    for r in (1, 2, 5, 12):
        hole = np.isnan(fill_gaps(z, r))
        assert hole[20:60, 25:55].sum() > 0.9 * 1200  # only the corners round off
        # the straight edges, away from the corners (within the radius), stay
        assert hole[20, 25 + r : 55 - r].all() and hole[59, 25 + r : 55 - r].all()
        assert hole[20 + r : 60 - r, 25].all() and hole[20 + r : 60 - r, 54].all()
        assert not hole[:20].any() and not hole[60:].any()  # nothing else is empty


def test_speckle_is_filled_and_the_input_kept() -> None:
    rng = np.random.default_rng(1)
    z = np.add.outer(np.sin(np.arange(200) / 9.0), np.cos(np.arange(300) / 7.0))
    speckled = np.where(rng.random(z.shape) < 0.35, np.nan, z)
    before = speckled.copy()
    out = fill_gaps(speckled, 2)
    np.testing.assert_array_equal(speckled, before)  # not mutated
    assert np.isnan(out).mean() < 0.03
    new = np.isnan(speckled) & ~np.isnan(out)
    err = np.abs(out[new] - z[new])  # a gradient of 0.14 per pixel, values of +-2
    assert float(err.max()) < 0.2 and float(err.mean()) < 0.03


@settings(max_examples=40, deadline=None)
@given(
    st.integers(1, 6),
    st.floats(0.0, 0.9),
    st.integers(0, 2**31 - 1),
)
def test_filled_values_are_local_means(radius: int, empty: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(40, 50))
    z[rng.random(z.shape) < empty] = np.nan
    out = fill_gaps(z, radius)
    have = ~np.isnan(z)
    np.testing.assert_array_equal(out[have], z[have])
    new = ~have & ~np.isnan(out)
    lo, hi = np.nanmin(z) if have.any() else 0, np.nanmax(z) if have.any() else 0
    assert np.all(out[new] >= lo - 1e-9) and np.all(out[new] <= hi + 1e-9)  # convex means


def test_fill_depth_fills_the_topography_with_the_same_pixels() -> None:
    depth = np.add.outer(np.arange(20.0), np.arange(20.0)) * 0.01
    depth[7, 7] = np.nan
    smoothed = np.full_like(depth, 0.05)
    topo = (depth - smoothed).astype(np.float32)
    stack = np.stack([topo, topo])
    filled, t, n = fill_depth(depth, np.stack([smoothed, smoothed]), stack, 2)
    assert n == 1 and filled[7, 7] == pytest.approx(0.14)
    np.testing.assert_allclose(t[:, 7, 7], 0.14 - 0.05, rtol=1e-6)
    assert np.isnan(stack[:, 7, 7]).all()  # inputs kept


@pytest.mark.parametrize("radius", [0, -1, 2.5, True, "3"])
def test_a_bad_radius_is_refused(radius: object) -> None:
    with pytest.raises(InputError, match="fill radius"):
        fill_gaps(np.ones((4, 4)), radius)  # type: ignore[arg-type]
