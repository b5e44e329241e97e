"""Dense 3D descriptors: analytic checks (sums, planes, degenerate pairs, invariance)."""

from __future__ import annotations

import numpy as np
import pytest

from microtopo import InputError, descriptors3d
from microtopo.descriptors3d import PointSet, describe
from tests.conftest import grid_cloud, rotation

R = 4.1  # about 50 neighbours at spacing 1
RN = 2.5


@pytest.fixture(scope="module")
def surface() -> tuple[np.ndarray, np.ndarray]:
    """A rough, wavy height field (spacing 1, 40 x 40) and its PCA normals."""
    rng = np.random.default_rng(3)
    pts = grid_cloud(40, 1.0, lambda x, y: 2 * np.sin(x / 6) * np.cos(y / 9), jitter=0.1)
    pts[:, 2] += rng.normal(0.0, 0.15, len(pts))
    return pts, descriptors3d.estimate_normals(pts, radius=RN)


def inner(side: int = 40, margin: int = 8) -> np.ndarray:
    """Indices of grid points at least ``margin`` from the border (full neighbourhoods)."""
    ij = np.mgrid[0:side, 0:side].reshape(2, -1).T
    ok = ((ij >= margin) & (ij < side - margin)).all(axis=1)
    return np.flatnonzero(ok)[::7]


def test_histogram_sums(surface) -> None:
    pts, nrm = surface
    q = inner()
    assert np.allclose(descriptors3d.pfh(pts, nrm, radius=R, indices=q).sum(axis=1), 100.0)
    for fn in (descriptors3d.fpfh, descriptors3d.spfh):
        h = fn(pts, nrm, radius=R, indices=q).reshape(len(q), 3, 11)
        assert np.allclose(h.sum(axis=2), 100.0)
    s = descriptors3d.shot(pts, nrm, radius=R, indices=q)
    assert np.allclose(np.linalg.norm(s, axis=1), 1.0)
    sc = descriptors3d.shape_context(pts, nrm, radius=R, indices=q)
    assert (sc >= 0).all() and (sc.sum(axis=1) > 0).all()


def test_flat_plane() -> None:
    """PFH: every pair in bin 62; FPFH: bins 5, 16, 27; SHOT: cosine slot 10 only (the
    normals are the frame's z); 3DSC: elevation bin 5 (the equator) only."""
    pts = grid_cloud(20, 1.0, jitter=0.1, seed=1)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    q = np.array([210, 95, 300])
    p = descriptors3d.pfh(pts, nrm, radius=R, indices=q)
    assert np.allclose(p[:, 62], 100.0) and np.allclose(np.delete(p, 62, axis=1), 0.0)
    f = descriptors3d.fpfh(pts, nrm, radius=R, indices=q)
    assert np.array_equal(np.flatnonzero(f[0]), [5, 16, 27]) and np.allclose(f[:, 5], 100.0)
    lrf = descriptors3d.shot_lrf(pts, radius=R, indices=q)
    assert np.allclose(np.abs(lrf[:, 2, 2]), 1.0)
    s = descriptors3d.shot(pts, nrm, radius=R, indices=q).reshape(len(q), 32, 11)
    slot = 10 if lrf[0, 2, 2] > 0 else 0
    assert np.allclose(np.delete(s, slot, axis=2), 0.0) and (s[..., slot].sum(axis=1) > 0).all()
    sc = descriptors3d.shape_context(pts, nrm, radius=R, indices=q).reshape(len(q), 12, 11, 15)
    assert np.allclose(np.delete(sc, 5, axis=2), 0.0) and (sc[:, :, 5].sum(axis=(1, 2)) > 0).all()
    n = descriptors3d.estimate_normals(pts, radius=RN, indices=q)
    assert np.allclose(n, [0.0, 0.0, 1.0])


def test_degenerate_pairs_counted_in_centre_bins() -> None:
    """A source normal along the line of the pair gives f = (0, 0, 0): counted (PCL)."""
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    nrm = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    p = descriptors3d.pfh(pts, nrm, radius=2.0)
    assert np.allclose(p[:, 62], 100.0) and np.allclose(p.sum(axis=1), 100.0)
    s = descriptors3d.spfh(pts, nrm, radius=2.0)
    assert np.array_equal(np.flatnonzero(s[0]), [5, 16, 27])
    f = descriptors3d.fpfh(pts, nrm, radius=2.0)
    assert np.allclose(f[:, [5, 16, 27]], 100.0)


