"""Block grid, labels, centres, skipping, options, representations, stacking."""

from __future__ import annotations

import numpy as np
import pytest

import microtopo
from microtopo import GridSpec, InputError, PointCloud
from microtopo.features import (
    DEFAULT_BLOCK_MM,
    GLCM,
    MULTISCALE_FACTORS,
    Representation,
    block_features,
    block_grid,
    depth_gradient,
    representation,
    stack_block_features,
    value_ranges,
)
from tests.conftest import grid_cloud

RES = 0.1


def make_rep(shape=(60, 80), *, labels=None, data=None, seed=0, name="depth", units=None):
    values = np.random.default_rng(seed).standard_normal(shape)
    grid = GridSpec(12.3, -4.0, RES, *shape)
    return Representation(name, {name: values}, grid, data=data, labels=labels, units=units)


def test_block_grid_in_cloud_units():
    g = block_grid(GridSpec(0.0, 0.0, 0.1, rows=60, cols=80), block=1.5, stride=1.0)
    assert g.size == 15 and g.stride == 10
    assert len(g) == 5 * 7  # rows 0..45 step 10 -> 5, cols 0..65 -> 7
    assert g.origins.max(axis=0).tolist() == [40, 60]


def test_block_labels_and_centres_round_trip_to_pixels():
    shape = (60, 80)
    rng = np.random.default_rng(1)
    labels = rng.integers(-1, 2, shape).astype(np.int16)
    labels[:, :40] = np.where(labels[:, :40] >= 0, 1, -1)  # left half engraved
    rep = make_rep(shape, labels=labels)
    bf = block_features(rep, feature="sf", block=1.3, stride=0.7)  # 13 px (odd), 7 px
    grid = rep.grid
    assert len(bf) == bf.n_blocks > 20
    rows, cols = grid.pixel_of(bf.centres[:, 0], bf.centres[:, 1])
    assert np.array_equal(rows, bf.origins_px[:, 0] + 6)  # the middle pixel of 13
    assert np.array_equal(cols, bf.origins_px[:, 1] + 6)
    assert np.allclose(bf.centres_px, bf.origins_px + 6.5)
    for i, (r, c) in enumerate(bf.origins_px):
        patch = labels[r : r + 13, c : c + 13]
        counts = np.bincount(patch[patch >= 0], minlength=2)
        assert bf.labels[i] == np.argmax(counts)  # majority, ties to the smaller label
        assert bf.purity[i] == pytest.approx(counts.max() / counts.sum())
    painted = bf.to_pixels(bf.labels.astype(float))
    assert painted.shape == shape
    assert np.all(painted[:, :36][np.isfinite(painted[:, :36])] == 1.0)


def test_unlabelled_blocks_get_minus_one():
    labels = np.full((40, 40), -1, np.int16)
    labels[:20, :20] = 0
    bf = block_features(make_rep((40, 40), labels=labels), feature="ghs", block=2.0)
    assert bf.labels.tolist() == [0, -1, -1, -1]
    assert np.isnan(bf.purity[1:]).all() and bf.purity[0] == 1.0


def test_a_hole_heavy_block_is_skipped_and_counted():
    data = np.ones((40, 40), bool)
    data[0:20, 20:40] = np.random.default_rng(2).random((20, 20)) < 0.3  # 70 % empty
    bf = block_features(make_rep((40, 40), data=data), feature="ghs", block=2.0)
    assert bf.n_blocks == 4 and bf.n_skipped == 1 and len(bf) == 3
    assert [0, 20] not in bf.origins_px.tolist()
    assert np.all(bf.valid_fraction == 1.0)
    loose = block_features(make_rep((40, 40), data=data), feature="ghs", block=2.0, min_valid=0.2)
    assert loose.n_skipped == 0 and loose.valid_fraction.min() < 0.5


