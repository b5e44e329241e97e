"""The dense method in the evaluation: its training pixels, its scored pixels, its blocks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from microtopo.errors import InputError
from microtopo.learn import _dense_eval, evaluate
from microtopo.learn._dense_eval import DenseEvaluation, _block_owner, dense_options
from microtopo.learn._methods import BlockTable, Method, labelled_counts
from microtopo.learn.dense import pixels_per_surface
from microtopo.learn.evaluate import block_pixel_scores
from tests.learn.helpers import BLOCK, TILE, small_dataset

FAST = {"scales": [0.2, 0.8], "pixels": 1500, "classifier_params": {"max_iter": 10}}


def _table(labels: np.ndarray, origins: list[tuple[int, int]], side: int) -> BlockTable:
    n = len(origins)
    o = np.array(origins, dtype=np.int64)
    px = np.full(n, side, dtype=np.int64)
    counts = labelled_counts(labels, o, px)
    pos = np.array([np.sum(labels[r : r + side, c : c + side] == 1) for r, c in origins])
    lab = np.where(2 * pos > counts, 1, 0)
    purity = np.where(lab == 1, pos, counts - pos) / counts
    return BlockTable(
        labels=lab, groups=np.zeros(n, np.int64), centres=np.zeros((n, 2)),
        sides=px.astype(float), block_px=px, origins_px=o, purity=purity,
        valid_fraction=np.ones(n), n_labelled=counts, X={}, feature_names={},
    )  # fmt: skip


def _labels() -> np.ndarray:
    """An 8 x 8 map of four 4 x 4 blocks: 12, 4, 8 and 0 engraved pixels, 2 unlabelled."""
    lab = np.zeros((8, 8), dtype=np.int16)
    lab[0:3, 0:4] = 1  # block (0, 0): 12 engraved
    lab[0:4, 4] = 1  # block (0, 4): 4 engraved
    lab[4:6, 0:4] = 1  # block (4, 0): 8 engraved (a tie: labelled 0, the smaller)
    lab[7, 6:8] = -1  # block (4, 4): 14 labelled, none engraved
    return lab


ORIGINS = [(0, 0), (0, 4), (4, 0), (4, 4)]


def test_labelled_counts_and_block_owner() -> None:
    lab = _labels()
    table = _table(lab, ORIGINS, 4)
    assert table.n_labelled.tolist() == [16, 16, 16, 14]
    assert table.labels.tolist() == [1, 0, 0, 0]
    owner = _block_owner(table, 0, (9, 9))
    assert owner[0, 0] == 0 and owner[7, 7] == 3 and owner[8, 8] == -1 and owner[3, 5] == 1


def _evaluation(monkeypatch, probability: np.ndarray) -> DenseEvaluation:
    lab = _labels()
    maps = SimpleNamespace(raster=SimpleNamespace(labels=lab, rgb=None))
    monkeypatch.setattr(_dense_eval, "dense_probability", lambda *a, **k: probability)
    ev = DenseEvaluation(_table(lab, ORIGINS, 4), {0: maps}, {0: "s"}, dense_options(None),  # type: ignore[dict-item]
                         positive=1, seed=0, resolution=1.0)  # fmt: skip
    return ev


def test_a_block_constant_probability_scores_as_the_painted_blocks(monkeypatch) -> None:
    """The dense method is scored on the labelled pixels of the test blocks: a map that is
    constant on every block gives the block methods' painted scores exactly."""
    block_p = np.array([0.9, 0.7, 0.2, 0.1])
    prob = np.kron(block_p.reshape(2, 2), np.ones((4, 4))).astype(np.float32)
    ev = _evaluation(monkeypatch, prob)
    test = np.arange(4)
    truth, p, pred = ev._predict(test, None, [1.0], 0.5)  # type: ignore[arg-type]
    assert truth.size == 62 and p.size == 62  # 4 x 16 pixels, 2 unlabelled
    assert pred.tolist() == [1, 1, 0, 0]  # the majority of the pixels' classes
    from microtopo.learn.metrics import probability_scores

    dense = probability_scores(truth, p, positive=1)
    blocks = block_pixel_scores(ev.table, test, block_p, positive=1)
    for k in ("roc_auc", "average_precision", "f1", "iou", "precision", "recall"):
        assert dense[k] == pytest.approx(blocks[f"pixel_{k}"]), k


def test_block_votes_follow_the_label_rule_with_ties_to_the_smaller_label(monkeypatch) -> None:
    prob = np.zeros((8, 8), dtype=np.float32)
    prob[0:2, 0:4] = 0.8  # block 0: 8 of 16 predicted engraved -> a tie -> 0
    prob[0:4, 4:7] = 0.8  # block 1: 12 of 16 -> 1
    prob[4:8, 4:8] = np.nan  # block 3: no probability -> the negative class
    ev = _evaluation(monkeypatch, prob)
    truth, _, pred = ev._predict(np.arange(4), None, [1.0], 0.5)  # type: ignore[arg-type]
    assert pred.tolist() == [0, 1, 0, 0] and truth.size == 48


