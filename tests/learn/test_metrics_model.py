"""Scores against scikit-learn; classifier pipelines by name or instance; methods."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import precision_recall_fscore_support
from sklearn.pipeline import Pipeline

from microtopo.errors import InputError
from microtopo.learn import (
    CLASSIFIERS,
    Method,
    binary_scores,
    fitted_estimators,
    make_classifier,
    minority_label,
    paper_methods,
    resolve_methods,
)


def test_binary_scores_match_scikit_learn() -> None:
    rng = np.random.default_rng(0)
    t = (rng.random(500) < 0.2).astype(int)
    p = np.where(rng.random(500) < 0.8, t, 1 - t)
    s = binary_scores(t, p)
    prec, rec, f1, _ = precision_recall_fscore_support(t, p, labels=[1, 0], zero_division=0)
    assert (s["precision"], s["recall"], s["f1"]) == pytest.approx((prec[0], rec[0], f1[0]))
    assert (s["precision_majority"], s["recall_majority"], s["f1_majority"]) == pytest.approx(
        (prec[1], rec[1], f1[1])
    )
    assert s["balanced_accuracy"] == pytest.approx((rec[0] + rec[1]) / 2)
    assert s["n"] == 500 and s["n_positive"] == int(t.sum())


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("weighted", [False, True])
def test_probability_scores_rank_as_scikit_learn(weighted: bool, dtype: type) -> None:
    from sklearn.metrics import average_precision_score, roc_auc_score

    from microtopo.learn.metrics import probability_scores

    rng = np.random.default_rng(4)
    y = (rng.random(5000) < 0.2).astype(int)
    p = np.round(rng.random(5000) * 0.6 + 0.4 * y, 2).astype(dtype)  # many ties
    w = rng.random(5000) if weighted else None
    s = probability_scores(y, p, weight=w)
    assert s["roc_auc"] == pytest.approx(roc_auc_score(y, p, sample_weight=w), abs=1e-12)
    assert s["average_precision"] == pytest.approx(
        average_precision_score(y, p, sample_weight=w), abs=1e-12
    )


def test_binary_scores_edge_cases() -> None:
    s = binary_scores([0, 0, 0], [0, 0, 0])
    assert s["f1"] == 0.0 and s["recall_majority"] == 1.0 and s["balanced_accuracy"] == 1.0
    assert binary_scores([1, 0], [1, 0], positive=0)["f1"] == 1.0
    with pytest.raises(InputError):
        binary_scores([0, 1], [0])
    with pytest.raises(InputError):
        binary_scores([], [])
    with pytest.raises(InputError):
        binary_scores([0.5, 1.0], [0, 1])


def test_minority_label() -> None:
    assert minority_label([0, 0, 1, -1, -1, -1]) == 1
    assert minority_label([1, 1, 0]) == 0
    with pytest.raises(InputError, match="only class"):
        minority_label([1, 1])


@pytest.mark.parametrize("name", sorted(CLASSIFIERS))
def test_named_classifiers_fit_and_report_their_size(name: str) -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(300, 4))
    X[:5, 1] = np.nan  # the imputer takes care of missing feature values
    y = (X[:, 0] > 0.9).astype(int)
    params = {"max_iter": 10} if name == "hgb" else {"n_estimators": 10}
    model = make_classifier(name, seed=0, **params).fit(X, y)
    assert [n for n, _ in model.steps] == ["impute", "scale", "classifier"]
    n = fitted_estimators(model)
    assert n is not None and 1 <= n <= 10
    assert binary_scores(y, model.predict(X))["f1"] > 0.6


def test_any_classifier_instance_is_cloned() -> None:
    lr = LogisticRegression(C=0.5)
    model = make_classifier(lr, C=2.0)
    assert model.steps[-1][1] is not lr and model.steps[-1][1].C == 2.0 and lr.C == 0.5
    pipe = Pipeline([("lr", LogisticRegression())])
    assert make_classifier(pipe, lr__C=3.0).steps[-1][1].C == 3.0
    assert fitted_estimators(make_classifier(lr).fit([[0.0], [1.0]], [0, 1])) is None


def test_bad_classifiers_are_refused() -> None:
    with pytest.raises(InputError, match="unknown classifier"):
        make_classifier("svm")
    with pytest.raises(InputError, match="no parameter"):
        make_classifier("rusboost", depth=3)
    with pytest.raises(InputError, match="classifier"):
        make_classifier(object())


def test_methods_and_the_paper_grid() -> None:
    grid = paper_methods()
    assert len(grid) == 19 and sum(m.is_proposed for m in grid) == 3
    assert {m.representation for m in grid} == {"color", "depth", "dgm", "etm"}
    assert all(m.is_baseline for m in grid if not m.is_proposed)
    m = Method.parse(" etm : sf+ghs , topography:areal ")
    assert m.name == "etm:sf+ghs,topography:areal" and not m.is_paper
    assert m.atoms == (("etm", "sf"), ("etm", "ghs"), ("topography", "areal"))
    names = [x.name for x in resolve_methods(["paper", "etm:lbp"], representations=["etm"])]
    assert names == ["etm:lbp", "etm:sift", "etm:hog", "etm:glcm", "etm:ghs", "etm:sf",
                     "etm:ghs+sf"]  # fmt: skip
    product = resolve_methods(representations=["etm_valleys", "etm_peaks"], features=["ghs"])
    assert [x.name for x in product] == ["etm_valleys:ghs", "etm_peaks:ghs"]
    for bad in ("etm", "etm:xyz", "mesh:lbp", "etm:lbp,etm:lbp", ""):
        with pytest.raises(InputError):
            Method.parse(bad)
