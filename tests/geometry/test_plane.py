import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtopo import InputError, Plane, fit_plane
from tests.conftest import grid_cloud, rotation


def tilted(side: int = 60, slope=(0.3, -0.1), noise: float = 0.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xyz = grid_cloud(side, 0.5, lambda x, y: slope[0] * x + slope[1] * y, jitter=0.3, seed=seed)
    xyz[:, 2] += noise * rng.standard_normal(len(xyz))
    return xyz


def expected_normal(slope=(0.3, -0.1)) -> np.ndarray:
    n = np.array([-slope[0], -slope[1], 1.0])
    return n / np.linalg.norm(n)


def test_tilted_plane_normal_and_rms():
    plane = fit_plane(tilted(noise=0.01))
    assert np.allclose(plane.normal, expected_normal(), atol=1e-3)
    assert plane.rms == pytest.approx(0.01, rel=0.1)
    assert plane.method == "lstsq"


def test_frame_is_right_handed_and_e1_along_largest_extent():
    xyz = grid_cloud(40, 1.0)
    xyz[:, 0] *= 3.0  # x is the long axis
    plane = fit_plane(xyz)
    assert np.allclose(np.cross(plane.e1, plane.e2), plane.normal)
    assert abs(plane.e1[0]) == pytest.approx(1.0)
    assert plane.e1[0] > 0  # deterministic sign


def test_far_from_origin_keeps_precision():
    base = tilted(noise=1e-5)
    near = fit_plane(base)
    far = fit_plane(base + np.array([1e6, -2e6, 1e6]))
    assert np.allclose(far.normal, near.normal, atol=1e-9)
    assert far.rms == pytest.approx(near.rms, rel=1e-4)
    assert np.allclose(far.origin - [1e6, -2e6, 1e6], near.origin, atol=1e-6)


def _reference_plane(xyz: np.ndarray) -> tuple[np.ndarray, float]:
    """Two-pass centred fit in long double: the normal and the rms of the residuals."""
    pts = xyz.astype(np.longdouble)
    d = pts - pts.mean(axis=0)
    cov = (d.T @ d / len(d)).astype(np.float64)
    normal = np.linalg.eigh(cov)[1][:, 0]
    r = d @ normal.astype(np.longdouble)
    return normal, float(np.sqrt(np.mean(r * r)))


@pytest.mark.parametrize("offset", [1e6, 1e7])
@pytest.mark.parametrize(
    "method",
    ["lstsq", pytest.param("robust", marks=pytest.mark.slow)],  # 70 s without the JIT
)
def test_georeferenced_offsets_match_a_long_double_reference(offset, method):
    # 400 k points of a tilted 2 x 2 plane with 1e-6 noise at a UTM-northing-sized offset:
    # the rms must not depend on the last bits of a covariance entry (issue 20)
    rng = np.random.default_rng(7)
    xy = rng.uniform(-1.0, 1.0, (400_000, 2))
    xyz = np.c_[xy, 0.2 * xy[:, 0] - 0.1 * xy[:, 1] + 1e-6 * rng.standard_normal(len(xy))]
    shift = np.array([offset, -2.0 * offset, 0.5 * offset])
    far = xyz + shift
    ref_normal, ref_rms = _reference_plane(far)
    plane = fit_plane(far, method=method)
    assert abs(float(plane.normal @ ref_normal)) == pytest.approx(1.0, abs=1e-12)
    if method == "lstsq":
        assert plane.rms == pytest.approx(ref_rms, rel=1e-6)
    else:  # Tukey-weighted: the rms of the weighted inliers, as the same cloud at the origin
        assert plane.rms == pytest.approx(fit_plane(far - shift, method=method).rms, rel=1e-4)


def test_up_orients_the_normal():
    xyz = tilted()
    assert fit_plane(xyz).normal[2] > 0
    assert fit_plane(xyz, up=(0, 0, -1)).normal[2] < 0


def test_scanner_position_is_the_default_up():
    from microtopo import PointCloud

    cloud = PointCloud(tilted(), meta={"scanner_position": [0.0, 0.0, -100.0]})
    assert fit_plane(cloud).normal[2] < 0


def test_robust_ignores_outliers_that_pull_least_squares():
    rng = np.random.default_rng(3)
    xyz = tilted(noise=0.005)
    idx = rng.choice(len(xyz), size=len(xyz) // 8, replace=False)
    xyz[idx, 2] += rng.uniform(5, 20, idx.size)  # 12.5 % clutter above the surface
    ls = fit_plane(xyz)
    robust = fit_plane(xyz, method="robust")
    err_ls = np.degrees(np.arccos(min(1.0, ls.normal @ expected_normal())))
    err_robust = np.degrees(np.arccos(min(1.0, robust.normal @ expected_normal())))
    assert err_ls > 1.0
    assert err_robust < 0.05
    assert robust.rms < 0.01
    assert robust.n_points < len(xyz)


@pytest.mark.parametrize(
    ("xyz", "phrase"),
    [
        (np.zeros((2, 3)), "at least 3 points"),
        (np.ones((50, 3)), "identical"),
        (np.c_[np.arange(50.0), 2 * np.arange(50.0), np.zeros(50)], "collinear"),
    ],
)
def test_degenerate_clouds_are_refused(xyz, phrase):
    with pytest.raises(InputError, match=phrase):
        fit_plane(xyz)


def test_plane_seen_edge_on_from_up_is_refused():
    xyz = grid_cloud(20, 1.0)[:, [0, 2, 1]]  # a vertical wall, normal along y
    with pytest.raises(InputError, match="edge-on"):
        fit_plane(xyz)
    assert abs(fit_plane(xyz, up=(0, 1, 0)).normal[1]) == pytest.approx(1.0)


def test_bad_arguments():
    with pytest.raises(InputError, match="method"):
        fit_plane(tilted(), method="ransac")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="up"):
        fit_plane(tilted(), up=(0, 0, 0))


def test_input_not_mutated():
    xyz = tilted(noise=0.01)
    before = xyz.copy()
    fit_plane(xyz, method="robust")
    assert np.array_equal(xyz, before)


def test_plane_dict_round_trip():
    plane = fit_plane(tilted())
    again = Plane.from_dict(plane.to_dict())
    assert np.allclose(again.normal, plane.normal) and again.rms == plane.rms


@settings(max_examples=30, deadline=None)
@given(
    axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda a: np.linalg.norm(a) > 0.1),
    angle=st.floats(0, 1.0),
    shift=st.tuples(*[st.floats(-1e5, 1e5)] * 3),
)
def test_rigid_motion_moves_the_plane_with_the_cloud(axis, angle, shift):
    xyz = tilted(side=25, noise=0.01)
    rot = rotation(np.array(axis), angle)
    up = rot @ np.array([0.0, 0.0, 1.0])
    moved = xyz @ rot.T + np.array(shift)
    p0, p1 = fit_plane(xyz), fit_plane(moved, up=up)
    assert np.allclose(p1.normal, rot @ p0.normal, atol=1e-7)
    assert np.allclose(p1.origin, rot @ p0.origin + np.array(shift), atol=1e-6)
    assert p1.rms == pytest.approx(p0.rms, rel=1e-6)


