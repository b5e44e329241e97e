"""The dense (per-pixel) model: compiled trees, scale choice, polarity, train/classify."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sklearn.ensemble import HistGradientBoostingClassifier

from microtopo import PointCloud
from microtopo.errors import InputError
from microtopo.io import read_points, write_points
from microtopo.learn import classify, dataset_surfaces, load_model, train
from microtopo.learn.dense import (
    DEFAULT_PIXELS,
    MIN_TOTAL_PIXELS,
    SCALE_CANDIDATES_PX,
    Forest,
    one_standard_error,
    pixels_per_surface,
    sample_pixels,
)
from microtopo.learn.metrics import probability_scores
from tests.learn.helpers import small_dataset
from tests.learn.test_model_files import _calls

FAST = {"max_iter": 30}


def test_forest_equals_scikit_learn_with_missing_values() -> None:
    rng = np.random.default_rng(3)
    X = rng.normal(size=(3000, 6)).astype(np.float32)
    y = ((X[:, 0] > 0.3) ^ (X[:, 1] * X[:, 2] > 0.5)).astype(int)
    X[rng.random(X.shape) < 0.1] = np.nan
    clf = HistGradientBoostingClassifier(max_iter=40, class_weight="balanced").fit(X, y)
    Xt = rng.normal(size=(2000, 6)).astype(np.float32)
    Xt[:1000][rng.random((1000, 6)) < 0.2] = np.nan  # the rows after 1000 have no NaN
    forest = Forest.from_classifier(clf)
    # values on and next to the split thresholds, where float32 rounding would show
    thr = forest.threshold[np.isfinite(forest.threshold)]
    on = thr[rng.integers(0, thr.size, size=(400, 6))].astype(np.float32)
    Xt[1200:1600] = np.nextafter(on, rng.choice([-np.inf, np.inf], size=on.shape))
    Xt[1600:] = on
    for data in (Xt, Xt.astype(np.float64)):
        got = forest.probability(data)
        assert got.dtype == np.float32
        assert np.max(np.abs(got - clf.predict_proba(data)[:, 1])) < 1e-6
    with pytest.raises(InputError, match="binary"):
        Forest.from_classifier(object())


def test_sample_pixels_takes_up_to_n_of_each_class() -> None:
    labels = np.full((10, 10), -1)
    labels[:2] = 1
    labels[5:] = 0
    valid = np.ones((10, 10), bool)
    valid[9] = False
    idx = sample_pixels(labels, valid, 30, np.random.default_rng(0))
    got = labels.ravel()[idx]
    assert np.sum(got == 1) == 20 and np.sum(got == 0) == 30 and np.all(idx < 90)
    assert np.all(np.diff(idx) > 0)


def test_few_surfaces_give_more_pixels_each_many_the_default() -> None:
    for n in range(1, 40):
        per = pixels_per_surface(n)
        assert per >= DEFAULT_PIXELS and per * n >= MIN_TOTAL_PIXELS
        assert per == DEFAULT_PIXELS or (per - 1) * n < MIN_TOTAL_PIXELS  # no more than needed
    assert pixels_per_surface(19) == DEFAULT_PIXELS  # the sherds' folds: unchanged


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return small_dataset(tmp_path_factory.mktemp("dense") / "synth", seed=5)


@pytest.fixture(scope="module")
def dense_model(dataset):
    return train(dataset, surfaces=[0, 1], pixels=1500, classifier_params=FAST)


def test_dense_model_records_the_chosen_scales_and_finds_engravings(dense_model, dataset):
    m = dense_model
    sel = m.params["scale_selection"]
    assert m.kind == "dense" and m.params["scales_source"] == "auto"
    assert sel["groups"] == "surface quadrant" and len(sel["scores"]) == len(SCALE_CANDIDATES_PX)
    assert m.params["scales_px"] == list(SCALE_CANDIDATES_PX[sel["chosen"]])
    folds = [c["fold_average_precision"] for c in sel["scores"]]
    largest = [max(c) for c in SCALE_CANDIDATES_PX]
    assert sel["chosen"] == one_standard_error(folds, sel["best"], largest)
    assert sel["scores"][sel["best"]]["average_precision"] == max(
        c["average_precision"] for c in sel["scores"]
    )
    assert np.allclose(np.array(m.params["scales"]) / m.resolution, m.params["scales_px"])
    assert 0.0 < m.threshold < 1.0
    scan = read_points(dataset / "surface_02.ply")
    result = classify(m, scan)
    assert result.threshold == m.threshold and result.block_px == 0
    per = result.at_points()
    s = probability_scores(scan.labels, per["probability"], threshold=m.threshold)
    assert s["roc_auc"] > 0.75 and s["f1"] > 0.5
    scores = result.scores(scan.labels)
    assert scores is not None and scores["points"]["roc_auc"] == pytest.approx(s["roc_auc"])
    assert {"roc_auc", "average_precision", "iou", "f1"} <= set(scores["pixels"])


def test_a_model_of_other_features_is_refused(dense_model, dataset):
    """Features of version 1 (no pyramid) would be read by trees fitted on others."""
    old = dataclasses.replace(dense_model, params={**dense_model.params, "features_version": 1})
    with pytest.raises(InputError, match=r"version 1.*retrain"):
        classify(old, dataset / "surface_02.ply")


def test_the_dense_model_learns_that_the_labelled_class_is_raised(dataset, tmp_path):
    """Flip every surface: the engravings become raised relief (peaks), T < 0 there."""
    flipped = tmp_path / "flipped"
    flipped.mkdir()
    for s in dataset_surfaces(dataset):
        c = read_points(s.path)
        xyz = c.xyz * np.array([1.0, 1.0, -1.0])
        write_points(flipped / s.path.name, PointCloud(xyz, labels=c.labels, units=c.units))
    kw = {"surfaces": [0, 1], "pixels": 1500, "scales": [0.2, 0.8], "colour": False}
    scan = read_points(flipped / "surface_02.ply")
    m = train(flipped, **kw, classifier_params=FAST)
    result = classify(m, scan)
    topo = result.maps.at_points(["topography"])["topography"]
    assert probability_scores(scan.labels, topo)["roc_auc"] < 0.45  # valleys are not it
    flipped_auc = probability_scores(scan.labels, result.at_points()["probability"])["roc_auc"]
    original = classify(train(dataset, **kw, classifier_params=FAST), dataset / "surface_02.ply")
    auc = probability_scores(scan.labels, original.at_points()["probability"])["roc_auc"]
    assert flipped_auc > 0.7 and flipped_auc == pytest.approx(auc, abs=0.05)


def test_dense_model_round_trips_and_refuses_block_options(dense_model, dataset, tmp_path):
    path = dense_model.save(tmp_path / "m.joblib")
    again = load_model(path)
    assert again.kind == "dense" and again.params["scales"] == dense_model.params["scales"]
    with pytest.raises(InputError, match="block model"):
        train(dataset, block=1.5)
    with pytest.raises(InputError, match="hgb"):
        train(dataset, classifier="rusboost")
    with pytest.raises(InputError, match="no block size"):
        _ = dense_model.block


def test_a_dense_model_file_classifies_from_its_forests_alone(dense_model, dataset, tmp_path):
    """The trees are in the file as plain arrays: read without scikit-learn or skops, the
    same probabilities bit for bit; the fitted classifiers load from the skops part when
    first needed (saving again, Model.probability)."""
    import subprocess
    import sys
    import zipfile

    from microtopo.learn.classify import FORESTS_MEMBER
    from microtopo.learn.dense import DenseForests

    path = dense_model.save(tmp_path / "m.skops")
    assert any(n.startswith(f"{FORESTS_MEMBER}/") for n in zipfile.ZipFile(path).namelist())
    back = load_model(path)
    assert isinstance(back.estimator, DenseForests)
    assert back.params == dense_model.params and back.training == dense_model.training
    for mine, theirs in zip(back.estimator.forests(), dense_model.estimator.forests(), strict=True):
        for name, arr in mine.arrays().items():
            want = theirs.arrays()[name]
            assert arr.dtype == want.dtype and np.array_equal(arr, want), name
    scan = dataset / "surface_02.ply"
    want = classify(dense_model, scan).probability
    assert np.array_equal(classify(back, scan).probability, want, equal_nan=True)
    X = np.random.default_rng(0).normal(size=(7, len(dense_model.params["feature_names"])))
    assert np.array_equal(back.probability(X), dense_model.probability(X))
    again = load_model(back.save(tmp_path / "again.skops"))  # the classifiers read back
    assert np.array_equal(again.probability(X), dense_model.probability(X))
    code = (
        "import sys\n"
        "from microtopo.learn import classify, load_model\n"
        f"classify(load_model({str(path)!r}), {str(scan)!r})\n"
        "print(sorted(m for m in ('sklearn', 'skops') if m in sys.modules))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]"


def test_forests_of_a_model_file_are_checked(dense_model, tmp_path):
    """A model file is input: trees whose indices leave their arrays are refused (the walk
    does not check them), and a skops part naming foreign types is still refused when
    the classifiers are read."""
    import io
    import json
    import zipfile

    from microtopo.errors import FileFormatError
    from microtopo.learn.classify import FORESTS_MEMBER

    forest = dense_model.estimator.forests()[0]
    n_features = len(dense_model.params["feature_names"])
    assert Forest.from_arrays(forest.arrays(), n_features).arrays().keys() == forest.arrays().keys()
    for name, bad, says in [
        ("child", forest.child + np.int32(forest.child.size), "out of range"),
        ("feature", np.full_like(forest.feature, n_features), "out of range"),
        ("roots", forest.roots - np.int32(1), "out of range"),
        ("value", forest.value[:-1], "inconsistent"),
        ("threshold", forest.threshold.astype(np.float32), "threshold must be a 1-d float64"),
    ]:
        with pytest.raises(InputError, match=says):
            Forest.from_arrays({**forest.arrays(), name: bad}, n_features)
    with pytest.raises(InputError, match="depths"):
        Forest.from_arrays({k: v for k, v in forest.arrays().items() if k != "depths"}, 3)

    good = dense_model.save(tmp_path / "good.skops")

    def rewrite(out, change):
        with zipfile.ZipFile(good) as src, zipfile.ZipFile(out, "w") as dst:
            for name in src.namelist():
                data = change(name, src.read(name))
                if data is not None:
                    dst.writestr(name, data)
        return out

    def npy(arr):
        buf = io.BytesIO()
        np.save(buf, arr)
        return buf.getvalue()

    child = f"{FORESTS_MEMBER}/pixels/child.npy"
    hostile = rewrite(
        tmp_path / "h.skops", lambda n, d: npy(forest.child + 10**6) if n == child else d
    )
    with pytest.raises(FileFormatError, match="damaged"):
        load_model(hostile)
    marker = tmp_path / "ran"

    def foreign(name, data):  # an estimator that runs code when skops builds it
        if name != "schema.json":
            return data
        schema = json.loads(data)
        code = f"open({str(marker)!r}, 'w').close()"
        schema["content"]["estimator"] = _calls("numpy.testing._private.utils", "runstring",
                                                [code, {}])  # fmt: skip
        return json.dumps(schema)

    swapped = load_model(rewrite(tmp_path / "f.skops", foreign))  # its forests are data
    with pytest.raises(FileFormatError, match="runstring"):
        swapped.save(tmp_path / "copy.skops")
    assert not marker.exists() and not (tmp_path / "copy.skops").exists()
    older = rewrite(tmp_path / "o.skops", lambda n, d: None if n.startswith(FORESTS_MEMBER) else d)
    assert type(load_model(older).estimator).__name__ == "DenseEstimator"  # read by skops


def _numpy_context(probability, pixels=None):
    """The context features as NumPy computes them (float32; the kernel's reference)."""
    from microtopo.features.pixels import smooth_maps
    from microtopo.learn.dense import CONTEXT_SCALES_PX, CONTEXT_SPREAD_PX, MIN_CONTEXT_WEIGHT

    flat = np.arange(probability.size) if pixels is None else pixels
    p = probability.astype(np.float32)
    mask = np.isfinite(p).astype(np.float32)
    p0 = np.where(mask > 0, p, np.float32(0.0))
    cols = [p.ravel()[flat]]
    spread = [m[0].ravel()[flat].copy() for m in smooth_maps([p0 * p0], CONTEXT_SPREAD_PX)]
    sds = []
    for s, sm in zip(CONTEXT_SCALES_PX, smooth_maps([mask, p0], CONTEXT_SCALES_PX), strict=True):
        w = sm[0].ravel()[flat]
        wd = np.maximum(w, np.float32(1e-12))
        mean = sm[1].ravel()[flat] / wd
        mean[w <= MIN_CONTEXT_WEIGHT] = np.nan
        cols.append(mean)
        if s in CONTEXT_SPREAD_PX:
            var = spread[CONTEXT_SPREAD_PX.index(s)] / wd - mean * mean
            sds.append(np.sqrt(np.maximum(var, 0.0)))
    return np.stack(cols + sds, axis=1)


def test_context_features_equal_numpy_bit_for_bit() -> None:
    from microtopo.learn.dense import context_features

    rng = np.random.default_rng(4)
    p = rng.random((300, 410), dtype=np.float32) ** 3
    p[::7, ::3] = np.nan  # scattered holes, a large one, and an empty border
    p[100:180, 40:300] = np.nan
    p[:, :5] = np.nan
    want = _numpy_context(p)
    assert np.isnan(want).any() and want.dtype == np.float32
    assert context_features(p).tobytes() == want.tobytes()
    idx = np.sort(rng.choice(p.size, 5000, replace=False))
    assert context_features(p, idx).tobytes() == _numpy_context(p, idx).tobytes()


def test_the_scale_choice_takes_the_smallest_scales_within_one_standard_error() -> None:
    """The one-standard-error rule: a larger set must beat the smaller ones by more than
    the folds' noise (the synthetic set's seed 4: 2-32 px ahead of 1-16 px by 4e-5)."""
    seed4 = [[0.79, 0.80, 0.80], [0.81, 0.82, 0.81], [0.82, 0.81, 0.81]]  # 1-8, 1-16, 2-32
    assert one_standard_error(seed4, 2, [8, 16, 32]) == 1
    clear = [[0.70, 0.71, 0.72], [0.75, 0.76, 0.77], [0.80, 0.81, 0.82]]
    assert one_standard_error(clear, 2, [8, 16, 32]) == 2
    # every fold the same difference: no noise, the best only
    assert one_standard_error([[0.79, 0.79], [0.80, 0.80]], 1, [16, 32]) == 1
    # fewer than two common folds: not within
    assert one_standard_error([[0.80], [0.81, 0.81]], 1, [16, 32]) == 1
    # a tie goes to the smaller scales
    assert one_standard_error([[0.80, 0.81], [0.80, 0.81]], 1, [16, 32]) == 0
