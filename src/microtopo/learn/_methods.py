"""Methods (representation x feature) and the paper's grid; block tables shared by all.

A **method** is one or more ``REPRESENTATION:FEATURE`` parts whose block features are
concatenated column-wise: ``etm:ghs+sf`` (the paper's proposal), ``depth:lbp``,
``etm:ghs+sf,topography:areal`` (GHS+SF of the ETM with the ISO 25178 height parameters of
the topography). ``FEATURE`` may join several features with ``+``; the columns come in the
order :func:`microtopo.features.block_features` gives them (per channel, per feature).

The paper's grid (:func:`paper_methods`): colour, depth, DGM and ETM with each of LBP,
SIFT, HOG and GLCM (the baselines), and ETM with GHS, SF and GHS+SF (the proposal). The
dense 3D group (:func:`dense3d_methods`, the word ``3d`` in a method list): the ``3d``
representation (the points) with PFH, FPFH, SHOT and 3DSC, the paper's other baseline,
on the same blocks.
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

from ..errors import InputError

if TYPE_CHECKING:
    from ..features import BlockFeatures, CloudRepresentation, Feature, Representation

log = logging.getLogger("microtopo")

__all__ = [
    "BASELINE_FEATURES",
    "DENSE3D_FEATURES",
    "PAPER_REPRESENTATIONS",
    "PROPOSED_FEATURES",
    "BlockTable",
    "Method",
    "build_block_table",
    "dense3d_methods",
    "make_features",
    "paper_methods",
    "resolve_methods",
]

#: The representations of the paper's grid, in its order.
PAPER_REPRESENTATIONS = ("color", "depth", "dgm", "etm")
#: The baseline features, computed on every representation.
BASELINE_FEATURES = ("lbp", "sift", "hog", "glcm")
#: The paper's proposed features, computed on the ETM.
PROPOSED_FEATURES = ("ghs", "sf", "ghs+sf")
#: The representation of the proposed features.
PROPOSED_REPRESENTATION = "etm"
#: The dense 3D descriptors, computed on the points (representation ``3d``).
DENSE3D_FEATURES = ("pfh", "fpfh", "shot", "3dsc")
#: The representation of the dense 3D descriptors.
DENSE3D_REPRESENTATION = "3d"
#: The word for the dense (per-pixel) model in a method list.
DENSE = "dense"


def _norm_feature(text: str) -> str:
    from ..features import parse_features

    return "+".join(f.name for f in parse_features(text))


def _norm_representation(text: str) -> str:
    from ..features import REPRESENTATIONS

    key = text.strip().lower()
    if key not in REPRESENTATIONS:
        raise InputError(
            f"unknown representation {text.strip()!r}; choose from {', '.join(REPRESENTATIONS)}"
        )
    return key


def _check_part(rep: str, feat: str) -> None:
    """Refuse a dense 3D descriptor on a map, or a map feature on the points, up front."""
    from ..features import FEATURES, Descriptor3D

    for single in feat.split("+"):
        if issubclass(FEATURES[single], Descriptor3D):
            FEATURES[single]().check(0, rep)  # refuses a representation other than 3d
        elif rep == DENSE3D_REPRESENTATION:
            raise InputError(
                f"feature {single!r} describes 2D maps; the representation "
                f"{DENSE3D_REPRESENTATION!r} takes {', '.join(DENSE3D_FEATURES)}"
            )


@dataclass(frozen=True)
class Method:
    """One classification method: ``(representation, feature)`` parts, concatenated.

    Examples
    --------
    >>> m = Method.parse("etm:ghs+sf,topography:areal")
    >>> m.name, m.representation, m.feature
    ('etm:ghs+sf,topography:areal', 'etm+topography', 'ghs+sf,areal')
    >>> m.atoms
    (('etm', 'ghs'), ('etm', 'sf'), ('topography', 'areal'))
    >>> Method.parse("ETM : GHS+SF").is_proposed
    True
    """

    parts: tuple[tuple[str, str], ...]

    @classmethod
    def parse(cls, text: str) -> Method:
        """Parse ``REP:FEATURE[,REP:FEATURE...]``, or the word ``dense`` (:attr:`is_dense`)."""
        if not isinstance(text, str) or not text.strip():
            raise InputError(f"a method is REPRESENTATION:FEATURE (e.g. etm:ghs+sf), got {text!r}")
        if text.strip().lower() == DENSE:
            return cls(())
        parts: list[tuple[str, str]] = []
        for chunk in text.split(","):
            if ":" not in chunk:
                raise InputError(
                    f"method part {chunk.strip()!r} must be REPRESENTATION:FEATURE, e.g. "
                    "'etm:ghs+sf' or 'etm:ghs+sf,topography:areal'"
                )
            rep, feat = chunk.split(":", 1)
            part = (_norm_representation(rep), _norm_feature(feat))
            _check_part(*part)
            if part in parts:
                raise InputError(f"method {text!r} names {part[0]}:{part[1]} twice")
            parts.append(part)
        return cls(tuple(parts))

    @property
    def name(self) -> str:
        """``rep:feature[,rep:feature]`` (``dense`` for the dense model)."""
        return ",".join(f"{r}:{f}" for r, f in self.parts) if self.parts else DENSE

    @property
    def is_dense(self) -> bool:
        """The dense model (:mod:`microtopo.learn.dense`): no block features, a probability
        per pixel from its own filter bank; scored on the same blocks and folds."""
        return not self.parts

    @property
    def representation(self) -> str:
        """The representation(s), joined by ``+`` (the group of the box plot)."""
        if self.is_dense:
            return DENSE
        reps: list[str] = []
        for r, _ in self.parts:
            if r not in reps:
                reps.append(r)
        return "+".join(reps)

    @property
    def feature(self) -> str:
        """The feature(s) of the parts, joined by ``,`` (``pixels`` for the dense model)."""
        return ",".join(f for _, f in self.parts) if self.parts else "pixels"

    @property
    def atoms(self) -> tuple[tuple[str, str], ...]:
        """Every (representation, single feature) pair to compute, in column order."""
        out: list[tuple[str, str]] = []
        for r, f in self.parts:
            for single in f.split("+"):
                if (r, single) not in out:
                    out.append((r, single))
        return tuple(out)

    @property
    def is_proposed(self) -> bool:
        """The paper's proposal: ETM with GHS, SF or GHS+SF."""
        return (
            len(self.parts) == 1
            and self.parts[0][0] == PROPOSED_REPRESENTATION
            and (self.parts[0][1] in PROPOSED_FEATURES)
        )

    @property
    def is_baseline(self) -> bool:
        """A baseline of the paper: one of its representations with LBP, SIFT, HOG or GLCM."""
        return (
            len(self.parts) == 1
            and self.parts[0][0] in PAPER_REPRESENTATIONS
            and (self.parts[0][1] in BASELINE_FEATURES)
        )

    @property
    def is_paper(self) -> bool:
        """Part of the paper's grid."""
        return self.is_proposed or self.is_baseline

    @property
    def is_dense3d(self) -> bool:
        """A dense 3D descriptor alone: ``3d`` with PFH, FPFH, SHOT or 3DSC."""
        return (
            len(self.parts) == 1
            and self.parts[0][0] == DENSE3D_REPRESENTATION
            and self.parts[0][1] in DENSE3D_FEATURES
        )

    def __str__(self) -> str:
        return self.name