def test_default_up_follows_coherent_point_normals():
    from microtopo import PointCloud

    xyz = tilted()
    down = np.tile([0.0, 0.0, -1.0], (len(xyz), 1))
    assert fit_plane(PointCloud(xyz, normals=down)).normal[2] < 0
    rng = np.random.default_rng(0)
    random_normals = rng.standard_normal((len(xyz), 3))  # no agreement: +z is kept
    assert fit_plane(PointCloud(xyz, normals=random_normals)).normal[2] > 0
    assert fit_plane(PointCloud(xyz, normals=down), up=(0, 0, 1)).normal[2] > 0


def test_default_up_follows_the_face_winding_of_a_mesh():
    from microtopo import PointCloud

    xyz = grid_cloud(10, 1.0)[:, [0, 2, 1]]  # a vertical wall: +z would be edge-on
    idx = np.arange(100).reshape(10, 10)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[1:, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, 1:].ravel(),
    )
    faces = np.r_[np.c_[a, b, c], np.c_[b, d, c]]
    normal = np.cross(xyz[faces[0, 1]] - xyz[faces[0, 0]], xyz[faces[0, 2]] - xyz[faces[0, 0]])
    plane = fit_plane(PointCloud(xyz, faces=faces))
    assert plane.normal @ normal > 0.99 * np.linalg.norm(normal)
    flipped = fit_plane(PointCloud(xyz, faces=faces[:, ::-1]))
    assert np.allclose(flipped.normal, -plane.normal)


def test_an_outlier_that_turns_the_plane_edge_on_is_diagnosed_as_such():
    """One far z outlier tilts the least-squares plane edge-on: the message names the fix
    (--plane-method robust), not --up (issue 21), and the robust fit works."""
    g = grid_cloud(50, 0.1)
    xyz = np.r_[np.c_[g[:, :2], np.zeros(len(g))], [[2.5, 2.5, 1e5]]]
    with pytest.raises(InputError, match="plane-method robust"):
        fit_plane(xyz)
    assert abs(fit_plane(xyz, method="robust").normal[2]) == pytest.approx(1.0)
    edge_on = np.c_[np.zeros(len(g)), g[:, 0], g[:, 1]]  # really seen edge-on: --up
    with pytest.raises(InputError, match="pass --up"):
        fit_plane(edge_on)


def test_a_small_cloud_far_from_the_origin_is_told_to_subtract_an_offset():
    g = grid_cloud(50, 0.1)
    with pytest.raises(InputError, match="subtract an offset"):
        fit_plane(np.c_[g[:, :2], np.zeros(len(g))] + 1e15)