def test_bad_options_raise_input_errors_that_say_what_to_do():
    rep = make_rep()
    cases = [
        (dict(feature="fourier"), "unknown feature"),
        (dict(feature="ghs+ghs"), "twice"),
        (dict(block=0.3), "at least 8 pixels"),
        (dict(block=7.0), "larger|only 60 x 80"),
        (dict(block=-1.0), "> 0"),
        (dict(stride=0.0), "stride"),
        (dict(stride=-2.0), "stride"),
        (dict(min_valid=1.5), "min_valid"),
        (dict(feature="ghs", value_range=(3.0, 1.0)), "lo < hi"),
        (dict(feature="ghs", value_range={"other": (0, 1)}), "no entry"),
        (dict(representation="etm"), "already the representation"),
        (dict(feature=GLCM(distances=(1, 8)), block=0.8), "distance"),
    ]
    for kwargs, message in cases:
        with pytest.raises(InputError, match=message):
            block_features(rep, **{"block": 2.0, **kwargs})
    with pytest.raises(InputError, match="unknown representation"):
        representation(_small_maps(), "normals")
    with pytest.raises(InputError, match="TopographyMaps"):
        block_features(np.zeros((10, 3)))


def test_default_block_follows_the_units():
    rep_mm = make_rep((80, 80), units="mm")
    assert block_features(rep_mm, feature="sf").block == DEFAULT_BLOCK_MM
    grid_m = GridSpec(0.0, 0.0, 1e-4, 80, 80)
    rep_m = Representation("depth", {"depth": np.zeros((80, 80))}, grid_m, units="m")
    bf = block_features(rep_m, feature="sf")
    assert bf.block == pytest.approx(DEFAULT_BLOCK_MM / 1000) and bf.block_px[0] == 30


def test_depth_gradient_is_hole_aware():
    y, x = np.mgrid[0:20, 0:30].astype(float)
    d = 0.3 * x * RES + 0.4 * y * RES  # slope 0.3 along u, 0.4 down the rows: |grad| 0.5
    d[5, 5] = np.nan
    d[10, 9:12] = np.nan  # (10, 10) has neither horizontal neighbour... nor itself
    d[15, 14] = np.nan  # (15, 15): one-sided along the row
    g = depth_gradient(d, RES)
    assert np.isnan(g[5, 5]) and np.isnan(g[10, 10])
    finite = np.isfinite(g)
    assert np.allclose(g[finite], 0.5)
    assert finite.sum() == d.size - 5


def _small_cloud():
    xyz = grid_cloud(90, 0.1, lambda x, y: 0.02 * np.sin(4 * x) * np.cos(3 * y), jitter=0.3)
    rng = np.random.default_rng(3)
    return PointCloud(
        xyz,
        rgb=rng.integers(0, 256, (len(xyz), 3)),
        labels=(xyz[:, 0] > 4.5).astype(int),
        units="mm",
    )


def _small_maps(**kw):
    return microtopo.extract(_small_cloud(), resolution=0.1, sigma=0.6, **kw)


def test_every_representation_of_an_extraction():
    maps = _small_maps()
    etm = representation(maps, "etm")
    assert etm.channel_names == ("valleys", "peaks")
    assert np.array_equal(etm.channels["valleys"], maps.valleys.astype(float), equal_nan=True)
    assert np.array_equal(etm.data_mask, maps.count > 0)
    grey = representation(maps, "color").channels["grey"]
    rgb = maps.raster.rgb.astype(float)
    expected = 0.2125 * rgb[..., 0] + 0.7154 * rgb[..., 1] + 0.0721 * rgb[..., 2]
    ok = maps.count > 0
    assert np.allclose(grey[ok], expected[ok]) and np.isnan(grey[~ok]).all()
    dgm = representation(maps, "dgm").channels["dgm"]
    assert np.array_equal(dgm, depth_gradient(maps.depth, maps.resolution), equal_nan=True)
    bfs = {}
    for name in ("color", "depth", "dgm", "etm", "etm_valleys", "etm_peaks", "topography"):
        bfs[name] = block_features(maps, representation=name, feature="ghs", block=1.5)
        assert np.isfinite(bfs[name].X).all()
    # the same blocks for every representation; ETM concatenates its two channels
    assert all(np.array_equal(b.origins_px, bfs["etm"].origins_px) for b in bfs.values())
    assert np.allclose(bfs["etm"].X, np.c_[bfs["etm_valleys"].X, bfs["etm_peaks"].X])
    assert set(bfs["etm"].labels.tolist()) == {0, 1}


