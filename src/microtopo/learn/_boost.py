"""RUSBoost without early termination: microtopo's default classifier.

**Why not imbalanced-learn's ``RUSBoostClassifier`` as it is.** RUSBoost (Seiffert et al.
2010) is AdaBoost whose weak learner, in every round, is trained on a random undersampling
(RUS) of the majority class to the size of the minority class. imbalanced-learn's version
measures each learner's weighted error on the *full, imbalanced* training set and ends
the ensemble as soon as that error reaches ``1 - 1/K`` (0.5 for two classes) -- which a
learner trained on a balanced sample reaches easily: it calls many majority blocks
engraved, and after the first reweighting those blocks hold half the weight. On the
default synthetic data set (10 spatial folds, 8 methods) its default stumps kept **1-6 of
50** rounds, and depth-3 trees at learning rate 0.1 kept 1-17; when the very first round
fails it raises "BaseClassifier in AdaBoostClassifier ensemble is worse than random".

**What this one does** (the decision; :class:`RUSBoost`):

- every round undersamples each class to the size of the smallest one, without
  replacement, fits a depth-``max_depth`` decision tree on it with the current weights of
  the drawn samples, and measures its weighted error on the full training set (SAMME:
  ``alpha = learning_rate * (ln((1 - err) / err) + ln(K - 1))``; misclassified samples'
  weights are multiplied by ``exp(alpha)``);
- **no early termination**: a round whose error reaches ``1 - 1/K`` is discarded and the
  weights are reset to their start -- the remedy of Bauer & Kohavi (1999) for AdaBoost
  with resampling -- and boosting goes on; a perfect round (error 0) ends it, as in
  AdaBoost, because the weights would not change any more;
- ``weights="balanced"`` (the default) starts from class-balanced weights (each class
  holds the same total weight) and keeps each class's current total weight in the
  undersample (the drawn samples of a class are scaled up), so the learner is trained on
  an unbiased sample of the very distribution its error is measured on; its error then
  exceeds 0.5 only when it is worse than chance, and resets are rare (49-50 of 50 rounds
  kept on the default data set). ``weights="uniform"`` is the textbook RUSBoost (uniform
  start weights, the drawn samples' weights renormalised together) with the reset rule:
  it discards 10-25 of 50 rounds there;
- depth-3 trees and learning rate 0.5 by default: stumps are too weak for 10-650
  features (below), deeper trees cost more for no significant gain;
- ``predict_proba`` is the weighted vote share, ``sum(alpha_t [h_t(x) = k]) / sum(alpha_t)``
  -- not a calibrated probability; ``predict`` is its argmax (0.5 for two classes), which is
  SAMME's decision.

**Measured** (``benchmarks/bench_evaluate.py --compare``; default data set, 4 surfaces,
12.3 M points; 10 spatial folds on the 3 training surfaces; the mean over 8 methods --
ETM GHS+SF, GHS, SF, LBP; depth LBP, GLCM; DGM GLCM; colour GLCM -- of their mean f1;
p: Fisher's randomisation test on the 80 paired fold scores against the default):

=================================  =======  ==========  =============================
classifier                         mean f1  estimators  vs default
=================================  =======  ==========  =============================
this RUSBoost (depth 3, lr 0.5)    0.415    49-50       --
  ``weights="uniform"``            0.426    25-40       +0.011, p = 0.14
  depth 1 (stumps)                 0.395    49-50       -0.020, p = 0.003
  depth 5                          0.423    50          +0.007, p = 0.09; 1.5x the time
imbalanced-learn, stumps, lr 1     0.382    1-6         -0.033, p = 0.0002
imbalanced-learn, depth 3, lr 0.1  0.416    1-17        +0.001, p = 0.88
gradient boosting, balanced        0.444    100 iter.   +0.029, p = 0.0006; 4-5x the time
=================================  =======  ==========  =============================

``n_estimators_`` is the number of learners in the ensemble, ``n_resets_`` the number of
discarded rounds; the evaluation reports both for every result. If no round beats chance
(labels unrelated to the features), the ensemble is the single learner of smallest error
and a warning is logged.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.tree import DecisionTreeClassifier
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_array, check_is_fitted, check_X_y

from ..errors import InputError

log = logging.getLogger("microtopo")

__all__ = ["RUSBoost"]

_WEIGHTS = ("balanced", "uniform")


class RUSBoost(ClassifierMixin, BaseEstimator):
    """RUSBoost with class-balanced weights and no early termination (see the module).

    Parameters
    ----------
    estimator : classifier, optional
        The weak learner; it must accept ``sample_weight``. Default: a
        ``DecisionTreeClassifier(max_depth=max_depth)``.
    n_estimators : int
        Boosting rounds.
    learning_rate : float
        Shrinks every learner's weight ``alpha`` (> 0).
    max_depth : int
        Depth of the default trees (ignored with ``estimator``).
    weights : {"balanced", "uniform"}
        Start weights and how the undersample is weighted (see the module docstring).
    random_state : int, RandomState or None
        Seeds the undersampling and the trees.

    Attributes
    ----------
    classes_ : ndarray of shape (K,)
    estimators_ : list of fitted learners
    estimator_weights_ : ndarray of shape (n_estimators_,)
        alpha of every learner.
    estimator_errors_ : ndarray of shape (n_estimators_,)
        Weighted training error of every kept learner.
    n_estimators_ : int
        Learners kept.
    n_resets_ : int
        Rounds discarded (error >= 1 - 1/K) and followed by a weight reset.
    n_features_in_ : int

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(600, 4))
    >>> y = (X[:, 0] + 0.5 * rng.normal(size=600) > 1.2).astype(int)   # 13 % positive
    >>> clf = RUSBoost(n_estimators=20, random_state=0).fit(X, y)
    >>> clf.n_estimators_ + clf.n_resets_       # every round kept, or discarded and reset
    20
    >>> bool((clf.predict(X) == y).mean() > 0.85)
    True
    """

    def __init__(
        self,
        estimator: Any = None,
        *,
        n_estimators: int = 50,
        learning_rate: float = 0.5,
        max_depth: int = 3,
        weights: str = "balanced",
        random_state: Any = None,
    ) -> None:
        self.estimator = estimator
        self.n_estimators = n_estimators
        self.learning_rate = learning_rate
        self.max_depth = max_depth
        self.weights = weights
        self.random_state = random_state

    def _check_params(self) -> None:
        def bad(name: str, want: str) -> InputError:
            return InputError(f"RUSBoost {name} must be {want}, got {getattr(self, name)!r}")

        n = self.n_estimators
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise bad("n_estimators", "an integer >= 1")
        lr = self.learning_rate
        if (
            isinstance(lr, bool)
            or not isinstance(lr, int | float)
            or not (math.isfinite(lr) and lr > 0)
        ):
            raise bad("learning_rate", "a finite number > 0")
        d = self.max_depth
        if isinstance(d, bool) or not isinstance(d, int | np.integer) or d < 1:
            raise bad("max_depth", "an integer >= 1")
        if self.weights not in _WEIGHTS:
            raise bad("weights", " or ".join(repr(w) for w in _WEIGHTS))

    def fit(self, X: ArrayLike, y: ArrayLike, sample_weight: ArrayLike | None = None) -> RUSBoost:
        """Fit the ensemble; returns ``self``.

        ``sample_weight`` (optional) multiplies the start weights.
        """
        self._check_params()
        Xa, ya = check_X_y(X, y, dtype=np.float64)
        check_classification_targets(ya)
        classes, yi = np.unique(ya, return_inverse=True)
        k = len(classes)
        if k < 2:
            raise InputError(
                f"RUSBoost needs at least two classes in the training labels, got 1 class "
                f"({classes.tolist()})"
            )
        rng = check_random_state(self.random_state)
        n = len(yi)
        counts = np.bincount(yi, minlength=k)
        members = [np.flatnonzero(yi == c) for c in range(k)]
        n_draw = int(counts.min())
        start = 1.0 / (k * counts[yi]) if self.weights == "balanced" else np.full(n, 1.0 / n)
        if sample_weight is not None:
            sw = np.asarray(sample_weight, dtype=np.float64)
            if sw.shape != (n,) or not (np.isfinite(sw).all() and (sw >= 0).all()):
                raise InputError("sample_weight must be one finite weight >= 0 per sample")
            if not sw.sum() > 0:
                raise InputError("sample_weight is zero for every sample; give positive weights")
            start = start * sw
        start = start / start.sum()
        base = (
            DecisionTreeClassifier(max_depth=int(self.max_depth))
            if self.estimator is None
            else self.estimator
        )
        chance = 1.0 - 1.0 / k
        w = start.copy()
        estimators: list[Any] = []
        alphas: list[float] = []
        errors: list[float] = []
        resets = 0
        fallback: tuple[float, Any] | None = None
        for _ in range(int(self.n_estimators)):
            drawn = [rng.choice(m, size=n_draw, replace=False) for m in members]
            idx = np.concatenate(drawn)
            dw = w[idx].copy()
            if self.weights == "balanced":
                start_at = 0
                for c, d in enumerate(drawn):
                    part = slice(start_at, start_at + d.size)
                    total = dw[part].sum()
                    if total > 0:
                        dw[part] *= w[members[c]].sum() / total
                    start_at += d.size
            if dw.sum() <= 0:
                dw = np.ones_like(dw)
            dw /= dw.sum()
            learner = clone(base)
            if "random_state" in learner.get_params():
                learner.set_params(random_state=int(rng.randint(np.iinfo(np.int32).max)))
            learner.fit(Xa[idx], yi[idx], sample_weight=dw)
            miss = learner.predict(Xa) != yi
            err = float(np.sum(w[miss]) / np.sum(w))
            if err >= chance:
                if fallback is None or err < fallback[0]:
                    fallback = (err, learner)
                resets += 1
                w = start.copy()
                continue
            if err <= 0.0:
                clipped = 0.5 / n
                alphas.append(
                    float(self.learning_rate)
                    * (math.log((1 - clipped) / clipped) + math.log(k - 1))
                )
                estimators.append(learner)
                errors.append(0.0)
                break
            alpha = float(self.learning_rate) * (math.log((1.0 - err) / err) + math.log(k - 1))
            estimators.append(learner)
            alphas.append(alpha)
            errors.append(err)
            w = w * np.exp(alpha * miss)
            w /= w.sum()
        if not estimators:
            assert fallback is not None
            log.warning(
                "RUSBoost: no round beat chance (best weighted error %.3f >= %.3f); the "
                "ensemble is that single learner: the features do not separate the classes",
                fallback[0],
                chance,
            )
            estimators, alphas, errors = [fallback[1]], [1.0], [fallback[0]]
        self.classes_ = classes
        self.estimators_ = estimators
        self.estimator_weights_ = np.asarray(alphas, dtype=np.float64)
        self.estimator_errors_ = np.asarray(errors, dtype=np.float64)
        self.n_estimators_ = len(estimators)
        self.n_resets_ = resets
        self.n_features_in_ = Xa.shape[1]
        return self

    def _votes(self, X: ArrayLike) -> NDArray[np.float64]:
        check_is_fitted(self, "estimators_")
        Xa = check_array(X, dtype=np.float64)
        if Xa.shape[1] != self.n_features_in_:
            raise InputError(
                f"X has {Xa.shape[1]} features, but RUSBoost is expecting "
                f"{self.n_features_in_} features as input"
            )
        k = len(self.classes_)
        votes = np.zeros((Xa.shape[0], k))
        rows = np.arange(Xa.shape[0])
        for learner, alpha in zip(self.estimators_, self.estimator_weights_, strict=True):
            votes[rows, learner.predict(Xa).astype(np.int64)] += alpha
        return votes / float(self.estimator_weights_.sum())

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Weighted vote share of every class, shape (n, K) (rows sum to 1)."""
        return self._votes(X)

    def decision_function(self, X: ArrayLike) -> NDArray[np.float64]:
        """For two classes, the vote share of ``classes_[1]`` minus 0.5; else the shares."""
        votes = self._votes(X)
        return votes[:, 1] - 0.5 if votes.shape[1] == 2 else votes

    def predict(self, X: ArrayLike) -> NDArray[Any]:
        """The class with the largest weighted vote (ties: the first class)."""
        votes = self._votes(X)
        return np.asarray(self.classes_[np.argmax(votes, axis=1)])
