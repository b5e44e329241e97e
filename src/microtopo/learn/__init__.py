"""Classification of engraved and natural rock, block by block, and the paper's evaluation.

- :func:`make_classifier`: a scikit-learn pipeline around the default :class:`RUSBoost`
  (microtopo's RUSBoost without imbalanced-learn's early termination; see
  :mod:`microtopo.learn._boost` for the decision), a named alternative (``hgb``:
  gradient boosting with balanced class weights, ``imblearn-rusboost``, ``balanced-rf``)
  or any scikit-learn classifier.
- :func:`spatial_folds`: cross-validation folds grouped by spatial tiles with a buffer, so
  neighbouring blocks never sit on both sides of a split.
- :func:`binary_scores`, :func:`compare_paired` (Fisher's randomisation test and the
  paired t-test): the paper's metric and significance tests.
- :func:`evaluate` and :func:`write_report`: the paper's protocol end to end
  (``microtopo evaluate``).
- :func:`train`, :func:`classify`, :class:`Model`, :func:`load_model`: fit a model on a
  labelled data set and find engravings on a new scan (``microtopo train``, ``microtopo
  classify``).

Examples
--------
>>> import numpy as np
>>> from microtopo.learn import binary_scores, make_classifier
>>> rng = np.random.default_rng(0)
>>> X = rng.normal(size=(400, 2)); y = (X[:, 0] > 1.0).astype(int)
>>> model = make_classifier(n_estimators=10).fit(X[:300], y[:300])
>>> binary_scores(y[300:], model.predict(X[300:]))["f1"] > 0.8
True
"""

from typing import TYPE_CHECKING, Any

from ._data import ExtractionPlan, Surface, dataset_surfaces, plan_extraction, select_surfaces
from ._methods import (
    BASELINE_FEATURES,
    DENSE3D_FEATURES,
    PAPER_REPRESENTATIONS,
    PROPOSED_FEATURES,
    BlockTable,
    Method,
    dense3d_methods,
    paper_methods,
    resolve_methods,
)
from .classify import (
    DEFAULT_THRESHOLD,
    Classification,
    Model,
    classify,
    classify_to_folder,
    load_model,
    train,
    warm_up,
)
from .cv import DEFAULT_TILE_BLOCKS, SpatialFolds, spatial_folds, touching_pairs
from .evaluate import DEFAULT_FOLDS, PAPER_PROPOSAL, Evaluation, evaluate
from .metrics import SCORE_NAMES, binary_scores, minority_label
from .model import CLASSIFIERS, DEFAULT_CLASSIFIER, fitted_estimators, make_classifier
from .report import REPORT_FILES, boxplot_figure, write_report
from .stats import (
    DEFAULT_ALPHA,
    PairedComparison,
    TestResult,
    compare_paired,
    paired_t_test,
    randomization_test,
)

if TYPE_CHECKING:
    from ._boost import RUSBoost


def __getattr__(name: str) -> Any:
    """``RUSBoost`` on first use: its module imports scikit-learn (1.5-2.5 s), which the
    rest of the package imports only where it is used."""
    if name == "RUSBoost":
        from ._boost import RUSBoost

        return RUSBoost
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BASELINE_FEATURES",
    "CLASSIFIERS",
    "DEFAULT_ALPHA",
    "DEFAULT_CLASSIFIER",
    "DEFAULT_FOLDS",
    "DEFAULT_THRESHOLD",
    "DEFAULT_TILE_BLOCKS",
    "DENSE3D_FEATURES",
    "PAPER_PROPOSAL",
    "PAPER_REPRESENTATIONS",
    "PROPOSED_FEATURES",
    "REPORT_FILES",
    "SCORE_NAMES",
    "BlockTable",
    "Classification",
    "Evaluation",
    "ExtractionPlan",
    "Method",
    "Model",
    "PairedComparison",
    "RUSBoost",
    "SpatialFolds",
    "Surface",
    "TestResult",
    "binary_scores",
    "boxplot_figure",
    "classify",
    "classify_to_folder",
    "compare_paired",
    "dataset_surfaces",
    "dense3d_methods",
    "evaluate",
    "fitted_estimators",
    "load_model",
    "make_classifier",
    "minority_label",
    "paired_t_test",
    "paper_methods",
    "plan_extraction",
    "randomization_test",
    "resolve_methods",
    "select_surfaces",
    "spatial_folds",
    "touching_pairs",
    "train",
    "warm_up",
    "write_report",
]
