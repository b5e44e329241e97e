"""Significance tests between two methods on paired fold scores.

Both tests compare the scores ``a[i]`` and ``b[i]`` of two methods on the same fold ``i``
(the folds are materialised once and shared by every method, see :mod:`microtopo.learn.cv`),
as the ICIP 2015 paper does, at ``alpha = 0.05``:

- **Fisher's randomisation test** (paired, sign-flip): under the null hypothesis the two
  scores of a fold are exchangeable, so each difference ``a[i] - b[i]`` is as likely to
  have either sign. The statistic is the mean difference; the p-value is the share of the
  ``2**n`` sign assignments whose mean is at least as extreme. It is
  ``scipy.stats.permutation_test((a, b), mean(x - y), permutation_type="samples")``, which
  enumerates all ``2**n`` assignments (an *exact* test) when ``2**n <= n_resamples``
  (n <= 13 for the default 9999: 10 folds give 1024) and otherwise draws ``n_resamples``
  random ones (seeded).
- **Student's paired t-test**: ``scipy.stats.ttest_rel(a, b)``, t with ``n - 1`` degrees of
  freedom on the differences.

Degenerate inputs, decided here rather than left to NaN: when every difference is the
same value ``d`` (to a relative 1e-12), the t statistic is undefined (zero spread); its
p-value is 1 when ``d == 0`` (no difference at all) and 0 otherwise (a constant, non-zero
difference on every fold). The randomisation test needs no special case.

**Caveat.** Cross-validation fold scores are not independent (the training sets
overlap), so both tests are optimistic; they are what the paper reports.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "DEFAULT_ALPHA",
    "PairedComparison",
    "TestResult",
    "compare_paired",
    "paired_t_test",
    "randomization_test",
]

#: Significance level of the paper.
DEFAULT_ALPHA = 0.05
#: Default number of random sign assignments when the exact test is too large.
DEFAULT_RESAMPLES = 9999

Alternative = Literal["two-sided", "greater", "less"]
_ALTERNATIVES = ("two-sided", "greater", "less")


@dataclass(frozen=True)
class TestResult:
    """The outcome of one test.

    Attributes
    ----------
    statistic : float
        Mean difference (randomisation test) or t (t-test).
    pvalue : float
    test : str
        ``"randomization"`` or ``"t"``.
    n : int
        Number of pairs.
    exact : bool
        The randomisation test enumerated every sign assignment (always False for t).
    n_resamples : int
        Sign assignments evaluated (``2**n`` when exact; 0 for t).
    """

    __test__ = False  # not a pytest test class

    statistic: float
    pvalue: float
    test: str
    n: int
    exact: bool = False
    n_resamples: int = 0


def _pairs(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.ndim != 1 or x.shape != y.shape:
        raise InputError(
            f"paired tests need two 1D score arrays of equal length (one score per fold), got "
            f"shapes {x.shape} and {y.shape}"
        )
    if x.size < 2:
        raise InputError(f"paired tests need at least 2 pairs of scores, got {x.size}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InputError(
            "fold scores must be finite; a NaN score usually means a fold without the minority "
            "class (use fewer folds or larger spatial tiles)"
        )
    return x, y


def _alternative(alternative: str) -> Alternative:
    if alternative not in _ALTERNATIVES:
        raise InputError(
            f"alternative must be one of {', '.join(_ALTERNATIVES)}, got {alternative!r}"
        )
    return alternative  # type: ignore[return-value]


def _mean_difference(x: NDArray[np.float64], y: NDArray[np.float64], axis: int) -> Any:
    return np.mean(x - y, axis=axis)


def randomization_test(
    a: ArrayLike,
    b: ArrayLike,
    *,
    n_resamples: int = DEFAULT_RESAMPLES,
    alternative: str = "two-sided",
    seed: int = 0,
) -> TestResult:
    """Fisher's paired randomisation (sign-flip) test of the mean difference ``a - b``.

    Parameters
    ----------
    a, b : array-like of shape (n,)
        Paired scores (e.g. the f1 of two methods on the same n folds).
    n_resamples : int
        Random sign assignments when ``2**n`` is larger; otherwise the test is exact.
    alternative : {"two-sided", "greater", "less"}
        ``"greater"``: a's mean exceeds b's.
    seed : int
        Seed of the random assignments (unused when exact).

    Returns
    -------
    TestResult

    Examples
    --------
    All ten differences positive: only 2 of the 1024 sign assignments (all +, all -) are
    as extreme, so the exact two-sided p-value is 2/1024.

    >>> r = randomization_test([0.9] * 10, [0.8] * 10)
    >>> r.pvalue, r.exact, r.n_resamples
    (0.001953125, True, 1024)
    """
    from scipy import stats

    x, y = _pairs(a, b)
    alt = _alternative(alternative)
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, int | np.integer):
        raise InputError(f"n_resamples must be an integer >= 1, got {n_resamples!r}")
    if n_resamples < 1:
        raise InputError(f"n_resamples must be an integer >= 1, got {n_resamples!r}")
    res = stats.permutation_test(
        (x, y),
        _mean_difference,
        permutation_type="samples",
        vectorized=True,
        n_resamples=int(n_resamples),
        alternative=alt,
        rng=np.random.default_rng(seed),
    )
    exact = 2**x.size <= n_resamples
    count = int(res.null_distribution.size)
    return TestResult(
        statistic=float(res.statistic),
        pvalue=float(res.pvalue),
        test="randomization",
        n=int(x.size),
        exact=exact,
        n_resamples=count,
    )


def paired_t_test(a: ArrayLike, b: ArrayLike, *, alternative: str = "two-sided") -> TestResult:
    """Student's paired t-test of ``a - b`` (``scipy.stats.ttest_rel``).

    Parameters
    ----------
    a, b : array-like of shape (n,)
        Paired scores.
    alternative : {"two-sided", "greater", "less"}

    Returns
    -------
    TestResult
        With a constant difference on every pair (zero spread) t is ``+-inf`` and p is 0,
        or t is NaN and p is 1 when the difference is zero (see the module docstring).

    Examples
    --------
    >>> r = paired_t_test([0.70, 0.72, 0.74, 0.71], [0.60, 0.65, 0.61, 0.66])
    >>> round(r.statistic, 3), round(r.pvalue, 4)
    (5.0, 0.0154)
    """
    from scipy import stats

    x, y = _pairs(a, b)
    alt = _alternative(alternative)
    d = x - y
    scale = max(1.0, float(np.max(np.abs(d))))
    if float(np.ptp(d)) <= 1e-12 * scale:  # one difference on every pair (up to rounding)
        if abs(float(np.mean(d))) <= 1e-12 * scale:
            return TestResult(statistic=math.nan, pvalue=1.0, test="t", n=int(x.size))
        t = math.copysign(math.inf, float(np.mean(d)))
        p = 0.0 if alt == "two-sided" or (alt == "greater") == (t > 0) else 1.0
        return TestResult(statistic=t, pvalue=p, test="t", n=int(x.size))
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # precision loss on nearly equal scores
        res = stats.ttest_rel(x, y, alternative=alt)
    return TestResult(
        statistic=float(res.statistic), pvalue=float(res.pvalue), test="t", n=int(x.size)
    )


@dataclass(frozen=True)
class PairedComparison:
    """Both tests of method ``a`` against method ``b`` on paired scores.

    Attributes
    ----------
    mean_a, mean_b, mean_difference : float
    randomization, t : TestResult
    alpha : float
    """

    mean_a: float
    mean_b: float
    mean_difference: float
    randomization: TestResult
    t: TestResult
    alpha: float = DEFAULT_ALPHA

    @property
    def significant_randomization(self) -> bool:
        """The randomisation test rejects equality at ``alpha``."""
        return self.randomization.pvalue < self.alpha

    @property
    def significant_t(self) -> bool:
        """The t-test rejects equality at ``alpha``."""
        return self.t.pvalue < self.alpha

    def to_dict(self) -> dict[str, Any]:
        """Flat JSON/CSV-ready fields."""
        return {
            "mean_a": self.mean_a,
            "mean_b": self.mean_b,
            "mean_difference": self.mean_difference,
            "randomization_p": self.randomization.pvalue,
            "randomization_exact": self.randomization.exact,
            "randomization_resamples": self.randomization.n_resamples,
            "t_statistic": self.t.statistic,
            "t_p": self.t.pvalue,
            "alpha": self.alpha,
            "significant_randomization": self.significant_randomization,
            "significant_t": self.significant_t,
            "n_pairs": self.t.n,
        }


def compare_paired(
    a: ArrayLike,
    b: ArrayLike,
    *,
    alpha: float = DEFAULT_ALPHA,
    n_resamples: int = DEFAULT_RESAMPLES,
    alternative: str = "two-sided",
    seed: int = 0,
) -> PairedComparison:
    """Fisher's randomisation test and the paired t-test of ``a`` against ``b``.

    Examples
    --------
    >>> c = compare_paired([0.9, 0.8, 0.85, 0.9, 0.95], [0.7, 0.75, 0.7, 0.8, 0.7])
    >>> c.significant_randomization, c.significant_t, round(c.mean_difference, 3)
    (False, True, 0.15)

    Five pairs allow only 32 sign assignments, so the smallest two-sided p-value of the
    randomisation test is 2/32 = 0.0625: it cannot reach 0.05 with fewer than 6 folds.
    """
    if not (isinstance(alpha, float | int) and 0.0 < float(alpha) < 1.0):
        raise InputError(f"alpha must be a number between 0 and 1, got {alpha!r}")
    x, y = _pairs(a, b)
    return PairedComparison(
        mean_a=float(x.mean()),
        mean_b=float(y.mean()),
        mean_difference=float((x - y).mean()),
        randomization=randomization_test(
            x, y, n_resamples=n_resamples, alternative=alternative, seed=seed
        ),
        t=paired_t_test(x, y, alternative=alternative),
        alpha=float(alpha),
    )