def paper_methods(
    representations: Sequence[str] | None = None, features: Sequence[str] | None = None
) -> list[Method]:
    """The paper's grid, optionally restricted to some representations and/or features.

    Examples
    --------
    >>> len(paper_methods()), [m.name for m in paper_methods(["etm"], ["ghs+sf", "lbp"])]
    (19, ['etm:lbp', 'etm:ghs+sf'])
    """
    reps = None if representations is None else {_norm_representation(r) for r in representations}
    feats = None if features is None else {_norm_feature(f) for f in features}
    grid = [Method(((r, f),)) for r in PAPER_REPRESENTATIONS for f in BASELINE_FEATURES]
    grid += [Method(((PROPOSED_REPRESENTATION, f),)) for f in PROPOSED_FEATURES]
    return [
        m
        for m in grid
        if (reps is None or m.parts[0][0] in reps) and (feats is None or m.parts[0][1] in feats)
    ]


def dense3d_methods() -> list[Method]:
    """The dense 3D group: ``3d`` with PFH, FPFH, SHOT and 3DSC.

    Examples
    --------
    >>> [m.name for m in dense3d_methods()]
    ['3d:pfh', '3d:fpfh', '3d:shot', '3d:3dsc']
    """
    return [Method(((DENSE3D_REPRESENTATION, f),)) for f in DENSE3D_FEATURES]


