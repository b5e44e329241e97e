"""Spatially grouped cross-validation folds for blocks of scanned surfaces.

Neighbouring blocks of a scan are not independent samples: they cover the same engraved
figure or the same crack, and their features share pixels (a block's ETM depends on the
Gaussian's support beyond its edges; SIFT and LBP look past the border; blocks classified
with a stride overlap). Folds that put neighbours on both sides of a split leak the answer
into the training set and inflate the scores. :func:`spatial_folds` prevents it twice:

1. **Tiles.** Within each surface the blocks are grouped into square spatial tiles of side
   ``tile`` (cloud units; a whole number of blocks -- the value is rounded to one -- so tile
   edges fall on block edges; default :data:`DEFAULT_TILE_BLOCKS` = 8 blocks, 24 mm with
   the default 3 mm block: wider than most engraved figures' strokes and natural cracks are
   long, and still 20-30 tiles per surface of the default data set). A tile is never split:
   every block of a tile is tested in the same fold. A block belongs to the tile holding
   its centre; the tiling starts at the top-left corner of the surface's blocks.
2. **Buffer.** A tile's border blocks still touch blocks of other tiles. In every fold, a
   training block whose square comes within ``buffer`` (cloud units, default 0: the
   blocks *touching* a test block -- sharing an edge or a corner -- or overlapping one) of
   a test block of the same surface is dropped from that fold's training set.

The tiles are distributed over the folds by scikit-learn's ``StratifiedGroupKFold``
(shuffled, seeded) on the block labels, so each fold has about the data set's share of
engraved blocks -- as far as whole tiles allow -- or by ``GroupKFold`` without labels.
The folds are computed **once** and then shared by every method compared, so the fold
scores of two methods are paired (the significance tests of :mod:`microtopo.learn.stats`
need that).

Examples
--------
>>> import numpy as np
>>> from microtopo.learn import spatial_folds
>>> ij = np.mgrid[0:16, 0:16].reshape(2, -1).T.astype(float)       # 16 x 16 blocks of 1
>>> centres = np.c_[ij[:, 1] + 0.5, -ij[:, 0] - 0.5]                # (u, v); v goes down
>>> folds = spatial_folds(centres, np.zeros(256, int), block=1.0, n_folds=4, tile=4.0)
>>> folds.n_folds, len(set(folds.tiles.tolist()))
(4, 16)
>>> train, test = next(iter(folds))
>>> len(test), bool(np.isin(train, test).any())
(64, False)
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

log = logging.getLogger("microtopo")

__all__ = ["DEFAULT_TILE_BLOCKS", "SpatialFolds", "spatial_folds", "touching_pairs"]

#: Default tile side, in blocks.
DEFAULT_TILE_BLOCKS = 8
#: Relative tolerance when testing whether two block squares touch.
_TOUCH_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class SpatialFolds:
    """Materialised spatially grouped folds (see the module docstring).

    Iterating gives ``(train, test)`` index arrays, fold by fold, so a :class:`SpatialFolds`
    can be passed as ``cv=`` to scikit-learn (``cross_validate``, ``GridSearchCV``).

    Attributes
    ----------
    test_fold : ndarray of shape (n,), int64
        The fold in which every block is tested.
    tiles : ndarray of shape (n,), int64
        The spatial tile of every block (unique over all surfaces).
    train, test : tuple of ndarray of int64
        Per fold, the training blocks (after the buffer) and the test blocks.
    n_dropped : tuple of int
        Per fold, training blocks dropped by the buffer.
    tile, buffer : float
        Tile side and buffer, cloud units (the tile after rounding to whole blocks).
    seed : int
    """

    test_fold: NDArray[np.int64]
    tiles: NDArray[np.int64]
    train: tuple[NDArray[np.int64], ...]
    test: tuple[NDArray[np.int64], ...]
    n_dropped: tuple[int, ...]
    tile: float
    buffer: float
    seed: int

    @property
    def n_folds(self) -> int:
        """Number of folds."""
        return len(self.test)

    def __len__(self) -> int:
        return self.n_folds

    def __iter__(self) -> Iterator[tuple[NDArray[np.int64], NDArray[np.int64]]]:
        return iter(zip(self.train, self.test, strict=True))

    def split(
        self, X: Any = None, y: Any = None, groups: Any = None
    ) -> Iterator[tuple[NDArray[np.int64], NDArray[np.int64]]]:
        """``(train, test)`` indices of every fold (the scikit-learn splitter interface)."""
        return iter(self)

    def get_n_splits(self, X: Any = None, y: Any = None, groups: Any = None) -> int:
        """Number of folds (the scikit-learn splitter interface)."""
        return self.n_folds

    def summary(self) -> dict[str, Any]:
        """JSON-ready description: sizes per fold, tile, buffer."""
        return {
            "n_folds": self.n_folds,
            "tile": self.tile,
            "buffer": self.buffer,
            "seed": self.seed,
            "n_tiles": len(np.unique(self.tiles)),
            "n_train": [len(t) for t in self.train],
            "n_test": [len(t) for t in self.test],
            "n_dropped_by_buffer": list(self.n_dropped),
        }


def _sides(block: ArrayLike, n: int) -> NDArray[np.float64]:
    arr = np.asarray(block, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"block must be one length or one per block ({n}), got shape {arr.shape}")
    if not (np.isfinite(arr).all() and (arr > 0).all()):
        raise InputError("block sides must be finite lengths > 0 (cloud units)")
    return arr


def _inputs(
    centres: ArrayLike, groups: ArrayLike, block: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    c = np.asarray(centres, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 2:
        raise InputError(f"centres must have shape (n, 2) (u, v per block), got {c.shape}")
    if not np.isfinite(c).all():
        raise InputError("block centres must be finite")
    g = np.asarray(groups)
    if g.shape != (c.shape[0],) or not np.issubdtype(g.dtype, np.integer):
        raise InputError(
            f"groups must be one integer surface id per block ({c.shape[0]}), got "
            f"{g.dtype} {g.shape}"
        )
    return c, g.astype(np.int64), _sides(block, c.shape[0])


def touching_pairs(
    centres: ArrayLike,
    groups: ArrayLike,
    *,
    block: ArrayLike,
    buffer: float = 0.0,
    among: ArrayLike | None = None,
    to: ArrayLike | None = None,
) -> NDArray[np.bool_]:
    """Which blocks of ``among`` come within ``buffer`` of a block of ``to``, same surface.

    Two axis-aligned squares of sides ``s1``, ``s2`` whose centres differ by ``(du, dv)``
    are within ``buffer`` of each other when ``max(|du|, |dv|) <= (s1 + s2) / 2 + buffer``
    (a relative tolerance of 1e-6 makes blocks sharing an edge or a corner touch).

    Parameters
    ----------
    centres : ndarray of shape (n, 2)
        Block centres (u, v), cloud units, each in its surface's frame.
    groups : ndarray of shape (n,)
        Surface id of every block.
    block : float or ndarray of shape (n,)
        Block sides, cloud units.
    buffer : float
        Gap allowed, cloud units (0: touching or overlapping).
    among, to : index arrays, optional
        The candidate blocks and the reference blocks (default: all).

    Returns
    -------
    ndarray of bool, shape (len(among),)

    Examples
    --------
    >>> import numpy as np
    >>> c = np.array([[0.5, 0.5], [1.5, 0.5], [2.5, 1.5], [4.0, 0.5]])
    >>> touching_pairs(c, np.zeros(4, int), block=1.0, among=[1, 2, 3], to=[0]).tolist()
    [True, False, False]
    >>> touching_pairs(c, np.zeros(4, int), block=1.0, among=[2], to=[1]).tolist()
    [True]
    """
    from scipy.spatial import cKDTree

    c, g, s = _inputs(centres, groups, block)
    if not (math.isfinite(buffer) and buffer >= 0):
        raise InputError(f"buffer must be a finite length >= 0 (cloud units), got {buffer!r}")
    cand = np.arange(len(c)) if among is None else np.asarray(among, dtype=np.int64)
    ref = np.arange(len(c)) if to is None else np.asarray(to, dtype=np.int64)
    out = np.zeros(cand.size, dtype=bool)
    if cand.size == 0 or ref.size == 0:
        return out
    smax = float(s.max())
    for surface in np.unique(g[ref]):
        r = ref[g[ref] == surface]
        sel = np.flatnonzero(g[cand] == surface)
        if sel.size == 0:
            continue
        tree = cKDTree(c[r])
        reach = smax + buffer
        hits = tree.query_ball_point(c[cand[sel]], r=reach * (1 + _TOUCH_TOL), p=np.inf)
        for k, neigh in zip(sel, hits, strict=True):
            if not neigh:
                continue
            j = cand[k]
            nb = r[np.asarray(neigh, dtype=np.int64)]
            gap = np.max(np.abs(c[nb] - c[j]), axis=1) - (s[nb] + s[j]) / 2.0
            limit = buffer + _TOUCH_TOL * max(smax, buffer)
            out[k] = bool(np.any(gap <= limit))
    return out


def _tile_ids(
    c: NDArray[np.float64], g: NDArray[np.int64], s: NDArray[np.float64], tile: float
) -> NDArray[np.int64]:
    tiles = np.empty(len(c), dtype=np.int64)
    next_id = 0
    for surface in np.unique(g):
        m = g == surface
        left = float(np.min(c[m, 0] - s[m] / 2))
        top = float(np.max(c[m, 1] + s[m] / 2))
        col = np.floor((c[m, 0] - left) / tile + 1e-9).astype(np.int64)
        row = np.floor((top - c[m, 1]) / tile + 1e-9).astype(np.int64)
        _, local = np.unique(row * (int(col.max()) + 1) + col, return_inverse=True)
        tiles[m] = local + next_id
        next_id += int(local.max()) + 1
    return tiles


def spatial_folds(
    centres: ArrayLike,
    groups: ArrayLike,
    *,
    block: ArrayLike,
    labels: ArrayLike | None = None,
    n_folds: int = 10,
    tile: float | None = None,
    buffer: float = 0.0,
    seed: int = 0,
) -> SpatialFolds:
    """Spatially grouped, stratified folds of blocks (see the module docstring).

    Parameters
    ----------
    centres : ndarray of shape (n, 2)
        Block centres (u, v) in the plane frame of their surface, cloud units
        (:attr:`BlockFeatures.centres <microtopo.features.BlockFeatures>`).
    groups : ndarray of shape (n,)
        Surface id of every block.
    block : float or ndarray of shape (n,)
        Block side(s), cloud units.
    labels : ndarray of shape (n,), optional
        Block classes, to stratify the folds (all must be >= 0).
    n_folds : int
        Number of folds (at least 2, at most the number of tiles).
    tile : float, optional
        Tile side, cloud units, rounded to a whole number of blocks (default
        :data:`DEFAULT_TILE_BLOCKS` blocks).
    buffer : float
        Training blocks within this gap of a test block of their surface are dropped from
        that fold (0: those touching it).
    seed : int
        Seed of the assignment of tiles to folds.

    Returns
    -------
    SpatialFolds

    Raises
    ------
    InputError
        Fewer tiles than folds, unlabelled blocks, bad shapes.
    """
    c, g, s = _inputs(centres, groups, block)
    n = len(c)
    if isinstance(n_folds, bool) or not isinstance(n_folds, int | np.integer) or n_folds < 2:
        raise InputError(f"n_folds must be an integer >= 2, got {n_folds!r}")
    side = float(np.median(s)) if n else 1.0
    if tile is None:
        tile_len = DEFAULT_TILE_BLOCKS * side
    else:
        t = float(tile)
        if not (math.isfinite(t) and t > 0):
            raise InputError(f"tile must be a finite length > 0 (cloud units), got {tile!r}")
        k = max(1, round(t / side))
        tile_len = k * side
        if not math.isclose(tile_len, t, rel_tol=1e-6):
            log.info("tile %g rounded to %d blocks of %g: %g", t, k, side, tile_len)
    if not (math.isfinite(buffer) and buffer >= 0):
        raise InputError(f"buffer must be a finite length >= 0 (cloud units), got {buffer!r}")
    y: NDArray[np.int64] | None = None
    if labels is not None:
        y = np.asarray(labels).astype(np.int64)
        if y.shape != (n,):
            raise InputError(f"labels must have one entry per block ({n}), got {y.shape}")
        if (y < 0).any():
            raise InputError(
                f"{int((y < 0).sum())} blocks have no label (-1); drop them before making folds"
            )
    tiles = _tile_ids(c, g, s, tile_len) if n else np.empty(0, dtype=np.int64)
    n_tiles = len(np.unique(tiles))
    if n_tiles < n_folds:
        raise InputError(
            f"{n_folds} folds need at least {n_folds} spatial tiles, but the blocks make only "
            f"{n_tiles} tiles of side {tile_len:g}; use fewer folds or a smaller tile"
        )
    from sklearn.model_selection import GroupKFold, StratifiedGroupKFold

    splitter: Any
    if y is not None and len(np.unique(y)) > 1:
        splitter = StratifiedGroupKFold(n_splits=int(n_folds), shuffle=True, random_state=seed)
        target = y
    else:
        splitter = GroupKFold(n_splits=int(n_folds), shuffle=True, random_state=seed)
        target = np.zeros(n, dtype=np.int64)
    test_fold = np.full(n, -1, dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "least populated class" notices
        for k, (_, test_idx) in enumerate(splitter.split(c, target, groups=tiles)):
            test_fold[test_idx] = k
    trains: list[NDArray[np.int64]] = []
    tests: list[NDArray[np.int64]] = []
    dropped: list[int] = []
    for k in range(int(n_folds)):
        test_idx = np.flatnonzero(test_fold == k)
        rest = np.flatnonzero(test_fold != k)
        near = touching_pairs(c, g, block=s, buffer=buffer, among=rest, to=test_idx)
        trains.append(rest[~near])
        tests.append(test_idx)
        dropped.append(int(near.sum()))
        if y is not None and len(np.unique(y[test_idx])) < len(np.unique(y)):
            log.warning(
                "fold %d tests %d blocks of only class(es) %s; its minority-class scores are "
                "undefined (reported as 0): use fewer folds or a smaller tile",
                k,
                test_idx.size,
                sorted(set(y[test_idx].tolist())),
            )
    log.info(
        "%d spatial folds over %d tiles of %g (%d blocks); buffer %g drops %d-%d training "
        "blocks per fold",
        n_folds,
        n_tiles,
        tile_len,
        n,
        buffer,
        min(dropped),
        max(dropped),
    )
    return SpatialFolds(
        test_fold=test_fold,
        tiles=tiles,
        train=tuple(trains),
        test=tuple(tests),
        n_dropped=tuple(dropped),
        tile=tile_len,
        buffer=float(buffer),
        seed=int(seed),
    )
