"""``microtopo evaluate`` end to end: the report, progress, parallel jobs, refusals."""

from __future__ import annotations

import csv
import json

import pytest

from microtopo.cli import main
from microtopo.learn import REPORT_FILES
from tests.learn.helpers import BLOCK, TILE, small_dataset

FAST = ["--folds", "3", "--block", str(BLOCK), "--tile", str(TILE), "--n-estimators", "8"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return small_dataset(tmp_path_factory.mktemp("cli-evaluate") / "synth", seed=4)


def read_results(folder):
    with open(folder / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_evaluate_writes_the_report(dataset, tmp_path, capsys) -> None:
    out = tmp_path / "report"
    argv = ["evaluate", str(dataset), "-o", str(out), "--methods", "etm:ghs", "depth:lbp", *FAST]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert "best:" in stdout and "summary.md" in stdout
    assert sorted(p.name for p in out.iterdir()) == sorted(REPORT_FILES)
    rows = read_results(out)
    assert len(rows) == 2 * 4 and {r["method"] for r in rows} == {"etm:ghs", "depth:lbp"}
    info = json.loads((out / "evaluation.json").read_text())
    assert info["test_surfaces"] == ["surface_02"] and info["classifier_params"] == {
        "n_estimators": 8
    }
    assert main(argv) == 2  # exists: refused without --overwrite
    assert "already exists" in capsys.readouterr().err
    assert main([*argv, "--overwrite", "-q", "--test", "surface_00"]) == 0
    info = json.loads((out / "evaluation.json").read_text())
    assert info["test_surfaces"] == ["surface_00"]


def test_two_jobs_give_the_same_scores(dataset, tmp_path, capsys) -> None:
    base = ["evaluate", str(dataset), "--methods", "etm:sf", *FAST, "-q"]
    assert main([*base, "-o", str(tmp_path / "one"), "--jobs", "1"]) == 0
    assert main([*base, "-o", str(tmp_path / "two"), "--jobs", "2"]) == 0
    one, two = read_results(tmp_path / "one"), read_results(tmp_path / "two")
    keys = ("method", "fold", "f1", "precision", "recall", "n_estimators")
    assert [[r[k] for k in keys] for r in one] == [[r[k] for k in keys] for r in two]
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--methods", "etm:nothing"], "unknown feature"),
        (["--methods", "stone:lbp"], "unknown representation"),
        (["--test", "surface_99"], "no surface"),
        (["--classifier", "svm"], "unknown classifier"),
        (["--classifier", "hgb", "--max-depth", "2", "--n-estimators", "5",
          "--learning-rate", "0.1", "--folds", "40"], "tiles"),
    ],
)  # fmt: skip
def test_bad_arguments_exit_2_with_one_line(dataset, tmp_path, capsys, extra, message) -> None:
    argv = [
        "evaluate",
        str(dataset),
        "-o",
        str(tmp_path / "r"),
        "--methods",
        "etm:ghs",
        *FAST,
        "-q",
    ]
    assert main([*argv, *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_missing_dataset(tmp_path, capsys) -> None:
    assert main(["evaluate", str(tmp_path / "none"), "-o", str(tmp_path / "r")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_the_dense_method_is_scored_next_to_the_block_methods(dataset, tmp_path, capsys) -> None:
    out = tmp_path / "dense"
    argv = ["evaluate", str(dataset), "-o", str(out), "--methods", "etm:ghs", "dense", *FAST,
            "--folds", "2", "--scales", "0.2,0.8", "--pixels", "400", "-q"]  # fmt: skip
    assert main(argv) == 0
    rows = read_results(out)
    dense = [r for r in rows if r["method"] == "dense"]
    blocks = [r for r in rows if r["method"] == "etm:ghs"]
    assert [r["fold"] for r in dense] == ["0", "1", "test"]
    assert [r["n_test"] for r in dense] == [r["n_test"] for r in blocks]  # the same blocks
    assert all(0.5 < float(r["pixel_roc_auc"]) <= 1.0 for r in dense)
    info = json.loads((out / "evaluation.json").read_text())
    assert info["dense"]["pixels"] == 400 and info["dense"]["scales"] == [0.2, 0.8]
    summary = (out / "summary.md").read_text()
    assert "| `dense` |" in summary and "Dense method: pixels 400" in summary
    with open(out / "significance.csv", newline="") as f:
        sig = list(csv.DictReader(f))
    assert {r["metric"] for r in sig} == {"f1", "pixel_f1"}


def test_dense_options_without_the_dense_method_are_refused(dataset, tmp_path, capsys) -> None:
    argv = ["evaluate", str(dataset), "-o", str(tmp_path / "r"), "--methods", "etm:ghs",
            "--pixels", "400", "-q"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--pixels belong(s) to the method dense" in err and err.count("\n") == 1