def resolve_methods(
    methods: Sequence[str | Method] | None = None,
    *,
    representations: Sequence[str] | None = None,
    features: Sequence[str] | None = None,
) -> list[Method]:
    """The methods to evaluate.

    - ``methods`` None (the default): the paper's grid (:func:`paper_methods`);
      ``representations`` / ``features`` restrict it (``representations`` naming ``3d``
      adds the dense 3D group). Given both, and when the grid has no such pair, their full
      product is taken instead (``etm`` x ``areal`` is refused by the feature, not here).
    - ``methods`` given: those, where the word ``paper`` stands for the (restricted) grid
      and the word ``3d`` for the dense 3D group (:func:`dense3d_methods`).

    Examples
    --------
    >>> [m.name for m in resolve_methods(["paper", "etm:ghs+sf,topography:areal"],
    ...                                   representations=["etm"], features=["ghs+sf"])]
    ['etm:ghs+sf', 'etm:ghs+sf,topography:areal']
    >>> [m.name for m in resolve_methods(["etm:ghs+sf", "3d"])]
    ['etm:ghs+sf', '3d:pfh', '3d:fpfh', '3d:shot', '3d:3dsc']
    >>> [m.name for m in resolve_methods(representations=["3d"], features=["fpfh", "shot"])]
    ['3d:fpfh', '3d:shot']
    >>> [m.name for m in resolve_methods(representations=["topography"], features=["areal"])]
    ['topography:areal']
    """

    def grid() -> list[Method]:
        chosen = paper_methods(representations, features)
        reps = {_norm_representation(r) for r in representations or ()}
        if DENSE3D_REPRESENTATION in reps:  # the dense 3D group joins a grid restricted to 3d
            feats = None if features is None else {_norm_feature(f) for f in features}
            chosen += [m for m in dense3d_methods() if feats is None or m.feature in feats]
        if not chosen and representations is not None and features is not None:
            chosen = [
                Method(((_norm_representation(r), _norm_feature(f)),))
                for r in representations
                for f in features
            ]
        if not chosen:
            raise InputError(
                "no method of the paper's grid matches these representations and features; "
                "give both --representations and --features for their product, or --methods"
            )
        return chosen

    out: list[Method] = []
    for item in ["paper"] if methods is None else list(methods):
        word = item.strip().lower() if isinstance(item, str) else None
        if word == "paper":
            found = grid()
        elif word == DENSE3D_REPRESENTATION:
            found = dense3d_methods()
        else:
            found = [item if isinstance(item, Method) else Method.parse(item)]
        for m in found:
            if m not in out:
                out.append(m)
    if not out:
        raise InputError("no method to evaluate")
    return out


def make_features(params: Mapping[str, Mapping[str, Any]] | None) -> dict[str, Feature]:
    """Feature instances with the given parameters, by feature name (the others keep their
    defaults).

    Examples
    --------
    >>> make_features({"fpfh": {"pooling": "mean"}})
    {'fpfh': FPFH(radius=None, normal_radius=None, pooling='mean')}
    """
    from ..features import FEATURES

    out: dict[str, Feature] = {}
    for name, kwargs in (params or {}).items():
        key = str(name).strip().lower()
        if key not in FEATURES:
            raise InputError(f"feature_params names an unknown feature {name!r}")
        try:
            out[key] = FEATURES[key](**dict(kwargs))
        except TypeError as exc:
            raise InputError(f"bad parameters for feature {key!r}: {exc}") from None
    return out


