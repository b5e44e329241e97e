"""Benchmark: the dense 3D descriptors against the ETM, on the same synthetic scan.

The paper found dense local 3D descriptors both weaker and more expensive than its maps.
This measures the cost side in one process, on one synthetic scan
(``microtopo.datasets.synthetic_scan``, default 1 million points, 70 x 70 mm):

- **ETM**: ``microtopo.extract`` (support plane, raster, enhanced maps) plus the ETM's
  GHS+SF block features (default 3 mm blocks): the paper's method;
- **dense 3D**: the ``3d`` representation (points in support coordinates, raster order),
  the normals of every point, and each descriptor **per point** over a spatially
  contiguous run of ``--sample`` points (mean-pooled as it goes, so the memory stays
  bounded), extrapolated to the whole scan: what describing every point costs;
- **at the block centres**: each descriptor on the same blocks as GHS+SF, one query per
  block (what ``microtopo evaluate --methods 3d`` computes; normals only where needed).

Printed: seconds, microseconds per point, seconds per data set (the scan), and the ratio
dense 3D / ETM, all measured here; JIT compilation happens in a warm-up before the timings.

    python benchmarks/bench_descriptors3d.py [--points 1000000] [--sample 200000]
           [--descriptors pfh,fpfh,shot,3dsc] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from typing import TypeVar

os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="microtopo-bench-numba-"))

import numpy as np

import microtopo
from microtopo.datasets import synthetic_scan
from microtopo.descriptors3d import describe
from microtopo.features import FPFH, block_features, cloud_representation

DESCRIPTORS = ("pfh", "fpfh", "shot", "3dsc")
T = TypeVar("T")


def warm_up() -> float:
    """Compile every kernel on a small scan; returns the seconds spent."""
    t = time.perf_counter()
    cloud = synthetic_scan(seed=1, n_points=40_000, size=(14.0, 14.0))
    maps = microtopo.extract(cloud)
    block_features(maps, feature="ghs+sf")
    rep = cloud_representation(cloud, maps)
    for name in DESCRIPTORS:
        block_features(rep, feature=name)
        describe(
            rep.pointset(0.2), name, radius=0.3, indices=np.arange(500), groups=np.zeros(500, int)
        )
    return time.perf_counter() - t


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    """``fn()`` and the seconds it took."""
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--sample", type=int, default=200_000, help="points described densely")
    parser.add_argument("--descriptors", default=",".join(DESCRIPTORS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    names = [d for d in args.descriptors.split(",") if d]
    print(f"JIT warm-up (compile, empty cache): {warm_up():.1f} s")

    cloud = synthetic_scan(seed=args.seed, n_points=args.points)
    n = len(cloud)
    maps, t_extract = timed(lambda: microtopo.extract(cloud))
    bf, t_ghs = timed(lambda: block_features(maps, feature="ghs+sf"))
    t_etm = t_extract + t_ghs
    print(
        f"\nscan: {n:,} points, resolution {maps.resolution:.4f} mm, {len(bf)} blocks of "
        f"{bf.block:g} mm\nETM: extract {t_extract:.2f} s + GHS+SF {t_ghs:.2f} s = {t_etm:.2f} s "
        f"({1e6 * t_etm / n:.2f} us/point)"
    )

    rep, t_rep = timed(lambda: cloud_representation(cloud, maps))
    radius, normal_radius = FPFH().radii(maps.resolution)  # the defaults
    ps = rep.pointset(normal_radius)
    _, t_tree = timed(lambda: ps.tree)
    _, t_normals = timed(lambda: ps.ensure_normals(np.arange(n)))
    base = t_rep + t_tree + t_normals
    print(
        f"\ndense 3D, radius {radius:.4f} mm ({radius / maps.resolution:.2f} px), normal "
        f"radius {normal_radius:.4f} mm:\n  3d representation {t_rep:.2f} s, k-d tree "
        f"{t_tree:.2f} s, normals of every point {t_normals:.2f} s "
        f"({1e6 * t_normals / n:.2f} us/point)"
    )
    start = (n - min(args.sample, n)) // 2
    run = np.arange(start, start + min(args.sample, n))
    print(
        f"\n  per point, {len(run):,} contiguous points, extrapolated to the scan "
        f"(+ representation, tree and normals):"
    )
    print(f"  {'descriptor':10s} {'us/point':>9s} {'s/scan':>8s} {'dense3D/ETM':>12s}")
    for name in names:
        _, dt = timed(
            lambda name=name: describe(
                ps, name, radius=radius, indices=run, groups=np.zeros(len(run), dtype=np.int64)
            )
        )
        per_point = dt / len(run)
        total = base + per_point * n
        print(f"  {name:10s} {1e6 * per_point:9.2f} {total:8.1f} {total / t_etm:12.1f}")

    print(f"\n  at the {len(bf)} block centres (fresh point set: normals only where needed):")
    print(f"  {'descriptor':10s} {'s':>8s} {'us/point':>9s} {'dense3D/ETM':>12s}")
    for name in names:
        fresh, t_fresh = timed(lambda: cloud_representation(cloud, maps))
        out, dt = timed(lambda name=name, fresh=fresh: block_features(fresh, feature=name))
        total = t_fresh + dt
        print(
            f"  {name:10s} {total:8.2f} {1e6 * total / n:9.2f} {total / t_etm:12.2f}"
            f"   ({len(out)} blocks, {out.n_skipped} skipped)"
        )


if __name__ == "__main__":
    main()
