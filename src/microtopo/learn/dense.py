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
   minority class; the best set wins;
4. fits scikit-learn's ``HistGradientBoostingClassifier`` on the sampled pixels, balanced
   by keeping as many pixels of the larger class as the smaller has (not by weights: see
   :func:`dense_classifier`);
5. with two or more surfaces, fits the **context stage**: the first stage is refitted on
   folds of whole surfaces, each surface's probability map is predicted out of fold, and a
   small booster learns the label from the probability and its neighbourhood
   (:func:`context_features`). Its threshold is 0.5 (both stages see balanced pixels); a
   model of one surface has no context stage and uses the threshold that maximises the
   pooled out-of-fold f1 of the scale choice.

The features hold both signs of the relief (valleys and peaks, both Hessian eigenvalues),
so the model learns from the labels whether the labelled class lies in the valleys
(engravings on rock) or on the peaks (the raised design of a stamped sherd).

:func:`dense_probability` computes the features band by band (memory bounded) and
predicts every pixel with :class:`Forest`, the fitted trees renumbered into flat arrays
and walked by a parallel numba kernel (equal to scikit-learn's ``predict_proba``, tested;
4.7x faster than it on one sherd, see DESIGN.md).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._jit import in_bands
from ..errors import InputError
from . import _kernels

if TYPE_CHECKING:
    from ..topography import TopographyMaps
    from ._data import ExtractionPlan, Surface

log = logging.getLogger("microtopo")

__all__ = [
    "DEFAULT_PIXELS",
    "MIN_TOTAL_PIXELS",
    "SCALE_CANDIDATES_PX",
    "Forest",
    "choose_scales",
    "dense_classifier",
    "dense_probability",
    "one_standard_error",
    "pixels_per_surface",
    "sample_pixels",
]

