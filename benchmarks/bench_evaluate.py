"""Benchmark: the paper's whole evaluation grid on the default data set, and the classifiers.

Runs ``microtopo.learn.evaluate`` (what ``microtopo evaluate DATASET -o REPORT --jobs 2``
runs) on the default synthetic data set -- 4 surfaces, 12.3 M points, written with
``microtopo synth`` into a temporary folder unless ``--dataset`` gives one -- and prints the
time of every stage, the total against the target (the whole grid in at most 20 minutes
on a 2-core machine), the parallel speed-up of the fits (the sum of the fit times over the
wall time of the fitting stage, measured in the same run), and the results table.

``--compare`` instead runs a subset of the grid (the ETM methods and the strongest
baselines) once per classifier -- microtopo's RUSBoost (default, and with the textbook
uniform weights), imbalanced-learn's RUSBoostClassifier with its default stumps and with
depth-3 trees at learning rate 0.1, and gradient boosting with balanced class weights --
and prints the mean f1 of every method with each, the fitted estimators and the fit time
relative to the default RUSBoost (the measurements behind the classifier decision in
``microtopo.learn._boost``).

    python benchmarks/bench_evaluate.py [--dataset DIR] [--jobs 2] [--report DIR]
    python benchmarks/bench_evaluate.py --compare [--dataset DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="microtopo-bench-numba-"))

import numpy as np

from microtopo.datasets import write_synthetic_dataset
from microtopo.learn import evaluate

TARGET_S = 20 * 60
COMPARE_METHODS = [
    "etm:ghs+sf",
    "etm:ghs",
    "etm:sf",
    "etm:lbp",
    "depth:lbp",
    "depth:glcm",
    "dgm:glcm",
    "color:glcm",
]
CLASSIFIERS: list[tuple[str, str, dict[str, Any]]] = [
    ("rusboost (default)", "rusboost", {}),
    ("rusboost weights=uniform", "rusboost", {"weights": "uniform"}),
    ("imblearn stumps, lr 1", "imblearn-rusboost", {"estimator": None, "learning_rate": 1.0}),
    ("imblearn depth 3, lr 0.1", "imblearn-rusboost", {}),
    ("hgb class_weight=balanced", "hgb", {}),
]


def dataset_folder(args: argparse.Namespace) -> Path:
    if args.dataset:
        return Path(args.dataset)
    folder = Path(tempfile.mkdtemp(prefix="microtopo-bench-")) / "dataset"
    t = time.perf_counter()
    write_synthetic_dataset(folder, n_points=args.points, seed=args.seed)
    print(f"wrote the default data set ({args.points:,} points) in {time.perf_counter() - t:.1f} s")
    return folder


def run_grid(args: argparse.Namespace, folder: Path) -> None:
    t = time.perf_counter()
    ev = evaluate(folder, n_jobs=args.jobs, quiet=False, seed=args.seed)
    wall = time.perf_counter() - t
    tm = ev.timings
    print("\nstage                                   seconds")
    print(f"choosing the resolution (read all)      {tm['plan']:8.1f}")
    for name, s in tm["extract"].items():
        print(f"read + extract + representations {name:7s}{s:7.1f}")
    print(f"features (all methods, all surfaces)    {sum(tm['features'].values()):8.1f}")
    serial = sum(r["fit_s"] for r in ev.rows)
    print(f"fits, wall ({args.jobs} jobs)                    {tm['fit_total']:8.1f}")
    print(
        f"fits, sum of fit times                  {serial:8.1f}  "
        f"(speed-up {serial / max(tm['fit_total'], 1e-9):.2f}x)"
    )
    verdict = "within" if wall <= TARGET_S else "OVER"
    print(f"total                                   {wall:8.1f}  ({verdict} the 20 min target)")
    print(f"\n{'method':24s} {'f1 (10-fold CV)':>17s} {'test f1':>8s} {'estimators':>11s}")
    for r in ev.summary():
        star = "*" if r["best"] else " "
        print(
            f"{star}{r['method']:23s} {r['f1_mean']:8.3f} ± {r['f1_sd']:.3f} "
            f"{r['test_f1']:8.3f} {r['n_estimators_min']:5d}-{r['n_estimators_max']}"
        )
    check = ev.paper_check()
    cmp = check.get("proposal_vs_best_baseline")
    if cmp:
        print(
            f"\nETM GHS+SF vs best baseline {check['best_baseline']}: "
            f"{cmp['mean_difference']:+.3f}, "
            f"randomisation p {cmp['randomization_p']:.3g}, t-test p {cmp['t_p']:.3g}"
        )
    if args.report:
        ev.save(args.report, overwrite=True)
        print(f"report written to {args.report}")


def run_compare(args: argparse.Namespace, folder: Path) -> None:
    table: dict[str, dict[str, float]] = {}
    info: dict[str, tuple[float, str]] = {}
    for label, name, params in CLASSIFIERS:
        t = time.perf_counter()
        ev = evaluate(
            folder,
            methods=COMPARE_METHODS,
            classifier=name,
            classifier_params=params,
            n_jobs=args.jobs,
            seed=args.seed,
        )
        fit = sum(r["fit_s"] for r in ev.rows)
        ests = [r["n_estimators"] for r in ev.rows if r["n_estimators"] is not None]
        table[label] = {m.name: float(np.mean(ev.fold_scores(m))) for m in ev.methods}
        info[label] = (fit, f"{min(ests)}-{max(ests)}")
        print(f"{label}: {time.perf_counter() - t:.0f} s", flush=True)
    base_fit = info[CLASSIFIERS[0][0]][0]
    print(
        f"\n{'mean f1 over 10 folds':28s}"
        + "".join(f"{m:>12s}" for m in COMPARE_METHODS)
        + f"{'mean':>8s}{'estimators':>12s}{'fit time':>10s}"
    )
    for label, row in table.items():
        vals = [row[m] for m in COMPARE_METHODS]
        fit, ests = info[label]
        print(
            f"{label:28s}"
            + "".join(f"{v:12.3f}" for v in vals)
            + f"{np.mean(vals):8.3f}{ests:>12s}{fit / base_fit:9.2f}x"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--dataset", help="a data set folder (default: write the default one)")
    parser.add_argument("--points", type=int, default=12_300_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--report", help="also write the report into this folder")
    parser.add_argument("--compare", action="store_true", help="compare the classifiers")
    args = parser.parse_args()
    folder = dataset_folder(args)
    if args.compare:
        run_compare(args, folder)
    else:
        run_grid(args, folder)


if __name__ == "__main__":
    main()
