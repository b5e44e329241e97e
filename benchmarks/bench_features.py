"""Benchmark: every block feature on every 2D representation of the default data set.

Generates the default synthetic data set (4 surfaces, 12.3 M points, 16.6 % engraved)
in memory one surface at a time, extracts its maps (``microtopo.extract``, defaults) and
keeps only the maps. The value ranges of every representation are computed once over the
four surfaces (``value_ranges``); then, for every representation and feature,
``block_features`` runs on each surface (default block and stride) and the total time and
the blocks per second are printed. The representations are built before the timing
(their build time is printed on its own); the JIT compile time is measured on a small
warm-up and is not in the timings.

    python benchmarks/bench_features.py [--points 12300000] [--block 3.0]
           [--features lbp,sift,hog,glcm,ghs,sf,ghs+sf,areal] [--representations ...]
    python benchmarks/bench_features.py --sweep 1,1.5,2,3,4,6,8

``--sweep`` measures instead how the block size changes the result (the note in
DESIGN.md): label purity of the blocks, and a quick classifier (scikit-learn's random
forest, 100 trees, balanced class weights, leave-one-surface-out) on the ETM GHS+SF
features: F1 of the engraved class per block and per pixel (block predictions painted
back onto the pixels that the kept blocks cover).

Target: no paper feature takes more than a few minutes for the whole data set on a
2-core machine.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="microtopo-bench-numba-"))

import numpy as np

import microtopo
from microtopo.datasets import synthetic_dataset
from microtopo.features import (
    block_features,
    representation,
    stack_block_features,
    value_ranges,
)

PAPER_FEATURES = ("lbp", "sift", "hog", "glcm", "ghs", "sf", "ghs+sf")
REPRESENTATIONS = ("color", "depth", "dgm", "etm")


def load_maps(n_points: int, seed: int) -> list[microtopo.TopographyMaps]:
    """Extract every surface of the default data set; keep the maps only."""
    out = []
    for spec in synthetic_dataset(n_points=n_points, seed=seed):
        t = time.perf_counter()
        cloud = spec.generate()
        t_gen = time.perf_counter() - t
        t = time.perf_counter()
        maps = microtopo.extract(cloud)
        t_ext = time.perf_counter() - t
        print(
            f"  {spec.name}: {len(cloud):,} points, grid {maps.grid.rows} x {maps.grid.cols} "
            f"at {maps.resolution:.4f} mm (generate {t_gen:.1f} s, extract {t_ext:.1f} s)",
            flush=True,
        )
        del cloud
        out.append(maps)
    return out


def warm_up() -> float:
    """Compile every kernel on a small extraction; returns the seconds spent."""
    t = time.perf_counter()
    g = np.mgrid[0:120, 0:120].reshape(2, -1).T * 0.1
    cloud = microtopo.PointCloud(
        np.c_[g, 0.02 * np.sin(g[:, 0] * 4)], rgb=np.full((len(g), 3), 100), units="mm"
    )
    maps = microtopo.extract(cloud, resolution=0.1, sigma=0.8)
    for rep in REPRESENTATIONS:
        for f in PAPER_FEATURES:
            block_features(maps, representation=rep, feature=f, block=1.0)
    block_features(maps, representation="topography", feature="areal", block=1.0)
    return time.perf_counter() - t


def bench(args: argparse.Namespace, all_maps: list[microtopo.TopographyMaps]) -> None:
    features = [f for f in args.features.split(",") if f]
    reps = [r for r in args.representations.split(",") if r]
    results: dict[tuple[str, str], tuple[int, float]] = {}
    for rep_name in [*reps, "topography"]:
        feats = [f for f in features if (f == "areal") == (rep_name == "topography")]
        if not feats:
            continue
        t = time.perf_counter()
        rep_list = [representation(m, rep_name) for m in all_maps]
        t_rep = time.perf_counter() - t
        t = time.perf_counter()
        ranges = value_ranges(rep_list)
        t_rng = time.perf_counter() - t
        print(
            f"\n{rep_name}: channels {rep_list[0].channel_names}, built in {t_rep:.2f} s, "
            f"value ranges in {t_rng:.2f} s: "
            + ", ".join(f"{c} {lo:.4g}..{hi:.4g}" for c, (lo, hi) in ranges.items()),
            flush=True,
        )
        for f in feats:
            t = time.perf_counter()
            parts = [
                block_features(r, feature=f, block=args.block, group=i, value_range=ranges)
                for i, r in enumerate(rep_list)
            ]
            dt = time.perf_counter() - t
            bf = stack_block_features(parts)
            results[(rep_name, f)] = (len(bf), dt)
            print(
                f"  {f:8s} {bf.X.shape[1]:5d} values  {len(bf):6d} blocks "
                f"({bf.n_skipped} skipped)  {dt:7.2f} s  {len(bf) / dt:9.0f} blocks/s",
                flush=True,
            )
    print("\nblocks/s (total seconds for the whole data set)")
    cols = [*reps, "topography"]
    print(f"{'feature':10s}" + "".join(f"{c:>20s}" for c in cols))
    for f in features:
        cells = []
        for c in cols:
            if (c, f) in results:
                n, dt = results[(c, f)]
                cells.append(f"{n / dt:10.0f} ({dt:5.1f} s)")
            else:
                cells.append("")
        print(f"{f:10s}" + "".join(f"{x:>20s}" for x in cells))


def sweep(args: argparse.Namespace, all_maps: list[microtopo.TopographyMaps]) -> None:
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.metrics import f1_score

    reps = [representation(m, "etm") for m in all_maps]
    ranges = value_ranges(reps)
    labels = [m.raster.labels for m in all_maps]
    print(
        "\nblock  px  blocks  engraved  purity  pure>=0.9  F1 block  F1 pixel  "
        "(ETM GHS+SF, leave-one-surface-out)"
    )
    for block in (float(b) for b in args.sweep.split(",")):
        parts = [
            block_features(r, feature="ghs+sf", block=block, group=i, value_range=ranges)
            for i, r in enumerate(reps)
        ]
        bf = stack_block_features(parts)
        ok = bf.labels >= 0
        y = bf.labels
        pred = np.full(len(bf), -1)
        for g in np.unique(bf.groups):
            train = ok & (bf.groups != g)
            test = ok & (bf.groups == g)
            clf = RandomForestClassifier(
                n_estimators=100,
                min_samples_leaf=2,
                class_weight="balanced_subsample",
                n_jobs=2,
                random_state=0,
            )
            clf.fit(bf.X[train], y[train])
            pred[test] = clf.predict(bf.X[test])
        f1_block = f1_score(y[ok], pred[ok], pos_label=1)
        truth, guess = [], []
        for g, lab in enumerate(labels):
            painted = bf.to_pixels(pred.astype(float), group=g)
            m = np.isfinite(painted) & (lab >= 0)
            truth.append(lab[m])
            guess.append(painted[m] >= 0.5)
        f1_pixel = f1_score(np.concatenate(truth), np.concatenate(guess), pos_label=1)
        print(
            f"{block:5.1f} {int(bf.block_px[0]):3d} {len(bf):7d}  {np.mean(y[ok] == 1):8.3f}  "
            f"{np.nanmean(bf.purity):6.3f}  {np.mean(bf.purity >= 0.9):9.3f}  "
            f"{f1_block:8.3f}  {f1_pixel:8.3f}",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=12_300_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--block", type=float, default=None, help="block side, mm")
    parser.add_argument("--features", default=",".join([*PAPER_FEATURES, "areal"]))
    parser.add_argument("--representations", default=",".join(REPRESENTATIONS))
    parser.add_argument("--sweep", default="", help="comma-separated block sizes, mm")
    args = parser.parse_args()
    print(f"JIT warm-up (compile, empty cache): {warm_up():.1f} s")
    print(f"default data set, {args.points:,} points:")
    all_maps = load_maps(args.points, args.seed)
    if args.sweep:
        sweep(args, all_maps)
    else:
        bench(args, all_maps)


if __name__ == "__main__":
    main()