def test_duplicate_point_is_a_zero_pair(surface) -> None:
    """A copy of the query joins its SPFH as one (0, 0, 0) pair and reweights the others;
    FPFH does not weight it (distance 0)."""
    pts, nrm = surface
    p = int(inner()[5])
    dup_pts = np.vstack([pts, pts[p]])
    dup_nrm = np.vstack([nrm, nrm[p]])
    k = int(PointSet(pts, normals=nrm).neighbours(np.array([p]), R)[1][0])
    before = descriptors3d.spfh(pts, nrm, radius=R, indices=[p])[0]
    after = descriptors3d.spfh(dup_pts, dup_nrm, radius=R, indices=[p])[0]
    expected = before * (k - 1) / k
    expected[[5, 16, 27]] += 100.0 / k
    np.testing.assert_allclose(after, expected, atol=1e-9)
    # both copies have the same descriptors
    two = descriptors3d.pfh(dup_pts, dup_nrm, radius=R, indices=[p, len(pts)])
    np.testing.assert_allclose(two[0], two[1], atol=1e-12)


@pytest.mark.parametrize("name", ["pfh", "fpfh", "shot", "3dsc"])
def test_rigid_motion_invariance(surface, name: str) -> None:
    """Rotating and moving the cloud (normals, and 3DSC's reference axis, along) changes
    nothing."""
    pts, nrm = surface
    rot = rotation(np.array([0.4, -1.0, 0.3]), 1.1)
    moved = pts @ rot.T + np.array([250.0, -40.0, 13.0])
    q = inner()
    extra: dict[str, object] = {}
    if name == "3dsc":
        extra = {"reference": rot @ [1.0, 0.0, 0.0], "fallback": rot @ [0.0, 1.0, 0.0]}
    a = describe(PointSet(pts, normals=nrm), name, radius=R, indices=q)
    b = describe(PointSet(moved, normals=nrm @ rot.T), name, radius=R, indices=q, **extra)
    scale = np.abs(a).max()
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-7 * scale)


def test_pooling_is_the_mean_of_the_points(surface) -> None:
    pts, nrm = surface
    ps = PointSet(pts, normals=nrm)
    q = inner()
    groups = np.arange(len(q)) % 3
    each = describe(ps, "fpfh", radius=R, indices=q)
    pooled = describe(ps, "fpfh", radius=R, indices=q, groups=groups, n_groups=4)
    for g in range(3):
        np.testing.assert_allclose(pooled[g], each[groups == g].mean(axis=0), atol=1e-12)
    assert np.isnan(pooled[3]).all()  # a group without points
    # a point may belong to several groups (overlapping blocks); -1 is no group
    two = np.c_[groups, np.where(groups == 0, 3, -1)]
    pooled2 = describe(ps, "fpfh", radius=R, indices=q, groups=two, n_groups=4)
    np.testing.assert_allclose(pooled2[3], pooled[0], atol=1e-12)


def test_chunks_and_lazy_normals_change_nothing(surface, monkeypatch) -> None:
    """Small chunks, a neighbour width that must grow, and normals estimated only where
    needed give the same numbers as one pass over precomputed normals."""
    pts, nrm = surface
    q = inner()
    full = {
        n: describe(PointSet(pts, normals=nrm), n, radius=R, indices=q)
        for n in ("fpfh", "shot", "3dsc")
    }
    monkeypatch.setattr(descriptors3d._cloud, "CHUNK_ENTRIES", 1000)
    lazy = PointSet(pts, normal_radius=RN)
    lazy._width[R] = 3  # far too narrow: the search must widen it
    for n, ref in full.items():
        np.testing.assert_array_equal(describe(lazy, n, radius=R, indices=q), ref)
    assert 0 < lazy._has_normal.sum() < len(pts)  # only the normals that were needed
    assert lazy.mean_neighbours(R) == pytest.approx(50, rel=0.1)


