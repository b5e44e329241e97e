"""The dense 3D group in evaluate, train, classify and the command line."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from microtopo.cli import main
from microtopo.errors import InputError
from microtopo.learn import Method, classify, evaluate, resolve_methods, train
from microtopo.learn._data import representations_of
from tests.learn.helpers import BLOCK, TILE, small_dataset

FAST = ["--folds", "3", "--block", str(BLOCK), "--tile", str(TILE), "--n-estimators", "5"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return small_dataset(tmp_path_factory.mktemp("dense3d") / "synth", seed=2)


@pytest.fixture(scope="module")
def ev(dataset):
    return evaluate(
        dataset,
        methods=["etm:ghs+sf", "3d:fpfh", "3d:shot"],
        n_folds=3,
        block=BLOCK,
        tile=TILE,
        classifier_params={"n_estimators": 5},
    )


def test_the_3d_group() -> None:
    names = [m.name for m in resolve_methods(["3d", "etm:ghs", "3D"])]
    assert names == ["3d:pfh", "3d:fpfh", "3d:shot", "3d:3dsc", "etm:ghs"]
    assert Method.parse("3d:fpfh").is_dense3d and not Method.parse("3d:fpfh").is_baseline
    assert not Method.parse("3d:fpfh+shot").is_dense3d
    grid = [m.name for m in resolve_methods(representations=["etm", "3d"], features=["sf", "pfh"])]
    assert grid == ["etm:sf", "3d:pfh"]
    assert len(resolve_methods(representations=["3d"])) == 4
    with pytest.raises(InputError, match="representation '3d'"):
        resolve_methods(["etm:fpfh"])
    with pytest.raises(InputError, match="describes 2D maps"):
        resolve_methods(["3d:lbp"])
    with pytest.raises(InputError, match="describes 2D maps"):
        resolve_methods(["3d:fpfh+ghs"])


def test_same_blocks_scores_and_costs(ev) -> None:
    """Every method is scored on the same blocks (one table); the dense 3D descriptors'
    cost is reported per point next to the extraction's; the paper check compares the
    proposal with the best dense 3D descriptor."""
    table = ev.blocks
    assert {k: v.shape[1] for k, v in table.X.items()} == {
        "etm:ghs+sf": 2 * (30 + 64),
        "3d:fpfh": 33,
        "3d:shot": 352,
    }
    assert all(len(v) == len(table) for v in table.X.values())
    per_point = ev.timings["us_per_point"]
    assert {"extract", "etm:ghs", "etm:sf", "3d:fpfh", "3d:shot"} <= set(per_point)
    assert all(v > 0 for v in per_point.values())
    summary = {r["method"]: r for r in ev.summary()}
    assert (
        summary["3d:fpfh"]["paper"] == "dense 3D" and summary["etm:ghs+sf"]["paper"] == "proposed"
    )
    check = ev.paper_check()
    assert check["best_dense3d"] in ("3d:fpfh", "3d:shot")
    assert "proposal_significantly_better_than_dense3d" in check
    assert "best_baseline" not in check


def test_report_lists_the_dense_3d_comparison(ev, tmp_path) -> None:
    out = ev.save(tmp_path / "report")
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert "the best dense 3D descriptor `3d:" in md and "Microseconds per point" in md
    timings = json.loads((out / "timings.json").read_text())
    assert timings["us_per_point"]["3d:fpfh"] > 0


def test_mean_pooling_in_the_evaluation(dataset, ev) -> None:
    pooled = evaluate(
        dataset,
        methods=["3d:fpfh"],
        n_folds=3,
        block=BLOCK,
        tile=TILE,
        classifier_params={"n_estimators": 5},
        feature_params={"fpfh": {"pooling": "mean"}},
    )
    assert pooled.config["feature_params"]["fpfh"]["pooling"] == "mean"
    a, b = pooled.blocks.X["3d:fpfh"], ev.blocks.X["3d:fpfh"]
    assert a.shape == b.shape and not np.allclose(a, b)
    # a mean over a block's points is smoother than one point's descriptor
    assert a.std(axis=0).mean() < b.std(axis=0).mean()
    with pytest.raises(InputError, match="unknown feature"):
        evaluate(dataset, methods=["3d:fpfh"], feature_params={"nothing": {}})
    with pytest.raises(InputError, match="bad parameters"):
        evaluate(dataset, methods=["3d:fpfh"], feature_params={"fpfh": {"size": 3}})


def test_train_and_classify_with_a_3d_method(dataset, monkeypatch) -> None:
    model = train(
        dataset,
        model="blocks",
        method="3d:fpfh",
        classifier_params={"n_estimators": 5},
        feature_params={"fpfh": {"radius": 0.25}},
        block=BLOCK,
    )
    assert model.params["representations"] == ["3d"] and model.params["value_ranges"] == {}
    assert model.params["feature_params"]["3d:fpfh"]["fpfh"]["radius"] == 0.25
    assert len(model.params["feature_names"]) == 33
    classify_module = sys.modules["microtopo.learn.classify"]
    seen = []
    real = classify_module.build_block_table

    def spy(*args, **kwargs):
        seen.append(kwargs["features"])
        return real(*args, **kwargs)

    monkeypatch.setattr(classify_module, "build_block_table", spy)
    scan = sorted(dataset.glob("surface_*.ply"))[0]
    result = classify(model, scan)
    assert np.isfinite(result.block_probability).all() and len(result.block_probability) > 10
    assert seen[0]["fpfh"].radius == 0.25  # the scan is described as the training data was


def test_representations_need_the_cloud(dataset) -> None:
    from microtopo.learn import dataset_surfaces, plan_extraction

    surface = dataset_surfaces(dataset)[0]
    maps = plan_extraction([surface]).extract(surface.read())
    with pytest.raises(InputError, match="point cloud"):
        representations_of(maps, ["etm", "3d"])


def test_cli_evaluate_with_the_3d_group(dataset, tmp_path, capsys) -> None:
    out = tmp_path / "cli"
    argv = ["evaluate", str(dataset), "-o", str(out), "--methods", "etm:ghs", "3d:pfh", *FAST]
    assert main([*argv, "-q", "--descriptor-radius", "0.25"]) == 0
    info = json.loads((out / "evaluation.json").read_text())
    assert info["methods"] == ["etm:ghs", "3d:pfh"]
    assert info["feature_params"]["pfh"]["radius"] == 0.25
    assert capsys.readouterr().err == ""
