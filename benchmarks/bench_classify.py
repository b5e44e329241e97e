"""Benchmark: ``classify`` of a 12.3 M-point scan with a dense model, stage by stage.

Trains a dense model (``microtopo.learn.train`` defaults: scales chosen by cross-validation,
two stages) on three small synthetic surfaces at the paper's spacing (0.07 mm), or loads
``--model``; takes the scan of ``--scan`` (default ``/tmp/bench/s/surface_00.ply``, made with
``microtopo synth /tmp/bench/s --surfaces 1 --points 12300000 --seed 0`` when missing), then,
best of ``--repeat``:

- ``microtopo classify MODEL SCAN -o OUT`` as a user runs it (a fresh process: start-up,
  reading the PLY, classifying, writing the maps);
- in this process: ``extract`` alone at the model's resolution and sigma (the baseline), and
  ``classify`` of the loaded cloud with its stages (extraction, first-stage features and
  trees, context features and trees).

    python benchmarks/bench_classify.py [--scan PLY] [--repeat 3] [--model M] [--before TREE]

``--before TREE`` (a source tree: ``git worktree add TREE REV`` or ``git archive``) then
runs the command of TREE and of this checkout alternately, ``--repeat`` times each on the
same model file: wall and CPU seconds of every run, the ratio of the best walls, and
whether the two wrote the same ``probability.tif`` and ``labels.tif``, byte for byte.

Target on a 2-core machine: ``classify`` <= 10 s (see DESIGN.md, "Dense classification").
The machine's load average is printed with the figures: other jobs slow every stage.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from microtopo.learn import Model

DEFAULT_SCAN = Path("/tmp/bench/s/surface_00.ply")
STAGES = ("extract", "features", "trees", "context_features", "context_trees")


def _train() -> Model:
    """A dense model (``train`` defaults) on three small synthetic surfaces, 0.07 mm."""
    from microtopo.datasets import synthetic_scan
    from microtopo.io import write_points
    from microtopo.learn import dataset_surfaces, train

    with tempfile.TemporaryDirectory() as tmp:
        for seed in (1, 2, 3):
            scan = synthetic_scan(seed=seed, n_points=400_000, size=(44.0, 44.0))
            write_points(Path(tmp) / f"surface_{seed}.ply", scan)
        return train(dataset_surfaces(tmp))


def _scan(path: Path) -> Path:
    if not path.exists():
        print(f"making {path} (microtopo synth, about 80 s)", flush=True)
        subprocess.run(
            [sys.executable, "-m", "microtopo", "synth", str(path.parent), "--surfaces", "1",
             "--points", "12300000", "--seed", "0", "-q"],
            check=True,
        )  # fmt: skip
    return path


def _load() -> str:
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scan", type=Path, default=DEFAULT_SCAN)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--model", type=Path, help="use this dense model instead of training")
    parser.add_argument("--save-model", type=Path, help="save the trained model here")
    parser.add_argument("--no-cli", action="store_true", help="skip the command-line runs")
    parser.add_argument("--before", type=Path, metavar="TREE", help="also compare with TREE")
    args = parser.parse_args()

    import numba

    from microtopo import extract
    from microtopo.io import read_points
    from microtopo.learn import classify, load_model

    t = time.perf_counter()
    model = load_model(args.model) if args.model is not None else _train()
    t_train = time.perf_counter() - t
    print(f"model: scales {model.params['scales_px']} px, context {model.params['context']}, "
          f"{model.training['n_estimators']} trees, ready in {t_train:.1f} s")  # fmt: skip
    scan = _scan(args.scan)
    with tempfile.TemporaryDirectory() as tmp:
        model_path = args.save_model or Path(tmp) / "model.skops"
        model.save(model_path, overwrite=True)
        t_cli = []
        for k in range(0 if args.no_cli else args.repeat):
            cmd = [sys.executable, "-m", "microtopo", "classify", str(model_path), str(scan),
                   "-o", str(Path(tmp) / f"out{k}"), "-q"]  # fmt: skip
            t = time.perf_counter()
            subprocess.run(cmd, check=True)
            t_cli.append(time.perf_counter() - t)
        if args.before is not None:
            compare(args.before, model_path, scan, Path(tmp), args.repeat)
        t = time.perf_counter()
        cloud = read_points(scan)
        t_read = time.perf_counter() - t
        res, sig = model.resolution, model.sigma
        maps = extract(cloud, resolution=res, sigma=sig)  # compile
        print(f"scan: {len(cloud):,} points, grid {maps.grid.shape[0]} x {maps.grid.shape[1]}, "
              f"numba threads {numba.get_num_threads()}, read in {t_read:.2f} s")  # fmt: skip
        del maps
        t_ext = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            maps = extract(cloud, resolution=res, sigma=sig)
            t_ext.append(time.perf_counter() - t)
            del maps
        x = cloud.xyz[:, 0]
        classify(model, cloud.subset(np.flatnonzero(x < np.quantile(x, 0.05))))  # compile
        best: dict[str, float] = {}
        t_cls, cpu = [], []
        for _ in range(args.repeat):
            t, c = time.perf_counter(), time.process_time()
            result = classify(model, cloud)
            t_cls.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            if t_cls[-1] <= min(t_cls):
                best = dict(result.timings)
            del result
    e, c = min(t_ext), min(t_cls)
    print(f"load average {_load()}")
    if t_cli:
        print(f"microtopo classify (command) {min(t_cli):7.2f} s (best of {len(t_cli)}; "
              f"all {', '.join(f'{v:.1f}' for v in t_cli)})")  # fmt: skip
    print(f"extract alone                {e:7.2f} s (best of {args.repeat})")
    print(f"classify (in process)        {c:7.2f} s (best of {args.repeat}; "
          f"all {', '.join(f'{v:.1f}' for v in t_cls)}; CPU {min(cpu):.1f} s)")  # fmt: skip
    print("  stages of the best: " + ", ".join(f"{s} {best.get(s, 0.0):.2f}" for s in STAGES))
    print(f"ratio classify / extract: {c / e:.1f}x")


def compare(before: Path, model: Path, scan: Path, work: Path, repeat: int) -> None:
    """``microtopo classify`` of the tree ``before`` and of this checkout, alternating."""
    from bench_cli import run  # one child's wall, peak RSS, output and CPU

    here = Path(__file__).resolve().parents[1] / "src"
    trees = {"before": before.resolve() / "src", "after": here}
    walls: dict[str, list[float]] = {name: [] for name in trees}
    cpus: dict[str, list[float]] = {name: [] for name in trees}
    for k in range(repeat + 1):  # the first round fills each tree's numba cache
        for name, src in trees.items():
            cmd = [sys.executable, "-m", "microtopo", "classify", str(model), str(scan),
                   "-o", str(work / name), "-q", "--overwrite"]  # fmt: skip
            wall, _, _, cpu = run(cmd, {**os.environ, "PYTHONPATH": str(src)})
            if k:
                walls[name].append(wall)
                cpus[name].append(cpu)
    for name in trees:
        print(f"classify command ({name}): best {min(walls[name]):.2f} s (runs "
              f"{', '.join(f'{w:.2f}' for w in walls[name])}; CPU "
              f"{', '.join(f'{c:.2f}' for c in cpus[name])})")  # fmt: skip
    same = all(
        (work / "before" / f).read_bytes() == (work / "after" / f).read_bytes()
        for f in ("probability.tif", "labels.tif")
    )
    print(f"    after / before = {min(walls['after']) / min(walls['before']):.3f} (load "
          f"{_load()}); probability.tif and labels.tif identical: {same}")  # fmt: skip


if __name__ == "__main__":
    main()