def test_sparse_points() -> None:
    """An isolated point: zeros for PFH, FPFH and 3DSC, NaN for SHOT and its frame (PCL);
    without 3 neighbours, no normal."""
    pts = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 1.0, 0.0], [11.0, 0.0, 0.3]])
    nrm = np.tile([0.0, 0.0, 1.0], (4, 1))
    for fn in (descriptors3d.pfh, descriptors3d.fpfh, descriptors3d.shape_context):
        alone = fn(pts, nrm, radius=2.0, indices=[0])
        assert alone.shape[0] == 1 and not alone.any()
    assert np.isnan(descriptors3d.shot(pts, nrm, radius=2.0, indices=[0, 1])).all()
    assert np.isnan(descriptors3d.shot_lrf(pts, radius=2.0, indices=[1])).all()
    n = descriptors3d.estimate_normals(pts, radius=2.0)
    assert np.isnan(n[0]).all() and np.isfinite(n[1:]).all()


def test_shape_context_azimuth_reference(surface) -> None:
    """The azimuth origin is the reference projected onto the tangent plane: turning it by
    one bin (30 degrees) about a flat patch's normal shifts the histogram by one azimuth bin;
    a reference along the normal falls back to ``fallback``."""
    pts = grid_cloud(20, 1.0, jitter=0.1, seed=2)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    q = [210]
    base = descriptors3d.shape_context(pts, nrm, radius=R, indices=q).reshape(12, 165)
    turned = rotation(np.array([0.0, 0.0, 1.0]), np.pi / 6) @ [1.0, 0.0, 0.0]
    shifted = descriptors3d.shape_context(pts, nrm, radius=R, indices=q, reference=turned)
    np.testing.assert_allclose(np.roll(shifted.reshape(12, 165), 1, axis=0), base, atol=1e-9)
    along = descriptors3d.shape_context(
        pts, nrm, radius=R, indices=q, reference=[0.0, 0.0, 1.0], fallback=[1.0, 0.0, 0.0]
    )
    np.testing.assert_array_equal(along.reshape(12, 165), base)


def test_inputs_not_modified(surface) -> None:
    pts, nrm = surface
    p0, n0 = pts.copy(), nrm.copy()
    descriptors3d.fpfh(pts, nrm, radius=R, indices=[1, 2])
    descriptors3d.estimate_normals(pts, radius=RN, indices=[3])
    assert np.array_equal(pts, p0) and np.array_equal(nrm, n0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda p, n: descriptors3d.fpfh(p, n, radius=0.0), "radius must be a finite length"),
        (lambda p, n: descriptors3d.fpfh(p, n, radius=R, indices=[len(p)]), "indices must lie"),
        (lambda p, n: descriptors3d.fpfh(p, n, radius=R, indices=[0.5]), "indices must be"),
        (lambda p, n: descriptors3d.fpfh(p, n[:5], radius=R), "normals must have the shape"),
        (lambda p, n: descriptors3d.fpfh(p[:, :2], n, radius=R), r"shape \(P, 3\)"),
        (lambda p, n: descriptors3d.pfh(np.full((3, 3), np.nan), n[:3], radius=R), "non-finite"),
        (lambda p, n: describe(PointSet(p, normals=n), "sift", radius=R), "unknown 3D"),
        (lambda p, n: describe(PointSet(p, normals=n), "fpfh", radius=R, min_radius=1), "3DSC"),
        (lambda p, n: describe(PointSet(p, normals=n), "pfh", radius=R, lrf_radius=1), "SHOT"),
        (lambda p, n: descriptors3d.shape_context(p, n, radius=1, min_radius=2), "smaller"),
        (lambda p, n: descriptors3d.shape_context(p, n, radius=R, reference=[0, 0]), "3-vector"),
        (lambda p, n: descriptors3d.estimate_normals(p, radius=R, up=[0, 0, 0]), "non-zero"),
        (lambda p, n: PointSet(p), "normal_radius"),
        (lambda p, n: describe(PointSet(p, normals=n), "pfh", radius=R, groups=[[0]]), "groups"),
    ],
)
def test_bad_inputs(surface, call, match: str) -> None:
    pts, nrm = surface
    with pytest.raises(InputError, match=match):
        call(pts, nrm)
