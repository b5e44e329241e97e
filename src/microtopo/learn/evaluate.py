"""The paper's evaluation protocol, end to end: :func:`evaluate`.

1. **Split by surface.** The test surfaces are the ones given, else the last surface of the
   data set (:data:`DEFAULT_TEST`: the last of ``dataset.json``'s list, or by name); every
   other surface is a training surface.
2. **One extraction.** Every surface is read and extracted once, with one resolution and
   Gaussian for the whole data set (:mod:`microtopo.learn._data`), and each representation
   and feature is computed once per surface and shared by the methods that use it
   (``ghs+sf`` reuses the ``ghs`` and ``sf`` columns). The value ranges that GHS bins and
   GLCM levels need are taken from the training surfaces only. Only the blocks that every
   method describes (and that hold labelled pixels) take part, so every method is scored
   on the same blocks.
3. **Cross-validation** on the training surfaces: ``n_folds`` spatially grouped,
   stratified folds with a buffer (:func:`~microtopo.learn.spatial_folds`), made once and
   shared by every method, so fold scores are paired.
4. **Per fold and method**: a fresh classifier (:func:`~microtopo.learn.make_classifier`)
   is fitted on the fold's training blocks and scored on its test blocks: precision and
   recall of both classes, f1 of the minority class (:func:`~microtopo.learn.binary_scores`),
   the number of fitted ensemble members; and at **pixel resolution**
   (:func:`block_pixel_scores`, ``pixel_*``): ROC AUC, average precision, f1 and IoU of
   the minority class of the block probabilities painted on their pixels, against the
   pixel labels. **On the test surfaces**, once: fitted on all training blocks, scored on
   the test surfaces' blocks.
5. **Significance**: the best method by mean cross-validated f1 against every other, with
   Fisher's randomisation test and Student's paired t-test on the fold f1 scores
   (:mod:`microtopo.learn.stats`), alpha = 0.05; the same at pixel resolution, the best
   method by mean pixel f1 against every other on the fold pixel f1 scores.

The **dense model** (the method ``dense``, ``train``'s default model) takes part on the
same blocks and folds (:mod:`microtopo.learn._dense_eval`): each split's model is fitted
on sampled pixels of the split's training blocks, as ``train`` fits it, and scored on
every labelled pixel of the test blocks (pixel scores) and by the majority of its pixels'
classes per test block (block scores), so that its scores pair with the block methods'.
With ``dense`` alone the blocks are those of ``depth:ghs`` (any block method describes the
same blocks of a scan; only their layout is used).

``n_jobs`` fits the (block method, fold) pairs in parallel processes (joblib); the
features and the dense method are computed in the main process (the dense method's
features and trees run on numba's threads).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._progress import Progress
from .._version import __version__
from ..errors import InputError
from ._data import (
    Surface,
    check_cloud_for,
    dataset_surfaces,
    plan_extraction,
    representations_of,
    select_surfaces,
)
from ._methods import (
    BASELINE_FEATURES,
    DENSE,
    BlockTable,
    FeatureTimer,
    Method,
    build_block_table,
    make_features,
    resolve_methods,
)
from .cv import SpatialFolds, spatial_folds
from .metrics import (
    PIXEL_SCORE_NAMES,
    SCORE_NAMES,
    binary_scores,
    minority_label,
    probability_scores,
)
from .model import DEFAULT_CLASSIFIER, classifier_description, fitted_estimators, make_classifier
from .stats import DEFAULT_ALPHA, compare_paired

log = logging.getLogger("microtopo")

__all__ = [
    "DEFAULT_FOLDS",
    "DEFAULT_TEST",
    "PAPER_PROPOSAL",
    "PIXEL_SCORE_KEYS",
    "Evaluation",
    "block_pixel_scores",
    "evaluate",
]

#: Default number of cross-validation folds (the paper's).
DEFAULT_FOLDS = 10
#: Default test split: the last surface of the data set.
DEFAULT_TEST = -1
#: The method the paper proposes.
PAPER_PROPOSAL = "etm:ghs+sf"
#: The blocks of an evaluation of the dense method alone (their layout, not their features).
LAYOUT_METHOD = "depth:ghs"


def _fit_and_score(
    X: NDArray[np.float64],
    y: NDArray[np.int64],
    train: NDArray[np.int64],
    test: NDArray[np.int64],
    classifier: Any,
    params: dict[str, Any],
    seed: int,
    positive: int,
) -> dict[str, Any]:
    """Fit a fresh pipeline on ``train`` and score it on ``test`` (runs in a worker)."""
    model = make_classifier(classifier, seed=seed, **params)
    t = time.perf_counter()
    model.fit(X[train], y[train])
    fit_s = time.perf_counter() - t
    t = time.perf_counter()
    pred = model.predict(X[test])
    predict_s = time.perf_counter() - t
    scores = binary_scores(y[test], pred, positive=positive)
    classes = list(np.asarray(model.classes_).tolist())
    final = model.steps[-1][1]
    return {
        **scores,
        "probability": np.asarray(model.predict_proba(X[test]))[:, classes.index(positive)],
        "n_train": int(train.size),
        "n_train_positive": int(np.sum(y[train] == positive)),
        "n_estimators": fitted_estimators(model),
        "n_resets": getattr(final, "n_resets_", None),
        "fit_s": fit_s,
        "predict_s": predict_s,
    }


def block_pixel_scores(
    table: BlockTable, rows: NDArray[np.int64], probability: NDArray[np.float64], positive: int
) -> dict[str, float]:
    """Pixel-level scores of block probabilities painted on their blocks' pixels.

    Every labelled pixel of a test block takes its block's probability (the evaluation's
    blocks do not overlap by default; with a stride below the block, a pixel counts once
    per block that holds it); a block stands for its engraved pixels (``purity`` or
    ``1 - purity`` of its ``n_labelled`` pixels) as positives and for the others as
    negatives: the scores are those of the painted map against the labels at pixel
    resolution, in :data:`PIXEL_SCORE_KEYS` (threshold 0.5, the classifier's own
    decision) -- on the pixels where the dense method is scored.
    """
    y = table.labels[rows]
    share = np.where(y == positive, table.purity[rows], 1.0 - table.purity[rows])
    n_px = table.n_labelled[rows].astype(np.float64)
    truth = np.r_[np.full(rows.size, positive), np.full(rows.size, 1 - positive)]
    s = probability_scores(
        truth,
        np.r_[probability, probability],
        positive=positive,
        weight=np.r_[share * n_px, (1.0 - share) * n_px],
    )
    return {f"pixel_{k}": s[k] for k in PIXEL_SCORE_NAMES}


#: Pixel-level scores of every evaluation row (see :func:`block_pixel_scores`).
PIXEL_SCORE_KEYS = tuple(f"pixel_{k}" for k in PIXEL_SCORE_NAMES)


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The result of :func:`evaluate`.

    Attributes
    ----------
    rows : tuple of dict
        One per method and fold (``split`` ``"cv"``, ``fold`` 0..n-1) and one per method
        on the test surfaces (``split`` ``"test"``, ``fold`` ``"test"``): the scores of
        :data:`~microtopo.learn.metrics.SCORE_NAMES`, counts, fitted estimators, seconds.
    methods : tuple of Method
    folds : SpatialFolds
        The cross-validation folds (indices into the training blocks).
    blocks : BlockTable
    train_surfaces, test_surfaces : tuple of str
    positive : int
        The minority class whose f1 is reported.
    config : dict
        Everything needed to reproduce the run.
    timings : dict
        Seconds per stage (``extract`` per surface: reading, extraction and the
        representations; ``features`` per representation and feature, the dense 3D
        descriptors ``3d:...`` included; ``fit`` per method; ``total``), and
        ``us_per_point``: the extraction and every feature in microseconds per point of
        the data set (the cost of the dense 3D descriptors next to the ETM's).
    """

    rows: tuple[dict[str, Any], ...]
    methods: tuple[Method, ...]
    folds: SpatialFolds
    blocks: BlockTable
    train_surfaces: tuple[str, ...]
    test_surfaces: tuple[str, ...]
    positive: int
    config: dict[str, Any]
    timings: dict[str, Any] = field(default_factory=dict)

    def _method(self, method: str | Method) -> Method:
        name = method.name if isinstance(method, Method) else Method.parse(method).name
        for m in self.methods:
            if m.name == name:
                return m
        raise InputError(
            f"method {name!r} was not evaluated; the methods are "
            f"{', '.join(m.name for m in self.methods)}"
        )

    def fold_scores(self, method: str | Method, metric: str = "f1") -> NDArray[np.float64]:
        """The cross-validated ``metric`` of ``method``, one per fold, in fold order."""
        m = self._method(method)
        rows = sorted(
            (r for r in self.rows if r["method"] == m.name and r["split"] == "cv"),
            key=lambda r: int(r["fold"]),
        )
        return np.array([float(r[metric]) for r in rows])

    def test_score(self, method: str | Method, metric: str = "f1") -> float:
        """``metric`` of ``method`` on the test surfaces."""
        m = self._method(method)
        for r in self.rows:
            if r["method"] == m.name and r["split"] == "test":
                return float(r[metric])
        raise InputError(f"no test-surface result for {m.name}")  # pragma: no cover

    @property
    def best(self) -> Method:
        """The method of highest mean cross-validated f1 (ties: the first evaluated)."""
        return self.best_by("f1")

    def best_by(self, metric: str) -> Method:
        """The method of highest mean cross-validated ``metric`` (ties: the first
        evaluated; NaN folds left out)."""
        means = [float(np.nanmean(self.fold_scores(m, metric))) for m in self.methods]
        return self.methods[int(np.nanargmax(means))]

    def summary(self) -> list[dict[str, Any]]:
        """Per method: mean and sd over the folds of every score, test scores, estimators."""
        out = []
        best = self.best.name
        for m in self.methods:
            cv = [r for r in self.rows if r["method"] == m.name and r["split"] == "cv"]
            row: dict[str, Any] = {
                "method": m.name,
                "representation": m.representation,
                "feature": m.feature,
                "best": m.name == best,
                "paper": (
                    "proposed"
                    if m.is_proposed
                    else "baseline"
                    if m.is_baseline
                    else "dense 3D"
                    if m.is_dense3d
                    else "dense"
                    if m.is_dense
                    else ""
                ),
            }
            for s in (*SCORE_NAMES, *PIXEL_SCORE_KEYS):
                vals = np.array([float(r[s]) for r in cv])
                ok = np.isfinite(vals)
                row[f"{s}_mean"] = float(vals[ok].mean()) if ok.any() else float("nan")
                row[f"{s}_sd"] = float(vals[ok].std(ddof=1)) if ok.sum() > 1 else 0.0
            for s in (*SCORE_NAMES, *PIXEL_SCORE_KEYS):
                row[f"test_{s}"] = self.test_score(m, s)
            ests = [r["n_estimators"] for r in cv if r["n_estimators"] is not None]
            row["n_estimators_mean"] = float(np.mean(ests)) if ests else None
            row["n_estimators_min"] = int(min(ests)) if ests else None
            row["n_estimators_max"] = int(max(ests)) if ests else None
            row["test_n_estimators"] = next(
                (
                    r["n_estimators"]
                    for r in self.rows
                    if r["method"] == m.name and r["split"] == "test"
                ),
                None,
            )
            row["fit_s"] = float(sum(r["fit_s"] for r in self.rows if r["method"] == m.name))
            out.append(row)
        return out

    def significance(
        self, reference: str | Method | None = None, *, metric: str = "f1"
    ) -> list[dict[str, Any]]:
        """Both tests of ``reference`` (default: the best by ``metric``,
        :meth:`best_by`) against every other method, on the fold ``metric`` scores."""
        ref = self.best_by(metric) if reference is None else self._method(reference)
        a = self.fold_scores(ref, metric)
        seed = int(self.config.get("seed", 0))
        out = []
        for m in self.methods:
            if m.name == ref.name:
                continue
            c = compare_paired(a, self.fold_scores(m, metric), alpha=DEFAULT_ALPHA, seed=seed)
            out.append({"method": ref.name, "other": m.name, "metric": metric, **c.to_dict()})
        return out

    def best_baseline(self, *, dense3d: bool = False) -> Method | None:
        """The paper's baseline method (LBP/SIFT/HOG/GLCM; with ``dense3d``, the dense 3D
        descriptors) of highest mean f1, if any."""
        base = [m for m in self.methods if (m.is_dense3d if dense3d else m.is_baseline)]
        if not base:
            return None
        means = [float(np.mean(self.fold_scores(m))) for m in base]
        return base[int(np.argmax(means))]

    def paper_check(self) -> dict[str, Any]:
        """The paper's findings, checked: is ETM GHS+SF the best block method, and
        significantly better than the best baseline (and the best dense 3D descriptor)?
        Which representation ranks first? (The dense model, not a block method, is left
        out of these: the paper's claims are about block features.)"""
        blocks = [m for m in self.methods if not m.is_dense]
        if not blocks:
            return {"proposal": PAPER_PROPOSAL, "best": None, "representation_ranking": []}
        means = [float(np.mean(self.fold_scores(m))) for m in blocks]
        best = blocks[int(np.argmax(means))].name
        out: dict[str, Any] = {"proposal": PAPER_PROPOSAL, "best": best}
        names = [m.name for m in blocks]
        if PAPER_PROPOSAL in names:
            out["proposal_is_best"] = best == PAPER_PROPOSAL
            out["proposal_f1_mean"] = float(np.mean(self.fold_scores(PAPER_PROPOSAL)))
            out["proposal_test_f1"] = self.test_score(PAPER_PROPOSAL)
            for key, better, base in (
                ("best_baseline", "proposal_significantly_better", self.best_baseline()),
                (
                    "best_dense3d",
                    "proposal_significantly_better_than_dense3d",
                    self.best_baseline(dense3d=True),
                ),
            ):
                if base is None:
                    continue
                c = compare_paired(
                    self.fold_scores(PAPER_PROPOSAL),
                    self.fold_scores(base),
                    seed=int(self.config.get("seed", 0)),
                )
                out[key] = base.name
                out[f"{key}_f1_mean"] = c.mean_b
                out[f"{key}_test_f1"] = self.test_score(base)
                out[f"proposal_vs_{key}"] = c.to_dict()
                out[better] = bool(
                    c.mean_difference > 0 and c.significant_randomization and c.significant_t
                )
        out["representation_ranking"] = self.representation_ranking()
        return out

    def representation_ranking(self) -> list[dict[str, Any]]:
        """Representations ranked by their best method's mean f1; with the mean over the
        baseline features (LBP, SIFT, HOG, GLCM) that every paper representation has."""
        groups: dict[str, list[Method]] = {}
        for m in self.methods:
            if not m.is_dense:
                groups.setdefault(m.representation, []).append(m)
        rows: list[dict[str, Any]] = []
        for rep, ms in groups.items():
            means = {m.name: float(np.mean(self.fold_scores(m))) for m in ms}
            best = max(means, key=lambda k: means[k])
            base = [means[m.name] for m in ms if m.is_baseline]
            rows.append(
                {
                    "representation": rep,
                    "best_method": best,
                    "best_f1_mean": means[best],
                    "baseline_features_f1_mean": (
                        float(np.mean(base)) if len(base) == len(BASELINE_FEATURES) else None
                    ),
                    "n_methods": len(ms),
                }
            )
        rows.sort(key=lambda r: -float(r["best_f1_mean"]))
        for i, r in enumerate(rows, start=1):
            r["rank"] = i
        return rows

    def save(self, outdir: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the report (see :func:`microtopo.learn.write_report`)."""
        from .report import write_report

        return write_report(self, outdir, overwrite=overwrite)


def _classifier_params(params: dict[str, Any] | None) -> dict[str, Any]:
    return {k: v for k, v in (params or {}).items() if v is not None}


def _task_order(n_methods: int, n_splits: int) -> list[tuple[int, int]]:
    return [(mi, k) for k in range(n_splits) for mi in range(n_methods)]


def evaluate(
    dataset: str | os.PathLike[str] | Sequence[Surface],
    *,
    methods: Sequence[str | Method] | None = None,
    representations: Sequence[str] | None = None,
    features: Sequence[str] | None = None,
    n_folds: int = DEFAULT_FOLDS,
    test: Sequence[str | int] | None = None,
    classifier: str | Any = DEFAULT_CLASSIFIER,
    classifier_params: dict[str, Any] | None = None,
    feature_params: Mapping[str, Mapping[str, Any]] | None = None,
    block: float | None = None,
    stride: float | None = None,
    tile: float | None = None,
    buffer: float = 0.0,
    extract_options: Any = None,
    dense: Mapping[str, Any] | None = None,
    seed: int = 0,
    n_jobs: int = 1,
    quiet: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Evaluation:
    """Run the paper's evaluation on a labelled data set (see the module docstring).

    Parameters
    ----------
    dataset : path or list of Surface
        A data set folder (``microtopo synth`` output, or a folder of labelled clouds; see
        :mod:`microtopo.learn._data`), or its surfaces.
    methods : list of str, optional
        ``REP:FEATURE[,REP:FEATURE]`` methods; ``"paper"`` stands for the paper's grid
        (the default: colour, depth, DGM, ETM x LBP, SIFT, HOG, GLCM; ETM x GHS, SF,
        GHS+SF), ``"3d"`` for the dense 3D descriptors (``3d:pfh``, ``3d:fpfh``,
        ``3d:shot``, ``3d:3dsc``) on the same blocks, ``"dense"`` for the dense
        (per-pixel) model on the same blocks and folds.
    representations, features : list of str, optional
        Restrict the grid (see :func:`~microtopo.learn.resolve_methods`).
    n_folds : int
        Cross-validation folds on the training surfaces.
    test : list of str or int, optional
        Test surfaces by name, file name or index (default: the last surface).
    classifier : str or scikit-learn classifier
        See :func:`~microtopo.learn.make_classifier` (default ``"rusboost"``).
    classifier_params : dict, optional
        Parameters of the classifier (``{"n_estimators": 100}``); None values are ignored.
    feature_params : dict of str to dict, optional
        Parameters of features by name, e.g. ``{"fpfh": {"pooling": "mean", "radius": 0.3}}``
        (the others keep their defaults; see :mod:`microtopo.features`).
    block, stride : float, optional
        Block side and step, cloud units (default: 3 mm, no overlap).
    tile, buffer : float
        Spatial tiles and buffer of the folds (see :func:`~microtopo.learn.spatial_folds`).
    extract_options : microtopo.pipeline.ExtractOptions, optional
        Resolution, sigma or window, aggregation, up vector, plane method.
    dense : dict, optional
        Options of the dense method (``scales``, ``pixels``, ``colour``,
        ``classifier_params``, ``context``; default: ``train``'s, see
        :data:`microtopo.learn._dense_eval.DENSE_OPTIONS`). ``classifier`` and
        ``classifier_params`` are the block methods'.
    seed : int
        Seeds the folds and the classifiers.
    n_jobs : int
        Parallel fits (joblib processes; -1: all cores).
    quiet : bool
        No progress report.
    progress : callable, optional
        Called with a label at every stage (instead of the built-in report).

    Returns
    -------
    Evaluation

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from microtopo.datasets import write_synthetic_dataset
    >>> folder = pathlib.Path(tempfile.mkdtemp()) / "synth"
    >>> _ = write_synthetic_dataset(folder, n_surfaces=2, n_points=160_000, seed=1)
    >>> ev = evaluate(folder, methods=["etm:ghs", "depth:lbp"], n_folds=3,
    ...               classifier_params={"n_estimators": 5}, tile=6.0)
    >>> ev.test_surfaces, [r["split"] for r in ev.rows].count("cv")
    (('surface_01',), 6)
    >>> sorted(ev.summary()[0])[:3]
    ['accuracy_mean', 'accuracy_sd', 'balanced_accuracy_mean']
    """
    from ..features import CLOUD_REPRESENTATION
    from ..features import value_ranges as compute_ranges

    t_start = time.perf_counter()
    surfaces = (
        list(dataset) if not isinstance(dataset, str | os.PathLike) else dataset_surfaces(dataset)
    )
    if len(surfaces) < 2:
        raise InputError(
            f"the evaluation needs at least 2 surfaces (training and test), got {len(surfaces)}"
        )
    test_s = select_surfaces(surfaces, [DEFAULT_TEST] if test is None else list(test))
    train_s = [s for s in surfaces if s not in test_s]
    if not train_s:
        raise InputError("every surface is a test surface; leave at least one for training")
    chosen = resolve_methods(methods, representations=representations, features=features)
    block_methods = [m for m in chosen if not m.is_dense]
    dense_mi = [mi for mi, m in enumerate(chosen) if m.is_dense]
    if dense_mi:
        from ._dense_eval import DenseEvaluation, dense_options

        dense_opts = dense_options(dense)
    elif dense:
        raise InputError(f"dense options are given but the method {DENSE!r} is not evaluated")
    table_methods = block_methods or [Method.parse(LAYOUT_METHOD)]
    if isinstance(n_folds, bool) or not isinstance(n_folds, int) or n_folds < 2:
        raise InputError(f"n_folds must be an integer >= 2, got {n_folds!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0 or n_jobs < -1:
        raise InputError(f"n_jobs must be an integer >= 1 (or -1: every core), got {n_jobs!r}")
    params = _classifier_params(classifier_params)
    make_classifier(classifier, seed=seed, **params)  # validate before the long work
    feature_set = make_features(feature_params)
    reps_needed: list[str] = []
    atoms: list[tuple[str, str]] = []
    for m in table_methods:
        for a in m.atoms:
            if a not in atoms:
                atoms.append(a)
            if a[0] not in reps_needed:
                reps_needed.append(a[0])
    n_splits = n_folds + 1
    total = 1 + len(surfaces) + len(surfaces) * len(atoms) + len(chosen) * n_splits + 1
    total += len(train_s) if dense_mi else 0
    bar = Progress(total, quiet=quiet or progress is not None)
    step = progress or bar.step
    log.info(
        "evaluating %d methods on %d training and %d test surface(s), %d folds",
        len(chosen),
        len(train_s),
        len(test_s),
        n_folds,
    )
    timings: dict[str, Any] = {"extract": {}, "features": {}, "fit": {}}

    step("choosing the resolution")
    t = time.perf_counter()
    plan = plan_extraction(surfaces, extract_options)
    timings["plan"] = time.perf_counter() - t

    per_surface: list[tuple[int, dict[str, Any]]] = []
    kept_maps: dict[int, Any] = {}
    surface_info: list[dict[str, Any]] = []
    for s in surfaces:
        step(f"extracting {s.name}")
        t = time.perf_counter()
        cloud = s.read()
        check_cloud_for(cloud, reps_needed, f"surface {s.name}")
        maps = plan.extract(cloud)
        n_points = len(cloud)
        reps = representations_of(maps, reps_needed, cloud=cloud)
        del cloud
        surface_info.append(
            {
                "name": s.name,
                "file": str(s.path),
                "index": s.index,
                "split": "test" if s in test_s else "train",
                "n_points": n_points,
                "grid": maps.grid.to_dict(),
            }
        )
        if dense_mi:
            kept_maps[s.index] = maps
        del maps
        per_surface.append((s.index, reps))
        timings["extract"][s.name] = time.perf_counter() - t

    t = time.perf_counter()
    train_ids = {s.index for s in train_s}
    ranges = {
        r: compute_ranges([reps[r] for gi, reps in per_surface if gi in train_ids])
        for r in reps_needed
        if r != CLOUD_REPRESENTATION
    }
    timings["value_ranges"] = time.perf_counter() - t
    timer = FeatureTimer()
    table = build_block_table(
        table_methods,
        per_surface,
        block=block,
        stride=stride,
        value_ranges=ranges,
        on_atom=step,
        timer=timer,
        features=feature_set,
    )
    timings["features"] = timer.seconds
    del per_surface
    n_points_all = sum(int(info["n_points"]) for info in surface_info)
    timings["us_per_point"] = {
        "extract": 1e6 * sum(timings["extract"].values()) / n_points_all,
        **{k: 1e6 * v / n_points_all for k, v in timer.seconds.items()},
    }

    is_train = np.isin(table.groups, list(train_ids))
    train_idx = np.flatnonzero(is_train)
    test_idx = np.flatnonzero(~is_train)
    if train_idx.size == 0 or test_idx.size == 0:
        raise InputError("the training or the test surfaces hold no labelled block")
    positive = minority_label(table.labels[train_idx])
    for name, idx in (("training", train_idx), ("test", test_idx)):
        present = set(np.unique(table.labels[idx]).tolist())
        if len(present) < 2:
            raise InputError(
                f"the {name} surfaces hold blocks of class {sorted(present)} only; both "
                "engraved and natural blocks are needed"
            )
    t = time.perf_counter()
    folds = spatial_folds(
        table.centres[train_idx],
        table.groups[train_idx],
        block=table.sides[train_idx],
        labels=table.labels[train_idx],
        n_folds=n_folds,
        tile=tile,
        buffer=buffer,
        seed=seed,
    )
    timings["folds"] = time.perf_counter() - t

    splits: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = [
        (train_idx[tr], train_idx[te]) for tr, te in folds
    ]
    splits.append((train_idx, test_idx))
    order = _task_order(len(chosen), n_splits)
    y = table.labels

    block_order = [(mi, k) for mi, k in order if mi not in dense_mi]

    def task_args(mi: int, k: int) -> tuple[Any, ...]:
        tr, te = splits[k]
        return (table.X[chosen[mi].name], y, tr, te, classifier, params, seed, positive)

    t_fit = time.perf_counter()
    results: dict[tuple[int, int], dict[str, Any]] = {}

    def label(mi: int, k: int) -> str:
        return f"{chosen[mi].name} {'test' if k == n_folds else f'fold {k + 1}'}"

    if n_jobs == 1:
        for mi, k in block_order:
            step(f"fitting {label(mi, k)}")
            results[(mi, k)] = _fit_and_score(*task_args(mi, k))
    elif block_order:
        from joblib import Parallel, delayed

        jobs = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            delayed(_indexed)(mi, k, *task_args(mi, k)) for mi, k in block_order
        )
        for mi, k, res in jobs:
            step(f"fitted {label(mi, k)}")
            results[(mi, k)] = res
    dense_config: dict[str, Any] | None = None
    if dense_mi:
        t = time.perf_counter()
        names = {s.index: s.name for s in surfaces}
        dense_eval = DenseEvaluation(
            table, kept_maps, names, dense_opts, positive, seed, plan.resolution
        )
        dense_eval.sample(sorted(train_ids), step)
        for k in range(n_splits):
            step(f"fitting {label(dense_mi[0], k)}")
            res = dense_eval.fit_and_score(*splits[k], step=lambda _label: None)
            for mi in dense_mi:
                results[(mi, k)] = res
        timings["dense"] = time.perf_counter() - t
        dense_config = {
            **{k: v for k, v in dense_opts.items() if k != "colour"},
            "colour": dense_eval.colour,
            "pixels": dense_eval.pixels,
            "scales_px_per_split": [
                results[(dense_mi[0], k)]["scales_px"] for k in range(n_splits)
            ],
        }
        del dense_eval, kept_maps
    timings["fit_total"] = time.perf_counter() - t_fit

    rows: list[dict[str, Any]] = []
    for mi, m in enumerate(chosen):
        for k in range(n_splits):
            res = dict(results[(mi, k)])
            te = splits[k][1]
            if not m.is_dense:
                res.update(block_pixel_scores(table, te, res.pop("probability"), positive))
            rows.append(
                {
                    "method": m.name,
                    "representation": m.representation,
                    "feature": m.feature,
                    "split": "test" if k == n_folds else "cv",
                    "fold": "test" if k == n_folds else k,
                    "n_test": int(te.size),
                    **res,
                }
            )
        timings["fit"][m.name] = float(sum(results[(mi, k)]["fit_s"] for k in range(n_splits)))
    bad = [r for r in rows if r["split"] == "cv" and r["n_positive"] == 0]
    if bad:
        log.warning(
            "%d of %d fold results have no minority-class block in their test set (f1 = 0)",
            len(bad),
            len(rows),
        )
    timings["total"] = time.perf_counter() - t_start
    step("evaluation done")
    bar.done()
    config = {
        "microtopo_version": __version__,
        "dataset": str(dataset) if isinstance(dataset, str | os.PathLike) else None,
        "surfaces": surface_info,
        "train_surfaces": [s.name for s in train_s],
        "test_surfaces": [s.name for s in test_s],
        "methods": [m.name for m in chosen],
        "n_folds": n_folds,
        "folds": folds.summary(),
        "classifier": classifier if isinstance(classifier, str) else None,
        "classifier_params": params,
        "feature_params": {k: f.params() for k, f in feature_set.items()},
        "classifier_description": classifier_description(
            make_classifier(classifier, seed=seed, **params)
        ),
        "dense": dense_config,
        "block": None if block is None else float(block),
        "stride": None if stride is None else float(stride),
        "block_px": sorted({round(s / plan.resolution) for s in table.sides.tolist()}),
        "extraction": plan.to_dict(),
        "value_ranges": {r: {c: list(v) for c, v in rr.items()} for r, rr in ranges.items()},
        "positive_class": positive,
        "n_blocks": len(table),
        "n_blocks_train": int(train_idx.size),
        "n_blocks_test": int(test_idx.size),
        "positive_fraction_train": float(np.mean(y[train_idx] == positive)),
        "positive_fraction_test": float(np.mean(y[test_idx] == positive)),
        "n_blocks_unlabelled": table.n_unlabelled,
        "n_blocks_not_common": table.n_dropped,
        "seed": seed,
        "n_jobs": n_jobs,
        "alpha": DEFAULT_ALPHA,
    }
    return Evaluation(
        rows=tuple(rows),
        methods=tuple(chosen),
        folds=folds,
        blocks=table,
        train_surfaces=tuple(s.name for s in train_s),
        test_surfaces=tuple(s.name for s in test_s),
        positive=positive,
        config=config,
        timings=timings,
    )


def _indexed(mi: int, k: int, *args: Any) -> tuple[int, int, dict[str, Any]]:
    return mi, k, _fit_and_score(*args)
