"""Block features: known answers, NaN handling, cross-checks with scikit-image."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.fft import dct, dctn

from microtopo import GridSpec, InputError
from microtopo.features import (
    AREAL_PARAMETERS,
    GHS,
    GLCM,
    GLCM_PROPERTIES,
    HOG,
    LBP,
    SF,
    SIFT,
    Representation,
    block_features,
)
from microtopo.features._spectral import area_resampling_matrix, dct_matrix

RES = 0.1


def rep_of(values, name="depth", *, data=None, labels=None, channel=None):
    """A one-channel representation on a 0.1-unit grid."""
    values = np.asarray(values, dtype=float)
    grid = GridSpec(0.0, values.shape[0] * RES, RES, *values.shape)
    return Representation(name, {channel or name: values}, grid, data=data, labels=labels)


def one_block(values, feature, **kw):
    """Features of the single block covering a square map."""
    rep = rep_of(values, kw.pop("name", "depth"))
    bf = block_features(rep, feature=feature, block=values.shape[0] * RES, **kw)
    assert len(bf) == 1
    return bf.X[0]


# ---------------------------------------------------------------- DCT, GHS, SF


def test_dct_matrix_is_scipys_orthonormal_dct2():
    x = np.random.default_rng(0).standard_normal((7, 7))
    m = dct_matrix(7)
    assert np.allclose(m @ x @ m.T, dctn(x, type=2, norm="ortho"))
    assert np.allclose(m @ m.T, np.eye(7))


def test_sf_of_a_constant_block_has_only_the_dc_term():
    sf = one_block(np.full((32, 32), 2.5), SF())
    assert sf[0] == pytest.approx(32 * 2.5)  # C[0, 0] = size x mean
    assert np.abs(sf[1:]).max() < 1e-12


def test_sf_equals_the_top_left_of_the_2d_dct_and_resamples_other_sizes():
    x = np.random.default_rng(1).standard_normal((32, 32))
    assert np.allclose(one_block(x, SF()), dctn(x, norm="ortho")[:8, :8].ravel())
    # a 48 px block is area-resampled to 32 px first: a constant stays a pure DC term
    sf = one_block(np.full((48, 48), 1.0), SF(size=32))
    assert sf[0] == pytest.approx(32.0) and np.abs(sf[1:]).max() < 1e-12
    a = area_resampling_matrix(32, 48)
    assert np.allclose(a.sum(axis=1), 1.0) and np.allclose(a.sum(axis=0), 32 / 48)


def test_ghs_is_the_dct_of_the_fixed_range_histogram():
    x = np.random.default_rng(2).uniform(0, 10, (32, 32))
    ghs = one_block(x, GHS(bins=64), value_range=(0.0, 10.0))
    h = np.histogram(x, bins=64, range=(0, 10))[0] / x.size
    assert np.allclose(ghs, dct(h, norm="ortho")[:30])
    assert ghs[0] == pytest.approx(1 / np.sqrt(64))  # the DC of a normalised histogram


def test_ghs_ignores_pixel_order_sf_does_not():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal((32, 32)), axis=1)  # spatially structured
    shuffled = rng.permutation(x.ravel()).reshape(x.shape)
    vr = (float(x.min()), float(x.max()))
    ghs = one_block(x, "ghs", value_range=vr)
    assert np.allclose(ghs, one_block(shuffled, "ghs", value_range=vr))
    assert not np.allclose(one_block(x, "sf"), one_block(shuffled, "sf"))


def test_ghs_bins_values_outside_the_range_into_the_end_bins():
    x = np.full((16, 16), 100.0)
    ghs = one_block(x, GHS(bins=32), value_range=(0.0, 1.0))
    h = np.zeros(32)
    h[-1] = 1.0
    assert np.allclose(ghs, dct(h, norm="ortho")[:30])


def test_ghs_uses_only_the_finite_pixels():
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 1, (32, 32))
    holed = x.copy()
    holed[:6] = np.nan  # 19 % missing: the block is still kept
    rep = rep_of(holed, data=np.isfinite(holed))
    bf = block_features(rep, feature=GHS(bins=40), block=3.2, value_range=(0, 1))
    h = np.histogram(x[6:], bins=40, range=(0, 1))[0] / x[6:].size
    assert np.allclose(bf.X[0], dct(h, norm="ortho")[:30])


# ---------------------------------------------------------------- LBP


def test_lbp_histograms_sum_to_one_and_match_scikit_image_inside_the_map():
    from skimage.feature import local_binary_pattern

    img = np.random.default_rng(5).integers(0, 20, (64, 64))
    rep = rep_of(img)
    for lbp in (LBP(), LBP(points=16, radius=2.0)):
        bf = block_features(rep, feature=lbp, block=1.6, stride=0.8)
        assert np.allclose(bf.X.sum(axis=1), 1.0)
        codes = local_binary_pattern(img, lbp.points, lbp.radius, method="uniform").astype(int)
        margin = int(np.ceil(lbp.radius))
        for (r, c), h in zip(bf.origins_px, bf.X, strict=True):
            if r >= margin and c >= margin and r + 16 + margin <= 64 and c + 16 + margin <= 64:
                ref = np.bincount(codes[r : r + 16, c : c + 16].ravel(), minlength=lbp.points + 2)
                assert np.allclose(h, ref / 256)


def test_lbp_of_a_constant_block_is_all_ones_code():
    h = one_block(np.full((16, 16), 3.0), "lbp")
    assert h[8] == 1.0  # every neighbour >= the centre: the uniform pattern with 8 ones


def test_lbp_counts_only_pixels_with_a_value():
    x = np.random.default_rng(6).standard_normal((32, 32))
    x[10:14, 10:14] = np.nan
    rep = rep_of(x, data=np.isfinite(x))
    h = block_features(rep, feature="lbp", block=3.2).X[0]
    assert np.isfinite(h).all() and h.sum() == pytest.approx(1.0)


# ---------------------------------------------------------------- GLCM


def test_glcm_of_a_constant_block_is_degenerate_as_documented():
    g = one_block(np.full((16, 16), 0.3), GLCM(), value_range=(0.0, 1.0))
    per_prop = g.reshape(len(GLCM_PROPERTIES), -1)
    expected = {
        "contrast": 0,
        "dissimilarity": 0,
        "homogeneity": 1,
        "energy": 1,
        "correlation": 1,
        "ASM": 1,
    }
    for name, row in zip(GLCM_PROPERTIES, per_prop, strict=True):
        assert np.allclose(row, expected[name]), name


def test_glcm_matches_scikit_image():
    from skimage.feature import graycomatrix, graycoprops

    img = np.random.default_rng(7).integers(0, 16, (32, 32))
    g = one_block(img.astype(float), GLCM(levels=16), value_range=(0.0, 16.0))
    p = graycomatrix(
        img.astype(np.uint8),
        [1, 2, 4],
        np.radians([0, 45, 90, 135]),
        levels=16,
        symmetric=True,
        normed=True,
    )
    ref = np.concatenate([graycoprops(p, prop).T.ravel() for prop in GLCM_PROPERTIES])
    assert np.allclose(g, ref)
    avg = one_block(img.astype(float), GLCM(average_angles=True), value_range=(0.0, 16.0))
    assert np.allclose(avg, g.reshape(6, 4, 3).mean(axis=1).ravel())


def test_glcm_skips_pairs_with_a_missing_pixel():
    img = np.zeros((16, 16))
    img[:, 1::2] = np.nan  # every horizontal neighbour pair has a missing pixel
    rep = rep_of(img, data=np.ones(img.shape, bool))
    g = (
        block_features(
            rep, feature=GLCM(distances=(1,), angles=(0.0, 90.0)), block=1.6, value_range=(0.0, 1.0)
        )
        .X[0]
        .reshape(6, 2)
    )
    assert np.isnan(g[:, 0]).all()  # no valid pair at 0°: NaN, not zero
    assert np.allclose(g[[0, 1, 2, 3, 4, 5], 1], [0, 0, 1, 1, 1, 1])


# ---------------------------------------------------------------- HOG, SIFT


def test_hog_is_scikit_images_on_the_block():
    from skimage.feature import hog

    img = np.random.default_rng(8).standard_normal((34, 34))
    ref = hog(img[1:33, 1:33], orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2))
    assert np.allclose(one_block(img, HOG()), ref)  # 34 // 4 = 8 px cells, centred


def test_sift_is_unit_length_and_zero_without_gradient():
    img = np.random.default_rng(9).standard_normal((64, 64))
    bf = block_features(rep_of(img), feature="sift", block=3.2)
    assert bf.X.shape == (4, 128)
    assert np.allclose(np.linalg.norm(bf.X, axis=1), 1.0)
    assert np.all(one_block(np.full((32, 32), 1.0), "sift") == 0.0)


def test_sift_responds_to_the_gradient_direction():
    y, x = np.mgrid[0:32, 0:32].astype(float)
    right = one_block(x, SIFT(smoothing=1.0)).reshape(4, 4, 8)  # increases to the right
    up = one_block(-y, SIFT(smoothing=1.0)).reshape(4, 4, 8)  # increases up the image
    assert right.sum(axis=(0, 1)).argmax() == 0  # 0 rad
    assert up.sum(axis=(0, 1)).argmax() == 2  # pi/2


def test_sift_agrees_with_opencv_at_opencvs_smoothing():
    pytest.importorskip("cv2")
    from scipy import ndimage

    img = ndimage.gaussian_filter(np.random.default_rng(10).standard_normal((192, 192)), 3)
    img = (img - img.min()) / (img.max() - img.min()) * 255
    rep = rep_of(img)
    ours = block_features(rep, feature=SIFT(smoothing=1.6), block=4.8).X
    cv = block_features(rep, feature=SIFT(backend="opencv"), block=4.8, value_range=(0, 255)).X
    cos = (ours * cv).sum(axis=1) / np.linalg.norm(cv, axis=1)
    # the map's border is handled differently (block mean vs OpenCV's reflection)
    assert cos.mean() > 0.98 and cos.min() > 0.95
    interior = [5, 6, 9, 10]  # the 2 x 2 blocks away from the border
    assert cos[interior].mean() > 0.995


# ---------------------------------------------------------------- ISO 25178


@pytest.mark.parametrize("amplitude", [0.05, 1.0])
def test_areal_sa_sq_of_a_sinusoid(amplitude):
    n = 128
    x = (np.arange(n) + 0.5) / n  # one whole period across the block, 128 samples
    t = amplitude * np.sin(2 * np.pi * x)[None, :] * np.ones((n, 1))
    sa, sq, ssk, sku, sp, sv, sz = one_block(t, "areal", name="topography")
    assert sa == pytest.approx(2 * amplitude / np.pi, rel=2e-4)  # sampling: 1e-4
    assert sq == pytest.approx(amplitude / np.sqrt(2), rel=1e-9)
    assert ssk == pytest.approx(0.0, abs=1e-9)
    assert sku == pytest.approx(1.5, rel=1e-9)
    assert sp == pytest.approx(amplitude, rel=5e-4) and sv == pytest.approx(amplitude, rel=5e-4)
    assert sz == pytest.approx(sp + sv)


def test_areal_heights_point_up_a_valley_is_a_pit():
    t = np.zeros((32, 32))
    t[16, 16] = 1.0  # T > 0: one deep valley pixel
    p = dict(zip(AREAL_PARAMETERS, one_block(t, "areal", name="topography"), strict=True))
    assert p["Sv"] > p["Sp"] and p["Ssk"] < 0


def test_areal_needs_heights():
    with pytest.raises(InputError, match="topography"):
        one_block(np.zeros((16, 16)), "areal", name="dgm")


def test_areal_of_a_flat_block_has_undefined_shape_parameters():
    p = one_block(np.zeros((16, 16)), "areal", name="topography")
    assert np.allclose(p[[0, 1, 4, 5, 6]], 0.0) and np.isnan(p[2:4]).all()


# ---------------------------------------------------------------- holes, never zeros


@pytest.mark.parametrize("feature", ["lbp", "sift", "hog", "glcm", "ghs", "sf"])
def test_blocks_with_holes_give_finite_features_and_inputs_are_untouched(feature):
    rng = np.random.default_rng(11)
    x = rng.standard_normal((48, 48))
    x[rng.random(x.shape) < 0.2] = np.nan  # scattered empty pixels
    x[5:12, 30:40] = np.nan  # and a hole
    before = x.copy()
    rep = rep_of(x, data=np.isfinite(x))
    bf = block_features(rep, feature=feature, block=1.6, value_range=(-3, 3))
    assert len(bf) == 9 and np.isfinite(bf.X).all()
    assert np.array_equal(np.isnan(x), np.isnan(before))
    assert np.array_equal(x[np.isfinite(x)], before[np.isfinite(before)])


def test_filled_pixels_do_not_fake_a_texture():
    # a plane with a fifth of its pixels missing: SF sees the plane, not salt-and-pepper
    y, x = np.mgrid[0:32, 0:32].astype(float)
    plane = 0.1 * x + 0.05 * y
    holed = plane.copy()
    holed[np.random.default_rng(12).random(plane.shape) < 0.2] = np.nan
    full = one_block(plane, "sf")
    rep = rep_of(holed, data=np.isfinite(holed))
    got = block_features(rep, feature="sf", block=3.2).X[0]
    err = np.abs(got - full)[1:].max() / np.abs(full[1:]).max()
    assert err < 0.02  # measured 0.0012; filling with the block mean alone gives 0.21
