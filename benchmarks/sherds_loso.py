"""Leave-one-sherd-out on the SnowVision sherds with ``microtopo train`` defaults.

For every sherd: train on the others (``microtopo.learn.train`` with its defaults, or
``--model blocks`` and its options), classify the held-out sherd and score the per-point
probability against its labels (ROC AUC, average precision, f1 and IoU at the model's
threshold); the raw topography -T of the same extraction is the baseline (the labels are
raised relief). Prints one row per sherd and the mean.

    python tools/sherds_to_ply.py ../shared/data/real/snowvision-sherds-train /tmp/sherds
    NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/sherds_loso.py /tmp/sherds
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="labelled sherd PLYs (tools/sherds_to_ply.py)")
    parser.add_argument("--model", default="dense", choices=["dense", "blocks"])
    parser.add_argument("--block", default=None, help="block model: side (mm) or auto")
    parser.add_argument("--classifier", default=None)
    parser.add_argument("--only", nargs="+", help="hold out only these sherds")
    parser.add_argument("--part", default="1/1", help="K/N: the K-th of N interleaved parts")
    parser.add_argument("--json", type=Path, help="write the rows here")
    args = parser.parse_args()

    import microtopo
    from microtopo.learn import classify, dataset_surfaces, train
    from microtopo.learn.metrics import probability_scores

    surfaces = dataset_surfaces(args.folder)
    rows = []
    k, n = (int(v) for v in args.part.split("/"))
    held = [s for s in surfaces if not args.only or s.name in args.only][k - 1 :: n]
    print(f"{'sherd':<14} {'points':>7} {'AUC':>6} {'AP':>6} {'f1':>6} {'IoU':>6} "
          f"{'-T AUC':>7} {'train s':>8} {'scales px / block':>20}")  # fmt: skip
    for s in held:
        t0 = time.perf_counter()
        block = None
        if args.block is not None:
            block = args.block if args.block == "auto" else float(args.block)
        model = train(
            [x for x in surfaces if x is not s],
            model=args.model,
            block=block,
            classifier=args.classifier,
        )
        t_train = time.perf_counter() - t0
        cloud = s.read()
        result = classify(model, cloud)
        per = result.at_points()
        sc = probability_scores(cloud.labels, per["probability"], threshold=result.threshold)
        topo = result.maps.at_points(["topography"])["topography"]
        raw = probability_scores(cloud.labels, -np.asarray(topo, dtype=np.float64))
        what = (
            model.params["scales_px"] if model.kind == "dense" else f"{model.params['block_px']} px"
        )
        row = {
            "sherd": s.name,
            "points": len(cloud),
            **{k: sc[k] for k in ("roc_auc", "average_precision", "f1", "iou")},
            "raw_auc": raw["roc_auc"],
            "train_s": t_train,
            "scales_or_block": what,
            "threshold": result.threshold,
        }
        rows.append(row)
        print(f"{s.name:<14} {len(cloud):>7} {sc['roc_auc']:6.3f} {sc['average_precision']:6.3f} "
              f"{sc['f1']:6.3f} {sc['iou']:6.3f} {raw['roc_auc']:7.3f} {t_train:8.1f} "
              f"{what!s:>20}", flush=True)  # fmt: skip
        del cloud, result
    keys = ("roc_auc", "average_precision", "f1", "iou", "raw_auc")
    means = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    print(f"{'mean':<14} {'':>7} {means['roc_auc']:6.3f} {means['average_precision']:6.3f} "
          f"{means['f1']:6.3f} {means['iou']:6.3f} {means['raw_auc']:7.3f}")  # fmt: skip
    print("microtopo", microtopo.__version__)
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "means": means}, indent=1))


if __name__ == "__main__":
    main()