def test_the_multi_scale_etm_representation():
    maps = _small_maps()
    ms = representation(maps, "etm_ms")
    k = len(MULTISCALE_FACTORS)
    assert ms.channel_names == tuple(
        [f"valleys_s{i}" for i in range(k)] + [f"peaks_s{i}" for i in range(k)]
    )
    # the scale of factor 1 is the extraction's own ETM, bit for bit
    one = MULTISCALE_FACTORS.index(1.0)
    etm = representation(maps, "etm")
    for ch in ("valleys", "peaks"):
        assert np.array_equal(ms.channels[f"{ch}_s{one}"], etm.channels[ch], equal_nan=True)
    # the finest scale is extract's at that sigma (same raster: same grid and points)
    fine = microtopo.extract(_small_cloud(), resolution=0.1, sigma=0.6 * MULTISCALE_FACTORS[0])
    assert np.array_equal(ms.channels["valleys_s0"], fine.valleys.astype(float), equal_nan=True)
    assert not np.array_equal(ms.channels["valleys_s0"], etm.channels["valleys"], equal_nan=True)
    bf_ms = block_features(ms, feature="ghs+sf", block=1.5)
    bf = block_features(etm, feature="ghs+sf", block=1.5)
    assert bf_ms.X.shape == (bf.X.shape[0], k * bf.X.shape[1])
    assert np.array_equal(bf_ms.origins_px, bf.origins_px)


def test_colour_needs_colours():
    xyz = grid_cloud(40, 0.1)
    maps = microtopo.extract(xyz, resolution=0.1, sigma=0.6)
    with pytest.raises(InputError, match="colours"):
        representation(maps, "color")


def test_value_ranges_are_pooled_and_stacking_checks_them():
    a = make_rep(seed=4)
    b = Representation("depth", {"depth": a.channels["depth"] + 5.0}, a.grid)
    ra = value_ranges([a], percentiles=(0, 100))["depth"]
    both = value_ranges([a, b], percentiles=(0, 100))["depth"]
    assert both[0] == ra[0] and both[1] == pytest.approx(ra[1] + 5.0)
    own = [block_features(r, feature="ghs", block=2.0, group=i) for i, r in enumerate((a, b))]
    with pytest.raises(InputError, match="value_ranges"):
        stack_block_features(own)
    fixed = [
        block_features(r, feature="ghs", block=2.0, group=i, value_range={"depth": both})
        for i, r in enumerate((a, b))
    ]
    st = stack_block_features(fixed)
    assert len(st) == len(fixed[0]) + len(fixed[1])
    assert sorted(st.grids) == [0, 1] and st.value_range == {"depth": both}
    with pytest.raises(InputError, match="group"):
        st.to_pixels(np.zeros(len(st)))
    assert st.to_pixels(np.ones(len(st)), group=1).shape == a.shape


def test_save_writes_arrays_and_metadata(tmp_path):
    import json

    bf = block_features(make_rep(), feature="ghs+sf", block=2.0, value_range=(-3, 3))
    path = bf.save(tmp_path / "f.npz")
    with np.load(path) as z:
        assert np.array_equal(z["X"], bf.X) and np.array_equal(z["groups"], bf.groups)
        meta = json.loads(str(z["metadata"]))
    assert meta["feature"] == "ghs+sf" and meta["n_features"] == 94
    assert meta["params"]["features"]["ghs"] == {"bins": 64, "coefficients": 30}
