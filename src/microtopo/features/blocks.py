"""Block-wise features: the block grid, :func:`block_features` and :class:`BlockFeatures`.

**Blocks.** Square blocks of ``block`` cloud units (``round(block / resolution)`` pixels)
placed every ``stride`` cloud units (default: the block, so blocks tile the map without
overlap) from the top-left pixel of the grid; the last partial row and column of blocks
is dropped. A block is kept when at least ``min_valid`` of its pixels hold data (points
fell there; the same mask for every representation, so all representations and features
of one extraction describe the same blocks) and every channel has a finite value in it;
the others are counted in ``n_skipped``.

**Labels.** A block's label is the majority label of its labelled pixels (ties: the
smaller label), -1 where it has none; ``purity`` is the share of that label.

**Where a block is.** ``origins_px`` is the (row, col) of its top-left pixel and
``block_px`` its side, so it covers rows ``row .. row + block_px - 1``; ``centres`` is its
geometric centre in plane coordinates (u, v) (for an odd ``block_px``, the centre of its
middle pixel: ``grid.pixel_of(*centre)`` gives that pixel back) and ``centres_px`` the same
point in continuous pixel coordinates (pixel (r, c) spans [r, r + 1) x [c, c + 1)).

**Default block size: 3 mm** (:data:`DEFAULT_BLOCK_MM`, converted to the source's unit when
it is known: 0.003 for metres). The engravings are strokes 1.5-5 mm wide and the paper's
window W is about 4 mm (4.4 mm on the synthetic scans: 62 px of 0.07 mm); a 3 mm block
(43 pixels at 0.07 mm) is narrower than most strokes, so most blocks lie on one class,
and holds enough pixels (1849) for stable histograms and co-occurrence statistics.
Measured on the default synthetic data set (4 surfaces, 12.3 M points, ETM, stride =
block, ``benchmarks/bench_features.py --sweep``; a random forest of 100 trees with
balanced class weights, leave-one-surface-out; F1 of the engraved class per block, and
per pixel with the block predictions painted back):

=====  ====  ======  ========  ======  =========  ================  ===============
block   px   blocks  engraved  purity  pure>=0.9  GHS+SF F1 block   GHS+SF F1 pixel
=====  ====  ======  ========  ======  =========  ================  ===============
1 mm    14   61879    0.165    0.975    0.918         0.491             0.482
1.5     21   26254    0.167    0.961    0.873         0.455             0.443
2       28   14888    0.167    0.949    0.834         0.441             0.417
3       43    6507    0.163    0.924    0.759         0.431             0.372
4       57    3699    0.163    0.903    0.698         0.342             0.282
6       85    1634    0.122    0.866    0.613         0.205             0.125
8      114     879    0.091    0.850    0.548         0.095             0.042
=====  ====  ======  ========  ======  =========  ================  ===============

Smaller blocks are purer and give more training blocks; above about 4 mm thin strokes
vanish from the majority labels (the engraved share falls) and F1 drops fast. Part of
the gain of small blocks for GHS+SF is the number of training blocks: with the training
set cut to 4800 blocks per fold (about the 3 mm count) the pixel F1 is 0.405 at 1 mm and
0.399 at 2 mm against 0.372 at 3 mm. The texture baselines go the other way -- they need
pixels: LBP pixel F1 0.204 / 0.221 / 0.240 at 1 / 2 / 3 mm, GLCM 0.068 / 0.130 at
2 / 3 mm. 3 mm is the compromise that does not favour one family of features over the
other; for GHS+SF alone 1.5-2 mm does better.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._units import convert_length
from ..errors import InputError
from ..types import GridSpec
from . import _kernels
from ._areal import Areal
from ._base import ChannelBlocks, Feature, block_means
from ._cloud import (
    FPFH,
    PFH,
    SHOT,
    CloudRepresentation,
    Descriptor3D,
    ShapeContext3D,
    cloud_columns,
)
from ._gradient import HOG, SIFT
from ._spectral import GHS, SF
from ._texture import GLCM, LBP
from .representations import GREY_RANGE, Representation, as_representation, value_ranges

if TYPE_CHECKING:
    from ..topography import TopographyMaps

log = logging.getLogger("microtopo")

__all__ = [
    "DEFAULT_BLOCK_MM",
    "DEFAULT_MIN_VALID",
    "FEATURES",
    "MIN_BLOCK_PX",
    "BlockFeatures",
    "BlockGrid",
    "block_features",
    "block_grid",
    "parse_features",
    "stack_block_features",
]

#: Default block side, millimetres (see the module docstring).
DEFAULT_BLOCK_MM = 3.0
#: Default minimum fraction of a block's pixels that must hold data.
DEFAULT_MIN_VALID = 0.5
#: Smallest block side accepted, pixels.
MIN_BLOCK_PX = 8
#: Feature names and their classes (default parameters).
FEATURES: dict[str, type[Feature]] = {
    "lbp": LBP,
    "sift": SIFT,
    "hog": HOG,
    "glcm": GLCM,
    "ghs": GHS,
    "sf": SF,
    "areal": Areal,
    "pfh": PFH,
    "fpfh": FPFH,
    "shot": SHOT,
    "3dsc": ShapeContext3D,
}
#: Millimetres per unit, to convert the default block size.

FeatureSpec = str | Feature | Sequence[str | Feature]


def parse_features(feature: FeatureSpec) -> tuple[Feature, ...]:
    """The features of ``feature``: a name, names joined by ``+``, instances, or a sequence.

    Examples
    --------
    >>> [f.name for f in parse_features("ghs+sf")]
    ['ghs', 'sf']
    >>> parse_features(LBP(points=16, radius=2.0))
    (LBP(points=16, radius=2.0),)
    """
    items = [feature] if isinstance(feature, str | Feature) else list(feature)
    out: list[Feature] = []
    for item in items:
        if isinstance(item, Feature):
            out.append(item)
            continue
        if not isinstance(item, str):
            raise InputError(f"a feature is a name or a Feature instance, got {item!r}")
        for part in item.split("+"):
            key = part.strip().lower()
            if key not in FEATURES:
                raise InputError(
                    f"unknown feature {part.strip()!r}; choose from {', '.join(FEATURES)} "
                    "(join several with '+', e.g. 'ghs+sf')"
                )
            out.append(FEATURES[key]())
    if not out:
        raise InputError("no feature given; e.g. feature='ghs+sf'")
    names = [f.name for f in out]
    if len(set(names)) != len(names):
        raise InputError(f"feature {'+'.join(names)!r} names a feature twice")
    return tuple(out)


@dataclass(frozen=True)
class BlockGrid:
    """Square blocks on a pixel grid.

    Attributes
    ----------
    grid : GridSpec
    size : int
        Block side, pixels.
    stride : int
        Step between blocks, pixels.
    origins : ndarray of shape (n, 2), int64
        (row, col) of every block's top-left pixel, row-major.
    """

    grid: GridSpec
    size: int
    stride: int
    origins: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.origins.shape[0])

    def centres(self, origins: ArrayLike | None = None) -> NDArray[np.float64]:
        """Plane coordinates (u, v) of the blocks' centres, shape (n, 2)."""
        org = self.origins if origins is None else np.asarray(origins)
        half = self.size / 2.0
        res = self.grid.resolution
        u = self.grid.u0 + (org[:, 1] + half) * res
        v = self.grid.v0 - (org[:, 0] + half) * res
        return np.column_stack([u, v])


