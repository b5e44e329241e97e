"""Train a model on a labelled data set, and find engravings on a new scan.

:func:`train` extracts every surface of a data set with one resolution and Gaussian (see
:mod:`microtopo.learn._data`), computes one method's block features (default ETM GHS+SF)
with the value ranges of the training surfaces, and fits a classifier
(:func:`~microtopo.learn.make_classifier`, default RUSBoost). The result is a
:class:`Model`: the fitted pipeline **and every parameter needed to describe a new scan
the same way** -- resolution, sigma, aggregation and plane method of the extraction, the
method (representations and features with their parameters), the block size, the value
ranges, the feature names -- plus the class labels, a description of the training data
and the microtopo version.

:func:`classify` applies a model to a new scan: it extracts the scan at the model's
resolution and sigma, computes the model's block features on blocks placed every
``stride`` (default half a block, :data:`DEFAULT_STRIDE_FRACTION`), predicts every block's
engraving probability, and spreads the probabilities to the pixels: **each pixel gets the
mean probability of the blocks that cover it** (with the default stride, four blocks cover
a pixel inside the scan; pixels covered by no kept block, and large holes, are NaN). The
label map is ``probability >= threshold`` (default :data:`DEFAULT_THRESHOLD` = 0.5, the
classifier's own decision for two classes); -1 where the probability is NaN. For the
default RUSBoost the "probability" is the ensemble's weighted vote share, not a
calibrated probability (see :class:`~microtopo.learn.RUSBoost`).

A model refuses an incompatible scan with a message saying why and what to do: a
different length unit, a point spacing more than :data:`SPACING_TOLERANCE` times finer
or coarser than the model's resolution, no colours for a colour model, a scan smaller
than one block.

**Security.** Models are shared ("here is my rock-art model"), so a model file must not be
able to run code. :meth:`Model.save` writes the skops format (a zip of JSON and NumPy
arrays, no pickle); :func:`load_model` accepts, beyond the types skops itself trusts, only
the few types the models of :func:`train` hold (:data:`MODEL_TYPES`, by their full names)
and refuses a file naming any other: a whole package cannot be trusted, since skops calls
some of the names a file gives (``numpy.testing``'s ``runstring`` executes its argument).
A pickle model (what microtopo 0.1 wrote) loads only with ``trust=True`` (``--trust``):
unpickling runs whatever the file holds.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._progress import Progress
from .._version import __version__
from ..errors import FileFormatError, InputError, MicrotopoError, MicrotopoIOError
from ..types import PointCloud
from ._data import (
    Surface,
    check_cloud_for,
    dataset_surfaces,
    plan_extraction,
    representations_of,
    select_surfaces,
)
from ._methods import Method, build_block_table, make_features
from .metrics import binary_scores, minority_label, probability_scores
from .model import DEFAULT_CLASSIFIER, classifier_description, fitted_estimators, make_classifier

if TYPE_CHECKING:
    from sklearn.pipeline import Pipeline

    from ..topography import TopographyMaps

log = logging.getLogger("microtopo")

__all__ = [
    "BLOCK_CANDIDATES_PX",
    "DEFAULT_MODEL",
    "DEFAULT_STRIDE_FRACTION",
    "DEFAULT_THRESHOLD",
    "MODEL_FORMAT",
    "MODEL_KINDS",
    "SPACING_TOLERANCE",
    "Classification",
    "Model",
    "choose_block",
    "classify",
    "classify_to_folder",
    "load_model",
    "train",
    "warm_up",
]

#: Default decision threshold on the engraving probability.
DEFAULT_THRESHOLD = 0.5
#: Default stride of :func:`classify`, as a fraction of the block.
DEFAULT_STRIDE_FRACTION = 0.5
#: A scan whose point spacing differs from the model's resolution by more than this
#: factor is refused (most pixels empty, or the scan undersampled).
SPACING_TOLERANCE = 2.0
#: Identifies a microtopo model file.
MODEL_FORMAT = "microtopo-model"
MODEL_FORMAT_VERSION = 2
#: The types, beyond those skops trusts itself, that the models of :func:`train` hold (every
#: classifier of ``--classifier``, the dense model): the only others a model file may name.
MODEL_TYPES = frozenset(
    {
        "imblearn.ensemble._forest.BalancedRandomForestClassifier",
        "imblearn.ensemble._weight_boosting.RUSBoostClassifier",
        "imblearn.pipeline.Pipeline",
        "imblearn.under_sampling._prototype_selection._random_under_sampler.RandomUnderSampler",
        "microtopo.learn._boost.RUSBoost",
        "microtopo.learn.dense.DenseEstimator",
        "numpy.dtype",
        "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",
        "sklearn.tree._tree.Tree",
    }
)
#: Model kinds of :func:`train`.
MODEL_KINDS = ("dense", "blocks")
#: The default kind of :func:`train` (measured: see DESIGN.md, "Dense classification").
DEFAULT_MODEL = "dense"
#: Candidate block sides of ``block="auto"``, pixels of the extraction.
BLOCK_CANDIDATES_PX = (8.0, 16.0, 32.0)


@dataclass(frozen=True, eq=False)
class Model:
    """A fitted classifier with the parameters to describe a new scan the same way.

    Attributes
    ----------
    estimator : sklearn.pipeline.Pipeline or dense model stages
        Block model: the fitted pipeline (impute -> scale -> classifier). Dense model: a
        :class:`~microtopo.learn.dense.DenseEstimator` (the fitted stages), or, read from
        a file, a :class:`~microtopo.learn.dense.DenseForests` (the trees as arrays; the
        fitted stages read from the file on first use).
    params : dict
        ``method``, ``representations``, ``feature_params``, ``block``, ``block_px``,
        ``extraction`` (resolution, sigma, window_px, aggregate, plane_method,
        gaussian_method, units), ``value_ranges``, ``feature_names``, ``classes``,
        ``positive``.
    training : dict
        The training data: data set, surfaces, blocks, class counts, fitted estimators,
        seconds.
    microtopo_version : str
        The version that trained the model.
    """

    estimator: Pipeline
    params: dict[str, Any]
    training: dict[str, Any] = field(default_factory=dict)
    microtopo_version: str = __version__

    @property
    def kind(self) -> str:
        """``"dense"`` (per-pixel) or ``"blocks"`` (the paper's block model)."""
        return str(self.params.get("kind", "blocks"))

    @property
    def method(self) -> Method:
        """The representation(s) and feature(s) of a block model."""
        if self.kind != "blocks":
            raise InputError("a dense model has no block method; see params['scales']")
        return Method.parse(self.params["method"])

    @property
    def threshold(self) -> float:
        """The model's decision threshold on the probability (dense: chosen by the inner
        cross-validation; blocks: :data:`DEFAULT_THRESHOLD`)."""
        return float(self.params.get("threshold", DEFAULT_THRESHOLD))

    @property
    def resolution(self) -> float:
        """Pixel size of the extraction, cloud units."""
        return float(self.params["extraction"]["resolution"])

    @property
    def sigma(self) -> float:
        """Gaussian standard deviation of the extraction, cloud units."""
        return float(self.params["extraction"]["sigma"])

    @property
    def block(self) -> float:
        """Block side, cloud units (block models)."""
        if self.kind != "blocks":
            raise InputError("a dense model has no block size")
        return float(self.params["block"])

    @property
    def units(self) -> str | None:
        """Length unit of the training data (None: unknown)."""
        u = self.params["extraction"].get("units")
        return None if u is None else str(u)

    @property
    def positive(self) -> int:
        """The engraving (minority) class."""
        return int(self.params["positive"])

    def probability(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Probability of the positive class for feature rows ``X`` of shape (n, d)."""
        if X.shape[1] != len(self.params["feature_names"]):
            raise InputError(
                f"the model expects {len(self.params['feature_names'])} features, got {X.shape[1]}"
            )
        if X.shape[0] == 0:
            return np.empty(0)
        proba = np.asarray(self.estimator.predict_proba(X), dtype=np.float64)
        if self.kind == "dense":  # fitted on (label == positive); the first stage
            return proba[:, 1]
        classes = list(np.asarray(self.estimator.classes_).tolist())
        return proba[:, classes.index(self.positive)]

    def describe(self) -> dict[str, Any]:
        """JSON-ready parameters and training summary (no estimator)."""
        return {
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "microtopo_version": self.microtopo_version,
            "params": {k: v for k, v in self.params.items() if k != "feature_names"},
            "n_features": len(self.params["feature_names"]),
            "training": self.training,
        }

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the model in the skops format (atomically; no pickle: see
        :func:`load_model`)."""
        import skops.io as sio

        from .._atomic import atomic_file
        from .dense import DenseForests

        fitted = self.estimator
        if isinstance(fitted, DenseForests):  # read for classify: the classifiers too now
            fitted = fitted.fitted()
        payload = {
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "microtopo_version": self.microtopo_version,
            "estimator": fitted,
            "params": self.params,
            "training": self.training,
        }
        out = Path(path)
        with atomic_file(out, overwrite=overwrite) as tmp:
            sio.dump(payload, tmp)
            if self.kind == "dense":
                _write_forests(tmp, payload, fitted.forests())
        return out


def load_model(path: str | os.PathLike[str], *, trust: bool = False) -> Model:
    """Read a model written by :meth:`Model.save` / ``microtopo train``.

    The file is refused when it names a type that skops does not trust and that is not in
    :data:`MODEL_TYPES` (a file made to run code when loaded names ``builtins.eval``,
    ``os.system``, a NumPy function that executes its argument...). ``trust=True``
    (``--trust``) also loads such a file, and the pickle models of microtopo 0.1: only for
    files you made or whose maker you trust, since unpickling runs any code they hold.

    A dense model's file also holds its trees as plain arrays (:data:`FORESTS_MEMBER`):
    they are read without scikit-learn or skops (0.05 s instead of 2-3 s of imports) and
    are all that :func:`classify` needs; the fitted classifiers (and the check of the
    types they name) are read from the skops part when first needed
    (:meth:`Model.probability`, :meth:`Model.save`). Files without that member (block
    models, dense models of earlier versions) are read by skops.

    Raises
    ------
    MicrotopoIOError
        Missing or unreadable file.
    FileFormatError
        Not a microtopo model, a format version this microtopo does not know, a type that
        is not model data, or a pickle without ``trust``.
    """
    p = Path(path)
    payload = _read_payload(p, trust, forests=True)
    trained = str(payload.get("microtopo_version"))
    if trained.split(".")[:2] != __version__.split(".")[:2]:
        log.warning(
            "model %s was trained with microtopo %s, this is %s; its features may differ",
            p.name,
            trained,
            __version__,
        )
    return Model(
        estimator=payload["estimator"],
        params=dict(payload["params"]),
        training=dict(payload.get("training", {})),
        microtopo_version=trained,
    )


def _read_payload(p: Path, trust: bool, *, forests: bool) -> dict[str, Any]:
    """The checked payload of a model file (see :func:`load_model`); with ``forests``, a
    dense model's is read from its forests where it has them (:func:`_load_forests`)."""
    import zipfile

    if not p.is_file():
        raise MicrotopoIOError(f"model file {p} does not exist; train one with microtopo train")
    try:
        if zipfile.is_zipfile(p):
            payload = (_load_forests(p, trust) if forests else None) or _load_skops(p, trust)
        elif trust:
            import joblib

            payload = joblib.load(p)
        else:
            raise FileFormatError(
                f"{p} is not a microtopo model in the safe format (a pickle, as microtopo 0.1 "
                "wrote, or another file): loading a pickle runs whatever code it holds, so it "
                "is refused; retrain the model, or pass --trust (trust=True) if you made the "
                "file or trust who did"
            )
    except MicrotopoError:
        raise
    except Exception as exc:
        raise FileFormatError(
            f"{p} is not a readable microtopo model ({type(exc).__name__}: {exc}); write one "
            "with 'microtopo train'"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != MODEL_FORMAT:
        raise FileFormatError(f"{p} is not a microtopo model file; write one with microtopo train")
    version = payload.get("format_version")
    if version not in (1, MODEL_FORMAT_VERSION):
        raise FileFormatError(
            f"{p} is a model of format version {version}; this microtopo ({__version__}) reads "
            f"version {MODEL_FORMAT_VERSION}: retrain it"
        )
    if not isinstance(payload.get("params"), dict) or "estimator" not in payload:
        raise FileFormatError(
            f"{p} is a damaged microtopo model (no estimator or parameters); retrain it"
        )
    return payload


#: The member of a dense model's file holding its parameters and the names of its
#: :class:`~microtopo.learn.dense.Forest` arrays (``FORESTS_MEMBER/<stage>/<array>.npy``),
#: beside skops' members (which skops ignores it, and it them).
FORESTS_MEMBER = "microtopo-forests"
#: Version of that member's layout (another: the file is read by skops).
FORESTS_VERSION = 1


def _write_forests(path: Path, payload: Mapping[str, Any], forests: tuple[Any, Any]) -> None:
    """Add a dense model's forests to its skops file ``path`` (see :func:`_load_forests`)."""
    import io
    import zipfile

    head = {k: v for k, v in payload.items() if k != "estimator"}
    stages = dict(zip(("pixels", "context"), forests, strict=True))
    head["forests"] = {"version": FORESTS_VERSION, "stages": [k for k, f in stages.items() if f]}
    with zipfile.ZipFile(path, "a") as z:
        z.writestr(f"{FORESTS_MEMBER}/model.json", json.dumps(head, allow_nan=True))
        for stage, forest in stages.items():
            for name, arr in ({} if forest is None else forest.arrays()).items():
                buf = io.BytesIO()
                np.save(buf, arr, allow_pickle=False)
                z.writestr(f"{FORESTS_MEMBER}/{stage}/{name}.npy", buf.getvalue())


def _load_forests(p: Path, trust: bool) -> dict[str, Any] | None:
    """The payload of a dense model file read from its forests, with a
    :class:`~microtopo.learn.dense.DenseForests` as the estimator (no scikit-learn or
    skops import, no object built from the file but JSON and arrays); None when the file
    has no forests of this layout (a block model, an older file)."""
    import functools
    import zipfile

    from .dense import DenseEstimator, DenseForests, Forest, context_names

    with zipfile.ZipFile(p) as z:
        try:
            head = json.loads(z.read(f"{FORESTS_MEMBER}/model.json"))
        except KeyError:
            return None
        about = head.get("forests") if isinstance(head, dict) else None
        if not isinstance(about, dict) or about.get("version") != FORESTS_VERSION:
            return None
        params = head.get("params")
        if not isinstance(params, dict) or not isinstance(params.get("feature_names"), list):
            raise FileFormatError(f"{p} is a damaged microtopo model (no parameters); retrain it")
        width = {"pixels": len(params["feature_names"]), "context": len(context_names())}
        stages: dict[str, Forest | None] = {"pixels": None, "context": None}
        for stage in about.get("stages", []):
            if stage not in stages:
                raise FileFormatError(f"{p} names a model stage {stage!r}; retrain it")
            arrays = {
                Path(name).stem: np.lib.format.read_array(z.open(name), allow_pickle=False)
                for name in z.namelist()
                if name.startswith(f"{FORESTS_MEMBER}/{stage}/") and name.endswith(".npy")
            }
            try:
                stages[stage] = Forest.from_arrays(arrays, width[stage])
            except InputError as exc:
                raise FileFormatError(
                    f"{p} is a damaged microtopo model ({exc}); retrain it"
                ) from None
    pixels = stages["pixels"]
    if pixels is None:
        raise FileFormatError(f"{p} is a damaged microtopo model (no first stage); retrain it")

    @functools.cache
    def fitted() -> DenseEstimator:
        est = _read_payload(p, trust, forests=False)["estimator"]
        if not isinstance(est, DenseEstimator):
            raise FileFormatError(f"{p} is a damaged dense model (its classifiers); retrain it")
        return est

    return {**head, "estimator": DenseForests(pixels, stages["context"], fitted)}


def _load_skops(p: Path, trust: bool) -> Any:
    """The payload of a skops model file, refusing types that are not model data."""
    import skops.io as sio

    untrusted = sio.get_untrusted_types(file=p)
    foreign = [t for t in untrusted if t not in MODEL_TYPES]
    if foreign and not trust:
        shown = ", ".join(foreign[:4]) + (", ..." if len(foreign) > 4 else "")
        raise FileFormatError(
            f"{p} names types that are not model data ({shown}); loading it could run code, "
            "so it is refused: use models made by microtopo train, or pass --trust "
            "(trust=True) if you know what the file holds"
        )
    return sio.load(p, trusted=untrusted)


def _method_of(method: str | Method | None, representation: str, feature: str) -> Method:
    if method is not None:
        return method if isinstance(method, Method) else Method.parse(method)
    return Method.parse(f"{representation}:{feature}")


def _reps_of(method: Method) -> list[str]:
    out: list[str] = []
    for r, _ in method.parts:
        if r not in out:
            out.append(r)
    return out


def train(
    dataset: str | os.PathLike[str] | Sequence[Surface],
    *,
    model: str = DEFAULT_MODEL,
    representation: str = "etm",
    feature: str = "ghs+sf",
    method: str | Method | None = None,
    surfaces: Sequence[str | int] | None = None,
    classifier: str | Any | None = None,
    classifier_params: dict[str, Any] | None = None,
    feature_params: Mapping[str, Mapping[str, Any]] | None = None,
    block: float | str | None = None,
    scales: str | Sequence[float] = "auto",
    colour: bool | None = None,
    pixels: int | None = None,
    extract_options: Any = None,
    seed: int = 0,
    quiet: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Model:
    """Fit a model on the labelled surfaces of a data set.

    Parameters
    ----------
    dataset : path or list of Surface
        A data set folder or one labelled file (see :mod:`microtopo.learn._data`).
    model : {"dense", "blocks"}
        ``"dense"`` (default): a probability for every pixel from a multi-scale filter bank
        and gradient boosting (:mod:`microtopo.learn.dense`); ``"blocks"``: the paper's
        block model (one method's block features and a classifier).
    representation, feature : str
        Block model: the method (default ``etm`` with ``ghs+sf``, the paper's proposal).
    method : str or Method, optional
        Block model: a method ``REP:FEATURE[,REP:FEATURE]`` instead (e.g.
        ``"etm:ghs+sf,topography:areal"``).
    surfaces : list of str or int, optional
        The training surfaces (default: all).
    classifier, classifier_params
        See :func:`~microtopo.learn.make_classifier` (block model; default RUSBoost). The
        dense model uses gradient boosting (``hgb``, the only choice); its parameters
        (``max_iter``, ``learning_rate``, ...) may be set with ``classifier_params``.
    feature_params : dict of str to dict, optional
        Block model: parameters of features by name (``{"fpfh": {"radius": 0.3}}``);
        stored in the model, and :func:`classify` describes new scans with them.
    block : float or "auto", optional
        Block model: block side, cloud units (default 3 mm, the paper's); ``"auto"``
        chooses among :data:`BLOCK_CANDIDATES_PX` pixels by cross-validation grouped by
        surface, on the pixel-weighted average precision.
    scales : "auto" or list of float
        Dense model: the Gaussian sigmas of the filter bank, cloud units; ``"auto"``
        (default) chooses a set by cross-validation grouped by surface
        (:func:`~microtopo.learn.dense.choose_scales`).
    colour : bool, optional
        Dense model: use the colours (default: when the first surface has them).
    pixels : int, optional
        Dense model: labelled pixels sampled per class and surface (default
        :func:`~microtopo.learn.dense.pixels_per_surface`: 6000, more with fewer than
        ten surfaces, so that each class has 60 000 in all).
    extract_options : microtopo.pipeline.ExtractOptions, optional
        Resolution, sigma or window, aggregation, plane method.
    seed : int
    quiet : bool
    progress : callable, optional

    Returns
    -------
    Model

    Examples
    --------
    >>> from microtopo.datasets import synthetic_scan
    >>> from microtopo.io import write_points
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "scan.ply"
    >>> _ = write_points(path, synthetic_scan(seed=2, n_points=60_000, size=(25, 25)))
    >>> blocks = train(path, model="blocks", classifier_params={"n_estimators": 10})
    >>> blocks.params["method"], round(blocks.resolution, 3), blocks.training["n_blocks"] > 20
    ('etm:ghs+sf', 0.103, True)
    >>> dense = train(path, scales=[0.2, 0.8], classifier_params={"max_iter": 10})
    >>> dense.kind, [round(s, 2) for s in dense.params["scales_px"]], dense.params["colour"]
    ('dense', [1.94, 7.75], True)
    """
    t0 = time.perf_counter()
    kind = str(model).strip().lower()
    if kind not in MODEL_KINDS:
        raise InputError(f"model must be one of {', '.join(MODEL_KINDS)}, got {model!r}")
    all_s = (
        list(dataset) if not isinstance(dataset, str | os.PathLike) else dataset_surfaces(dataset)
    )
    chosen = all_s if surfaces is None else select_surfaces(all_s, list(surfaces))
    params = {k: v for k, v in (classifier_params or {}).items() if v is not None}
    if kind == "dense":
        block_only = [
            name
            for name, given in (
                ("block", block is not None),
                ("method", method is not None),
                ("feature_params", bool(feature_params)),
                ("representation", representation != "etm"),
                ("feature", feature != "ghs+sf"),
            )
            if given
        ]
        if block_only:
            raise InputError(
                f"{', '.join(block_only)} belong(s) to the block model; pass model='blocks'"
            )
        return _train_dense(
            dataset, chosen, classifier=classifier, params=params, scales=scales,
            colour=colour, pixels=pixels, extract_options=extract_options, seed=seed,
            quiet=quiet, progress=progress, t0=t0,
        )  # fmt: skip
    return _train_blocks(
        dataset, chosen, representation=representation, feature=feature, method=method,
        classifier=DEFAULT_CLASSIFIER if classifier is None else classifier, params=params,
        feature_params=feature_params, block=block, extract_options=extract_options,
        seed=seed, quiet=quiet, progress=progress, t0=t0,
    )  # fmt: skip


def _train_dense(
    dataset: Any,
    chosen: Sequence[Surface],
    *,
    classifier: Any,
    params: dict[str, Any],
    scales: str | Sequence[float],
    colour: bool | None,
    pixels: int | None,
    extract_options: Any,
    seed: int,
    quiet: bool,
    progress: Callable[[str], None] | None,
    t0: float,
) -> Model:
    from .dense import dense_classifier, pixels_per_surface, train_dense

    if classifier is not None and classifier != "hgb":
        raise InputError(
            f"the dense model uses gradient boosting (hgb), got classifier {classifier!r}; "
            "use --model blocks for the other classifiers"
        )
    n_pix = pixels_per_surface(len(chosen)) if pixels is None else pixels
    if isinstance(n_pix, bool) or not isinstance(n_pix, int) or n_pix < 10:
        raise InputError(f"pixels must be an integer >= 10 (per class and surface), got {pixels!r}")
    dense_classifier(seed=seed, **params)  # validate first
    n_steps = 3 + 2 * len(chosen) + (0 if not isinstance(scales, str) else 9)
    bar = Progress(n_steps, quiet=quiet or progress is not None)
    step = progress or bar.step
    step("choosing the resolution")
    plan = plan_extraction(chosen, extract_options)
    clf, dense_params, summary = train_dense(
        chosen, plan, scales=scales, colour=colour, pixels=n_pix, classifier_params=params,
        seed=seed, step=step,
    )  # fmt: skip
    bar.done()
    return Model(
        estimator=clf,
        params={
            **dense_params,
            "extraction": plan.to_dict(),
            "classifier": classifier_description(clf.pixels),
            "seed": seed,
        },
        training={
            "dataset": str(dataset) if isinstance(dataset, str | os.PathLike) else None,
            "surfaces": [s.name for s in chosen],
            **summary,
            "total_s": time.perf_counter() - t0,
        },
    )


def _train_blocks(
    dataset: Any,
    chosen: Sequence[Surface],
    *,
    representation: str,
    feature: str,
    method: str | Method | None,
    classifier: Any,
    params: dict[str, Any],
    feature_params: Mapping[str, Mapping[str, Any]] | None,
    block: float | str | None,
    extract_options: Any,
    seed: int,
    quiet: bool,
    progress: Callable[[str], None] | None,
    t0: float,
) -> Model:
    from ..features import CLOUD_REPRESENTATION, value_ranges

    meth = _method_of(method, representation, feature)
    make_classifier(classifier, seed=seed, **params)  # validate first
    auto_block = isinstance(block, str)
    if auto_block and str(block).strip().lower() != "auto":
        raise InputError(f"block must be a length > 0 (cloud units) or 'auto', got {block!r}")
    feature_set = make_features(feature_params)
    reps_needed = _reps_of(meth)
    bar = Progress(3 + len(chosen) + (len(BLOCK_CANDIDATES_PX) if auto_block else 0),
                   quiet=quiet or progress is not None)  # fmt: skip
    step = progress or bar.step
    step("choosing the resolution")
    plan = plan_extraction(chosen, extract_options)
    per_surface: list[tuple[int, dict[str, Any]]] = []
    n_points = 0
    for s in chosen:
        step(f"extracting {s.name}")
        cloud = s.read()
        check_cloud_for(cloud, reps_needed, f"surface {s.name}")
        n_points += len(cloud)
        maps = plan.extract(cloud)
        per_surface.append((s.index, representations_of(maps, reps_needed, cloud=cloud)))
        del cloud, maps
    step("block features")
    ranges = {
        r: value_ranges([reps[r] for _, reps in per_surface])
        for r in reps_needed
        if r != CLOUD_REPRESENTATION
    }
    selection = None
    if auto_block:
        block_units: float | None
        block_units, selection = choose_block(
            meth, per_surface, plan.resolution, ranges=ranges, features=feature_set,
            classifier=classifier, params=params, seed=seed, progress=step,
        )  # fmt: skip
    else:
        block_units = None if block is None else float(block)
    table = build_block_table(
        [meth], per_surface, block=block_units, stride=None, value_ranges=ranges,
        features=feature_set,
    )  # fmt: skip
    del per_surface
    y = table.labels
    if len(table) == 0:
        raise InputError("the training surfaces hold no labelled block; check the labels")
    positive = minority_label(y)
    step(f"fitting {meth.name} on {len(table)} blocks")
    estimator = make_classifier(classifier, seed=seed, **params)
    t = time.perf_counter()
    X = table.X[meth.name]
    estimator.fit(X, y)
    fit_s = time.perf_counter() - t
    from ..features import parse_features

    used = {
        f"{r}:{f}": {p.name: feature_set.get(p.name, p).params() for p in parse_features(f)}
        for r, f in meth.parts
    }
    classes = [int(c) for c in np.unique(y)]
    final = estimator.steps[-1][1]
    bar.done()
    return Model(
        estimator=estimator,
        params={
            "kind": "blocks",
            "method": meth.name,
            "representations": reps_needed,
            "feature_params": used,
            "block": float(table.block),
            "block_px": int(np.median(table.block_px)),
            "block_source": "auto" if auto_block else ("given" if block is not None else "default"),
            "block_selection": selection,
            "extraction": plan.to_dict(),
            "value_ranges": {r: {c: list(v) for c, v in rr.items()} for r, rr in ranges.items()},
            "feature_names": list(table.feature_names[meth.name]),
            "classes": classes,
            "positive": positive,
            "classifier": classifier_description(estimator),
            "seed": seed,
        },
        training={
            "dataset": str(dataset) if isinstance(dataset, str | os.PathLike) else None,
            "surfaces": [s.name for s in chosen],
            "n_points": n_points,
            "n_blocks": len(table),
            "class_counts": {str(c): int(np.sum(y == c)) for c in classes},
            "n_estimators": fitted_estimators(estimator),
            "n_resets": getattr(final, "n_resets_", None),
            "fit_s": fit_s,
            "total_s": time.perf_counter() - t0,
        },
    )


def choose_block(
    method: Method,
    per_surface: Sequence[tuple[int, Mapping[str, Any]]],
    resolution: float,
    *,
    ranges: Mapping[str, Mapping[str, tuple[float, float]]],
    features: Mapping[str, Any],
    classifier: Any,
    params: dict[str, Any],
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> tuple[float, dict[str, Any]]:
    """The block side (cloud units) of :data:`BLOCK_CANDIDATES_PX` with the best
    cross-validated pixel-weighted average precision, and the record of the choice.

    Folds are groups of whole surfaces (with fewer than three surfaces, of surface
    quadrants). Every held-out block is scored with its pixels: it counts as a positive
    with the weight of its engraved pixels and as a negative with that of the others, so
    the score approximates the pixel-level average precision of painting each block's
    probability on its pixels, comparable between block sizes.
    """
    from sklearn.metrics import average_precision_score

    step = progress or (lambda _label: None)
    scores: list[float] = []
    rng = np.random.default_rng(seed)
    for bp in BLOCK_CANDIDATES_PX:
        step(f"choosing the block: {bp:g} px")
        table = build_block_table(
            [method], per_surface, block=bp * resolution, stride=None, value_ranges=ranges,
            features=features,
        )  # fmt: skip
        y = table.labels
        if len(table) < 10 or np.unique(y).size < 2:
            scores.append(math.nan)
            continue
        pos = minority_label(y)
        if np.unique(table.groups).size >= 3:
            groups = table.groups
        else:
            mid = np.array([np.median(table.centres[table.groups == g], axis=0)
                            for g in table.groups])  # fmt: skip
            groups = (
                4 * table.groups
                + 2 * (table.centres[:, 0] > mid[:, 0])
                + (table.centres[:, 1] > mid[:, 1])
            )
        uniq = np.unique(groups)
        n_folds = min(3, uniq.size)
        fold_of = dict(zip(rng.permutation(uniq).tolist(), np.arange(uniq.size) % n_folds,
                           strict=True))  # fmt: skip
        fold = np.array([fold_of[g] for g in groups.tolist()])
        frac_pos = np.where(y == pos, table.purity, 1.0 - table.purity)
        area = table.block_px.astype(float) ** 2
        fold_ap = []
        X = table.X[method.name]
        for f in range(n_folds):
            tr, te = np.flatnonzero(fold != f), np.flatnonzero(fold == f)
            if np.unique(y[tr]).size < 2 or np.unique(y[te]).size < 2:
                continue
            est = make_classifier(classifier, seed=seed, **params).fit(X[tr], y[tr])
            classes = list(np.asarray(est.classes_).tolist())
            p = est.predict_proba(X[te])[:, classes.index(pos)]
            w = np.r_[frac_pos[te] * area[te], (1 - frac_pos[te]) * area[te]]
            truth = np.r_[np.ones(te.size), np.zeros(te.size)]
            fold_ap.append(float(average_precision_score(truth, np.r_[p, p], sample_weight=w)))
        scores.append(float(np.mean(fold_ap)) if fold_ap else math.nan)
    arr = np.array(scores)
    if not np.isfinite(arr).any():
        raise InputError("no candidate block size could be scored; give --block explicitly")
    best = int(np.nanargmax(arr))
    record = {
        "candidates_px": list(BLOCK_CANDIDATES_PX),
        "average_precision": scores,
        "chosen_px": BLOCK_CANDIDATES_PX[best],
        "metric": "pixel-weighted average precision",
    }
    log.info("block chosen by grouped cross-validation: %g px (%s)", BLOCK_CANDIDATES_PX[best],
             [round(x, 4) for x in scores])  # fmt: skip
    return BLOCK_CANDIDATES_PX[best] * resolution, record


@dataclass(frozen=True, eq=False)
class Classification:
    """Per-block and per-pixel engraving probabilities of one scan.

    Attributes
    ----------
    maps : TopographyMaps
        The scan's extraction (at the model's resolution and sigma).
    probability : ndarray of shape (rows, cols), float32
        Dense model: the pixel's own probability; block model: the mean probability of the
        blocks covering each pixel. NaN where none does or outside the scan.
    labels : ndarray of shape (rows, cols), int16
        1 where ``probability >= threshold``, 0 below, -1 where the probability is NaN.
    block_probability : ndarray of shape (n,)
        (Block model; empty for a dense one.)
    block_origins : ndarray of shape (n, 2), int64
        Top-left pixel of every classified block.
    block_px : int
        Block side, pixels.
    block_labels : ndarray of shape (n,), int64
        The blocks' true labels where the scan is labelled (-1: none).
    threshold, stride : float
    model : Model
    timings : dict
    """

    maps: TopographyMaps
    probability: NDArray[np.float32]
    labels: NDArray[np.int16]
    block_probability: NDArray[np.float64]
    block_origins: NDArray[np.int64]
    block_px: int
    block_labels: NDArray[np.int64]
    threshold: float
    stride: float | None
    model: Model
    timings: dict[str, float] = field(default_factory=dict)

    def at_points(self) -> dict[str, NDArray[Any]]:
        """Per-point ``probability`` (float32, NaN: none) and ``label`` (int32, -1: none)."""
        pix = self.maps.raster.pixel_of_point
        return {
            "probability": self.probability.ravel()[pix],
            "label": self.labels.ravel()[pix].astype(np.int32),
        }

    def scores(self, point_labels: NDArray[Any] | None = None) -> dict[str, Any] | None:
        """Scores against the scan's own labels (blocks, pixels, points), if it has any."""
        pos = self.model.positive
        out: dict[str, Any] = {}
        lab = self.block_labels
        ok = lab >= 0
        if ok.any() and len(np.unique(lab[ok])) > 0:
            pred = (self.block_probability[ok] >= self.threshold).astype(np.int64)
            out["blocks"] = binary_scores(lab[ok], np.where(pred == 1, pos, 1 - pos), positive=pos)
        truth = self.maps.raster.labels
        if truth is not None:
            m = (truth >= 0) & (self.labels >= 0)
            if m.any():
                pred_px = np.where(self.labels[m] == 1, pos, 1 - pos)
                out["pixels"] = {
                    **binary_scores(truth[m], pred_px, positive=pos),
                    **_ranking(truth[m], self.probability[m], pos, self.threshold),
                }
        if point_labels is not None:
            per = self.at_points()
            lab = np.asarray(point_labels)
            m = (lab >= 0) & (per["label"] >= 0)
            if m.any():
                pred_pt = np.where(per["label"][m] == 1, pos, 1 - pos)
                out["points"] = {
                    **binary_scores(lab[m], pred_pt, positive=pos),
                    **_ranking(lab[m], per["probability"][m], pos, self.threshold),
                }
        return out or None

    def metadata(self, point_labels: NDArray[Any] | None = None) -> dict[str, Any]:
        """The ``metadata.json`` of :meth:`save`."""
        valid = self.labels >= 0
        return {
            "microtopo_version": __version__,
            "input": self.maps.source,
            "n_points": self.maps.n_points,
            "units": self.maps.units or "unknown",
            "model": self.model.describe(),
            "threshold": self.threshold,
            "stride": self.stride,
            "block_px": self.block_px,
            "n_blocks": int(self.block_probability.size),
            "pixels_classified": int(valid.sum()),
            "engraved_fraction": float(np.mean(self.labels[valid] == 1)) if valid.any() else None,
            "probability_definition": (
                "the pixel's probability of the engraving class from its multi-scale "
                "features (gradient boosting fitted on class-balanced pixels)"
                if self.model.kind == "dense"
                else "mean over the blocks covering the pixel of the classifier's probability "
                "of the engraving class (RUSBoost: the ensemble's weighted vote share)"
            ),
            "label_definition": (
                f"1 where probability >= {self.threshold:g}, 0 below, -1 where "
                + (
                    "the scan has no smoothed map"
                    if self.model.kind == "dense"
                    else "no block covers the pixel"
                )
            ),
            "grid": self.maps.grid.to_dict(),
            "plane": self.maps.plane.to_dict(),
            "resolution": self.maps.resolution,
            "sigma": self.maps.sigma,
            "scores": self.scores(point_labels),
            "timings": dict(self.timings),
        }

    def save(
        self,
        outdir: str | os.PathLike[str],
        *,
        cloud: PointCloud | None = None,
        overwrite: bool = False,
    ) -> Path:
        """Write ``probability.tif/.png``, ``labels.tif/.png``, ``overlay.png`` (PNGs at
        preview size),
        ``metadata.json`` and, with ``cloud``, ``points.ply`` (every point with its
        ``probability`` and predicted ``label``; the input labels, if any, as
        ``label_input``)."""
        from concurrent.futures import ThreadPoolExecutor

        from .._atomic import atomic_output_dir
        from ..io import write_points
        from ..io.tiff import write_tiff
        from ..outputs.maps import grid_description, tiff_tags
        from ..viz import write_map_png, write_png

        desc = grid_description(self.maps)
        _, tags = tiff_tags(self.maps.plane, self.maps.grid, None)
        point_labels = None if cloud is None else cloud.labels
        with ThreadPoolExecutor(1) as pool, atomic_output_dir(outdir, overwrite=overwrite) as tmp:
            # the scores (sorts of millions of values, without the GIL) beside the encoding
            scored = pool.submit(self.metadata, point_labels)
            files = []
            for name, values in (("probability", self.probability), ("labels", self.labels)):
                write_tiff(
                    tmp / f"{name}.tif", values, description={"map": name, **desc}, extratags=tags
                )
            write_map_png(tmp / "probability.png", "probability", self.probability)
            shown = np.where(self.labels >= 0, self.labels.astype(np.float32), np.nan)
            write_map_png(tmp / "labels.png", "labels", shown)
            write_png(tmp / "overlay.png", self.overlay())
            files += [
                "probability.tif",
                "labels.tif",
                "probability.png",
                "labels.png",
                "overlay.png",
            ]
            if cloud is not None:
                per = self.at_points()
                fields: dict[str, NDArray[Any]] = {
                    "probability": per["probability"].astype(np.float32)
                }
                if cloud.labels is not None:
                    fields["label_input"] = cloud.labels
                out_cloud = PointCloud(
                    cloud.xyz,
                    rgb=cloud.rgb,
                    labels=per["label"],
                    normals=cloud.normals,
                    fields={
                        k: v
                        for k, v in cloud.fields.items()
                        if k not in ("probability", "label_input")
                    },
                    units=cloud.units,
                    meta=cloud.meta,
                )
                write_points(tmp / "points.ply", out_cloud, fields=fields)
                files.append("points.ply")
            meta = scored.result()
            meta["files"] = sorted([*files, "metadata.json"])
            (tmp / "metadata.json").write_text(
                json.dumps(_jsonable(meta), indent=2, allow_nan=False) + "\n", encoding="utf-8"
            )
        return Path(outdir)

    def overlay(self, max_side: int | None = None) -> NDArray[np.uint8]:
        """RGBA image: the shaded relief in grey (empty pixels filled with the smoothed
        depth), engraved pixels tinted red, more strongly the higher their probability; at
        preview size (every k-th row and column, the long side at most ``max_side``
        pixels; default :data:`microtopo.viz.PREVIEW_MAX_SIDE`, None: the full map)."""
        from ..viz import PREVIEW_MAX_SIDE, hillshade, preview, preview_step

        side = PREVIEW_MAX_SIDE if max_side is None else max_side
        k = preview_step(self.labels.shape, side)
        depth = np.asarray(preview(self.maps.depth, side), dtype=np.float32)
        smooth = np.asarray(preview(self.maps.smoothed, side), dtype=np.float32)
        relief = np.where(np.isfinite(depth), depth, smooth)  # scattered empty pixels filled
        shade = hillshade(-relief, self.maps.resolution * k, azimuths=(315.0,), altitude=35.0)
        shown = np.isfinite(shade)
        grey = np.where(shown, 0.15 + 0.8 * np.nan_to_num(shade, nan=0.0), 0.0)
        labels = preview(self.labels, side)
        p = np.nan_to_num(preview(self.probability, side).astype(np.float32), nan=0.0)
        alpha = np.where(labels == 1, 0.35 + 0.5 * np.clip(p, 0.0, 1.0), 0.0)
        out = np.empty((*grey.shape, 4), dtype=np.uint8)
        for ch, red in enumerate((0.84, 0.15, 0.12)):
            v = (1 - alpha) * grey + alpha * red
            out[..., ch] = np.clip(np.rint(v * 255), 0, 255).astype(np.uint8)
        out[..., 3] = np.where(shown | (labels >= 0), 255, 0)
        return out


def _ranking(truth: Any, prob: Any, positive: int, threshold: float) -> dict[str, float]:
    """ROC AUC, average precision and IoU of ``positive`` (see ``probability_scores``)."""
    s = probability_scores(truth, prob, positive=positive, threshold=threshold)
    return {k: s[k] for k in ("roc_auc", "average_precision", "iou")}


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _check_compatible(model: Model, cloud: PointCloud, up: Any) -> Any:
    """Refuse a scan the model cannot describe as it was trained (see the module); returns
    the scan's support plane."""
    from ..geometry import fit_plane
    from ..raster import estimate_spacing

    check_cloud_for(cloud, model.params["representations"], "the scan")
    if model.kind == "dense":
        from ..features.pixels import FEATURES_VERSION

        got = model.params.get("features_version", 1)
        if got != FEATURES_VERSION:
            raise InputError(
                f"the model's per-pixel features are of version {got}, this microtopo computes "
                f"version {FEATURES_VERSION}; retrain the model with this microtopo"
            )
    mu, cu = model.units, cloud.units
    if mu is not None and cu is not None and str(mu) != str(cu):
        raise InputError(
            f"the model was trained on data in {mu} but the scan is in {cu}; convert the scan "
            f"to {mu} (or pass --units {mu} if its coordinates already are)"
        )
    if mu is not None and cu is None:
        log.info("the scan's unit is unknown; assuming the model's (%s)", mu)
    method = model.params["extraction"].get("plane_method", "lstsq")
    plane = fit_plane(cloud, method=method, up=up)
    spacing = float(estimate_spacing(cloud, plane=plane))
    ratio = spacing / model.resolution
    unit = mu or cu or "units"
    if not (1.0 / SPACING_TOLERANCE <= ratio <= SPACING_TOLERANCE):
        kind = "coarser" if ratio > 1 else "finer"
        raise InputError(
            f"the scan's point spacing ({spacing:.4g} {unit}) is {max(ratio, 1 / ratio):.1f}x "
            f"{kind} than the model's resolution ({model.resolution:.4g} {unit}); the model "
            f"accepts spacings within a factor {SPACING_TOLERANCE:g}: classify scans sampled "
            f"like its training data, or train a model at resolution ~{spacing:.3g}"
        )
    return plane


def _paint(
    values: NDArray[np.float64], origins: NDArray[np.int64], side: int, shape: tuple[int, int]
) -> NDArray[np.float64]:
    total = np.zeros(shape)
    count = np.zeros(shape)
    for (r, c), v in zip(origins.tolist(), values.tolist(), strict=True):
        total[r : r + side, c : c + side] += v
        count[r : r + side, c : c + side] += 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def classify(
    model: Model | str | os.PathLike[str],
    source: PointCloud | str | os.PathLike[str],
    *,
    stride: float | None = None,
    threshold: float | None = None,
    up: Any = None,
    units: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Classification:
    """Engraving probability and label maps of a scan (see the module docstring).

    Parameters
    ----------
    model : Model or path
        A trained model, or its file (see :func:`load_model`: no code runs).
    source : PointCloud or path
        The scan.
    stride : float, optional
        Block model: step between blocks, cloud units (default: half the model's block).
    threshold : float, optional
        Probability at and above which a pixel is labelled engraved (0-1); default: the
        model's (:attr:`Model.threshold`).
    up : 3-vector, optional
        The scanner's side of the surface (default +z).
    units : str, optional
        The scan's length unit, if its file does not say.
    progress : callable, optional

    Returns
    -------
    Classification

    Raises
    ------
    InputError
        A scan the model cannot describe (unit, spacing, colours, size).
    """
    t0 = time.perf_counter()
    step = progress or (lambda _label: None)
    mdl = model if isinstance(model, Model) else load_model(model)
    if threshold is not None and not (
        isinstance(threshold, int | float) and 0.0 <= float(threshold) <= 1.0
    ):
        raise InputError(f"threshold must be a probability between 0 and 1, got {threshold!r}")
    if isinstance(source, PointCloud):
        cloud = source
    else:
        from ..io import read_points

        step(f"reading {Path(source).name}")
        cloud = read_points(source)
    if units is not None:
        cloud = cloud.with_units(units)
    up_vec = None if up is None else np.asarray(up, dtype=float)
    step("checking the scan against the model")
    plane = _check_compatible(mdl, cloud, up_vec)
    ext = mdl.params["extraction"]
    step("extracting the maps")
    t = time.perf_counter()
    from ..topography import extract

    support = str(ext.get("support", "plane"))
    where: dict[str, Any] = {"plane": plane} if support == "plane" else {"support": support}
    maps = extract(
        cloud,
        resolution=mdl.resolution,
        sigma=mdl.sigma,
        aggregate=ext.get("aggregate", "mean"),
        gaussian_method=ext.get("gaussian_method", "auto"),
        **where,
    )
    timings = {"extract": time.perf_counter() - t}
    thr = mdl.threshold if threshold is None else float(threshold)
    if mdl.kind == "dense":
        from .dense import dense_probability

        step("pixel features and probabilities")
        t = time.perf_counter()
        pixel = dense_probability(
            maps,
            mdl.estimator,
            scales=mdl.params["scales"],
            colour=bool(mdl.params["colour"]),
            timings=timings,
        )
        timings["classify"] = time.perf_counter() - t
        labels = np.where(np.isfinite(pixel), (pixel >= thr).astype(np.int16), -1)
        timings["total"] = time.perf_counter() - t0
        return Classification(
            maps=maps,
            probability=pixel,
            labels=labels.astype(np.int16),
            block_probability=np.empty(0),
            block_origins=np.empty((0, 2), dtype=np.int64),
            block_px=0,
            block_labels=np.empty(0, dtype=np.int64),
            threshold=thr,
            stride=None,
            model=mdl,
            timings=timings,
        )
    step("block features")
    t = time.perf_counter()
    meth = mdl.method
    step_len = mdl.block * DEFAULT_STRIDE_FRACTION if stride is None else float(stride)
    if not (math.isfinite(step_len) and step_len > 0):
        raise InputError(f"stride must be a finite length > 0 (cloud units), got {stride!r}")
    reps = representations_of(maps, mdl.params["representations"], cloud=cloud)
    ranges = {
        r: {c: (float(v[0]), float(v[1])) for c, v in rr.items()}
        for r, rr in mdl.params["value_ranges"].items()
    }
    table = build_block_table(
        [meth],
        [(0, reps)],
        block=mdl.block,
        stride=step_len,
        value_ranges=ranges,
        keep_unlabelled=True,
        features=make_features(
            {k: v for part in mdl.params["feature_params"].values() for k, v in part.items()}
        ),
    )
    del reps
    names = list(table.feature_names[meth.name])
    if names != list(mdl.params["feature_names"]):
        raise InputError(
            "the scan's features do not match the model's (different feature parameters or "
            "microtopo version); retrain the model with this microtopo"
        )
    timings["features"] = time.perf_counter() - t
    step(f"classifying {len(table)} blocks")
    t = time.perf_counter()
    prob = mdl.probability(table.X[meth.name])
    side = int(table.block_px[0]) if len(table) else int(mdl.params["block_px"])
    painted = _paint(prob, table.origins_px, side, maps.grid.shape)
    painted[~np.isfinite(maps.smoothed)] = np.nan
    labels = np.where(np.isfinite(painted), (painted >= thr).astype(np.int16), -1).astype(np.int16)
    timings["classify"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return Classification(
        maps=maps,
        probability=painted.astype(np.float32),
        labels=labels,
        block_probability=prob,
        block_origins=table.origins_px,
        block_px=side,
        block_labels=table.labels,
        threshold=thr,
        stride=step_len,
        model=mdl,
        timings=timings,
    )


def warm_up() -> Callable[[], None]:
    """A task that loads the kernels of a dense :func:`classify` and of its outputs, by
    classifying a tiny coloured scan with a one-leaf model (extraction, the features at
    fine and pyramid scales, colour, both stages' tree walks, the overlay's shading): for
    a command to run on a thread while it reads the scan and the model.

    Loading the cached kernels takes about 1.4 s, partly in LLVM with the GIL released,
    and reading a scan is mostly I/O and copies that release it too. The task does
    nothing before the kernels are first compiled (not cached: the job compiles what it
    needs) and drops its errors (the job meets them itself). The modules it uses are
    imported here, in the calling thread: two threads importing modules that import each
    other can see them half-initialised.

    Examples
    --------
    >>> import threading
    >>> thread = threading.Thread(target=warm_up())
    >>> thread.start()  # ... read the scan and the model meanwhile ...
    >>> thread.join()
    """
    # with the modules the task's classify imports (_check_compatible's, the overlay's)
    from ..features.pixels import FEATURES_VERSION
    from ..geometry import fit_plane  # noqa: F401
    from ..raster import estimate_spacing  # noqa: F401
    from ..topography import kernels_cached
    from ..viz import hillshade  # noqa: F401
    from .dense import DenseForests, Forest

    def task() -> None:
        if not kernels_cached():
            return
        n = 64
        g = np.mgrid[0:n, 0:n].reshape(2, -1).T.astype(np.float64)
        rng = np.random.default_rng(0)
        cloud = PointCloud(
            np.c_[g, 0.05 * rng.standard_normal(len(g))],
            rgb=rng.integers(0, 256, (len(g), 3), dtype=np.uint8),
            labels=(g[:, 0] > n / 2).astype(np.int32),
        )
        leaf = Forest(
            feature=np.zeros(1, np.int32), threshold=np.full(1, np.inf),
            nan_right=np.zeros(1, np.uint8), child=np.zeros(1, np.int32), value=np.zeros(1),
            roots=np.zeros(1, np.int32), depths=np.ones(1, np.int32), baseline=0.0,
        )  # fmt: skip
        model = Model(
            DenseForests(leaf, leaf, lambda: None),  # type: ignore[arg-type,return-value]
            params={
                "kind": "dense", "scales": [1.0, 2.0, 4.0, 8.0], "colour": True,
                "features_version": FEATURES_VERSION, "representations": ["color"],
                "positive": 1, "extraction": {"resolution": 1.0, "sigma": 10.0, "units": None},
            },
        )  # fmt: skip
        try:
            classify(model, cloud).overlay()
        except Exception:  # a warm-up only
            return

    return task


def classify_to_folder(
    model: Model | str | os.PathLike[str],
    source: str | os.PathLike[str] | PointCloud,
    outdir: str | os.PathLike[str],
    *,
    points: bool = False,
    stride: float | None = None,
    threshold: float | None = None,
    up: Any = None,
    units: str | None = None,
    overwrite: bool = False,
    quiet: bool = True,
    trust: bool = False,
) -> Path:
    """Classify a scan and write the maps (``microtopo classify``); returns the folder.

    The output folder is checked before any work starts; see :meth:`Classification.save`
    for the files, and :func:`load_model` for ``trust``.
    """
    from .._atomic import check_output_dir
    from ..io import read_points

    check_output_dir(outdir, overwrite=overwrite)
    bar = Progress(7, quiet=quiet)
    if isinstance(source, PointCloud):
        mdl = model if isinstance(model, Model) else load_model(model, trust=trust)
        cloud = source
    elif isinstance(model, Model):
        bar.step(f"reading {Path(source).name}")
        cloud = read_points(source)
        mdl = model
    else:
        # loading a model imports scikit-learn and skops (1.5-2.5 s, mostly holding the
        # GIL); reading a scan is mostly I/O and copies that release it: side by side, and
        # the bar starts once both are done (a refused model or scan is one line)
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1) as pool:
            loading = pool.submit(load_model, model, trust=trust)
            cloud = read_points(source)
            mdl = loading.result()
        bar.step(f"read {Path(source).name} and the model")
    if units is not None:
        cloud = cloud.with_units(units)
    result = classify(mdl, cloud, stride=stride, threshold=threshold, up=up, progress=bar.step)
    bar.step("writing outputs")
    out = result.save(outdir, cloud=cloud if points else None, overwrite=overwrite)
    bar.done()
    # the scores against the scan's labels are in the metadata (on 12 M pixels and points
    # they cost seconds: not computed twice)
    scores = json.loads((out / "metadata.json").read_text(encoding="utf-8"))["scores"]
    if scores and "pixels" in scores:
        log.info(
            "against the scan's labels: pixel f1 %.3f (precision %.3f, recall %.3f)",
            scores["pixels"]["f1"],
            scores["pixels"]["precision"],
            scores["pixels"]["recall"],
        )
    return out
