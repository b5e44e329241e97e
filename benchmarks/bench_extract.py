"""Benchmark: plane + rasterize + extract on the paper's data size (12.3 M points).

Runs microtopo's extraction and, in the same process on the same cloud with the same
resolution and sigma, a straightforward numpy/scipy implementation of the same steps
(covariance + eigh, projection by matrix product, ``np.bincount`` aggregation, normalised
``scipy.ndimage.gaussian_filter``), then prints both times, their ratio, the JIT compile
time (measured with an empty numba cache) and the peak memory.

    python benchmarks/bench_extract.py [--points 12300000] [--repeat 7] [--data synthetic]

The cloud (``--data synthetic``: one surface of microtopo's synthetic rock-art generator at
0.07 mm spacing; ``--data grid``: a tilted, bent, jittered grid) is generated first and
saved; the measurement runs in a child process that only loads it, so the peak RSS reported
is that of the extraction (plus the cloud it holds), not of the generator.

Targets on a 2-core machine: >= 10x the straightforward version, <= 1.5 s, <= 3 GB.
The best of several runs is reported: on a virtual machine a run whose fresh maps land on
memory the host must back again can take twice as long (see DESIGN.md, "Speed").
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

# measure the real compile time: an empty on-disk cache for this run
os.environ.setdefault("NUMBA_CACHE_DIR", tempfile.mkdtemp(prefix="microtopo-bench-numba-"))

import numpy as np
from scipy import ndimage


def make_cloud(n_points: int, seed: int = 0) -> np.ndarray:
    """A scanned-looking patch: jittered grid, tilted and turned, bent, with micro-relief."""
    rng = np.random.default_rng(seed)
    side = int(np.sqrt(n_points))
    spacing = 0.07  # mm: 12.3 M points cover about 245 x 245 mm
    i, j = np.meshgrid(np.arange(side, dtype=np.float64), np.arange(side, dtype=np.float64))
    x = (i.ravel() + rng.uniform(-0.25, 0.25, side * side)) * spacing
    y = (j.ravel() + rng.uniform(-0.25, 0.25, side * side)) * spacing
    del i, j
    z = 0.002 * (x - x.mean()) ** 2 / 10 + 0.05 * np.sin(x / 3.0) * np.cos(y / 4.0)
    z += 0.02 * rng.standard_normal(z.size)
    a, b = np.radians(25.0), np.radians(10.0)
    rot = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1.0]]) @ np.array(
        [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    )
    xyz = np.empty((x.size, 3))
    for k in range(3):
        xyz[:, k] = rot[k, 0] * x + rot[k, 1] * y + rot[k, 2] * z + 1000.0 * (k + 1)
    return xyz


def straightforward(xyz: np.ndarray, resolution: float, sigma_px: float) -> dict[str, np.ndarray]:
    """The same steps with plain numpy/scipy, as a user would write them."""
    origin = xyz.mean(axis=0)
    centred = xyz - origin
    _evals, evecs = np.linalg.eigh(np.cov(centred.T))
    normal, e1 = evecs[:, 0], evecs[:, 2]
    if normal[2] < 0:
        normal = -normal
    e2 = np.cross(normal, e1)
    local = centred @ np.stack([e1, e2, normal]).T
    del centred
    u, v, depth = local[:, 0], local[:, 1], -local[:, 2]
    col = np.floor((u - u.min()) / resolution).astype(np.int64)
    row = np.floor((v.max() - v) / resolution).astype(np.int64)
    rows, cols = row.max() + 1, col.max() + 1
    pix = row * cols + col
    count = np.bincount(pix, minlength=rows * cols).reshape(rows, cols)
    total = np.bincount(pix, weights=depth, minlength=rows * cols).reshape(rows, cols)
    valid = count > 0
    d = np.where(valid, total / np.maximum(count, 1), 0.0)

    def smooth(a: np.ndarray) -> np.ndarray:
        return ndimage.gaussian_filter(a, sigma_px, mode="constant", truncate=4.0)

    weight = smooth(valid.astype(np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        smoothed = smooth(d) / weight
        topo = np.where(valid, d - smoothed, np.nan)
        tv = np.where(valid & (topo > 0), topo, 0.0)
        tp = np.where(valid & (topo < 0), -topo, 0.0)
        floor = 1e-3 * resolution
        ev = np.log(np.maximum(smooth(tv) / weight, floor))
        ep = np.log(np.maximum(smooth(tp) / weight, floor))
    return {"topography": topo, "valleys": ev, "peaks": ep}


def measure(path: str, repeat: int) -> int:
    """Child process: load the cloud, time microtopo and the straightforward version."""
    import microtopo

    t = time.perf_counter()
    warm = make_cloud(40_000)
    microtopo.extract(warm, sigma=0.5)
    jit_s = time.perf_counter() - t
    t = time.perf_counter()
    microtopo.extract(warm, sigma=0.5)
    small_s = time.perf_counter() - t
    del warm

    xyz = np.load(path)
    cloud = microtopo.PointCloud(xyz)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB
    ours = []
    for i in range(repeat):
        t = time.perf_counter()
        maps = microtopo.extract(cloud)
        ours.append(time.perf_counter() - t)
        if i < repeat - 1:
            del maps
    rss_ours = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    resolution, sigma_px, grid = maps.resolution, maps.sigma_px, maps.grid
    timings = dict(maps.timings)
    ours_topo = maps.topography.copy()
    del maps

    t = time.perf_counter()
    ref = straightforward(xyz, resolution, sigma_px)
    base_s = time.perf_counter() - t
    best = min(ours)

    print(f"points                   {len(xyz):,}")
    print(
        f"grid                     {grid.rows} x {grid.cols} px at {resolution:.4g} "
        f"(estimated spacing), sigma {sigma_px:.3g} px (W = {6 * sigma_px:.0f} px)"
    )
    print(
        f"microtopo extract        {best:.3f} s (best of {repeat}: "
        f"{', '.join(f'{x:.3f}' for x in ours)})"
    )
    print("  stages                 " + ", ".join(f"{k} {v:.3f}" for k, v in timings.items()))
    print(f"straightforward numpy    {base_s:.3f} s")
    print(f"ratio                    {base_s / best:.1f}x faster")
    print(f"JIT compile (first call) {jit_s:.2f} s (empty cache)")
    print(f"then, on 40 k points     {small_s:.3f} s")
    print(
        f"peak RSS                 {rss_ours:.2f} GB during microtopo "
        f"({rss_before:.2f} GB holding the cloud before)"
    )
    if ref["topography"].shape == ours_topo.shape:
        ok = np.isfinite(ref["topography"]) & np.isfinite(ours_topo)
        diff = np.abs(ours_topo[ok] - ref["topography"][ok]).max()
        span = np.ptp(ref["topography"][ok])
        print(f"max |T - T_numpy|        {diff:.3g} (T spans {span:.3g})")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--points", type=int, default=12_300_000)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--data", choices=("synthetic", "grid"), default="synthetic")
    parser.add_argument("--measure", metavar="NPY", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        return measure(args.measure, args.repeat)

    with tempfile.TemporaryDirectory(prefix="microtopo-bench-") as tmp:
        path = os.path.join(tmp, "cloud.npy")
        t = time.perf_counter()
        if args.data == "synthetic":
            from microtopo.datasets import synthetic_scan

            side = float(np.sqrt(args.points) * 0.07)
            xyz = synthetic_scan(seed=0, size=(side, side), spacing=0.07).xyz
        else:
            xyz = make_cloud(args.points)
        np.save(path, xyz)
        print(f"cloud                    {args.data}, generated in {time.perf_counter() - t:.1f} s")
        del xyz
        cmd = [sys.executable, __file__, "--measure", path, "--repeat", str(args.repeat)]
        return subprocess.run(cmd, check=False).returncode


if __name__ == "__main__":
    sys.exit(main())