def _length(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a length in the cloud's unit, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise InputError(f"{name} must be a finite length > 0 (cloud units), got {value!r}")
    return x


def block_grid(grid: GridSpec, *, block: float, stride: float | None = None) -> BlockGrid:
    """The blocks of side ``block`` every ``stride`` (cloud units) on ``grid``.

    Parameters
    ----------
    grid : GridSpec
    block : float
        Block side, cloud units; ``round(block / resolution)`` pixels, at least
        :data:`MIN_BLOCK_PX` and at most the map's smaller side.
    stride : float, optional
        Step between blocks, cloud units (default: ``block``, no overlap); at least one
        pixel.

    Examples
    --------
    >>> from microtopo import GridSpec
    >>> g = block_grid(GridSpec(0.0, 10.0, 0.1, rows=100, cols=100), block=3.0, stride=2.0)
    >>> g.size, g.stride, len(g), g.origins[:2].tolist()
    (30, 20, 16, [[0, 0], [0, 20]])
    """
    res = grid.resolution
    size_mm = _length("block", block)
    size = round(size_mm / res)
    if size < MIN_BLOCK_PX:
        raise InputError(
            f"block {size_mm:g} is {size} pixels at resolution {res:.4g}; blocks need at least "
            f"{MIN_BLOCK_PX} pixels: use block >= {MIN_BLOCK_PX * res:.4g}"
        )
    if size > min(grid.rows, grid.cols):
        raise InputError(
            f"block {size_mm:g} is {size} pixels but the map is only {grid.rows} x {grid.cols} "
            f"pixels; use block <= {min(grid.rows, grid.cols) * res:.4g}"
        )
    if stride is None:
        step = size
    else:
        try:
            s = float(stride)
        except (TypeError, ValueError):
            raise InputError(f"stride must be a length, got {stride!r}") from None
        if not (math.isfinite(s) and s > 0):
            raise InputError(f"stride must be a finite length > 0 (cloud units), got {stride!r}")
        step = round(s / res)
        if step < 1:
            raise InputError(
                f"stride {s:g} is less than half a pixel (resolution {res:.4g}); use stride "
                f">= {res:.4g}"
            )
    r0 = np.arange(0, grid.rows - size + 1, step, dtype=np.int64)
    c0 = np.arange(0, grid.cols - size + 1, step, dtype=np.int64)
    rr, cc = np.meshgrid(r0, c0, indexing="ij")
    origins = np.ascontiguousarray(np.column_stack([rr.ravel(), cc.ravel()]))
    return BlockGrid(grid=grid, size=size, stride=step, origins=origins)


@dataclass(frozen=True, eq=False)
class BlockFeatures:
    """Features of the blocks of one or more surfaces.

    Attributes
    ----------
    X : ndarray of shape (n, d), float64
        One row per kept block; columns named by ``feature_names``.
    labels : ndarray of shape (n,), int64
        Majority label of the block's labelled pixels; -1 where it has none.
    centres : ndarray of shape (n, 2), float64
        Block centres in the plane frame of their surface, (u, v) in cloud units.
    groups : ndarray of shape (n,), int64
        Surface id of every block (for grouped cross-validation).
    valid_fraction : ndarray of shape (n,), float64
        Share of the block's pixels that hold data.
    origins_px : ndarray of shape (n, 2), int64
        (row, col) of the block's top-left pixel.
    block_px : ndarray of shape (n,), int64
        Block side in pixels (surfaces of another resolution may differ).
    purity : ndarray of shape (n,), float64
        Share of the majority label among the labelled pixels (NaN: none).
    feature_names : tuple of str
        ``channel:feature[index]`` for every column.
    representation, feature : str
        What was computed (``feature`` joins several with ``+``).
    block, stride, min_valid : float
        Block side and stride (cloud units) and the validity threshold.
    n_blocks, n_skipped : int
        Blocks of the grid(s), and those skipped (too little data).
    value_range : dict of str to (float, float) or None
        The fixed value range of every channel, where a feature bins or quantises values.
    grids : dict of int to GridSpec
        The pixel grid of every group.
    params : dict
        The feature parameters and the block sizes in pixels.
    """

    X: NDArray[np.float64]
    labels: NDArray[np.int64]
    centres: NDArray[np.float64]
    groups: NDArray[np.int64]
    valid_fraction: NDArray[np.float64]
    origins_px: NDArray[np.int64]
    block_px: NDArray[np.int64]
    purity: NDArray[np.float64]
    feature_names: tuple[str, ...]
    representation: str
    feature: str
    block: float
    stride: float
    min_valid: float
    n_blocks: int
    n_skipped: int
    value_range: dict[str, tuple[float, float]] | None = None
    grids: dict[int, GridSpec] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.X.shape[0])

    @property
    def centres_px(self) -> NDArray[np.float64]:
        """Block centres in continuous pixel coordinates (row, col), shape (n, 2)."""
        return self.origins_px + self.block_px[:, None] / 2.0

    def to_pixels(self, values: ArrayLike, *, group: int | None = None) -> NDArray[np.float64]:
        """Paint one value per block onto the pixel grid of ``group``.

        Each pixel gets the mean of the values of the blocks that cover it (several with a
        stride below the block size), NaN where no kept block does: a per-pixel map of,
        e.g., a classifier's probabilities.

        Parameters
        ----------
        values : ndarray of shape (n,)
            One value per block (all groups; the blocks of other groups are ignored).
        group : int, optional
            Which surface; may be left out when there is only one.

        Returns
        -------
        ndarray of shape (rows, cols), float64
        """
        vals = np.asarray(values, dtype=np.float64)
        if vals.shape != (len(self),):
            raise InputError(f"give one value per block ({len(self)}), got shape {vals.shape}")
        if group is None:
            if len(self.grids) != 1:
                raise InputError(
                    f"these blocks come from {len(self.grids)} groups; pass group= one of "
                    f"{sorted(self.grids)}"
                )
            group = next(iter(self.grids))
        if group not in self.grids:
            raise InputError(f"no group {group}; the groups are {sorted(self.grids)}")
        grid = self.grids[group]
        total = np.zeros(grid.shape)
        count = np.zeros(grid.shape)
        for i in np.flatnonzero(self.groups == group):
            r, c = self.origins_px[i]
            b = self.block_px[i]
            total[r : r + b, c : c + b] += vals[i]
            count[r : r + b, c : c + b] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, total / count, np.nan)

    def metadata(self) -> dict[str, Any]:
        """A JSON-ready description of how the features were computed."""
        return {
            "representation": self.representation,
            "feature": self.feature,
            "n_features": int(self.X.shape[1]),
            "n_kept": len(self),
            "n_blocks": self.n_blocks,
            "n_skipped": self.n_skipped,
            "block": self.block,
            "stride": self.stride,
            "min_valid": self.min_valid,
            "value_range": None
            if self.value_range is None
            else {k: list(v) for k, v in self.value_range.items()},
            "grids": {str(k): g.to_dict() for k, g in self.grids.items()},
            "params": self.params,
            "feature_names": list(self.feature_names),
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the arrays and :meth:`metadata` (as JSON text) to an ``.npz`` file."""
        from ..io.numpy_formats import write_arrays

        out = Path(path)
        arrays = {
            "X": self.X,
            "labels": self.labels,
            "centres": self.centres,
            "groups": self.groups,
            "valid_fraction": self.valid_fraction,
            "origins_px": self.origins_px,
            "block_px": self.block_px,
            "purity": self.purity,
            "metadata": np.array(json.dumps(self.metadata())),
        }
        write_arrays(out, arrays, compress=True)
        return out


def _check_table_memory(n_blocks: int, n_columns: int) -> None:
    """Refuse a feature table that would not fit in memory, before computing it (the
    columns and the table they are joined into; the blocks' pixels go in chunks)."""
    from .._memory import available_memory, human_bytes
    from ..errors import ResourceError

    need = 2 * n_blocks * n_columns * 8
    have = available_memory()
    if need > 0.8 * have:
        raise ResourceError(
            f"{n_blocks:,} blocks x {n_columns} features need about {human_bytes(need)} but only "
            f"{human_bytes(have)} of memory are available; use a larger stride or block, or fewer "
            "features"
        )


def _default_block(units: str | None) -> float:
    from .._units import normalise_unit

    key = normalise_unit(units or "")
    if key is None:
        log.info("units %r unknown: the default block of %g assumes mm", units, DEFAULT_BLOCK_MM)
        return DEFAULT_BLOCK_MM
    return convert_length(DEFAULT_BLOCK_MM, "mm", key)


def _resolve_ranges(rep: Representation, value_range: Any) -> dict[str, tuple[float, float]]:
    chans = rep.channel_names
    if value_range is None:
        own = [c for c in chans if c != "grey"]
        out = value_ranges([rep], percentiles=(0.5, 99.5)) if own else {}
        out.update({c: GREY_RANGE for c in chans if c == "grey"})
        log.info(
            "value ranges from this surface alone (%s); for a data set compute them once with "
            "value_ranges() and pass value_range=",
            ", ".join(f"{c} {lo:.4g}..{hi:.4g}" for c, (lo, hi) in out.items()),
        )
        return {c: out[c] for c in chans}
    if isinstance(value_range, Mapping):
        missing = [c for c in chans if c not in value_range]
        if missing:
            raise InputError(
                f"value_range has no entry for channel(s) {', '.join(missing)} of "
                f"representation {rep.name!r}; give {{channel: (lo, hi)}} for "
                f"{', '.join(chans)}"
            )
        pairs = {c: value_range[c] for c in chans}
    else:
        pairs = dict.fromkeys(chans, value_range)
    out = {}
    for c, pair in pairs.items():
        try:
            lo, hi = (float(x) for x in pair)
        except (TypeError, ValueError):
            raise InputError(
                f"value_range for {c!r} must be a pair (lo, hi), got {pair!r}"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise InputError(f"value_range for {c!r} must be finite with lo < hi, got {pair!r}")
        out[c] = (lo, hi)
    return out


def block_features(
    source: TopographyMaps | Representation | CloudRepresentation,
    *,
    representation: str | None = None,
    feature: FeatureSpec = "ghs+sf",
    block: float | None = None,
    stride: float | None = None,
    min_valid: float = DEFAULT_MIN_VALID,
    group: int = 0,
    value_range: tuple[float, float] | Mapping[str, tuple[float, float]] | None = None,
) -> BlockFeatures:
    """Features of square blocks of a 2D representation of a scan, or of its points.

    Parameters
    ----------
    source : TopographyMaps, Representation or CloudRepresentation
        An extraction (:func:`microtopo.extract`), or a representation already built
        (:func:`~microtopo.features.representation`, or one of your own arrays), or the
        scan's points on the extraction's grid (:func:`~microtopo.features.cloud_representation`,
        the ``3d`` representation: same blocks, dense 3D descriptors).
    representation : {"color", "depth", "dgm", "etm", "etm_valleys", "etm_peaks", \
"topography", "etm_ms"}, optional
        Which representation of ``source`` (default ``"etm"``; leave it out when
        ``source`` is a :class:`Representation`). With several channels (``etm``: Ev and
        Ep) the features of every channel are concatenated.
    feature : str, Feature or sequence
        ``"lbp"``, ``"sift"``, ``"hog"``, ``"glcm"``, ``"ghs"``, ``"sf"``, ``"areal"``, or
        several joined by ``+`` (``"ghs+sf"``, the default, the paper's proposal), or
        instances with other parameters (``LBP(points=16, radius=2)``); on the ``3d``
        representation ``"pfh"``, ``"fpfh"``, ``"shot"``, ``"3dsc"`` (see
        :mod:`microtopo.features._cloud` for the radii and the pooling).
    block : float, optional
        Block side in cloud units (default 3 mm in the source's unit, see the module
        docstring).
    stride : float, optional
        Step between blocks in cloud units (default: ``block``).
    min_valid : float
        Blocks where a smaller fraction of the pixels holds data are skipped (0-1).
    group : int
        Surface id stored in ``groups``.
    value_range : (lo, hi) or dict of channel to (lo, hi), optional
        Fixed range for the features that bin or quantise values (GHS, GLCM). Default: the
        0.5th-99.5th percentiles of this source ((0, 255) for colour) -- compute them
        once for a whole data set with :func:`~microtopo.features.value_ranges` instead,
        so that the bins mean the same on every surface.

    Returns
    -------
    BlockFeatures

    Raises
    ------
    InputError
        Unknown representation or feature, a block below :data:`MIN_BLOCK_PX` pixels or
        larger than the map, a stride of zero or less, a bad value range.

    Examples
    --------
    >>> import numpy as np
    >>> import microtopo
    >>> g = np.mgrid[0:120, 0:120].reshape(2, -1).T * 0.1
    >>> z = 0.02 * np.sin(g[:, 0] * 4) * np.cos(g[:, 1] * 3)
    >>> maps = microtopo.extract(np.c_[g, z], resolution=0.1, sigma=0.8)
    >>> bf = block_features(maps, representation="etm", feature="ghs+sf", block=2.0)
    >>> bf.X.shape, bf.feature_names[0], bf.feature_names[-1]
    ((36, 188), 'valleys:ghs[0]', 'peaks:sf[7,7]')
    """
    if isinstance(source, CloudRepresentation):
        if representation not in (None, source.name):
            raise InputError(
                f"the source is the {source.name!r} representation (the points), but "
                f"representation={representation!r} was asked; leave representation out"
            )
        rep: Representation | CloudRepresentation = source
    else:
        rep = as_representation(source, representation)
    feats = parse_features(feature)
    cloud = isinstance(rep, CloudRepresentation)
    if cloud and not all(isinstance(f, Descriptor3D) for f in feats):
        raise InputError(
            f"representation {rep.name!r} takes the dense 3D descriptors "
            f"({', '.join(k for k, v in FEATURES.items() if issubclass(v, Descriptor3D))}); "
            f"{'+'.join(f.name for f in feats)!r} describes 2D maps"
        )
    if not 0.0 <= float(min_valid) <= 1.0:
        raise InputError(f"min_valid must be a fraction within [0, 1], got {min_valid!r}")
    if isinstance(group, bool) or not isinstance(group, int | np.integer):
        raise InputError(f"group must be an integer surface id, got {group!r}")
    units = rep.units
    size_units = _default_block(units) if block is None else _length("block", block)
    layout = block_grid(rep.grid, block=size_units, stride=stride)
    b = layout.size
    for f in feats:
        f.check(b, rep.name)

    n_all = len(layout)
    counts = np.empty(n_all, dtype=np.int64)
    _kernels.block_counts(rep.data_mask, layout.origins, b, counts)
    valid_fraction = counts / float(b * b)
    keep = valid_fraction >= float(min_valid)
    if isinstance(rep, CloudRepresentation):
        kept = np.flatnonzero(keep)
        X, names, described = cloud_columns(
            rep,
            [f for f in feats if isinstance(f, Descriptor3D)],
            layout.origins[kept],
            b,
            layout.stride,
            layout.centres(layout.origins[kept]),
        )
        finite = np.isfinite(X).all(axis=1)
        if not finite.all():
            log.info("%d blocks skipped: no finite descriptor", int((~finite).sum()))
            keep[kept[~finite]] = False
            X = np.ascontiguousarray(X[finite])
    else:
        for arr in rep.channels.values():
            keep &= np.isfinite(block_means(arr, layout.origins, b))
    origins = np.ascontiguousarray(layout.origins[keep])
    n = int(origins.shape[0])
    log.info(
        "blocks of %d px (%.4g), stride %d px: %d of %d kept, %d skipped (data < %.2f)",
        b,
        b * rep.grid.resolution,
        layout.stride,
        n,
        n_all,
        n_all - n,
        float(min_valid),
    )

    labels = np.full(n, -1, dtype=np.int64)
    purity = np.full(n, np.nan)
    if rep.labels is not None and n and int(rep.labels.max()) >= 0:
        _kernels.block_labels(rep.labels, origins, b, int(rep.labels.max()) + 1, labels, purity)

    ranges = None
    extra: dict[str, Any] = {}
    if isinstance(rep, CloudRepresentation):
        extra["descriptors3d"] = described
    else:
        _check_table_memory(n, len(rep.channels) * sum(f.n_values for f in feats))
        if any(f.uses_range for f in feats):
            ranges = _resolve_ranges(rep, value_range)
        columns: list[NDArray[np.float64]] = []
        names = []
        for ch, values in rep.channels.items():
            cb = ChannelBlocks(
                rep.name, ch, values, origins, b, None if ranges is None else ranges[ch]
            )
            for f in feats:
                columns.append(f.compute(cb) if n else np.empty((0, f.n_values)))
                names += [f"{ch}:{v}" for v in f.value_names()]
        X = np.ascontiguousarray(np.concatenate(columns, axis=1))
    return BlockFeatures(
        X=X,
        labels=labels,
        centres=layout.centres(origins),
        groups=np.full(n, int(group), dtype=np.int64),
        valid_fraction=valid_fraction[keep],
        origins_px=origins,
        block_px=np.full(n, b, dtype=np.int64),
        purity=purity,
        feature_names=tuple(names),
        representation=rep.name,
        feature="+".join(f.name for f in feats),
        block=size_units,
        stride=size_units if stride is None else float(stride),
        min_valid=float(min_valid),
        n_blocks=n_all,
        n_skipped=n_all - n,
        value_range=ranges,
        grids={int(group): rep.grid},
        params={
            "features": {f.name: f.params() for f in feats},
            "block_px": {str(int(group)): b},
            "stride_px": {str(int(group)): layout.stride},
            **extra,
        },
    )


def stack_block_features(parts: Sequence[BlockFeatures]) -> BlockFeatures:
    """Concatenate the blocks of several surfaces (e.g. one call per surface, ``group=i``).

    The parts must have the same representation, features, columns and block size in
    cloud units, and -- where a feature bins or quantises values -- the same value
    ranges (compute them once with :func:`~microtopo.features.value_ranges`).

    Examples
    --------
    >>> import numpy as np
    >>> import microtopo
    >>> g = np.mgrid[0:80, 0:80].reshape(2, -1).T * 0.1
    >>> maps = microtopo.extract(np.c_[g, 0.01 * np.sin(g[:, 0] * 5)], resolution=0.1, sigma=0.6)
    >>> parts = [block_features(maps, feature="sf", block=2.0, group=i) for i in range(2)]
    >>> both = stack_block_features(parts)
    >>> len(both), sorted(set(both.groups.tolist()))
    (32, [0, 1])
    """
    if not parts:
        raise InputError("stack_block_features needs at least one part")
    first = parts[0]
    for p in parts[1:]:
        for attr in ("representation", "feature", "feature_names", "min_valid"):
            if getattr(p, attr) != getattr(first, attr):
                raise InputError(
                    f"cannot stack block features with different {attr}: "
                    f"{getattr(first, attr)!r} and {getattr(p, attr)!r}"
                )
        if not math.isclose(p.block, first.block, rel_tol=1e-9):
            raise InputError(f"cannot stack blocks of {first.block:g} and {p.block:g}")
        if p.params.get("features") != first.params.get("features"):
            raise InputError("cannot stack block features computed with different parameters")
        if p.value_range != first.value_range:
            raise InputError(
                "the parts were binned on different value ranges "
                f"({first.value_range} and {p.value_range}): compute them once over every "
                "surface with microtopo.features.value_ranges() and pass value_range="
            )
    grids: dict[int, GridSpec] = {}
    block_px: dict[str, int] = {}
    stride_px: dict[str, int] = {}
    for p in parts:
        for g, spec in p.grids.items():
            if g in grids and grids[g] != spec:
                raise InputError(f"group {g} appears with two different grids; renumber groups")
            grids[g] = spec
        block_px.update(p.params.get("block_px", {}))
        stride_px.update(p.params.get("stride_px", {}))

    def cat(name: str) -> NDArray[Any]:
        return np.concatenate([getattr(p, name) for p in parts], axis=0)

    return BlockFeatures(
        X=cat("X"),
        labels=cat("labels"),
        centres=cat("centres"),
        groups=cat("groups"),
        valid_fraction=cat("valid_fraction"),
        origins_px=cat("origins_px"),
        block_px=cat("block_px"),
        purity=cat("purity"),
        feature_names=first.feature_names,
        representation=first.representation,
        feature=first.feature,
        block=first.block,
        stride=first.stride,
        min_valid=first.min_valid,
        n_blocks=sum(p.n_blocks for p in parts),
        n_skipped=sum(p.n_skipped for p in parts),
        value_range=first.value_range,
        grids=grids,
        params={**first.params, "block_px": block_px, "stride_px": stride_px},
    )