#: Candidate scale sets of ``scales="auto"``: Gaussian sigmas in pixels of the extraction.
SCALE_CANDIDATES_PX: tuple[tuple[float, ...], ...] = (
    (1.0, 2.0, 4.0, 8.0),
    (1.0, 2.0, 4.0, 8.0, 16.0),
    (2.0, 4.0, 8.0, 16.0, 32.0),
)
#: Labelled pixels sampled per class and surface for training (at least; see
#: :data:`MIN_TOTAL_PIXELS`).
DEFAULT_PIXELS = 6000
#: Labelled pixels sampled per class over all training surfaces, at least: with few
#: surfaces, each gives more (:func:`pixels_per_surface`; measured in DESIGN.md).
MIN_TOTAL_PIXELS = 60_000
#: Gradient-boosting settings of the dense model (trained on class-balanced pixels).
#: Compact: classify walks 25 x 6 tree levels per pixel (measured against 100 trees at
#: learning rate 0.15, and 40 of depth 5, in DESIGN.md).
DENSE_CLASSIFIER_PARAMS: dict[str, Any] = {
    "max_iter": 25,
    "learning_rate": 0.4,
    "max_leaf_nodes": 31,
    "max_depth": 6,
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
    nan_right: NDArray[np.uint8]
    child: NDArray[np.int32]
    value: NDArray[np.float64]
    roots: NDArray[np.int32]
    depths: NDArray[np.int32]
    baseline: float

    @classmethod
    def from_classifier(cls, clf: Any) -> Forest:
        """Compile a fitted binary ``HistGradientBoostingClassifier``: every tree's nodes
        renumbered breadth first so that the two children of a node are neighbours (see
        :func:`microtopo.learn._kernels.forest_raw`)."""
        predictors = getattr(clf, "_predictors", None)
        if predictors is None or len(np.asarray(getattr(clf, "classes_", []))) != 2:
            raise InputError("a Forest needs a fitted binary HistGradientBoostingClassifier")
        feats: list[int] = []
        thr: list[float] = []
        nan_right: list[int] = []
        child: list[int] = []
        vals: list[float] = []
        roots: list[int] = []
        depths: list[int] = []
        for per_class in predictors:
            nodes = per_class[0].nodes
            if np.any(nodes["is_categorical"]):
                raise InputError("categorical splits are not supported by Forest")
            base = len(feats)
            order = [0]  # breadth first; the children of order[k] are appended together
            new = {0: base}
            k = 0
            while k < len(order):
                n = order[k]
                if not nodes["is_leaf"][n]:
                    for c in (int(nodes["left"][n]), int(nodes["right"][n])):
                        new[c] = base + len(order)
                        order.append(c)
                k += 1
            for n in order:
                if nodes["is_leaf"][n]:
                    feats.append(0)
                    thr.append(np.inf)
                    nan_right.append(0)
                    child.append(new[n])
                else:
                    feats.append(int(nodes["feature_idx"][n]))
                    thr.append(float(nodes["num_threshold"][n]))
                    nan_right.append(0 if nodes["missing_go_to_left"][n] else 1)
                    child.append(new[int(nodes["left"][n])])
                vals.append(float(nodes["value"][n]))
            roots.append(base)
            depths.append(int(nodes["depth"].max()))
        return cls(
            feature=np.asarray(feats, dtype=np.int32),
            threshold=np.asarray(thr, dtype=np.float64),
            nan_right=np.asarray(nan_right, dtype=np.uint8),
            child=np.asarray(child, dtype=np.int32),
            value=np.asarray(vals, dtype=np.float64),
            roots=np.asarray(roots, dtype=np.int32),
            depths=np.asarray(depths, dtype=np.int32),
            baseline=float(np.ravel(clf._baseline_prediction)[0]),
        )

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The forest as named arrays (``baseline`` 0-d), for a model file: see
        :meth:`from_arrays`."""
        out: dict[str, NDArray[Any]] = {k: getattr(self, k) for k in _FOREST_ARRAYS}
        out["baseline"] = np.asarray(self.baseline, dtype=np.float64)
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, NDArray[Any]], n_features: int) -> Forest:
        """The forest of :meth:`arrays`, checked so that a walk over rows of
        ``n_features`` columns stays inside them (a model file is input: the kernel does
        not check its indices).

        Raises
        ------
        InputError
            A missing array, another dtype or shape, or an index out of range.
        """
        try:
            got = {k: np.asarray(arrays[k]) for k in (*_FOREST_ARRAYS, "baseline")}
        except KeyError as exc:
            raise InputError(f"the forest has no array {exc.args[0]!r}") from None
        for k, dtype in _FOREST_ARRAYS.items():
            if got[k].dtype != dtype or got[k].ndim != 1:
                raise InputError(
                    f"the forest's {k} must be a 1-d {np.dtype(dtype)} array, got {got[k].dtype} "
                    f"of shape {got[k].shape}"
                )
        n = got["feature"].size
        n_trees = got["roots"].size
        # a walk reads X[:, feature[n]] at every node, then goes to child[n], or to
        # child[n] + 1 unless the threshold is +inf and NaN goes left (a leaf)
        stays = np.isposinf(got["threshold"]) & (got["nan_right"] == 0)
        last = got["child"].astype(np.int64) + np.where(stays, 0, 1)
        ok = (
            n > 0
            and n_trees > 0
            and got["baseline"].shape == ()
            and all(got[k].size == n for k in ("threshold", "nan_right", "child", "value"))
            and got["depths"].size == n_trees
            and bool(np.all((got["roots"] >= 0) & (got["roots"] < n)))
            and bool(np.all(got["depths"] >= 0))
            and bool(np.all((got["child"] >= 0) & (last < n)))
            and bool(np.all((got["feature"] >= 0) & (got["feature"] < n_features)))
        )
        if not ok:
            raise InputError(
                f"the forest's arrays are inconsistent (nodes, trees or indices out of range "
                f"for {n_features} features)"
            )
        return cls(**{k: got[k] for k in _FOREST_ARRAYS}, baseline=float(got["baseline"]))

    def probability(self, X: NDArray[np.floating]) -> NDArray[np.float32]:
        """Probability of the second class for every row of ``X`` (n, d), float32."""
        arr: NDArray[np.floating] = np.ascontiguousarray(X)
        thr: NDArray[np.floating] = self.threshold
        if arr.dtype == np.float32:
            thr = _below_in_float32(self.threshold)
        else:
            arr = arr.astype(np.float64, copy=False)
        raw = np.empty(arr.shape[0], dtype=np.float64)
        in_bands(
            _kernels.forest_raw, -(-arr.shape[0] // _kernels.ROW_BLOCK), arr, self.feature, thr,
            self.nan_right, self.child, self.value, self.roots, self.depths, self.baseline, raw,
        )  # fmt: skip
        with np.errstate(over="ignore"):
            return (1.0 / (1.0 + np.exp(-raw))).astype(np.float32)


#: The arrays of a :class:`Forest` and their dtypes (besides the 0-d ``baseline``).
_FOREST_ARRAYS: dict[str, type[np.generic]] = {
    "feature": np.int32,
    "threshold": np.float64,
    "nan_right": np.uint8,
    "child": np.int32,
    "value": np.float64,
    "roots": np.int32,
    "depths": np.int32,
}


def _below_in_float32(threshold: NDArray[np.float64]) -> NDArray[np.float32]:
    """The largest float32 at or below each threshold: for a float32 ``x``,
    ``x > t32`` exactly when ``x > t`` (so the walk compares in float32, as fast, and
    splits as scikit-learn's float64 comparison does).

    >>> t = np.array([0.1, 1.0, np.inf])
    >>> bool(np.all(_below_in_float32(t) <= t)), _below_in_float32(t)[1]
    (True, np.float32(1.0))
    """
    t32 = threshold.astype(np.float32)
    above = t32.astype(np.float64) > threshold
    t32[above] = np.nextafter(t32[above], np.float32(-np.inf))
    return t32


def pixels_per_surface(n_surfaces: int) -> int:
    """The default labelled pixels sampled per class and surface for ``n_surfaces``
    training surfaces: :data:`DEFAULT_PIXELS`, or more where the surfaces are too few to
    give :data:`MIN_TOTAL_PIXELS` of each class together.

    >>> pixels_per_surface(19), pixels_per_surface(3), pixels_per_surface(1)
    (6000, 20000, 60000)
    """
    return max(DEFAULT_PIXELS, -(-MIN_TOTAL_PIXELS // max(1, int(n_surfaces))))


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
    pixels: NDArray[np.int64]

    def subset(self, keep: NDArray[np.bool_]) -> PixelSample:
        """The sampled pixels where ``keep``."""
        return PixelSample(
            self.name, self.X[keep], self.y[keep], self.quadrant[keep], self.pixels[keep]
        )


def surface_sample(
    maps: TopographyMaps,
    name: str,
    *,
    scales: Sequence[float],
    colour: bool,
    pixels: int,
    rng: np.random.Generator,
    within: NDArray[np.bool_] | None = None,
) -> PixelSample:
    """Features of ``pixels`` labelled pixels per class of one extraction (of the pixels
    where ``within``, if given)."""
    from ..features.pixels import pixel_features

    labels = maps.raster.labels
    if labels is None:
        raise InputError(f"surface {name} has no labels on its grid")
    valid = np.isfinite(maps.smoothed)
    if within is not None:
        valid &= within
    idx = sample_pixels(labels, valid, pixels, rng)
    X = pixel_features(maps, scales=scales, colour=colour, pixels=idx)
    rows, cols = labels.shape
    r, c = np.divmod(idx, cols)
    quadrant = (2 * (r >= rows // 2) + (c >= cols // 2)).astype(np.int64)
    return PixelSample(name, X, labels.ravel()[idx].astype(np.int64), quadrant, idx)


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
    """Score every candidate scale set by cross-validation grouped by surface, and choose
    by the one-standard-error rule (:func:`one_standard_error`).

    Returns a JSON-ready record: ``candidates_px``, per candidate ``average_precision``
    and ``roc_auc`` (mean over the folds) and ``fold_average_precision``, ``best`` (the
    index of the highest mean), ``chosen`` (index), ``rule``, ``threshold`` (the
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
    scores: list[dict[str, Any]] = []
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
                "fold_average_precision": ap,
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
    chosen = one_standard_error(
        [s["fold_average_precision"] for s in scores], best, [max(c) for c in candidates_px]
    )
    ok = np.isfinite(oof_all[chosen])
    threshold = _best_f1_threshold(y[ok], oof_all[chosen][ok])
    return {
        "candidates_px": [list(map(float, c)) for c in candidates_px],
        "scores": scores,
        "best": best,
        "chosen": chosen,
        "rule": "one standard error: the set with the smallest largest scale among those "
        "whose mean average precision is within one standard error (of the paired fold "
        "differences) of the best",
        "threshold": threshold,
        "metric": "average_precision",
        "groups": how,
        "n_folds": n_folds,
    }


def one_standard_error(
    fold_scores: Sequence[Sequence[float]], best: int, sizes: Sequence[float]
) -> int:
    """The candidate of smallest ``size`` (then the lower index) whose mean score is
    within one standard error of candidate ``best``'s: the standard error of the mean of
    the paired, fold by fold differences to ``best`` (the folds are the same for every
    candidate). A candidate with fewer than two folds in common with ``best`` is not
    within. The inner CV on a few surfaces cannot tell close candidates apart: the
    default synthetic set's 2-32 px beat 1-16 px by 4e-5 of average precision for one
    seed, and its pixel f1 fell from 0.68 to 0.60.

    >>> one_standard_error([[0.80, 0.84, 0.82], [0.81, 0.84, 0.81]], 1, [16, 32])
    0
    >>> one_standard_error([[0.70, 0.72, 0.71], [0.81, 0.84, 0.81]], 1, [16, 32])
    1
    """
    ref = np.asarray(fold_scores[best], dtype=np.float64)
    within = [best]
    for k, scores in enumerate(fold_scores):
        d = ref - np.asarray(scores, dtype=np.float64)
        if k == best or d.size != ref.size or d.size < 2:
            continue
        if float(d.mean()) <= float(d.std(ddof=1) / math.sqrt(d.size)):
            within.append(k)
    return min(within, key=lambda k: (sizes[k], k))


#: Gaussian sigmas (pixels) of the context features of the second stage.
CONTEXT_SCALES_PX = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
#: Of these, the scales of the probability's local standard deviation.
CONTEXT_SPREAD_PX = (4.0, 16.0)
#: Gradient-boosting settings of the second stage (few, shallow trees: 9 features).
CONTEXT_CLASSIFIER_PARAMS: dict[str, Any] = {
    "max_iter": 15,
    "learning_rate": 0.3,
    "max_depth": 3,
    "early_stopping": False,
}


def context_names() -> list[str]:
    """Column names of :func:`context_features`."""
    return ["p", *[f"p_s{k}" for k in range(len(CONTEXT_SCALES_PX))], "p_std_s2", "p_std_s4"]


def context_features(
    probability: NDArray[np.float32], pixels: NDArray[np.int64] | None = None
) -> NDArray[np.float32]:
    """The second stage's features of a first-stage probability map: the probability,
    its Gaussian means at :data:`CONTEXT_SCALES_PX` (normalised over the pixels that have
    one) and its local standard deviations at 4 and 16 px; rows of ``pixels`` (flat
    indices; default: every pixel).

    >>> p = np.zeros((20, 20), np.float32); p[:, 10:] = 1.0
    >>> X = context_features(p, np.array([0, 19]))
    >>> X.shape, float(X[0, 0]), float(X[1, 0])
    ((2, 9), 0.0, 1.0)
    """
    from ..features.pixels import smooth_maps

    rows, cols = probability.shape
    idx = np.empty(0, np.int64) if pixels is None else np.asarray(pixels, dtype=np.int64)
    n_out = rows * cols if pixels is None else idx.size
    out = np.empty((n_out, len(context_names())), dtype=np.float32)
    p = np.ascontiguousarray(probability, dtype=np.float32)
    mask = np.isfinite(p).astype(np.float32)
    p0 = np.where(mask > 0, p, np.float32(0.0))
    n = len(CONTEXT_SCALES_PX)
    squares = smooth_maps([p0 * p0], CONTEXT_SPREAD_PX)
    floor = np.float32(MIN_CONTEXT_WEIGHT)
    for k, sm in enumerate(smooth_maps([mask, p0], CONTEXT_SCALES_PX)):
        spread = CONTEXT_SCALES_PX[k] in CONTEXT_SPREAD_PX
        sq = next(squares)[0].ravel() if spread else p.ravel()
        sd_col = n + 1 + CONTEXT_SPREAD_PX.index(CONTEXT_SCALES_PX[k]) if spread else -1
        in_bands(
            _kernels.context_columns, n_out, sm[0].ravel(), sm[1].ravel(), sq, p.ravel(), idx,
            floor, out, 1 + k, sd_col, 0 if k == 0 else -1,
        )  # fmt: skip
        del sm, sq
    return out


#: Gaussian weight of data below which a context feature is missing.
MIN_CONTEXT_WEIGHT = 1e-3


@dataclass(frozen=True, eq=False)
class DenseEstimator:
    """The fitted stages of a dense model: ``pixels`` (features -> probability) and, if
    any, ``context`` (the first stage's probability and its neighbourhood -> probability,
    :func:`context_features`)."""

    pixels: Any
    context: Any | None = None

    @property
    def classes_(self) -> NDArray[np.int64]:
        return np.asarray(self.pixels.classes_)

    def predict_proba(self, X: NDArray[np.floating]) -> NDArray[np.float64]:
        """First-stage probabilities of feature rows (scikit-learn's layout)."""
        return np.asarray(self.pixels.predict_proba(X))

    def forests(self) -> tuple[Forest, Forest | None]:
        """Both stages compiled for the tree walk (:meth:`Forest.from_classifier`)."""
        ctx = None if self.context is None else Forest.from_classifier(self.context)
        return Forest.from_classifier(self.pixels), ctx


@dataclass(frozen=True, eq=False)
class DenseForests:
    """A dense model's stages as :class:`Forest` arrays only, as its model file holds them
    beside the fitted scikit-learn classifiers: all that :func:`dense_probability` needs,
    read without importing scikit-learn or skops (2-3 s of a ``classify``). The fitted
    classifiers (:class:`DenseEstimator`) are read from the file on first use, by
    ``load`` (:meth:`predict_proba`, saving the model again)."""

    pixels: Forest
    context: Forest | None
    load: Callable[[], DenseEstimator] = field(repr=False)

    @property
    def classes_(self) -> NDArray[np.int64]:
        return np.array([0, 1])  # a dense stage is fitted on (label == positive)

    def forests(self) -> tuple[Forest, Forest | None]:
        """The two stages (the second None if the model has none)."""
        return self.pixels, self.context

    def fitted(self) -> DenseEstimator:
        """The fitted classifiers, read from the model file."""
        return self.load()

    def predict_proba(self, X: NDArray[np.floating]) -> NDArray[np.float64]:
        """First-stage probabilities of feature rows, by the fitted classifier."""
        return self.fitted().predict_proba(X)


def dense_probability(
    maps: TopographyMaps,
    estimator: DenseEstimator | DenseForests,
    *,
    scales: Sequence[float],
    colour: bool,
    timings: dict[str, float] | None = None,
) -> NDArray[np.float32]:
    """Per-pixel probability map of the positive class (NaN where the scan has no
    smoothed map): the first stage band by band, then the context stage if the model has
    one; ``timings`` (if given) gets the seconds of the features and of the trees of the
    first stage (``features``, ``trees``) and of the context stage (``context_features``,
    ``context_trees``)."""
    from ..features.pixels import iter_pixel_features

    rows, cols = maps.grid.shape
    out = np.full(rows * cols, np.nan, dtype=np.float32)
    forest, context = estimator.forests()
    t_feat = t_pred = 0.0
    t = time.perf_counter()
    for r0, r1, X in iter_pixel_features(maps, scales=scales, colour=colour):
        t1 = time.perf_counter()
        t_feat += t1 - t
        out[r0 * cols : r1 * cols] = forest.probability(X)
        t = time.perf_counter()
        t_pred += t - t1
    invalid = ~np.isfinite(maps.smoothed.ravel())
    out[invalid] = np.nan
    if timings is not None:
        timings["features"] = t_feat
        timings["trees"] = t_pred
    if context is not None:
        t = time.perf_counter()
        ctx = context_features(out.reshape(rows, cols))
        t1 = time.perf_counter()
        out = context.probability(ctx)
        del ctx
        out[invalid] = np.nan
        if timings is not None:
            timings["context_features"] = t1 - t
            timings["context_trees"] = time.perf_counter() - t1
    return out.reshape(rows, cols)


#: A first-stage probability map of a training sample's surface: ``stage_map(i, stage,
#: scales)`` for sample ``i`` (the context stage's training, see :func:`fit_dense`).
StageMap = Callable[[int, DenseEstimator, Sequence[float]], NDArray[np.float32]]


def _context_training(
    samples: Sequence[PixelSample],
    X: NDArray[np.float32],
    y: NDArray[np.int64],
    cols: NDArray[np.int64],
    *,
    scales: Sequence[float],
    stage_map: StageMap,
    classifier_params: dict[str, Any],
    seed: int,
    step: Callable[[str], None],
) -> NDArray[np.float32]:
    """Context features of every sampled pixel from out-of-fold first-stage maps: the
    surfaces in folds (of whole surfaces), each surface's map predicted by a first stage
    fitted on the other folds."""
    rng = np.random.default_rng(seed + 1)
    n = len(samples)
    n_folds = min(INNER_FOLDS, n)
    fold_of = rng.permutation(np.arange(n) % n_folds)
    owner = np.concatenate([np.full(s.y.size, i) for i, s in enumerate(samples)])
    start = np.cumsum([0] + [s.y.size for s in samples])
    out = np.empty((y.size, len(context_names())), dtype=np.float32)
    for f in range(n_folds):
        tr = np.flatnonzero(fold_of[owner] != f)
        tr = tr[balanced_rows(y[tr], rng)]
        fitted = dense_classifier(seed=seed, **classifier_params).fit(X[np.ix_(tr, cols)], y[tr])
        stage = DenseEstimator(fitted)
        for i in np.flatnonzero(fold_of == f).tolist():
            step(f"context of {samples[i].name}")
            p = stage_map(i, stage, scales)
            out[start[i] : start[i + 1]] = context_features(p, samples[i].pixels)
            del p
    return out


def scale_union(scales: str | Sequence[float], resolution: float) -> tuple[list[float], bool]:
    """The sigmas (pixels) whose features the training samples hold, and whether the set
    is chosen among :data:`SCALE_CANDIDATES_PX` (``scales="auto"``) or given (cloud units).

    >>> scale_union("auto", 0.1)
    ([1.0, 2.0, 4.0, 8.0, 16.0, 32.0], True)
    >>> scale_union([0.2, 0.8], 0.1)
    ([2.0, 8.0], False)
    """
    from ..features.pixels import check_scales

    if isinstance(scales, str):
        if scales.strip().lower() != "auto":
            raise InputError(f"scales must be 'auto' or lengths (cloud units), got {scales!r}")
        return sorted({float(s) for c in SCALE_CANDIDATES_PX for s in c}), True
    return [s / resolution for s in check_scales(scales)], False


def fit_dense(
    samples: Sequence[PixelSample],
    *,
    union_px: Sequence[float],
    auto: bool,
    resolution: float,
    colour: bool,
    positive: int,
    classifier_params: dict[str, Any],
    stage_map: StageMap,
    context: bool = True,
    seed: int,
    rng: np.random.Generator,
    step: Callable[[str], None],
) -> tuple[DenseEstimator, dict[str, Any], dict[str, Any]]:
    """Steps 3-5 of the dense model (see the module) on the sampled pixels of the training
    surfaces (features at ``union_px``): the scale choice when ``auto``, the first stage,
    and with two or more samples and ``context`` the context stage, whose training maps
    ``stage_map`` gives. Returns the estimator, the scale and threshold parameters and
    the fit's summary (``rng`` draws the balanced pixels)."""
    selection: dict[str, Any] | None = None
    threshold = 0.5
    if auto:
        selection = choose_scales(
            samples, SCALE_CANDIDATES_PX, union_px, colour=colour, positive=positive,
            seed=seed, classifier_params=classifier_params, progress=step,
        )  # fmt: skip
        chosen_px = list(SCALE_CANDIDATES_PX[selection["chosen"]])
        threshold = float(selection["threshold"])
        log.info(
            "scales chosen by grouped cross-validation: %s px (average precision %s)",
            chosen_px,
            [round(s["average_precision"], 4) for s in selection["scores"]],
        )
    else:
        chosen_px = list(union_px)
    index = {float(s): k for k, s in enumerate(union_px)}
    X = np.concatenate([s.X for s in samples])
    picked = [index[float(s)] for s in chosen_px]
    cols = np.asarray(_columns(X.shape[1], picked, colour, len(union_px)))
    y = (np.concatenate([s.y for s in samples]) == positive).astype(np.int64)
    rows = balanced_rows(y, rng)
    step(f"fitting the dense model on {rows.size} pixels")
    t = time.perf_counter()
    clf = dense_classifier(seed=seed, **classifier_params).fit(X[np.ix_(rows, cols)], y[rows])
    fit_s = time.perf_counter() - t
    scales_units = [s * resolution for s in chosen_px]
    stage2 = None
    if context and len(samples) >= 2:
        ctx = _context_training(
            samples, X, y, cols, scales=scales_units, stage_map=stage_map,
            classifier_params=classifier_params, seed=seed, step=step,
        )  # fmt: skip
        step(f"fitting the context stage on {rows.size} pixels")
        stage2 = dense_classifier(seed=seed, **CONTEXT_CLASSIFIER_PARAMS).fit(ctx[rows], y[rows])
        threshold = 0.5
    params = {
        "scales": scales_units,
        "scales_px": chosen_px,
        "scales_source": "auto" if auto else "given",
        "scale_selection": selection,
        "context": stage2 is not None,
        "context_scales_px": list(CONTEXT_SCALES_PX) if stage2 is not None else None,
        "threshold": threshold,
    }
    summary = {"n_pixels": int(rows.size), "n_estimators": int(clf.n_iter_), "fit_s": fit_s}
    return DenseEstimator(clf, stage2), params, summary


def train_dense(
    chosen: Sequence[Surface],
    plan: ExtractionPlan,
    *,
    scales: str | Sequence[float],
    colour: bool | None,
    pixels: int,
    classifier_params: dict[str, Any],
    context: bool = True,
    seed: int,
    step: Callable[[str], None],
) -> tuple[DenseEstimator, dict[str, Any], dict[str, Any]]:
    """Fit the dense model (see the module); returns the fitted classifier, the model's
    parameters and the training summary."""
    from ..features.pixels import FEATURES_VERSION, pixel_feature_names
    from .metrics import minority_label

    t0 = time.perf_counter()
    res = plan.resolution
    union_px, auto = scale_union(scales, res)
    union = [s * res for s in union_px]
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
                maps,
                s.name,
                scales=union,
                colour=bool(use_colour),
                pixels=pixels,
                rng=rng,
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

    def stage_map(i: int, stage: DenseEstimator, sc: Sequence[float]) -> NDArray[np.float32]:
        maps = plan.extract(chosen[i].read())
        return dense_probability(maps, stage, scales=sc, colour=bool(use_colour))

    estimator, fitted, summary = fit_dense(
        samples, union_px=union_px, auto=auto, resolution=res, colour=bool(use_colour),
        positive=positive, classifier_params=classifier_params, stage_map=stage_map,
        context=context, seed=seed, rng=rng, step=step,
    )  # fmt: skip
    params = {
        "kind": "dense",
        **fitted,
        "colour": bool(use_colour),
        "feature_names": pixel_feature_names(len(fitted["scales_px"]), bool(use_colour)),
        "features_version": FEATURES_VERSION,
        "classes": [int(c) for c in np.unique(y_all)],
        "positive": int(positive),
        "pixels_per_class": int(pixels),
        "representations": ["color"] if use_colour else [],
    }
    training = {
        "n_points": n_points,
        "n_pixels": summary["n_pixels"],
        "class_counts": {str(c): int(np.sum(y_all == c)) for c in np.unique(y_all)},
        "n_estimators": summary["n_estimators"],
        "fit_s": summary["fit_s"],
        "total_s": time.perf_counter() - t0,
    }
    return estimator, params, training
