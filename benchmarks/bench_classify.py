"""Benchmark: ``classify`` of a 12.3 M-point scan with a dense model, against extraction.

Trains a dense model (``microtopo.learn.train`` defaults: scales chosen by cross-validation,
two stages) on three small synthetic surfaces, generates one synthetic rock-art scan of
``--points`` points at the same spacing (0.07 mm; the paper's size by default), then times
in the same process, best of ``--repeat``:

- ``extract`` alone at the model's resolution and sigma (the baseline), and
- ``classify`` (extraction, per-pixel features band by band, both stages of trees),

and prints both, the ratio, and the breakdown of classify (features, trees).

    python benchmarks/bench_classify.py [--points 12300000] [--repeat 3]

Target on a 2-core machine: classify <= 10 s (see DESIGN.md, "Dense classification").
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _train():  # type: ignore[no-untyped-def]
    """A dense model (``train`` defaults) on three small synthetic surfaces, 0.07 mm."""
    from microtopo.datasets import synthetic_scan
    from microtopo.io import write_points
    from microtopo.learn import dataset_surfaces, train

    with tempfile.TemporaryDirectory() as tmp:
        for seed in (1, 2, 3):
            scan = synthetic_scan(seed=seed, n_points=400_000, size=(44.0, 44.0))
            write_points(Path(tmp) / f"surface_{seed}.ply", scan)
        return train(dataset_surfaces(tmp))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=12_300_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--model", type=Path, help="use this dense model instead of training")
    parser.add_argument("--save-model", type=Path, help="save the trained model here")
    args = parser.parse_args()

    import numba

    from microtopo import extract
    from microtopo.datasets import synthetic_scan
    from microtopo.learn import classify, load_model

    t = time.perf_counter()
    model = load_model(args.model) if args.model is not None else _train()
    t_train = time.perf_counter() - t
    if args.save_model is not None:
        model.save(args.save_model, overwrite=True)
    print(f"model: scales {model.params['scales_px']} px, context {model.params['context']}, "
          f"{model.training['n_estimators']} trees, trained in {t_train:.1f} s")  # fmt: skip
    side = 0.07 * args.points**0.5  # the paper's spacing at any size
    cloud = synthetic_scan(seed=0, n_points=args.points, size=(side, side))
    kw = {"resolution": model.resolution, "sigma": model.sigma}
    maps = extract(cloud, **kw)  # compile
    print(f"scan: {len(cloud):,} points, grid {maps.grid.shape[0]} x {maps.grid.shape[1]}, "
          f"numba threads {numba.get_num_threads()}")  # fmt: skip
    del maps
    t_ext = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        maps = extract(cloud, **kw)
        t_ext.append(time.perf_counter() - t)
        del maps
    x = cloud.xyz[:, 0]
    corner = np.flatnonzero(x < np.quantile(x, 0.05))
    classify(model, cloud.subset(corner))  # compile the kernels on a strip of the scan
    best = None
    t_cls = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        result = classify(model, cloud)
        t_cls.append(time.perf_counter() - t)
        if best is None or t_cls[-1] <= min(t_cls):
            best = dict(result.timings)
        del result
    e, c = min(t_ext), min(t_cls)
    assert best is not None
    print(f"extract alone  {e:7.2f} s (best of {args.repeat})")
    print(f"classify       {c:7.2f} s (best of {args.repeat}): extract {best['extract']:.2f}, "
          f"features {best['features']:.2f}, trees {best['trees']:.2f}")  # fmt: skip
    print(f"ratio classify / extract: {c / e:.1f}x")


if __name__ == "__main__":
    main()
