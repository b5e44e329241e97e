"""Dense model against block models at pixel resolution, on a labelled data set.

Trains every model on all surfaces but the test surface (default: the last), classifies
the test surface and scores the per-pixel probability map against its pixel labels
(ROC AUC, average precision, and f1 / IoU of the engraved class at each model's own
threshold). The block models are classified as ``microtopo classify`` does (blocks every
half block, probabilities averaged per pixel).

    microtopo synth /tmp/synth4          # the default synthetic data set
    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/dense_vs_blocks.py /tmp/synth4

``--seeds 0 1 2`` trains the dense model once per seed (``train(..., seed=s)``: the
sampled pixels, the folds of the scale choice and of the context stage, the boosters),
one row each, and prints the chosen scales; a seed moves the dense f1 by several
hundredths on this data set, so compare settings over several.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--test", default="-1", help="test surface (name or index)")
    parser.add_argument(
        "--blocks", nargs="*", default=["etm:ghs+sf", "etm_ms:ghs+sf"], help="block methods"
    )
    parser.add_argument(
        "--seeds", nargs="+", type=int, default=[0], help="seeds of the dense model (default 0)"
    )
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()

    from microtopo.learn import classify, dataset_surfaces, select_surfaces, train

    surfaces = dataset_surfaces(args.dataset)
    test = select_surfaces(surfaces, [args.test])[0]
    training = [s for s in surfaces if s is not test]
    cloud = test.read()
    runs: list[tuple[str, dict]] = [
        ("dense" if len(args.seeds) == 1 and args.seeds[0] == 0 else f"dense seed {s}", {"seed": s})
        for s in args.seeds
    ]
    runs += [(f"blocks {m}", {"model": "blocks", "method": m}) for m in args.blocks]
    out = []
    print(f"{'model':<24} {'AUC':>6} {'AP':>6} {'f1':>6} {'IoU':>6} {'thr':>6} "
          f"{'train s':>8} {'classify s':>10}  scales px")  # fmt: skip
    for name, kw in runs:
        t = time.perf_counter()
        model = train(training, **kw)
        t_train = time.perf_counter() - t
        t = time.perf_counter()
        result = classify(model, cloud)
        t_cls = time.perf_counter() - t
        px = (result.scores() or {})["pixels"]
        row = {"model": name, **{k: px[k] for k in ("roc_auc", "average_precision", "f1", "iou")},
               "threshold": result.threshold, "train_s": t_train, "classify_s": t_cls,
               "params": {k: model.params.get(k) for k in ("scales_px", "block_px")}}  # fmt: skip
        out.append(row)
        print(f"{name:<24} {px['roc_auc']:6.3f} {px['average_precision']:6.3f} {px['f1']:6.3f} "
              f"{px['iou']:6.3f} {result.threshold:6.3f} {t_train:8.1f} {t_cls:10.1f}  "
              f"{model.params.get('scales_px') or ''}", flush=True)  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
