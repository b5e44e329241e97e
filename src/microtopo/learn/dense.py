"""Dense (per-pixel) classification: a filter bank and gradient boosting, pixel by pixel.

The paper's model classifies blocks; a **dense** model gives every pixel (and so every
point) its own probability, so a map says *where* the engraving is at the resolution of
the scan. :func:`train_dense`:

1. extracts every training surface with one resolution and Gaussian (as the block model);
2. samples up to ``pixels`` labelled pixels per class and surface (seeded), the same
   number of each class where the surface has them, and computes their per-pixel features
   (:mod:`microtopo.features.pixels`) at every candidate scale;
3. **chooses the scales** (``scales="auto"``): every candidate set of
   :data:`SCALE_CANDIDATES_PX` (sigmas in pixels of the extraction, recorded in cloud
   units) is scored by cross-validation grouped by surface (folds of whole surfaces; with
   fewer than three surfaces, of surface quadrants), on the average precision of the
   minority class; the best set wins, and the decision threshold is the one that maximises
   the pooled out-of-fold f1 of the chosen set;
4. fits scikit-learn's ``HistGradientBoostingClassifier`` on the sampled pixels, balanced
   by keeping as many pixels of the larger class as the smaller has (not by weights: see
   :func:`dense_classifier`).

The features hold both signs of the relief (valleys and peaks, both Hessian eigenvalues),
so the model learns from the labels whether the labelled class lies in the valleys
(engravings on rock) or on the peaks (the raised design of a stamped sherd).

:func:`classify_dense` computes the features band by band (memory bounded) and predicts
every pixel with :class:`Forest`, the fitted trees compiled into flat arrays and walked
by a parallel numba kernel (identical to scikit-learn's ``predict_proba``, tested; about
5x faster on this machine because scikit-learn's predictor converts every band to float64
and runs a Python-level loop per tree).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from . import _kernels

if TYPE_CHECKING:
    from ..topography import TopographyMaps
    from ._data import ExtractionPlan, Surface

log = logging.getLogger("microtopo")

__all__ = [
    "DEFAULT_PIXELS",
    "SCALE_CANDIDATES_PX",
    "Forest",
    "choose_scales",
    "dense_classifier",
    "dense_probability",
    "sample_pixels",
]

#: Candidate scale sets of ``scales="auto"``: Gaussian sigmas in pixels of the extraction.
SCALE_CANDIDATES_PX: tuple[tuple[float, ...], ...] = (
    (1.0, 2.0, 4.0, 8.0),
    (1.0, 2.0, 4.0, 8.0, 16.0),
    (2.0, 4.0, 8.0, 16.0, 32.0),
)
#: Labelled pixels sampled per class and surface for training.
DEFAULT_PIXELS = 6000
#: Gradient-boosting settings of the dense model (trained on class-balanced pixels).
DENSE_CLASSIFIER_PARAMS: dict[str, Any] = {
    "max_iter": 150,
    "learning_rate": 0.1,
    "max_leaf_nodes": 31,
    "early_stopping": False,
}
#: Inner cross-validation folds of the scale choice (at most).
INNER_FOLDS = 3
#: Pixels of the inner cross-validation's training sets (subsampled, seeded).
INNER_PIXELS = 60_000


def dense_classifier(*, seed: int = 0, **params: Any) -> Any:
    """A fresh ``HistGradientBoostingClassifier`` with the dense model's settings.

    No class weights: the training pixels are balanced by sampling instead
    (:func:`balanced_rows`). Why: scikit-learn 1.9 bins weighted samples with one weighted
    percentile per bin and feature, in Python; measured on 6000 rows x 44 features, 30
    iterations, one thread: 13.4 s with ``class_weight="balanced"``, 0.3 s without.
    """
    from sklearn.ensemble import HistGradientBoostingClassifier

    settings = {**DENSE_CLASSIFIER_PARAMS, **params}
    clf = HistGradientBoostingClassifier(random_state=seed)
    valid = clf.get_params()
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        raise InputError(
            f"the dense model's classifier (HistGradientBoostingClassifier) has no "
            f"parameter(s) {', '.join(unknown)}"
        )
    return clf.set_params(**settings)


@dataclass(frozen=True, eq=False)
class Forest:
    """The trees of a fitted binary ``HistGradientBoostingClassifier`` as flat arrays.

    :meth:`probability` equals the classifier's ``predict_proba(X)[:, 1]`` (to float
    rounding) and walks the trees in a parallel numba kernel.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.ensemble import HistGradientBoostingClassifier
    >>> rng = np.random.default_rng(0)
    >>> X = rng.normal(size=(500, 3)).astype(np.float32); y = (X[:, 0] > 0).astype(int)
    >>> clf = HistGradientBoostingClassifier(max_iter=10).fit(X, y)
    >>> f = Forest.from_classifier(clf)
    >>> bool(np.allclose(f.probability(X), clf.predict_proba(X)[:, 1], atol=1e-6))
    True
    """

    feature: NDArray[np.int32]
    threshold: NDArray[np.float64]
    missing_left: NDArray[np.uint8]
    left: NDArray[np.int32]
    right: NDArray[np.int32]
    value: NDArray[np.float64]
    roots: NDArray[np.int32]
    baseline: float

    @classmethod
    def from_classifier(cls, clf: Any) -> Forest:
        """Compile a fitted binary ``HistGradientBoostingClassifier``."""
        predictors = getattr(clf, "_predictors", None)
        if predictors is None or len(np.asarray(clf.classes_)) != 2:
            raise InputError("a Forest needs a fitted binary HistGradientBoostingClassifier")
        feats, thr, miss, lefts, rights, vals, roots = [], [], [], [], [], [], []
        offset = 0
        for per_class in predictors:
            nodes = per_class[0].nodes
            if np.any(nodes["is_categorical"]):
                raise InputError("categorical splits are not supported by Forest")
            leaf = nodes["is_leaf"].astype(bool)
            feats.append(np.where(leaf, -1, nodes["feature_idx"]).astype(np.int32))
            thr.append(nodes["num_threshold"].astype(np.float64))
            miss.append(nodes["missing_go_to_left"].astype(np.uint8))
            lefts.append(nodes["left"].astype(np.int32) + offset)
            rights.append(nodes["right"].astype(np.int32) + offset)
            vals.append(nodes["value"].astype(np.float64))
            roots.append(offset)
            offset += len(nodes)
        return cls(
            feature=np.concatenate(feats),
            threshold=np.concatenate(thr),
            missing_left=np.concatenate(miss),
            left=np.concatenate(lefts),
            right=np.concatenate(rights),
            value=np.concatenate(vals),
            roots=np.asarray(roots, dtype=np.int32),
            baseline=float(np.ravel(clf._baseline_prediction)[0]),
        )

    def probability(self, X: NDArray[np.floating]) -> NDArray[np.float32]:
        """Probability of the second class for every row of ``X`` (n, d), float32."""
        arr = np.ascontiguousarray(X)
        raw = np.empty(arr.shape[0], dtype=np.float64)
        _kernels.forest_raw(
            arr, self.feature, self.threshold, self.missing_left, self.left, self.right,
            self.value, self.roots, self.baseline, raw,
        )  # fmt: skip
        with np.errstate(over="ignore"):
            return (1.0 / (1.0 + np.exp(-raw))).astype(np.float32)


def balanced_rows(y: NDArray[np.int64], rng: np.random.Generator) -> NDArray[np.int64]:
    """Indices of all rows of the smaller class of ``y`` (0/1) and as many of the other,
    sorted: a class-balanced training set without sample weights.

    >>> balanced_rows(np.array([0, 0, 0, 1, 0, 1]), np.random.default_rng(0)).size
    4
    """
    pos = np.flatnonzero(y == 1)
    neg = np.flatnonzero(y == 0)
    small, large = (pos, neg) if pos.size <= neg.size else (neg, pos)
    return np.sort(np.r_[small, rng.choice(large, small.size, replace=False)])


def sample_pixels(
    labels: NDArray[np.integer], valid: NDArray[np.bool_], n: int, rng: np.random.Generator
) -> NDArray[np.int64]:
    """Up to ``n`` flat indices of every label ``>= 0`` among the ``valid`` pixels, sorted."""
    flat = labels.ravel()
    ok = valid.ravel()
    picked = []
    for c in np.unique(flat[ok & (flat >= 0)]):
        idx = np.flatnonzero(ok & (flat == c))
        picked.append(idx if idx.size <= n else rng.choice(idx, n, replace=False))
    return np.sort(np.concatenate(picked)) if picked else np.empty(0, np.int64)


@dataclass(frozen=True)
class PixelSample:
    """Sampled labelled pixels of one surface: features at every candidate scale."""

    name: str
    X: NDArray[np.float32]
    y: NDArray[np.int64]
    quadrant: NDArray[np.int64]


def surface_sample(
    maps: TopographyMaps,
    name: str,
    *,
    scales: Sequence[float],
    colour: bool,
    pixels: int,
    rng: np.random.Generator,
) -> PixelSample:
    """Features of ``pixels`` labelled pixels per class of one extraction."""
    from ..features.pixels import pixel_features

    labels = maps.raster.labels
    if labels is None:
        raise InputError(f"surface {name} has no labels on its grid")
    idx = sample_pixels(labels, np.isfinite(maps.smoothed), pixels, rng)
    X = pixel_features(maps, scales=scales, colour=colour, pixels=idx)
    rows, cols = labels.shape
    r, c = np.divmod(idx, cols)
    quadrant = (2 * (r >= rows // 2) + (c >= cols // 2)).astype(np.int64)
    return PixelSample(name, X, labels.ravel()[idx].astype(np.int64), quadrant)


def _columns(n_all: int, chosen: Sequence[int], colour: bool, n_scales_all: int) -> list[int]:
    from ..features.pixels import COLOUR_FEATURES, SCALE_FEATURES

    cols = [0, 1]
    ns, nc = len(SCALE_FEATURES), len(COLOUR_FEATURES)
    for k in chosen:
        cols += [2 + ns * k + j for j in range(ns)]
    if colour:
        base = 2 + ns * n_scales_all
        for k in chosen:
            cols += [base + nc * k + j for j in range(nc)]
    assert max(cols) < n_all
    return cols


def _best_f1_threshold(y: NDArray[np.int64], p: NDArray[np.float64]) -> float:
    from sklearn.metrics import precision_recall_curve

    prec, rec, thr = precision_recall_curve(y, p)
    with np.errstate(invalid="ignore", divide="ignore"):
        f1 = np.where(prec + rec > 0, 2 * prec * rec / (prec + rec), 0.0)[:-1]
    return float(thr[int(np.argmax(f1))]) if thr.size else 0.5


def choose_scales(
    samples: Sequence[PixelSample],
    candidates_px: Sequence[Sequence[float]],
    union_px: Sequence[float],
    *,
    colour: bool,
    positive: int,
    seed: int = 0,
    classifier_params: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Score every candidate scale set by cross-validation grouped by surface.

    Returns a JSON-ready record: ``candidates_px``, per candidate ``average_precision``
    and ``roc_auc`` (mean over the folds), ``chosen`` (index), ``threshold`` (the
    f1-optimal threshold of the chosen set's pooled out-of-fold probabilities), ``groups``
    and ``n_folds``.
    """
    from sklearn.metrics import average_precision_score, roc_auc_score

    step = progress or (lambda _label: None)
    X = np.concatenate([s.X for s in samples])
    y = (np.concatenate([s.y for s in samples]) == positive).astype(np.int64)
    if len(samples) >= 3:
        groups = np.concatenate([np.full(s.y.size, i) for i, s in enumerate(samples)])
        how = "surface"
    else:
        groups = np.concatenate([4 * i + s.quadrant for i, s in enumerate(samples)])
        how = "surface quadrant"
    uniq = np.unique(groups)
    n_folds = min(INNER_FOLDS, uniq.size)
    rng = np.random.default_rng(seed)
    fold_of = dict(zip(rng.permutation(uniq).tolist(), np.arange(uniq.size) % n_folds, strict=True))
    fold = np.array([fold_of[g] for g in groups.tolist()])
    index = {float(s): k for k, s in enumerate(union_px)}
    params = {**(classifier_params or {})}
    scores: list[dict[str, float]] = []
    oof_all: list[NDArray[np.float64]] = []
    for ci, cand in enumerate(candidates_px):
        cols = np.asarray(
            _columns(X.shape[1], [index[float(s)] for s in cand], colour, len(union_px))
        )
        oof = np.full(y.size, np.nan)
        ap, auc = [], []
        for f in range(n_folds):
            step(f"choosing the scales: set {ci + 1}/{len(candidates_px)}, fold {f + 1}")
            tr = np.flatnonzero(fold != f)
            te = np.flatnonzero(fold == f)
            if np.unique(y[tr]).size < 2 or np.unique(y[te]).size < 2:
                continue
            tr = tr[balanced_rows(y[tr], rng)]
            if tr.size > INNER_PIXELS:
                tr = np.sort(rng.choice(tr, INNER_PIXELS, replace=False))
            clf = dense_classifier(seed=seed, **params).fit(X[np.ix_(tr, cols)], y[tr])
            p = clf.predict_proba(X[np.ix_(te, cols)])[:, 1]
            oof[te] = p
            ap.append(float(average_precision_score(y[te], p)))
            auc.append(float(roc_auc_score(y[te], p)))
        scores.append(
            {
                "average_precision": float(np.mean(ap)) if ap else math.nan,
                "roc_auc": float(np.mean(auc)) if auc else math.nan,
            }
        )
        oof_all.append(oof)
    ap_scores = np.array([s["average_precision"] for s in scores])
    if not np.isfinite(ap_scores).any():
        raise InputError(
            "the scales cannot be chosen: no cross-validation fold holds both classes; give "
            "scales explicitly or more labelled surfaces"
        )
    best = int(np.nanargmax(ap_scores))
    ok = np.isfinite(oof_all[best])
    threshold = _best_f1_threshold(y[ok], oof_all[best][ok])
    return {
        "candidates_px": [list(map(float, c)) for c in candidates_px],
        "scores": scores,
        "chosen": best,
        "threshold": threshold,
        "metric": "average_precision",
        "groups": how,
        "n_folds": n_folds,
    }


