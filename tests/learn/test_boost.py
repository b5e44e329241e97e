"""microtopo's RUSBoost: scikit-learn conventions, no early termination, toy data sets."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from imblearn.ensemble import RUSBoostClassifier
from sklearn.base import clone
from sklearn.datasets import make_classification
from sklearn.utils.estimator_checks import check_estimator

from microtopo.errors import InputError
from microtopo.learn import RUSBoost, binary_scores, make_classifier


@pytest.fixture(scope="module")
def imbalanced() -> tuple[np.ndarray, np.ndarray]:
    """The data set of the descriptors note: 2000 samples, 20 features, 10 % minority."""
    return make_classification(
        n_samples=2000,
        n_features=20,
        n_informative=5,
        weights=[0.9, 0.1],
        flip_y=0.05,
        random_state=0,
    )


def test_scikit_learn_estimator_checks() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SkipTestWarning: pandas is not installed
        check_estimator(
            RUSBoost(n_estimators=5, random_state=0),
            expected_failed_checks={
                "check_sample_weight_equivalence_on_dense_data": "each round undersamples: "
                "a weight is not a repeated sample",
            },
        )


def test_parameters_only_in_init_and_fit_returns_self(imbalanced) -> None:
    X, y = imbalanced
    clf = RUSBoost(n_estimators=7, learning_rate=0.3, max_depth=2, random_state=1)
    assert clf.get_params()["n_estimators"] == 7
    assert not [a for a in vars(clf) if a.endswith("_")]
    assert clf.fit(X, y) is clf
    learned = sorted(a for a in vars(clf) if a.endswith("_"))
    assert learned == [
        "classes_",
        "estimator_errors_",
        "estimator_weights_",
        "estimators_",
        "n_estimators_",
        "n_features_in_",
        "n_resets_",
    ]
    assert clone(clf).get_params() == clf.get_params()


def test_every_round_is_kept_where_imbalanced_learn_stops_early(imbalanced) -> None:
    X, y = imbalanced
    ours = RUSBoost(random_state=0).fit(X, y)
    assert ours.n_estimators_ + ours.n_resets_ == 50 and ours.n_estimators_ >= 45
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = RUSBoostClassifier(random_state=0).fit(X, y)
    assert len(theirs.estimators_) < 10  # the pitfall: it stops after a few stumps
    uniform = RUSBoost(weights="uniform", random_state=0).fit(X, y)
    assert uniform.n_estimators_ + uniform.n_resets_ == 50
    assert uniform.n_resets_ > 0  # the textbook weights do reach error 0.5: reset, not stop
    f1 = binary_scores(y, ours.predict(X))["f1"]
    assert f1 > 0.5


def test_perfectly_separable_data_gives_f1_of_one() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(900, 5))
    X = X[np.abs(X[:, 2] - 1.0) > 0.25][:600]  # a margin around the threshold
    y = (X[:, 2] > 1.0).astype(int)  # 13 % positive, a threshold on one feature
    model = make_classifier("rusboost", seed=0).fit(X[:400], y[:400])
    assert binary_scores(y[400:], model.predict(X[400:]))["f1"] == 1.0
    assert binary_scores(y[:400], model.predict(X[:400]))["f1"] == 1.0


def test_shuffled_labels_give_chance(imbalanced) -> None:
    X, y = imbalanced
    y_shuffled = np.random.default_rng(1).permutation(y)
    model = make_classifier("rusboost", seed=0).fit(X[:1500], y_shuffled[:1500])
    s = binary_scores(y_shuffled[1500:], model.predict(X[1500:]))
    assert abs(s["balanced_accuracy"] - 0.5) < 0.08
    prevalence = float(np.mean(y_shuffled[1500:]))
    assert s["f1"] < 2.5 * prevalence  # chance f1 is about the prevalence (0.1)


def test_probabilities_are_vote_shares() -> None:
    rng = np.random.default_rng(2)
    X = rng.normal(size=(300, 3))
    y = np.digitize(X[:, 0], [-0.5, 0.8])  # three classes
    clf = RUSBoost(n_estimators=10, random_state=0).fit(X, y)
    p = clf.predict_proba(X)
    assert p.shape == (300, 3) and np.allclose(p.sum(axis=1), 1.0)
    assert np.array_equal(clf.classes_[np.argmax(p, axis=1)], clf.predict(X))
    votes = sum(
        a * (e.predict(X)[:, None] == np.arange(3))
        for e, a in zip(clf.estimators_, clf.estimator_weights_, strict=True)
    )
    assert np.allclose(p, votes / clf.estimator_weights_.sum())
    binary = RUSBoost(n_estimators=6, random_state=0).fit(X, (y == 2).astype(int))
    assert np.allclose(binary.decision_function(X), binary.predict_proba(X)[:, 1] - 0.5)


def test_same_seed_same_model(imbalanced) -> None:
    X, y = imbalanced
    a = RUSBoost(n_estimators=10, random_state=3).fit(X, y).predict_proba(X)
    b = RUSBoost(n_estimators=10, random_state=3).fit(X, y).predict_proba(X)
    c = RUSBoost(n_estimators=10, random_state=4).fit(X, y).predict_proba(X)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"n_estimators": 0}, "n_estimators"),
        ({"learning_rate": -1.0}, "learning_rate"),
        ({"max_depth": 0}, "max_depth"),
        ({"weights": "equal"}, "weights"),
    ],
)
def test_bad_parameters_are_refused_at_fit(params, match, imbalanced) -> None:
    X, y = imbalanced
    with pytest.raises(InputError, match=match):
        RUSBoost(**params).fit(X, y)


def test_one_class_is_refused() -> None:
    with pytest.raises(InputError, match="two classes"):
        RUSBoost().fit(np.zeros((5, 2)), np.zeros(5, int))