@dataclass(frozen=True, eq=False)
class BlockTable:
    """The blocks every method describes (the same rows for all, so scores pair up).

    Attributes
    ----------
    labels, groups : ndarray of shape (n,), int64
        Block class and surface index.
    centres : ndarray of shape (n, 2)
        Block centres (u, v) in their surface's plane frame.
    sides : ndarray of shape (n,)
        Block sides, cloud units (``block_px * resolution``).
    block_px : ndarray of shape (n,), int64
        Block sides, pixels.
    origins_px : ndarray of shape (n, 2), int64
        Top-left pixel (row, col) of every block on its surface's grid.
    purity, valid_fraction : ndarray of shape (n,)
    n_labelled : ndarray of shape (n,), int64
        Labelled pixels (label >= 0) of every block.
    X : dict of str to ndarray of shape (n, d)
        The feature matrix of every method, by method name.
    feature_names : dict of str to tuple of str
    block : float
        The nominal block side, cloud units.
    n_dropped : int
        Blocks kept by some but not all representations/features, left out.
    n_unlabelled : int
        Blocks without any labelled pixel, left out (0 with ``keep_unlabelled``).
    """

    labels: NDArray[np.int64]
    groups: NDArray[np.int64]
    centres: NDArray[np.float64]
    sides: NDArray[np.float64]
    block_px: NDArray[np.int64]
    origins_px: NDArray[np.int64]
    purity: NDArray[np.float64]
    valid_fraction: NDArray[np.float64]
    n_labelled: NDArray[np.int64]
    X: dict[str, NDArray[np.float64]]
    feature_names: dict[str, tuple[str, ...]]
    block: float = math.nan
    n_dropped: int = 0
    n_unlabelled: int = 0

    def __len__(self) -> int:
        return int(self.labels.shape[0])


@dataclass
class FeatureTimer:
    """Seconds spent per (representation, feature)."""

    seconds: dict[str, float] = field(default_factory=dict)

    def add(self, key: str, dt: float) -> None:
        self.seconds[key] = self.seconds.get(key, 0.0) + dt


def _keys(bf: BlockFeatures) -> NDArray[np.int64]:
    o = bf.origins_px.astype(np.int64)
    return o[:, 0] * (1 << 32) + o[:, 1]


def _assemble(
    method: Method,
    atoms: Mapping[tuple[str, str], BlockFeatures],
    rows: Mapping[tuple[str, str], NDArray[np.int64]],
    channels: Mapping[str, tuple[str, ...]],
) -> tuple[NDArray[np.float64], list[str]]:
    cols: list[NDArray[np.float64]] = []
    names: list[str] = []
    for rep, feat in method.parts:
        singles = feat.split("+")
        for ci, _ in enumerate(channels[rep]):
            for single in singles:
                bf = atoms[(rep, single)]
                width = bf.X.shape[1] // len(channels[rep])
                sl = slice(ci * width, (ci + 1) * width)
                cols.append(bf.X[rows[(rep, single)], sl])
                names += list(bf.feature_names[sl])
    return np.ascontiguousarray(np.concatenate(cols, axis=1)), names


