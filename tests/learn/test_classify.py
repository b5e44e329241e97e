"""Train -> classify round trip, model files, and the refusal of incompatible scans."""

from __future__ import annotations

import joblib
import numpy as np
import pytest

from microtopo import PointCloud
from microtopo.errors import FileFormatError, InputError, MicrotopoIOError
from microtopo.learn import DEFAULT_THRESHOLD, Model, binary_scores, classify, load_model, train
from microtopo.learn.classify import _paint
from tests.learn.helpers import BLOCK, small_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return small_dataset(tmp_path_factory.mktemp("classify") / "synth", seed=7)


@pytest.fixture(scope="module")
def model(dataset) -> Model:
    return train(
        dataset, model="blocks", surfaces=["surface_00", "surface_01"], block=BLOCK,
        classifier_params={"n_estimators": 30},
    )  # fmt: skip


@pytest.fixture(scope="module")
def scan(dataset) -> PointCloud:
    from microtopo.io import read_points

    return read_points(dataset / "surface_02.ply")


@pytest.fixture(scope="module")
def result(model, scan):
    return classify(model, scan)


def test_model_stores_its_training_parameters(model) -> None:
    p = model.params
    assert p["method"] == "etm:ghs+sf" and p["block"] == BLOCK and p["block_px"] == 21
    assert p["extraction"]["units"] == "mm"
    assert p["extraction"]["window_px"] == pytest.approx(62.0)
    assert model.sigma == pytest.approx(62 / 6 * model.resolution)
    assert set(p["value_ranges"]["etm"]) == {"valleys", "peaks"}
    assert p["feature_params"]["etm:ghs+sf"]["ghs"]["bins"] == 64
    assert len(p["feature_names"]) == 188 and p["classes"] == [0, 1] and p["positive"] == 1
    t = model.training
    assert t["surfaces"] == ["surface_00", "surface_01"] and t["n_estimators"] >= 25
    assert sum(t["class_counts"].values()) == t["n_blocks"]


def test_round_trip_finds_the_engravings(result, scan) -> None:
    maps = result.maps
    assert result.probability.shape == result.labels.shape == maps.grid.shape
    assert result.stride == pytest.approx(BLOCK / 2)
    valid = np.isfinite(result.probability)
    assert np.array_equal(valid, result.labels >= 0)
    assert valid.mean() > 0.8
    assert np.array_equal(result.labels[valid] == 1, result.probability[valid] >= 0.5)
    per = result.at_points()
    assert per["probability"].shape == (len(scan),)
    truth = scan.labels
    ok = per["label"] >= 0
    s = binary_scores(truth[ok], per["label"][ok])
    prevalence = float(truth.mean())
    assert s["f1"] > max(0.45, 2.5 * prevalence), s  # chance is about the prevalence
    scores = result.scores(truth)
    assert scores["points"]["f1"] == pytest.approx(s["f1"])
    assert scores["pixels"]["f1"] > 0.45 and scores["blocks"]["f1"] > 0.45


def test_threshold_moves_the_labels(model, scan, result) -> None:
    low = classify(model, scan, threshold=0.0)
    assert np.all(low.labels[low.labels >= 0] == 1)
    high = classify(model, scan, threshold=1.0, stride=BLOCK)
    assert (high.labels == 1).sum() < (result.labels == 1).sum()
    assert high.block_probability.size < result.block_probability.size  # no overlap
    with pytest.raises(InputError, match="threshold"):
        classify(model, scan, threshold=1.5)


def test_model_file_round_trip(model, scan, tmp_path) -> None:
    path = model.save(tmp_path / "model.joblib")
    back = load_model(path)
    assert back.params == model.params and back.training == model.training
    X = np.random.default_rng(0).normal(size=(5, len(model.params["feature_names"])))
    assert np.array_equal(back.probability(X), model.probability(X))
    with pytest.raises(MicrotopoIOError, match="overwrite"):
        model.save(path)
    import skops.io as sio

    bad = tmp_path / "bad.skops"
    sio.dump({"format": "something else"}, bad)
    with pytest.raises(FileFormatError, match="not a microtopo model"):
        load_model(bad)
    sio.dump({"format": "microtopo-model", "format_version": 99}, bad)
    with pytest.raises(FileFormatError, match="version 99"):
        load_model(bad)
    (tmp_path / "text.joblib").write_text("hello")
    with pytest.raises(FileFormatError, match="safe format"):
        load_model(tmp_path / "text.joblib")
    joblib.dump({"format": "microtopo-model"}, bad)  # a pickle: only with trust
    with pytest.raises(FileFormatError, match="--trust"):
        load_model(bad)
    with pytest.raises(MicrotopoIOError, match="does not exist"):
        load_model(tmp_path / "none.joblib")


def test_incompatible_scans_are_refused(model, scan) -> None:
    metres = PointCloud(scan.xyz, rgb=scan.rgb, labels=scan.labels, units="m")
    with pytest.raises(InputError, match="trained on data in mm but the scan is in m"):
        classify(model, metres)
    coarse = scan.subset(np.arange(0, len(scan), 9))  # spacing x 3
    with pytest.raises(InputError, match=r"3\.\dx coarser than the model's resolution"):
        classify(model, coarse)
    tiny = scan.subset(np.flatnonzero(np.all(np.abs(scan.xyz - scan.xyz.mean(0))[:, :2] < 0.6,
                                            axis=1)))  # fmt: skip
    with pytest.raises(InputError, match="block"):
        classify(model, tiny)


def test_colour_models_need_colours(dataset, scan, tmp_path) -> None:
    colour = train(dataset / "surface_00.ply", model="blocks", representation="color",
                   feature="lbp", block=BLOCK, classifier_params={"n_estimators": 3})  # fmt: skip
    grey = PointCloud(scan.xyz, labels=scan.labels, units="mm")
    with pytest.raises(InputError, match="needs colours"):
        classify(colour, grey)
    from microtopo.io import write_points

    path = write_points(tmp_path / "grey.ply", grey)
    with pytest.raises(InputError, match="needs colours"):
        train(path, model="blocks", representation="color", feature="lbp", block=BLOCK)


def test_painting_averages_the_covering_blocks() -> None:
    origins = np.array([[0, 0], [0, 2], [2, 0]])
    out = _paint(np.array([1.0, 0.0, 0.5]), origins, 3, (6, 6))
    assert out[0, 0] == 1.0 and out[0, 2] == 0.5 and out[2, 2] == pytest.approx(0.5)
    assert out[2, 0] == 0.75 and np.isnan(out[5, 5])
    assert DEFAULT_THRESHOLD == 0.5


def test_block_auto_chooses_a_candidate_by_grouped_cross_validation(dataset) -> None:
    from microtopo.learn.classify import BLOCK_CANDIDATES_PX

    m = train(dataset, model="blocks", block="auto", surfaces=[0, 1],
              classifier_params={"n_estimators": 10})  # fmt: skip
    sel = m.params["block_selection"]
    assert m.params["block_source"] == "auto" and sel["candidates_px"] == list(BLOCK_CANDIDATES_PX)
    assert len(sel["average_precision"]) == len(BLOCK_CANDIDATES_PX)
    best = max(range(len(BLOCK_CANDIDATES_PX)), key=lambda i: sel["average_precision"][i])
    assert sel["chosen_px"] == BLOCK_CANDIDATES_PX[best] == m.params["block_px"]
    assert m.block == pytest.approx(BLOCK_CANDIDATES_PX[best] * m.resolution)
    with pytest.raises(InputError, match="'auto'"):
        train(dataset, model="blocks", block="big")
