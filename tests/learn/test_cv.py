"""Spatially grouped folds: tiles never split, no training block touches a test block."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.model_selection import cross_val_score
from sklearn.tree import DecisionTreeClassifier

from microtopo.errors import InputError
from microtopo.learn import spatial_folds, touching_pairs


def block_layout(
    rows: int, cols: int, *, side: float = 1.0, stride: float = 1.0, surfaces: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Centres (u, v) and surface ids of a rows x cols grid of blocks on each surface; the
    surfaces share their coordinates (each is in its own plane frame)."""
    ij = np.mgrid[0:rows, 0:cols].reshape(2, -1).T.astype(float)
    centres = np.c_[ij[:, 1] * stride + side / 2, 10.0 - ij[:, 0] * stride - side / 2]
    return np.tile(centres, (surfaces, 1)), np.repeat(np.arange(surfaces), len(centres))


def labels_for(centres: np.ndarray, seed: int = 0) -> np.ndarray:
    """About 20 % engraved, in spatial clumps (as engravings are)."""
    rng = np.random.default_rng(seed)
    blobs = rng.uniform(0, 16, (6, 2))
    d = np.min(np.linalg.norm(centres[:, None, :] - blobs[None], axis=2), axis=1)
    return (d < 2.2).astype(int)


def brute_force_touching(c: np.ndarray, g: np.ndarray, side: float, a, b, gap: float) -> np.ndarray:
    """Which blocks of ``a`` come within ``gap`` of a block of ``b`` (squares, same surface),
    from the full matrix of pairwise gaps."""
    a, b = np.asarray(a), np.asarray(b)
    if a.size == 0 or b.size == 0:
        return np.zeros(a.size, dtype=bool)
    dist = np.max(np.abs(c[a][:, None, :] - c[b][None, :, :]), axis=2) - side
    same = g[a][:, None] == g[b][None, :]
    return np.any(same & (dist <= gap + 1e-9), axis=1)


@pytest.mark.parametrize("stride", [1.0, 0.5])
@pytest.mark.parametrize("buffer", [0.0, 1.0])
def test_folds_never_share_a_tile_and_training_never_touches_test(stride, buffer) -> None:
    rows = cols = 16 if stride == 1.0 else 24
    c, g = block_layout(rows, cols, stride=stride)
    y = labels_for(c)
    folds = spatial_folds(c, g, block=1.0, labels=y, n_folds=5, tile=4.0, buffer=buffer, seed=1)
    assert folds.n_folds == len(folds) == 5
    tested = np.concatenate(folds.test)
    assert np.array_equal(np.sort(tested), np.arange(len(c)))  # every block tested once
    for k, (train, test) in enumerate(folds):
        assert np.all(folds.test_fold[test] == k)
        assert not set(folds.tiles[train]) & set(folds.tiles[test])
        assert not np.isin(train, test).any()
        near = brute_force_touching(c, g, 1.0, train, test, buffer)
        assert not near.any()
        # the buffer dropped exactly the blocks that touch (no more)
        rest = np.flatnonzero(folds.test_fold != k)
        dropped = np.setdiff1d(rest, train)
        assert brute_force_touching(c, g, 1.0, dropped, test, buffer).all()
        assert folds.n_dropped[k] == dropped.size


def test_tiles_follow_the_tile_side_and_stay_within_a_surface() -> None:
    c, g = block_layout(16, 16)
    folds = spatial_folds(c, g, block=1.0, n_folds=4, tile=4.0)
    assert len(np.unique(folds.tiles)) == 2 * 16
    for t in np.unique(folds.tiles):
        members = folds.tiles == t
        assert len(np.unique(g[members])) == 1 and members.sum() == 16
        assert np.ptp(c[members, 0]) == 3.0 and np.ptp(c[members, 1]) == 3.0
    rounded = spatial_folds(c, g, block=1.0, n_folds=4, tile=4.3)
    assert rounded.tile == 4.0


def test_surfaces_at_the_same_coordinates_do_not_touch() -> None:
    c, g = block_layout(2, 2)
    near = touching_pairs(c, g, block=1.0, among=np.arange(4, 8), to=np.arange(4))
    assert not near.any()
    assert touching_pairs(c, g, block=1.0, among=np.arange(1, 4), to=[0]).all()


def test_folds_are_stratified_and_deterministic() -> None:
    c, g = block_layout(16, 16)
    y = labels_for(c, seed=2)
    a = spatial_folds(c, g, block=1.0, labels=y, n_folds=4, tile=4.0, seed=3)
    b = spatial_folds(c, g, block=1.0, labels=y, n_folds=4, tile=4.0, seed=3)
    other = spatial_folds(c, g, block=1.0, labels=y, n_folds=4, tile=4.0, seed=4)
    assert np.array_equal(a.test_fold, b.test_fold)
    assert not np.array_equal(a.test_fold, other.test_fold)
    share = [y[t].mean() for t in a.test]
    assert min(share) > 0 and max(share) - min(share) < 0.25


def test_folds_work_as_a_scikit_learn_splitter() -> None:
    c, g = block_layout(16, 16)
    y = labels_for(c)
    X = np.c_[y + np.random.default_rng(0).normal(0, 0.3, len(y)), c]
    folds = spatial_folds(c, g, block=1.0, labels=y, n_folds=4, tile=4.0)
    scores = cross_val_score(DecisionTreeClassifier(max_depth=2), X, y, cv=folds)
    assert scores.shape == (4,) and folds.get_n_splits() == 4
    assert folds.summary()["n_tiles"] == 32


def test_bad_inputs_are_refused() -> None:
    c, g = block_layout(8, 8, surfaces=1)
    with pytest.raises(InputError, match="tiles"):
        spatial_folds(c, g, block=1.0, n_folds=10, tile=4.0)  # 4 tiles
    with pytest.raises(InputError, match="no label"):
        spatial_folds(c, g, block=1.0, labels=np.full(len(c), -1), n_folds=2, tile=2.0)
    with pytest.raises(InputError, match="n_folds"):
        spatial_folds(c, g, block=1.0, n_folds=1)
    with pytest.raises(InputError, match="buffer"):
        spatial_folds(c, g, block=1.0, n_folds=2, tile=2.0, buffer=-1.0)
    with pytest.raises(InputError, match="centres"):
        spatial_folds(c[:, :1], g, block=1.0)
    with pytest.raises(InputError, match="groups"):
        spatial_folds(c, g[:-1], block=1.0)
