"""Classifier pipelines by name, or around any scikit-learn classifier.

Every classifier runs inside a scikit-learn ``Pipeline``: ``SimpleImputer`` (median; a
feature may be NaN, e.g. the skewness of a perfectly flat block) -> ``StandardScaler``
(harmless for trees, needed by linear models and SVMs a user may plug in) -> the
classifier. Names (:data:`CLASSIFIERS`):

``rusboost`` (default)
    :class:`~microtopo.learn.RUSBoost`: RUSBoost of depth-3 trees, learning rate 0.5, 50
    rounds, class-balanced weights, no early termination (the decision and its reasons
    are in :mod:`microtopo.learn._boost` and ``DESIGN.md``).
``imblearn-rusboost``
    imbalanced-learn's ``RUSBoostClassifier`` with depth-3 trees and learning rate 0.1
    (its default stumps keep 1-6 of 50 rounds on the synthetic data set; this setting
    still stops early, after 1-17: its ``estimators_`` say how many it kept).
``hgb``
    scikit-learn's ``HistGradientBoostingClassifier(class_weight="balanced")``: the strong
    alternative (gradient boosting with class weights; 100 iterations, no early stopping
    below 10 000 samples). On the synthetic data set its mean f1 over 8 methods is 0.029
    higher than the default's (0.444 against 0.415; ETM GHS+SF 0.534 against 0.461), at
    4-5 times the fitting time: the whole grid would not fit the 20-minute budget on two
    cores, so it is not the default (see :mod:`microtopo.learn._boost` for the table).
``balanced-rf``
    imbalanced-learn's ``BalancedRandomForestClassifier`` (each tree on a balanced
    bootstrap), 200 trees.

Any other scikit-learn classifier (an instance) is accepted as it is, and a ``Pipeline``
too (then it is used unchanged). Keyword parameters set the classifier's own parameters
(``n_estimators=100``, ``max_depth=4``).

Examples
--------
>>> from microtopo.learn import make_classifier, fitted_estimators
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> X = rng.normal(size=(200, 3)); y = (X[:, 0] + rng.normal(0, 0.5, 200) > 0.8).astype(int)
>>> model = make_classifier("rusboost", n_estimators=10, seed=0).fit(X, y)
>>> [name for name, _ in model.steps], fitted_estimators(model)
(['impute', 'scale', 'classifier'], 10)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from sklearn.pipeline import Pipeline

# scikit-learn is imported where it is used: importing it takes 1.5-2.5 s (it pulls in
# pandas, scipy.stats and dask.array), which `microtopo classify` overlaps with reading
# the scan (see `classify_to_folder`)

__all__ = [
    "CLASSIFIERS",
    "DEFAULT_CLASSIFIER",
    "classifier_description",
    "fitted_estimators",
    "make_classifier",
]

DEFAULT_CLASSIFIER = "rusboost"


def _rusboost(seed: int) -> Any:
    from ._boost import RUSBoost

    return RUSBoost(random_state=seed)


def _imblearn_rusboost(seed: int) -> Any:
    from imblearn.ensemble import RUSBoostClassifier
    from sklearn.tree import DecisionTreeClassifier

    return RUSBoostClassifier(
        DecisionTreeClassifier(max_depth=3), learning_rate=0.1, random_state=seed
    )


def _hgb(seed: int) -> Any:
    from sklearn.ensemble import HistGradientBoostingClassifier

    return HistGradientBoostingClassifier(class_weight="balanced", random_state=seed)


def _balanced_rf(seed: int) -> Any:
    from imblearn.ensemble import BalancedRandomForestClassifier

    return BalancedRandomForestClassifier(
        n_estimators=200,
        sampling_strategy="all",
        replacement=True,
        bootstrap=False,
        random_state=seed,
    )


#: Classifier names and the factory of each (taking the seed).
CLASSIFIERS: dict[str, Callable[[int], Any]] = {
    "rusboost": _rusboost,
    "imblearn-rusboost": _imblearn_rusboost,
    "hgb": _hgb,
    "balanced-rf": _balanced_rf,
}


def make_classifier(
    classifier: str | Any = DEFAULT_CLASSIFIER, *, seed: int = 0, **params: Any
) -> Pipeline:
    """A fresh, unfitted classification pipeline.

    Parameters
    ----------
    classifier : str or scikit-learn classifier
        A name of :data:`CLASSIFIERS`, or an estimator instance (cloned, never modified),
        or a ``Pipeline`` (cloned and used as it is).
    seed : int
        ``random_state`` of a named classifier (an instance keeps its own).
    **params
        Parameters of the classifier (``n_estimators=100``); for a Pipeline, use its
        ``step__param`` names.

    Returns
    -------
    sklearn.pipeline.Pipeline
        ``impute -> scale -> classifier``.

    Raises
    ------
    InputError
        Unknown name, an object that is not a classifier, an unknown parameter.
    """
    from sklearn.base import clone
    from sklearn.pipeline import Pipeline

    if isinstance(classifier, str):
        key = classifier.strip().lower()
        if key not in CLASSIFIERS:
            raise InputError(
                f"unknown classifier {classifier!r}; choose from {', '.join(CLASSIFIERS)} "
                "or pass a scikit-learn classifier instance"
            )
        est = CLASSIFIERS[key](int(seed))
    elif isinstance(classifier, Pipeline):
        pipe = clone(classifier)
        _set(pipe, params)
        return pipe
    elif _is_classifier(classifier):
        est = clone(classifier)
    else:
        raise InputError(
            f"classifier must be a name ({', '.join(CLASSIFIERS)}) or a scikit-learn "
            f"classifier, got {type(classifier).__name__}"
        )
    _set(est, params)
    from sklearn.impute import SimpleImputer
    from sklearn.preprocessing import StandardScaler

    return Pipeline(
        [
            ("impute", SimpleImputer(strategy="median", keep_empty_features=True)),
            ("scale", StandardScaler()),
            ("classifier", est),
        ]
    )


def _is_classifier(obj: Any) -> bool:
    from sklearn.base import ClassifierMixin, is_classifier

    if isinstance(obj, ClassifierMixin):
        return True
    try:
        return bool(is_classifier(obj))
    except AttributeError:  # not a scikit-learn estimator at all
        return False


def _set(est: Any, params: dict[str, Any]) -> None:
    if not params:
        return
    valid = est.get_params()
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise InputError(
            f"{type(est).__name__} has no parameter(s) {', '.join(unknown)}; its parameters "
            f"are {', '.join(sorted(k for k in valid if '__' not in k))}"
        )
    est.set_params(**params)


def _final(model: Any) -> Any:
    from sklearn.pipeline import Pipeline

    return model.steps[-1][1] if isinstance(model, Pipeline) else model


def fitted_estimators(model: Any) -> int | None:
    """Number of fitted ensemble members of a (pipeline's) classifier, None if not one.

    ``n_estimators_`` (microtopo's RUSBoost), else ``len(estimators_)`` (imbalanced-learn's
    RUSBoost, random forests), else an integer ``n_iter_`` (histogram gradient boosting).
    """
    est = _final(model)
    for attr in ("n_estimators_",):
        if hasattr(est, attr):
            return int(getattr(est, attr))
    if hasattr(est, "estimators_"):
        return len(est.estimators_)
    n_iter = getattr(est, "n_iter_", None)
    if isinstance(n_iter, int | np.integer):  # boosting iterations (an array for linear models)
        return int(n_iter)
    return None


def classifier_description(model: Any) -> dict[str, Any]:
    """JSON-ready name and parameters of a (pipeline's) classifier."""
    est = _final(model)
    params = {
        k: (v if isinstance(v, int | float | str | bool | type(None)) else repr(v))
        for k, v in est.get_params(deep=False).items()
    }
    return {"class": f"{type(est).__module__}.{type(est).__qualname__}", "params": params}