def dense_probability(
    maps: TopographyMaps, forest: Forest, *, scales: Sequence[float], colour: bool
) -> NDArray[np.float32]:
    """Per-pixel probability map of the positive class (NaN where the scan has no
    smoothed map), features band by band."""
    from ..features.pixels import iter_pixel_features

    rows, cols = maps.grid.shape
    out = np.full(rows * cols, np.nan, dtype=np.float32)
    for r0, r1, X in iter_pixel_features(maps, scales=scales, colour=colour):
        out[r0 * cols : r1 * cols] = forest.probability(X)
    out[~np.isfinite(maps.smoothed.ravel())] = np.nan
    return out.reshape(rows, cols)


def train_dense(
    chosen: Sequence[Surface],
    plan: ExtractionPlan,
    *,
    scales: str | Sequence[float],
    colour: bool | None,
    pixels: int,
    classifier_params: dict[str, Any],
    seed: int,
    step: Callable[[str], None],
) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """Fit the dense model (see the module); returns the fitted classifier, the model's
    parameters and the training summary."""
    from ..features.pixels import check_scales, pixel_feature_names
    from .metrics import minority_label

    t0 = time.perf_counter()
    res = plan.resolution
    auto = isinstance(scales, str)
    if auto and str(scales).strip().lower() != "auto":
        raise InputError(f"scales must be 'auto' or lengths (cloud units), got {scales!r}")
    if auto:
        union_px = sorted({float(s) for c in SCALE_CANDIDATES_PX for s in c})
        union = [s * res for s in union_px]
    else:
        union = list(check_scales(scales))
        union_px = [s / res for s in union]
    rng = np.random.default_rng(seed)
    samples: list[PixelSample] = []
    n_points = 0
    use_colour = colour
    for s in chosen:
        step(f"extracting {s.name}")
        cloud = s.read()
        if use_colour is None:
            use_colour = cloud.rgb is not None
        if use_colour and cloud.rgb is None:
            raise InputError(
                f"surface {s.name} has no colours but the model uses them (colour features "
                "come from the first surface); give colours to every surface or none"
            )
        n_points += len(cloud)
        maps = plan.extract(cloud)
        del cloud
        step(f"pixel features of {s.name}")
        samples.append(
            surface_sample(
                maps, s.name, scales=union, colour=bool(use_colour), pixels=pixels, rng=rng
            )
        )
        del maps
    y_all = np.concatenate([s.y for s in samples])
    if y_all.size == 0 or np.unique(y_all).size < 2:
        raise InputError(
            "the training surfaces hold labelled pixels of one class only (or none); both "
            "engraved and other pixels are needed"
        )
    positive = minority_label(y_all)
    selection: dict[str, Any] | None = None
    threshold = 0.5
    if auto:
        selection = choose_scales(
            samples, SCALE_CANDIDATES_PX, union_px, colour=bool(use_colour),
            positive=positive, seed=seed, classifier_params=classifier_params, progress=step,
        )  # fmt: skip
        chosen_px = list(SCALE_CANDIDATES_PX[selection["chosen"]])
        threshold = float(selection["threshold"])
        log.info(
            "scales chosen by grouped cross-validation: %s px (average precision %s)",
            chosen_px,
            [round(s["average_precision"], 4) for s in selection["scores"]],
        )
    else:
        chosen_px = union_px
    index = {float(s): k for k, s in enumerate(union_px)}
    X = np.concatenate([s.X for s in samples])
    picked = [index[float(s)] for s in chosen_px]
    cols = np.asarray(_columns(X.shape[1], picked, bool(use_colour), len(union_px)))
    y = (y_all == positive).astype(np.int64)
    rows = balanced_rows(y, rng)
    step(f"fitting the dense model on {rows.size} pixels")
    t = time.perf_counter()
    clf = dense_classifier(seed=seed, **classifier_params).fit(X[np.ix_(rows, cols)], y[rows])
    fit_s = time.perf_counter() - t
    scales_units = [s * res for s in chosen_px]
    params = {
        "kind": "dense",
        "scales": scales_units,
        "scales_px": chosen_px,
        "scales_source": "auto" if auto else "given",
        "scale_selection": selection,
        "colour": bool(use_colour),
        "feature_names": pixel_feature_names(len(chosen_px), bool(use_colour)),
        "classes": [int(c) for c in np.unique(y_all)],
        "positive": int(positive),
        "threshold": threshold,
        "pixels_per_class": int(pixels),
        "representations": ["color"] if use_colour else [],
    }
    training = {
        "n_points": n_points,
        "n_pixels": int(rows.size),
        "class_counts": {str(c): int(np.sum(y_all == c)) for c in np.unique(y_all)},
        "n_estimators": int(clf.n_iter_),
        "fit_s": fit_s,
        "total_s": time.perf_counter() - t0,
    }
    return clf, params, training
