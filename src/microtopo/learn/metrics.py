"""Scores of a block classification: precision and recall of both classes, f1 of the minority.

The paper reports the f1 score of the minority class (engravings: 16.6 % of its points),
with precision and recall of both classes. A class absent from both the truth and the
predictions of a fold has no precision or recall; they are reported as 0 (and a warning
is logged by :func:`~microtopo.learn.evaluate`), as ``sklearn.metrics`` does with
``zero_division=0`` -- prefer folds that hold both classes (the spatial folds are
stratified where possible).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "PIXEL_SCORE_NAMES",
    "SCORE_NAMES",
    "binary_scores",
    "minority_label",
    "probability_scores",
]

#: The scores of :func:`binary_scores`, in column order.
SCORE_NAMES = (
    "f1",
    "precision",
    "recall",
    "precision_majority",
    "recall_majority",
    "f1_majority",
    "accuracy",
    "balanced_accuracy",
)


def minority_label(labels: ArrayLike) -> int:
    """The label of the smallest class among ``labels`` >= 0 (ties: the larger label).

    Examples
    --------
    >>> minority_label([0, 0, 0, 1, 1, -1])
    1
    """
    y = np.asarray(labels)
    y = y[y >= 0]
    if y.size == 0:
        raise InputError("no labelled sample: cannot tell the minority class")
    counts = np.bincount(y.astype(np.int64))
    present = np.flatnonzero(counts)
    if present.size < 2:
        raise InputError(
            f"the labels hold only class {int(present[0])}; a classifier needs both engraved "
            "(1) and natural (0) samples"
        )
    smallest = counts[present].min()
    return int(present[counts[present] == smallest].max())


def _as_labels(name: str, values: ArrayLike) -> NDArray[np.int64]:
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise InputError(f"{name} must be one label per sample (1D), got shape {arr.shape}")
    integral = np.issubdtype(arr.dtype, np.integer) or arr.dtype == bool
    if arr.size and not integral and not np.all(np.isfinite(arr) & (arr == np.round(arr))):
        raise InputError(f"{name} must hold integer class labels, got {arr.dtype}")
    return arr.astype(np.int64) if not np.issubdtype(arr.dtype, np.integer) else arr


def binary_scores(
    y_true: ArrayLike, y_pred: ArrayLike, *, positive: int = 1, negative: int | None = None
) -> dict[str, Any]:
    """Precision and recall of both classes and the f1 of ``positive`` (the minority).

    Parameters
    ----------
    y_true, y_pred : array-like of shape (n,)
        True and predicted class of every sample.
    positive : int
        The class whose f1, precision and recall are ``f1``, ``precision``, ``recall``
        (the minority class: engravings, 1).
    negative : int, optional
        The other class (default: 0 when ``positive`` is 1, else 1); its scores are
        ``*_majority``.

    Returns
    -------
    dict
        ``f1 precision recall precision_majority recall_majority f1_majority accuracy
        balanced_accuracy`` (0 where undefined) and the counts ``n``, ``n_positive``,
        ``n_predicted_positive``.

    Examples
    --------
    >>> s = binary_scores([1, 1, 0, 0, 0, 0], [1, 0, 1, 0, 0, 0])
    >>> s["precision"], s["recall"], s["f1"], s["recall_majority"]
    (0.5, 0.5, 0.5, 0.75)
    """
    t = _as_labels("y_true", y_true)
    p = _as_labels("y_pred", y_pred)
    if t.shape != p.shape:
        raise InputError(f"y_true and y_pred differ in length: {t.size} and {p.size}")
    if t.size == 0:
        raise InputError("no sample to score")
    neg = (0 if positive == 1 else 1) if negative is None else int(negative)
    if neg == positive:
        raise InputError(f"positive and negative classes must differ, both are {positive}")

    def prf(c: int) -> tuple[float, float, float]:
        pc, tc = p == c, t == c
        tp = float(np.count_nonzero(pc & tc))
        pred = float(np.count_nonzero(pc))
        true = float(np.count_nonzero(tc))
        precision = tp / pred if pred else 0.0
        recall = tp / true if true else 0.0
        f1 = 2 * tp / (pred + true) if pred + true else 0.0
        return precision, recall, f1

    pp, rp, fp = prf(int(positive))
    pn, rn, fn = prf(neg)
    present = [r for r, c in ((rp, positive), (rn, neg)) if np.any(t == c)]
    n_positive = int(np.count_nonzero(t == positive))
    return {
        "f1": fp,
        "precision": pp,
        "recall": rp,
        "precision_majority": pn,
        "recall_majority": rn,
        "f1_majority": fn,
        "accuracy": float(np.count_nonzero(t == p) / t.size),
        "balanced_accuracy": float(np.mean(present)) if present else 0.0,
        "n": int(t.size),
        "n_positive": n_positive,
        "n_predicted_positive": int(np.count_nonzero(p == positive)),
    }


#: The scores of :func:`probability_scores`.
PIXEL_SCORE_NAMES = ("roc_auc", "average_precision", "f1", "iou", "precision", "recall")


def probability_scores(
    truth: ArrayLike,
    probability: ArrayLike,
    *,
    positive: int = 1,
    threshold: float = 0.5,
    weight: ArrayLike | None = None,
) -> dict[str, float]:
    """Threshold-free and thresholded scores of probabilities against labels.

    Samples whose label is < 0 or whose probability is NaN are left out. ``roc_auc`` and
    ``average_precision`` rank the probabilities; ``f1``, ``iou`` (intersection over union
    of the predicted and true ``positive`` samples), ``precision`` and ``recall`` are those
    of ``probability >= threshold``. NaN where undefined (one class only).

    Examples
    --------
    >>> s = probability_scores([0, 0, 1, 1, -1], [0.1, 0.6, 0.7, 0.9, 0.5])
    >>> s["roc_auc"], round(s["f1"], 3), round(s["iou"], 3)
    (1.0, 0.8, 0.667)
    """
    t = np.asarray(truth).ravel()
    p = np.asarray(probability).ravel()
    if p.dtype != np.float32:  # float32 stays: it sorts faster, in the same order
        p = p.astype(np.float64)
    if t.shape != p.shape:
        raise InputError(f"truth and probability differ in size: {t.size} and {p.size}")
    w = None if weight is None else np.asarray(weight, dtype=np.float64).ravel()
    ok = (t >= 0) & np.isfinite(p)
    if w is not None:
        ok &= w > 0
    y = (t[ok] == positive).astype(np.int64)
    q = p[ok]
    ww = None if w is None else w[ok]
    nan = float("nan")
    out = dict.fromkeys(PIXEL_SCORE_NAMES, nan)
    out["n"] = float(y.size)
    if y.size == 0:
        return out
    pred = q >= _at_or_above(threshold, q.dtype)
    if ww is None:
        tp = float(np.count_nonzero(pred & (y == 1)))
        n_pred = float(np.count_nonzero(pred))
        n_true = float(np.count_nonzero(y))
    else:
        tp = float(np.sum(ww[pred & (y == 1)]))
        n_pred = float(np.sum(ww[pred]))
        n_true = float(np.sum(ww[y == 1]))
    out["precision"] = tp / n_pred if n_pred else 0.0
    out["recall"] = tp / n_true if n_true else nan
    out["f1"] = 2 * tp / (n_pred + n_true) if n_pred + n_true else nan
    union = n_pred + n_true - tp
    out["iou"] = tp / union if union else nan
    if 0 < y.sum() < y.size:
        out["roc_auc"], out["average_precision"] = _ranking_scores(y, q, ww)
    return out


def _at_or_above(threshold: float, dtype: np.dtype[Any]) -> Any:
    """The smallest value of ``dtype`` at or above ``threshold``: for an array ``q`` of
    that type, ``q >= it`` exactly when ``q >= threshold`` in real numbers.

    >>> float(_at_or_above(0.1, np.dtype(np.float32))) >= 0.1
    True
    """
    t = np.asarray(threshold, dtype=dtype)
    if float(t) < threshold:
        t = np.nextafter(t, np.asarray(np.inf, dtype=dtype))
    return t


def _ranking_scores(
    y: NDArray[np.int64], q: NDArray[np.floating], w: NDArray[np.float64] | None
) -> tuple[float, float]:
    """ROC AUC and average precision (scikit-learn's definitions, ties as one threshold)
    of (weighted, ``w``) 0/1 labels ``y`` ranked by ``q``: scikit-learn's two functions
    sort twice and check their input at length, 6 s of a 12 M-pixel scan's. Unweighted,
    from the two classes' values sorted apart (:func:`_class_ranking`); weighted, from
    one joint order."""
    if w is None:
        return _class_ranking(np.sort(q[y == 1]), np.sort(q[y == 0]))
    order = np.argsort(-q)  # the order within ties does not matter: a tie is one threshold
    qs = q[order]
    pos = np.cumsum(w[order] * y[order])
    allw = np.cumsum(w[order])
    last = np.r_[np.flatnonzero(np.diff(qs)), qs.size - 1]  # last of every distinct value
    tps, fps = pos[last], allw[last] - pos[last]
    tpr = np.r_[0.0, tps / tps[-1]]
    fpr = np.r_[0.0, fps / fps[-1]]
    auc = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) * 0.5))
    ap = float(np.sum(np.diff(tpr) * tps / (tps + fps)))
    return auc, ap


def _class_ranking(pos: NDArray[np.floating], neg: NDArray[np.floating]) -> tuple[float, float]:
    """ROC AUC and average precision from the sorted (ascending) values of the positives
    and of the negatives. Only thresholds at a positive's value move the recall, so both
    are sums over the distinct positive values v: the AUC counts, for every positive, the
    negatives below it and half those equal (the trapezoids of the ROC curve, ties as one
    threshold); the AP weighs the precision at v, #pos >= v / #all >= v, by the positives
    at v. A sort per class is several times faster than one joint ``argsort``.

    >>> _class_ranking(np.array([0.5, 0.9]), np.array([0.1, 0.5]))
    (0.875, 0.8333333333333333)
    """
    n_pos, n_neg = pos.size, neg.size
    start = np.r_[0, np.flatnonzero(pos[1:] != pos[:-1]) + 1]
    vals = pos[start]
    count = np.diff(np.r_[start, n_pos]).astype(np.float64)
    below = np.searchsorted(neg, vals, side="left")
    equal = np.searchsorted(neg, vals, side="right") - below
    auc = float(np.sum(count * (below + 0.5 * equal)) / (float(n_pos) * float(n_neg)))
    tps = (n_pos - start).astype(np.float64)
    fps = (n_neg - below).astype(np.float64)
    ap = float(np.sum(count * tps / (tps + fps)) / n_pos)
    return auc, ap
