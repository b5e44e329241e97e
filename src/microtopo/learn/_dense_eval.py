"""The dense model as a method of :func:`~microtopo.learn.evaluate`, on the block methods'
blocks and folds.

Every split (a cross-validation fold, or all training blocks against the test surfaces)
is a set of training blocks and a set of test blocks of the evaluation's block table
(:class:`~microtopo.learn._methods.BlockTable`). For the dense model:

- **training pixels**: once per training surface, up to ``pixels`` labelled pixels per
  class are sampled among the pixels of its blocks and their features computed at every
  candidate scale (:func:`~microtopo.learn.dense.surface_sample`); a split trains on the
  sampled pixels of its training blocks only, so the spatial folds and their buffer hold
  for the dense model as for the block methods. The fit is the one of ``train``
  (:func:`~microtopo.learn.dense.fit_dense`: the scale choice, the first stage and the
  context stage, whose out-of-fold maps are predicted on the whole surfaces: features, not
  labels, cross the blocks' borders);
- **scores at pixel resolution**: the probability of every labelled pixel of the test
  blocks, against its label (:func:`~microtopo.learn.metrics.probability_scores`, the
  model's threshold) -- the same (block, pixel) pairs as the block methods' painted
  probabilities (:func:`~microtopo.learn.evaluate.block_pixel_scores`);
- **block scores**: a test block's predicted class is the majority of its labelled pixels'
  predicted classes (ties: the smaller label), as a block's label is the majority of its
  pixels' labels; :func:`~microtopo.learn.metrics.binary_scores` of those.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from .dense import (
    DenseEstimator,
    PixelSample,
    dense_classifier,
    dense_probability,
    fit_dense,
    pixels_per_surface,
    scale_union,
    surface_sample,
)
from .metrics import PIXEL_SCORE_NAMES, binary_scores, probability_scores

if TYPE_CHECKING:
    from ..topography import TopographyMaps
    from ._methods import BlockTable

__all__ = ["DENSE_OPTIONS", "DenseEvaluation", "dense_options"]

#: The options of the dense method in :func:`~microtopo.learn.evaluate` and their defaults
#: (those of ``train``): scales ("auto" or cloud units), labelled pixels per class and
#: surface (None: :func:`~microtopo.learn.dense.pixels_per_surface` of the training
#: surfaces), colour (None: when the scans have colours), the boosting parameters, the
#: context stage.
DENSE_OPTIONS: dict[str, Any] = {
    "scales": "auto",
    "pixels": None,
    "colour": None,
    "classifier_params": {},
    "context": True,
}


def dense_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """:data:`DENSE_OPTIONS` updated by ``options``, checked.

    >>> dense_options({"pixels": 500})["pixels"], dense_options(None)["scales"]
    (500, 'auto')
    >>> dense_options(None)["pixels"] is None
    True
    """
    given = dict(options or {})
    unknown = sorted(set(given) - set(DENSE_OPTIONS))
    if unknown:
        raise InputError(
            f"unknown dense option(s) {', '.join(unknown)}; the options are "
            f"{', '.join(DENSE_OPTIONS)}"
        )
    out = {**DENSE_OPTIONS, **{k: v for k, v in given.items() if v is not None}}
    n = out["pixels"]
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 10):
        raise InputError(f"pixels must be an integer >= 10 (per class and surface), got {n!r}")
    out["classifier_params"] = dict(out["classifier_params"])
    dense_classifier(**out["classifier_params"])  # refuses unknown parameters
    return out


def _block_owner(table: BlockTable, group: int, shape: tuple[int, int]) -> NDArray[np.int64]:
    """The table row of every pixel of surface ``group`` that lies in one of its blocks
    (-1 elsewhere; where blocks overlap, the later row)."""
    owner = np.full(shape, -1, dtype=np.int64)
    for i in np.flatnonzero(table.groups == group).tolist():
        r, c = (int(v) for v in table.origins_px[i])
        b = int(table.block_px[i])
        owner[r : r + b, c : c + b] = i
    return owner


@dataclass
class DenseEvaluation:
    """The dense method's state in one evaluation: the surfaces' maps (by group id), the
    sampled training pixels of every training surface and the table row each lies in."""

    table: BlockTable
    maps: Mapping[int, TopographyMaps]
    names: Mapping[int, str]
    options: dict[str, Any]
    positive: int
    seed: int
    resolution: float

    def __post_init__(self) -> None:
        self.union_px, self.auto = scale_union(self.options["scales"], self.resolution)
        colour = self.options["colour"]
        has_rgb = [m.raster.rgb is not None for m in self.maps.values()]
        if colour and not all(has_rgb):
            raise InputError("the dense method's colour features need colours on every surface")
        self.colour = all(has_rgb) if colour is None else bool(colour)
        self.rng = np.random.default_rng(self.seed)
        self.pool: list[tuple[int, PixelSample, NDArray[np.int64]]] = []
        self.pixels: int | None = self.options["pixels"]  # per class and surface, once sampled

    def sample(self, groups: Sequence[int], step: Callable[[str], None]) -> None:
        """Sample and describe the training pixels of the surfaces ``groups``."""
        union = [s * self.resolution for s in self.union_px]
        given = self.options["pixels"]
        n = self.pixels = pixels_per_surface(len(groups)) if given is None else int(given)
        for g in groups:
            step(f"pixel features of {self.names[g]}")
            maps = self.maps[g]
            owner = _block_owner(self.table, g, maps.grid.shape)
            s = surface_sample(
                maps, self.names[g], scales=union, colour=self.colour,
                pixels=n, rng=self.rng, within=owner >= 0,
            )  # fmt: skip
            self.pool.append((g, s, owner.ravel()[s.pixels]))

    def fit_and_score(
        self, train: NDArray[np.int64], test: NDArray[np.int64], step: Callable[[str], None]
    ) -> dict[str, Any]:
        """Fit on the sampled pixels of the blocks ``train`` (table rows), score on the
        blocks ``test`` (see the module); the keys of the block methods' results."""
        samples: list[PixelSample] = []
        owners: list[int] = []
        for g, s, rows in self.pool:
            keep = np.isin(rows, train)
            if keep.any():
                samples.append(s.subset(keep))
                owners.append(g)
        y = np.concatenate([s.y for s in samples]) if samples else np.empty(0, np.int64)
        if np.unique(y).size < 2:
            raise InputError(
                "a split's training blocks hold sampled pixels of one class only; the dense "
                "method needs both (more pixels, or fewer folds)"
            )
        colour = self.colour

        def stage_map(i: int, stage: DenseEstimator, sc: Sequence[float]) -> NDArray[np.float32]:
            return dense_probability(self.maps[owners[i]], stage, scales=sc, colour=colour)

        t = time.perf_counter()
        estimator, fitted, summary = fit_dense(
            samples, union_px=self.union_px, auto=self.auto, resolution=self.resolution,
            colour=colour, positive=self.positive,
            classifier_params=self.options["classifier_params"], stage_map=stage_map,
            context=bool(self.options["context"]), seed=self.seed, rng=self.rng, step=step,
        )  # fmt: skip
        fit_s = time.perf_counter() - t
        t = time.perf_counter()
        threshold = float(fitted["threshold"])
        truth, prob, pred = self._predict(test, estimator, fitted["scales"], threshold)
        predict_s = time.perf_counter() - t
        table = self.table
        pixel = probability_scores(truth, prob, positive=self.positive, threshold=threshold)
        return {
            **binary_scores(table.labels[test], pred, positive=self.positive),
            **{f"pixel_{k}": pixel[k] for k in PIXEL_SCORE_NAMES},
            "n_train": int(summary["n_pixels"]),
            "n_train_positive": int(summary["n_pixels"] // 2),
            "n_estimators": int(summary["n_estimators"]),
            "n_resets": None,
            "fit_s": fit_s,
            "predict_s": predict_s,
            "threshold": threshold,
            "scales_px": fitted["scales_px"],
        }

    def _predict(
        self,
        test: NDArray[np.int64],
        estimator: DenseEstimator,
        scales: Sequence[float],
        threshold: float,
    ) -> tuple[NDArray[np.int64], NDArray[np.float32], NDArray[np.int64]]:
        """Labels and probabilities of the labelled pixels of the blocks ``test`` (block by
        block), and every block's predicted class."""
        table = self.table
        negative = 0 if self.positive == 1 else 1
        tie = min(self.positive, negative)
        truth: list[NDArray[np.int64]] = []
        prob: list[NDArray[np.float32]] = []
        pred = np.full(test.size, negative, dtype=np.int64)
        groups = table.groups[test]
        for g in np.unique(groups).tolist():
            maps = self.maps[g]
            p = dense_probability(maps, estimator, scales=scales, colour=self.colour)
            labels = maps.raster.labels
            assert labels is not None  # the evaluation's surfaces are labelled
            for j in np.flatnonzero(groups == g).tolist():
                i = int(test[j])
                r, c = (int(v) for v in table.origins_px[i])
                b = int(table.block_px[i])
                lab = labels[r : r + b, c : c + b].ravel().astype(np.int64)
                pb = p[r : r + b, c : c + b].ravel()
                ok = (lab >= 0) & np.isfinite(pb)
                truth.append(lab[ok])
                prob.append(pb[ok])
                n_pos = int(np.sum(pb[ok] >= threshold))
                n_neg = int(ok.sum()) - n_pos
                if n_pos or n_neg:
                    pred[j] = self.positive if n_pos > n_neg else negative if n_neg > n_pos else tie
        return np.concatenate(truth), np.concatenate(prob), pred
