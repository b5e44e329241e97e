import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from microtopo import InputError, masked_gaussian
from microtopo.topography import gaussian

#: Documented deviation of the recursive filter from the exact Gaussian (fraction of the peak).
RECURSIVE_TOLERANCE = 1.5e-3


def exact(image, sigma):
    return ndimage.gaussian_filter(image, sigma, mode="constant", cval=0.0, truncate=10.0)


@pytest.mark.parametrize("sigma", [1.0, 2.0, 3.0, 5.0, 10.33, 25.0])
def test_recursive_matches_the_exact_gaussian_on_an_impulse(sigma):
    size = int(16 * sigma) | 1
    img = np.zeros((size, size))
    img[size // 2, size // 2] = 1.0
    ref = exact(img, sigma)
    out = gaussian(img, sigma, method="recursive")
    assert np.abs(out - ref).max() <= RECURSIVE_TOLERANCE * ref.max()
    assert out.sum() == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("sigma", [3.0, 10.0])
def test_recursive_matches_the_exact_gaussian_on_noise_with_borders(sigma):
    img = np.random.default_rng(0).standard_normal((120, 170))
    ref = exact(img, sigma)
    out = gaussian(img, sigma, method="recursive")
    assert np.abs(out - ref).max() <= RECURSIVE_TOLERANCE * np.abs(img).max()


def test_exact_method_is_scipy():
    img = np.random.default_rng(1).standard_normal((50, 60))
    ref = ndimage.gaussian_filter(img, 2.5, mode="constant", truncate=4.0)
    assert np.allclose(gaussian(img, 2.5, method="exact"), ref)


def test_auto_picks_exact_for_small_sigma():
    img = np.random.default_rng(1).standard_normal((30, 30))
    assert np.array_equal(gaussian(img, 1.0), gaussian(img, 1.0, method="exact"))
    assert np.array_equal(gaussian(img, 5.0), gaussian(img, 5.0, method="recursive"))


def test_nan_counts_as_zero():
    img = np.ones((20, 20))
    img[5, 5] = np.nan
    filled = img.copy()
    filled[5, 5] = 0.0
    assert np.allclose(gaussian(img, 4.0), gaussian(filled, 4.0))


@pytest.mark.parametrize("method", ["recursive", "exact"])
def test_masked_gaussian_is_unbiased_by_holes_and_borders(method):
    img = np.full((80, 90), 3.5)
    img[20:40, 30:60] = np.nan
    img[:, :5] = np.nan
    out = masked_gaussian(img, 6.0, method=method)
    assert np.allclose(out[np.isfinite(img)], 3.5, rtol=1e-9)


def test_masked_gaussian_reproduces_a_linear_ramp_inside():
    yy, xx = np.mgrid[0:100, 0:100].astype(float)
    img = 0.3 * xx - 0.2 * yy
    out = masked_gaussian(img, 5.0)
    inner = (slice(30, 70), slice(30, 70))
    assert np.allclose(out[inner], img[inner], atol=1e-3)


def test_bad_arguments():
    with pytest.raises(InputError, match="sigma"):
        gaussian(np.zeros((5, 5)), 0.0)
    with pytest.raises(InputError, match="2D"):
        gaussian(np.zeros(5), 1.0)
    with pytest.raises(InputError, match="method"):
        gaussian(np.zeros((5, 5)), 1.0, method="fft")  # type: ignore[arg-type]


def test_input_not_mutated():
    img = np.random.default_rng(2).standard_normal((40, 40))
    img[3, 3] = np.nan
    before = img.copy()
    masked_gaussian(img, 4.0)
    gaussian(img, 4.0)
    assert np.array_equal(img, before, equal_nan=True)


@settings(max_examples=25, deadline=None)
@given(
    rows=st.integers(1, 40),
    cols=st.integers(1, 40),
    sigma=st.floats(3.0, 20.0),
    seed=st.integers(0, 2**16),
)
def test_recursive_is_linear_and_bounded(rows, cols, sigma, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal((2, rows, cols))
    ga, gb, gab = (gaussian(x, sigma, method="recursive") for x in (a, b, 2 * a - b))
    assert np.allclose(gab, 2 * ga - gb, atol=1e-9)
    assert np.abs(ga).max() <= np.abs(a).max() * (1 + 1e-2)


@settings(max_examples=20, deadline=None)
@given(cols=st.integers(1, 20_000), bands=st.integers(1, 16))
def test_column_blocks_cover_the_columns_in_equal_shares(cols, bands):
    from microtopo.topography._kernels import _COL_WIDTH, col_blocks

    width, blocks = col_blocks(cols, bands)
    assert 1 <= width <= _COL_WIDTH
    assert (blocks - 1) * width < cols <= blocks * width
    if cols >= bands * bands:  # a multiple of the bands: equal work per band
        assert blocks % bands == 0


@pytest.mark.parametrize("width", [1, 7, 64, 300])
def test_the_column_block_width_does_not_change_the_result(width):
    from microtopo.topography import _kernels
    from microtopo.topography._gaussian import iir_coefficients

    rng = np.random.default_rng(5)
    src = rng.standard_normal((50, 300)).astype(np.float32)
    coef = iir_coefficients(4.0)
    ref, out = np.empty_like(src), np.empty_like(src)
    _kernels.iir_cols(src, ref, coef, 300, 0, 1)
    _kernels.iir_cols(src, out, coef, width, 0, -(-300 // width))
    assert np.array_equal(out, ref)


@pytest.mark.parametrize("rows", [1, 15, 16, 17, 37])
def test_rows_filtered_in_blocks_equal_each_row_alone(rows):
    from microtopo.topography import _kernels
    from microtopo.topography._gaussian import iir_coefficients

    rng = np.random.default_rng(rows)
    src = rng.standard_normal((rows, 60)).astype(np.float32)
    src[0, 3] = np.nan
    coef = iir_coefficients(4.0)
    out = np.empty_like(src)
    _kernels.iir_rows(src, out, coef, _kernels.POSITIVE, 0, _kernels.row_blocks(rows))
    for r in range(rows):
        alone = np.empty((1, 60), dtype=np.float32)
        _kernels.iir_rows(src[r : r + 1], alone, coef, _kernels.POSITIVE, 0, 1)
        assert np.array_equal(out[r], alone[0])