def labelled_counts(
    labels: NDArray[np.integer] | None, origins: NDArray[np.int64], sides: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Labelled pixels (label >= 0) of every block (top-left ``origins``, ``sides`` px),
    from an integral image; zeros without labels.

    >>> lab = np.array([[0, 1, -1], [1, -1, -1], [0, 0, 0]])
    >>> labelled_counts(lab, np.array([[0, 0], [1, 1]]), np.array([2, 2])).tolist()
    [3, 2]
    """
    if labels is None:
        return np.zeros(len(origins), dtype=np.int64)
    s = np.zeros((labels.shape[0] + 1, labels.shape[1] + 1), dtype=np.int64)
    np.cumsum(np.cumsum(np.asarray(labels) >= 0, axis=0), axis=1, out=s[1:, 1:])
    r, c = origins[:, 0], origins[:, 1]
    return s[r + sides, c + sides] - s[r, c + sides] - s[r + sides, c] + s[r, c]


def build_block_table(
    methods: Sequence[Method],
    surfaces: Sequence[tuple[int, Mapping[str, Representation | CloudRepresentation]]],
    *,
    block: float | None,
    stride: float | None,
    value_ranges: Mapping[str, Mapping[str, tuple[float, float]]],
    on_atom: Callable[[str], None] | None = None,
    timer: FeatureTimer | None = None,
    keep_unlabelled: bool = False,
    features: Mapping[str, Feature] | None = None,
) -> BlockTable:
    """Compute every (representation, feature) once per surface and assemble the methods.

    ``surfaces`` holds ``(group id, {representation: Representation})``; the blocks kept
    by every representation and feature of a surface are the table's rows (others are
    counted in ``n_dropped``); unlabelled blocks (label -1) are left out unless
    ``keep_unlabelled``. ``features`` gives the instance to use for a feature name
    (:func:`make_features`; default: the feature's defaults).
    """
    from ..features import REPRESENTATIONS, block_features

    methods = [m for m in methods if not m.is_dense]
    if not methods:
        raise InputError("a block table needs a block method (REP:FEATURE)")
    atom_list: list[tuple[str, str]] = []
    for m in methods:
        for a in m.atoms:
            if a not in atom_list:
                atom_list.append(a)
    per_method: dict[str, list[NDArray[np.float64]]] = {m.name: [] for m in methods}
    names: dict[str, tuple[str, ...]] = {}
    meta: dict[str, list[NDArray[Any]]] = {
        k: []
        for k in (
            "labels", "groups", "centres", "sides", "px", "origins", "purity", "valid",
            "n_labelled",
        )
    }  # fmt: skip
    dropped = 0
    nominal = math.nan
    for group, reps in surfaces:
        atoms: dict[tuple[str, str], BlockFeatures] = {}
        for rep, feat in atom_list:
            if on_atom is not None:
                on_atom(f"surface {group}: {rep} {feat}")
            t = time.perf_counter()
            atoms[(rep, feat)] = block_features(
                reps[rep],
                feature=(features or {}).get(feat, feat),
                block=block,
                stride=stride,
                group=int(group),
                value_range=value_ranges.get(rep) or None,
            )
            if timer is not None:
                timer.add(f"{rep}:{feat}", time.perf_counter() - t)
        keys = {a: _keys(bf) for a, bf in atoms.items()}
        common = None
        for k in keys.values():
            common = k if common is None else np.intersect1d(common, k)
        assert common is not None
        union = len(np.unique(np.concatenate(list(keys.values()))))
        dropped += union - len(common)
        rows = {}
        for a, k in keys.items():
            order = np.argsort(k, kind="stable")
            rows[a] = order[np.searchsorted(k, common, sorter=order)]
        first = atoms[atom_list[0]]
        nominal = first.block
        r0 = rows[atom_list[0]]
        res = first.grids[int(group)].resolution
        meta["labels"].append(first.labels[r0])
        meta["groups"].append(first.groups[r0])
        meta["centres"].append(first.centres[r0])
        meta["sides"].append(first.block_px[r0] * res)
        meta["px"].append(first.block_px[r0])
        meta["origins"].append(first.origins_px[r0])
        meta["purity"].append(first.purity[r0])
        meta["valid"].append(first.valid_fraction[r0])
        meta["n_labelled"].append(
            labelled_counts(reps[atom_list[0][0]].labels, first.origins_px[r0], first.block_px[r0])
        )
        for m in methods:
            X, nm = _assemble(m, atoms, rows, REPRESENTATIONS)
            per_method[m.name].append(X)
            names[m.name] = tuple(nm)
        del atoms
    labels = np.concatenate(meta["labels"]).astype(np.int64)
    keep = np.ones(labels.shape, dtype=bool) if keep_unlabelled else labels >= 0
    n_unlabelled = int((~keep).sum())
    if n_unlabelled:
        log.info("%d blocks without labelled pixels left out", n_unlabelled)
    if dropped:
        log.info("%d blocks not kept by every representation/feature left out", dropped)
    return BlockTable(
        labels=labels[keep],
        groups=np.concatenate(meta["groups"]).astype(np.int64)[keep],
        centres=np.concatenate(meta["centres"])[keep],
        sides=np.concatenate(meta["sides"]).astype(np.float64)[keep],
        block_px=np.concatenate(meta["px"]).astype(np.int64)[keep],
        origins_px=np.concatenate(meta["origins"]).astype(np.int64)[keep],
        purity=np.concatenate(meta["purity"])[keep],
        valid_fraction=np.concatenate(meta["valid"])[keep],
        n_labelled=np.concatenate(meta["n_labelled"]).astype(np.int64)[keep],
        X={k: np.ascontiguousarray(np.concatenate(v)[keep]) for k, v in per_method.items()},
        feature_names=names,
        block=float(nominal),
        n_dropped=dropped,
        n_unlabelled=n_unlabelled,
    )
