"""Do multi-scale ETM features beat the single scale? (issue 9; a script, not a test)

On a synthetic data set (``microtopo synth``; the last surface is the test surface, as in
``microtopo evaluate``), every surface is extracted once at the default scales
(W = 15.5, 31, 62, 124 px; ``multiscale``, direct filtering, so the W = 62 px scale *is* the
single-scale extraction), and two representations are described block by block with the
paper's GHS+SF:

- ``etm``: Ev and Ep at W = 62 px (the paper's proposal);
- ``etm_ms``: Ev and Ep at the four scales, features concatenated (8 channels).

Both describe the same blocks. Scores: F1 of the engraving class in spatially grouped
cross-validation on the training surfaces (paired by fold: Fisher's randomisation test and
the paired t-test) and on the test surface. Run::

    python benchmarks/multiscale_features.py [--points 4000000] [--surfaces 4] [--folds 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from microtopo.datasets import write_synthetic_dataset
from microtopo.features import Representation, block_features, representation, value_ranges
from microtopo.learn import (
    binary_scores,
    compare_paired,
    dataset_surfaces,
    make_classifier,
    plan_extraction,
    spatial_folds,
)
from microtopo.topography import DEFAULT_WINDOWS_PX, multiscale


def multiscale_etm(ms) -> Representation:
    """Ev and Ep at every scale as one representation (channels ``valleys_s0``, ...)."""
    channels = {}
    for k in range(ms.n_scales):
        channels[f"valleys_s{k}"] = ms.map(f"valleys_s{k}").astype(np.float64)
        channels[f"peaks_s{k}"] = ms.map(f"peaks_s{k}").astype(np.float64)
    return Representation(
        "etm_ms", channels, ms.grid, data=ms.count > 0, labels=ms.raster.labels, units=ms.units
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=4_000_000)
    ap.add_argument("--surfaces", type=int, default=4)
    ap.add_argument("--folds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--estimators", type=int, default=None)
    ap.add_argument("--data", type=Path, default=None, help="an existing synth folder")
    args = ap.parse_args()
    t0 = time.perf_counter()
    tmp = None
    folder = args.data
    if folder is None:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name) / "synth"
        write_synthetic_dataset(
            folder, n_surfaces=args.surfaces, n_points=args.points, seed=args.seed
        )
    surfaces = dataset_surfaces(folder)
    plan = plan_extraction(surfaces)
    main_scale = list(DEFAULT_WINDOWS_PX).index(62.0)
    reps: dict[str, list[Representation]] = {"etm": [], "etm_ms": []}
    for s in surfaces:
        cloud = s.read()
        ms = multiscale(cloud, resolution=plan.resolution, windows=DEFAULT_WINDOWS_PX)
        assert abs(ms.sigmas[main_scale] - plan.sigma) < 1e-9 * plan.sigma
        reps["etm"].append(representation(ms.scale(main_scale), "etm"))
        reps["etm_ms"].append(multiscale_etm(ms))
        del cloud, ms
    t_extract = time.perf_counter() - t0
    n = len(surfaces)
    train_ids = list(range(n - 1))
    X, meta = {}, {}
    for name, rs in reps.items():
        ranges = value_ranges([rs[i] for i in train_ids])
        parts = [
            block_features(r, feature="ghs+sf", block=3.0, group=g, value_range=ranges)
            for g, r in enumerate(rs)
        ]
        keep = [p.labels >= 0 for p in parts]
        X[name] = np.concatenate([p.X[k] for p, k in zip(parts, keep, strict=True)])
        meta[name] = {
            "labels": np.concatenate([p.labels[k] for p, k in zip(parts, keep, strict=True)]),
            "groups": np.concatenate([p.groups[k] for p, k in zip(parts, keep, strict=True)]),
            "centres": np.concatenate([p.centres[k] for p, k in zip(parts, keep, strict=True)]),
            "origins": np.concatenate([p.origins_px[k] for p, k in zip(parts, keep, strict=True)]),
        }
    a, b = meta["etm"], meta["etm_ms"]
    assert all(np.array_equal(a[k], b[k]) for k in a), "the two representations differ in blocks"
    y, groups = a["labels"].astype(int), a["groups"]
    is_train = np.isin(groups, train_ids)
    folds = spatial_folds(
        a["centres"][is_train],
        groups[is_train],
        block=3.0,
        labels=y[is_train],
        n_folds=args.folds,
        seed=args.seed,
    )
    params = {} if args.estimators is None else {"n_estimators": args.estimators}
    f1: dict[str, list[float]] = {"etm": [], "etm_ms": []}
    test_f1 = {}
    tr_idx, te_idx = np.flatnonzero(is_train), np.flatnonzero(~is_train)
    for name in f1:
        Xt = X[name][tr_idx]
        yt = y[tr_idx]
        for fit, val in folds:
            model = make_classifier(seed=args.seed, **params).fit(Xt[fit], yt[fit])
            f1[name].append(binary_scores(yt[val], model.predict(Xt[val]))["f1"])
        model = make_classifier(seed=args.seed, **params).fit(Xt, yt)
        test_f1[name] = binary_scores(y[te_idx], model.predict(X[name][te_idx]))["f1"]
    cmp = compare_paired(f1["etm_ms"], f1["etm"])
    print(f"data: {folder} ({n} surfaces, {len(y)} labelled blocks, {int(y.sum())} engraved)")
    print(f"resolution {plan.resolution:.4g} mm, W = 62 px -> sigma {plan.sigma:.4g} mm")
    print(f"features: etm {X['etm'].shape[1]} columns, etm_ms {X['etm_ms'].shape[1]} columns")
    for name in f1:
        v = np.asarray(f1[name])
        print(
            f"{name:7s} CV F1 {v.mean():.3f} +- {v.std(ddof=1):.3f}   test F1 {test_f1[name]:.3f}"
        )
    print(
        f"etm_ms - etm: {cmp.mean_difference:+.3f} (randomisation p = "
        f"{cmp.randomization.pvalue:.3g}, paired t p = {cmp.t.pvalue:.3g})"
    )
    print(f"time: extraction {t_extract:.0f} s, total {time.perf_counter() - t0:.0f} s")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