def test_dense_options_are_checked() -> None:
    with pytest.raises(InputError, match="unknown dense option"):
        dense_options({"trees": 3})
    with pytest.raises(InputError, match="pixels must be"):
        dense_options({"pixels": 2})
    with pytest.raises(InputError, match="no parameter"):
        dense_options({"classifier_params": {"n_estimators": 3}})
    assert Method.parse("Dense").is_dense and Method.parse("dense").name == "dense"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return small_dataset(tmp_path_factory.mktemp("dense-eval") / "synth", seed=0)


@pytest.fixture(scope="module")
def ev(dataset):
    return evaluate(dataset, methods=["etm:ghs+sf", "dense"], n_folds=3, block=BLOCK, tile=TILE,
                    classifier_params={"n_estimators": 10}, dense=FAST, seed=0)  # fmt: skip


def test_dense_rows_pair_with_the_block_methods(ev) -> None:
    dense = [r for r in ev.rows if r["method"] == "dense"]
    blocks = [r for r in ev.rows if r["method"] == "etm:ghs+sf"]
    assert [r["fold"] for r in dense] == [0, 1, 2, "test"]
    assert [r["n_test"] for r in dense] == [r["n_test"] for r in blocks]
    assert all(r["scales_px"] == dense[0]["scales_px"] for r in dense)
    # trained on the pixels of the training blocks only: fewer in a fold than in the test fit
    assert all(r["n_train"] < dense[-1]["n_train"] for r in dense[:-1])
    # it finds the (easy) engravings at pixel resolution
    assert ev.fold_scores("dense", "pixel_roc_auc").mean() > 0.8
    assert ev.test_score("dense", "pixel_f1") > 0.5
    summary = {r["method"]: r for r in ev.summary()}
    assert summary["dense"]["paper"] == "dense"
    # the paper's findings are about block methods: the dense model stays out of them
    check = ev.paper_check()
    assert check["best"] == "etm:ghs+sf" and check["proposal_is_best"]
    assert [r["representation"] for r in check["representation_ranking"]] == ["etm"]
    sig = ev.significance(metric="pixel_f1")
    assert sig[0]["method"] == ev.best_by("pixel_f1").name and sig[0]["n_pairs"] == 3


def test_training_pixels_of_a_split_lie_in_its_training_blocks(ev, dataset) -> None:
    """Sampled once per surface, restricted per split to the split's training blocks."""
    from microtopo.learn import dataset_surfaces, plan_extraction

    surfaces = dataset_surfaces(dataset)
    plan = plan_extraction(surfaces)
    maps = {s.index: plan.extract(s.read()) for s in surfaces[:2]}
    table = ev.blocks
    de = DenseEvaluation(table, maps, {0: "a", 1: "b"}, dense_options(FAST), positive=1,
                         seed=0, resolution=plan.resolution)  # fmt: skip
    de.sample([0, 1], lambda _label: None)
    train_idx = np.flatnonzero(np.isin(table.groups, [0, 1]))
    for g, s, rows in de.pool:
        assert np.all(rows >= 0) and np.all(table.groups[rows] == g)
        owner = _block_owner(table, g, maps[g].grid.shape).ravel()
        assert np.array_equal(owner[s.pixels], rows)
        assert set(rows.tolist()) <= set(train_idx.tolist())
    assert de.pixels == FAST["pixels"] and ev.config["dense"]["pixels"] == FAST["pixels"]
    auto = DenseEvaluation(table, maps, {0: "a", 1: "b"}, dense_options({**FAST, "pixels": None}),
                           positive=1, seed=0, resolution=plan.resolution)  # fmt: skip
    auto.sample([0, 1], lambda _label: None)
    assert auto.pixels == pixels_per_surface(2)  # the default: as train's for two surfaces


def test_dense_alone_uses_the_layout_blocks_and_refuses_stray_options(dataset) -> None:
    with pytest.raises(InputError, match="dense options"):
        evaluate(dataset, methods=["etm:ghs"], dense={"pixels": 100})
    alone = evaluate(dataset, methods=["dense"], n_folds=2, block=BLOCK, tile=TILE,
                     dense={**FAST, "context": False}, seed=0)  # fmt: skip
    assert [m.name for m in alone.methods] == ["dense"]
    assert alone.config["dense"]["context"] is False
    assert alone.test_score("dense", "pixel_roc_auc") > 0.8
