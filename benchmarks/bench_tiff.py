"""Benchmark: encoding a float map's TIFF tiles (``encode_tiles``, what the out-of-core
writers and the Dask workers run), with microtopo's floating-point predictor against
tifffile's (imagecodecs' ``floatpred_encode``), in the same process, alternating; the
bytes are checked equal.

    python benchmarks/bench_tiff.py [--rows 2048] [--cols 16166] [--repeat 5]

A map like a topography (smooth, with NaN where there is no data), float32, compressed
with the default codec (zstd level 1 + predictor).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2048)
    ap.add_argument("--cols", type=int, default=16166)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    import tifffile

    import microtopo.io.tiff as tiff

    rng = np.random.default_rng(0)
    values = np.cumsum(rng.standard_normal((args.rows, args.cols)), axis=1).astype(np.float32)
    values *= 1e-3
    values[:, : args.cols // 10] = np.nan
    ours = tiff._float_predictor

    def encode(predictor) -> tuple[float, list[bytes]]:
        tiff._float_predictor = predictor
        t = time.perf_counter()
        out = [t for r0 in range(0, args.rows, tiff.TILE) for t in tiff.encode_tiles(values[r0:])]
        return time.perf_counter() - t, out

    theirs = tifffile.TIFF.PREDICTORS[3]
    encode(ours), encode(theirs)  # compile, warm up
    best = {"microtopo": np.inf, "tifffile": np.inf}
    for _ in range(args.repeat):
        for name, predictor in (("microtopo", ours), ("tifffile", theirs)):
            seconds, tiles = encode(predictor)
            best[name] = min(best[name], seconds)
            if name == "microtopo":
                mine = tiles
            elif tiles != mine:
                raise SystemExit("the predictors gave different bytes")
    tiff._float_predictor = ours
    mpix = args.rows * args.cols / 1e6
    print(f"encode_tiles of a {args.rows} x {args.cols} float32 map ({mpix:.1f} M pixels), zstd")
    for name, seconds in best.items():
        print(f"  {name + ' predictor':<22} {seconds:.3f} s  ({mpix / seconds:.0f} M pixels/s)")
    print(f"  ratio                  {best['tifffile'] / best['microtopo']:.2f}x faster")


if __name__ == "__main__":
    main()
