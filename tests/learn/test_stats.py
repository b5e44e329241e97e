"""Significance tests: agreement with scipy and with exact enumeration, degenerate inputs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats

from microtopo.errors import InputError
from microtopo.learn import compare_paired, paired_t_test, randomization_test


def enumerate_sign_flips(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided p of the paired sign-flip test by listing all 2**n assignments."""
    d = a - b
    observed = abs(d.mean())
    count = 0
    for signs in itertools.product((1.0, -1.0), repeat=d.size):
        if abs((np.asarray(signs) * d).mean()) >= observed - 1e-12:
            count += 1
    return count / 2**d.size


@pytest.fixture
def scores() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    a = rng.uniform(0.5, 0.8, 10)
    return a, a - rng.normal(0.03, 0.04, 10)


def test_randomization_is_exact_for_ten_folds_and_matches_enumeration(scores) -> None:
    a, b = scores
    r = randomization_test(a, b)
    assert r.exact and r.n_resamples == 1024 and r.n == 10
    assert r.pvalue == pytest.approx(enumerate_sign_flips(a, b), abs=1e-12)
    assert r.statistic == pytest.approx(np.mean(a - b))


def test_randomization_matches_scipy_recipe(scores) -> None:
    a, b = scores
    ref = stats.permutation_test(
        (a, b),
        lambda x, y, axis: np.mean(x - y, axis=axis),
        permutation_type="samples",
        vectorized=True,
        n_resamples=9999,
        alternative="two-sided",
        rng=np.random.default_rng(0),
    )
    assert randomization_test(a, b).pvalue == pytest.approx(ref.pvalue, abs=1e-12)
    for alt in ("greater", "less"):
        one = stats.permutation_test(
            (a, b),
            lambda x, y, axis: np.mean(x - y, axis=axis),
            permutation_type="samples",
            vectorized=True,
            alternative=alt,
        )
        assert randomization_test(a, b, alternative=alt).pvalue == pytest.approx(one.pvalue)


def test_randomization_samples_when_enumeration_is_too_large() -> None:
    rng = np.random.default_rng(5)
    a = rng.uniform(0.4, 0.7, 15)
    b = a - rng.normal(0.01, 0.05, 15)
    r = randomization_test(a, b, n_resamples=9999, seed=1)
    assert not r.exact and r.n_resamples == 9999
    exact = enumerate_sign_flips(a, b)  # 32768 assignments
    assert r.pvalue == pytest.approx(exact, abs=0.02)  # Monte Carlo error ~ 0.005
    assert randomization_test(a, b, n_resamples=9999, seed=1).pvalue == r.pvalue  # seeded


def test_all_differences_of_one_sign_give_the_smallest_p() -> None:
    r = randomization_test([0.9] * 10, [0.8] * 10)
    assert r.pvalue == pytest.approx(2 / 1024)


def test_t_test_agrees_with_scipy(scores) -> None:
    a, b = scores
    ref = stats.ttest_rel(a, b)
    r = paired_t_test(a, b)
    assert r.statistic == pytest.approx(ref.statistic) and r.pvalue == pytest.approx(ref.pvalue)
    one = stats.ttest_1samp(a - b, 0.0)
    assert r.pvalue == pytest.approx(one.pvalue)
    g = paired_t_test(a, b, alternative="greater")
    assert g.pvalue == pytest.approx(stats.ttest_rel(a, b, alternative="greater").pvalue)


def test_t_test_known_value() -> None:
    # differences 0.1, 0.07, 0.13, 0.05: mean 0.0875, sd 0.035, t = 0.0875 / (0.035 / 2) = 5.0
    r = paired_t_test([0.7, 0.72, 0.74, 0.71], [0.6, 0.65, 0.61, 0.66])
    assert r.statistic == pytest.approx(5.0, rel=1e-9)
    assert r.pvalue == pytest.approx(2 * stats.t.sf(5.0, 3))


def test_degenerate_differences() -> None:
    same = paired_t_test([0.5, 0.6, 0.7], [0.5, 0.6, 0.7])
    assert same.pvalue == 1.0 and np.isnan(same.statistic)
    assert randomization_test([0.5, 0.6, 0.7], [0.5, 0.6, 0.7]).pvalue == 1.0
    shifted = paired_t_test([0.6, 0.7, 0.8], [0.5, 0.6, 0.7])
    assert shifted.pvalue == 0.0 and shifted.statistic == np.inf
    assert paired_t_test([0.6, 0.7, 0.8], [0.5, 0.6, 0.7], alternative="less").pvalue == 1.0


def test_compare_paired_reports_both_at_alpha(scores) -> None:
    a, b = scores
    c = compare_paired(a, b)
    assert c.mean_difference == pytest.approx(np.mean(a - b))
    assert c.significant_randomization == (c.randomization.pvalue < 0.05)
    assert c.significant_t == (c.t.pvalue < 0.05)
    row = c.to_dict()
    assert row["randomization_exact"] and row["n_pairs"] == 10 and row["alpha"] == 0.05
    loose = compare_paired(a, b, alpha=0.5)
    assert loose.significant_t or loose.t.pvalue >= 0.5


@pytest.mark.parametrize(
    ("a", "b"),
    [([0.1, 0.2], [0.1]), ([0.1], [0.2]), ([0.1, np.nan], [0.2, 0.3]), ([[0.1]], [[0.2]])],
)
def test_bad_inputs_are_refused(a, b) -> None:
    with pytest.raises(InputError):
        randomization_test(a, b)
    with pytest.raises(InputError):
        paired_t_test(a, b)


def test_bad_options_are_refused(scores) -> None:
    a, b = scores
    with pytest.raises(InputError, match="alternative"):
        randomization_test(a, b, alternative="both")
    with pytest.raises(InputError, match="n_resamples"):
        randomization_test(a, b, n_resamples=0)
    with pytest.raises(InputError, match="alpha"):
        compare_paired(a, b, alpha=1.5)
