"""The evaluation protocol end to end on a small data set, and its report files."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from PIL import Image

from microtopo.errors import InputError, MicrotopoIOError
from microtopo.features import (
    MULTISCALE_FACTORS,
    block_features,
    representation,
    value_ranges,
)
from microtopo.learn import REPORT_FILES, Method, dataset_surfaces, evaluate, plan_extraction
from microtopo.learn._methods import build_block_table
from tests.learn.helpers import BLOCK, TILE, small_dataset

METHODS = ["etm:ghs+sf", "depth:lbp", "etm:ghs,topography:areal", "etm_ms:ghs+sf"]
FOLDS = 3


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return small_dataset(tmp_path_factory.mktemp("learn") / "synth")


@pytest.fixture(scope="module")
def ev(dataset):
    return evaluate(
        dataset,
        methods=METHODS,
        n_folds=FOLDS,
        block=BLOCK,
        tile=TILE,
        classifier_params={"n_estimators": 15},
        seed=0,
    )


def test_combined_features_equal_block_features_columns(dataset) -> None:
    surfaces = dataset_surfaces(dataset)[:1]
    maps = plan_extraction(surfaces).extract(surfaces[0].read())
    rep = representation(maps, "etm")
    vr = {"etm": value_ranges([rep])}
    table = build_block_table([Method.parse("etm:ghs+sf")], [(0, {"etm": rep})],
                              block=BLOCK, stride=None, value_ranges=vr)  # fmt: skip
    ref = block_features(rep, feature="ghs+sf", block=BLOCK, value_range=vr["etm"])
    ref_rows = ref.labels >= 0
    assert table.feature_names["etm:ghs+sf"] == ref.feature_names
    assert np.array_equal(table.X["etm:ghs+sf"], ref.X[ref_rows])
    assert np.array_equal(table.origins_px, ref.origins_px[ref_rows])


def test_protocol_rows_folds_and_pairing(ev) -> None:
    assert ev.train_surfaces == ("surface_00", "surface_01")
    assert ev.test_surfaces == ("surface_02",)
    assert len(ev.rows) == len(METHODS) * (FOLDS + 1)
    n_test_blocks = int(np.sum(ev.blocks.groups == 2))
    for m in ev.methods:
        rows = [r for r in ev.rows if r["method"] == m.name]
        assert [r["fold"] for r in rows] == [0, 1, 2, "test"]
        assert all(r["n_estimators"] is not None and r["n_estimators"] >= 1 for r in rows)
        assert rows[-1]["n_test"] == n_test_blocks
        # every method is scored on the same blocks of every fold (paired scores)
        assert [r["n_test"] for r in rows[:-1]] == [len(t) for t in ev.folds.test]
    for train, test in ev.folds:
        assert not set(ev.folds.tiles[train]) & set(ev.folds.tiles[test])
    assert ev.positive == 1
    assert ev.config["block_px"] == [21]
    # the multi-scale ETM: GHS+SF of every scale's valleys and peaks on the same blocks
    width = ev.blocks.X["etm:ghs+sf"].shape[1]
    assert ev.blocks.X["etm_ms:ghs+sf"].shape[1] == len(MULTISCALE_FACTORS) * width


def test_summary_best_significance_and_paper_check(ev) -> None:
    summary = ev.summary()
    means = {r["method"]: r["f1_mean"] for r in summary}
    assert ev.best.name == max(means, key=means.get)
    assert [r["best"] for r in summary].count(True) == 1
    for r in summary:
        f1 = ev.fold_scores(r["method"])
        assert r["f1_mean"] == pytest.approx(f1.mean())
        assert r["f1_sd"] == pytest.approx(f1.std(ddof=1))
        assert r["test_f1"] == ev.test_score(r["method"])
        assert 0.0 <= r["precision_mean"] <= 1.0
    sig = ev.significance()
    assert len(sig) == len(METHODS) - 1 and all(s["method"] == ev.best.name for s in sig)
    assert all(s["randomization_exact"] and s["randomization_resamples"] == 2**FOLDS for s in sig)
    check = ev.paper_check()
    assert check["proposal"] == "etm:ghs+sf" and check["best_baseline"] == "depth:lbp"
    assert check["proposal_is_best"] == (ev.best.name == "etm:ghs+sf")
    ranks = [r["representation"] for r in check["representation_ranking"]]
    assert sorted(ranks) == ["depth", "etm", "etm+topography", "etm_ms"]
    # the engravings are found: f1 well above chance (about the prevalence, 0.2) on easy data
    assert ev.fold_scores("etm:ghs+sf").mean() > 0.5
    assert ev.test_score("etm:ghs+sf") > ev.config["positive_fraction_test"]
    # and at pixel resolution: ranked well above chance, f1 of the painted blocks
    assert ev.fold_scores("etm:ghs+sf", "pixel_roc_auc").mean() > 0.7
    assert 0.0 < ev.test_score("etm:ghs+sf", "pixel_f1") <= 1.0


def test_block_pixel_scores_weigh_blocks_by_their_labelled_pixels() -> None:
    from microtopo.learn._methods import BlockTable
    from microtopo.learn.evaluate import block_pixel_scores

    # two blocks of 4 x 4 px: one 75 % engraved (label 1), one 25 % engraved (label 0)
    table = BlockTable(
        labels=np.array([1, 0]), groups=np.zeros(2, np.int64), centres=np.zeros((2, 2)),
        sides=np.ones(2), block_px=np.array([4, 4]), origins_px=np.zeros((2, 2), np.int64),
        purity=np.array([0.75, 0.75]), valid_fraction=np.full(2, 0.5),
        n_labelled=np.array([16, 16]), X={}, feature_names={},
    )  # fmt: skip
    s = block_pixel_scores(table, np.array([0, 1]), np.array([0.9, 0.2]), positive=1)
    # 16 engraved pixels: 12 predicted (block 0), 4 missed; 4 false positives in block 0
    assert s["pixel_precision"] == pytest.approx(0.75) and s["pixel_recall"] == pytest.approx(0.75)
    assert s["pixel_iou"] == pytest.approx(12 / 20)
    # pairs (positive, negative): 12 x 12 won, 12 x 4 + 4 x 12 tied, 4 x 4 lost
    assert s["pixel_roc_auc"] == pytest.approx((144 + 0.5 * 96) / 256)


def test_report_files_exist_and_parse(ev, tmp_path) -> None:
    out = ev.save(tmp_path / "report")
    assert sorted(p.name for p in out.iterdir()) == sorted(REPORT_FILES)
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(ev.rows)
    assert {r["split"] for r in rows} == {"cv", "test"}
    assert float(rows[0]["f1"]) == pytest.approx(ev.rows[0]["f1"])
    assert all(int(r["n_estimators"]) >= 1 for r in rows)
    with open(out / "significance.csv", newline="") as f:
        sig = list(csv.DictReader(f))
    assert [s["metric"] for s in sig] == ["f1"] * (len(METHODS) - 1) + ["pixel_f1"] * (
        len(METHODS) - 1
    )
    assert float(rows[0]["pixel_roc_auc"]) == pytest.approx(ev.rows[0]["pixel_roc_auc"])
    assert all(0.0 <= float(s["randomization_p"]) <= 1.0 and 0.0 <= float(s["t_p"]) <= 1.0
               for s in sig)  # fmt: skip
    with open(out / "summary.csv", newline="") as f:
        assert [r["method"] for r in csv.DictReader(f)] == METHODS
    md = (out / "summary.md").read_text()
    assert f"| **\\*** | `{ev.best.name}`" in md and "## Significance" in md
    assert "pixel ROC AUC" in md and "fold pixel f1" in md
    assert "The paper's findings" in md and "Timings" in md
    with Image.open(out / "boxplot.png") as img:
        assert img.format == "PNG" and img.size[0] > 500
    info = json.loads((out / "evaluation.json").read_text())
    assert info["best"] == ev.best.name and info["n_folds"] == FOLDS
    timings = json.loads((out / "timings.json").read_text())
    assert timings["total"] > 0 and set(timings["extract"]) == {
        "surface_00", "surface_01", "surface_02",
    }  # fmt: skip
    with open(out / "folds.csv", newline="") as f:
        folds = list(csv.DictReader(f))
    fold_of_tile: dict[str, set[str]] = {}
    for r in folds:
        fold_of_tile.setdefault(r["tile"], set()).add(r["fold"])
    assert all(len(v) == 1 for v in fold_of_tile.values())
    with pytest.raises(MicrotopoIOError, match="overwrite"):
        ev.save(out)
    ev.save(out, overwrite=True)


def test_bad_protocols_are_refused(dataset) -> None:
    with pytest.raises(InputError, match="no surface"):
        evaluate(dataset, methods=["etm:ghs"], test=["surface_09"])
    with pytest.raises(InputError, match="at least 2 surfaces"):
        evaluate(dataset / "surface_00.ply", methods=["etm:ghs"])
    with pytest.raises(InputError, match="leave at least one"):
        evaluate(dataset, methods=["etm:ghs"], test=[0, 1, 2])
    with pytest.raises(InputError, match="unknown classifier"):
        evaluate(dataset, methods=["etm:ghs"], classifier="svm")
    with pytest.raises(InputError, match="tiles"):
        evaluate(dataset, methods=["etm:ghs"], block=BLOCK, n_folds=40, tile=TILE)
