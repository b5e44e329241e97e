import numpy as np
import pytest

from microtopo import InputError, Plane, PointCloud, ResourceError, estimate_spacing, rasterize
from microtopo.raster import grid_for
from tests.conftest import grid_cloud

FLAT = Plane(origin=[0, 0, 0], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])


def brute_force(xyz, grid, plane, reducer):
    u, v, h = plane.project(xyz)
    row, col = grid.pixel_of(u, v)
    out = np.full(grid.shape, np.nan)
    for r, c in set(zip(row.tolist(), col.tolist(), strict=True)):
        sel = (row == r) & (col == c)
        out[r, c] = reducer(-h[sel])
    return out


@pytest.fixture
def random_cloud():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 10, (3000, 2))
    return np.c_[xy, rng.normal(0, 1, 3000)]


@pytest.mark.parametrize(
    ("aggregate", "reducer"),
    [("mean", np.mean), ("min", np.min), ("max", np.max), ("median", np.median), ("count", len)],
)
def test_aggregates_match_brute_force(random_cloud, aggregate, reducer):
    r = rasterize(random_cloud, plane=FLAT, resolution=0.7, aggregate=aggregate)
    expected = brute_force(random_cloud, r.grid, FLAT, reducer)
    assert np.allclose(r.depth, expected, equal_nan=True)
    assert int(r.count.sum()) == len(random_cloud)


def test_pixel_of_every_point_and_half_open_pixels():
    xyz = np.array([[0.0, 0.0, 0], [0.99, 0.0, 0], [1.0, 0.0, 0], [0.0, -0.5, 0], [2.5, -2.0, 1]])
    r = rasterize(xyz, plane=FLAT, resolution=1.0)
    assert (r.grid.u0, r.grid.v0) == (0.0, 0.0)
    rows, cols = np.divmod(r.pixel_of_point, r.grid.cols)
    assert cols.tolist() == [0, 0, 1, 0, 2]
    assert rows.tolist() == [0, 0, 0, 0, 2]
    u, _v = r.grid.centre_of(rows, cols)
    assert np.all(np.abs(u - xyz[:, 0]) <= 0.5 + 1e-12)


def test_grid_edges_on_multiples_of_the_resolution():
    grid = grid_for((0.33, 7.9, -2.2, 3.14), 0.5)
    assert grid.u0 == 0.0 and grid.v0 == 3.5
    assert grid.cols == 16 and grid.rows == 12


def test_depth_sign_is_minus_height():
    xyz = grid_cloud(10, 1.0, lambda x, y: np.where((x == 4) & (y == 4), -2.0, 0.0))
    r = rasterize(xyz, plane=FLAT, resolution=1.0)
    assert np.nanmax(r.depth) == pytest.approx(2.0)


def test_colour_mean_and_majority_label():
    xyz = np.array(
        [
            [0.1, -0.1, 0],
            [0.2, -0.2, 0],
            [0.3, -0.3, 0],
            [1.5, -0.5, 0],
            [2.5, -2.5, 0],
            [0.5, -2.5, 0],
        ]
    )
    rgb = np.array(
        [[0, 0, 0], [100, 50, 10], [200, 100, 20], [255, 255, 255], [1, 2, 3], [4, 5, 6]],
        dtype=np.uint8,
    )
    labels = np.array([1, 1, 0, 0, -1, 1])
    r = rasterize(PointCloud(xyz, rgb=rgb, labels=labels), plane=FLAT, resolution=1.0)
    assert r.rgb is not None and r.labels is not None
    assert r.rgb[0, 0].tolist() == [100, 50, 10]
    assert r.labels[0, 0] == 1 and r.labels[0, 1] == 0
    assert r.labels[2, 2] == -1  # only an unlabelled point fell there
    assert r.labels[1, 1] == -1  # empty


def test_majority_tie_goes_to_the_smaller_label():
    xyz = np.array([[0.1, -0.1, 0], [0.2, -0.2, 0], [2.5, -2.5, 0]])
    r = rasterize(PointCloud(xyz, labels=[1, 0, 0]), plane=FLAT, resolution=1.0)
    assert r.labels[0, 0] == 0


def test_huge_grid_refused_before_allocation():
    xyz = np.array([[0, 0, 0], [1e4, 0, 0], [0, 1e4, 0.0]])
    with pytest.raises(ResourceError, match=r"does not fit .* coarser resolution"):
        rasterize(xyz, plane=FLAT, resolution=1e-3)


@pytest.mark.parametrize("resolution", [0.0, -1.0, np.nan, np.inf])
def test_bad_resolution(resolution):
    with pytest.raises(InputError, match="resolution"):
        rasterize(grid_cloud(5, 1.0), plane=FLAT, resolution=resolution)


def test_resolution_larger_than_the_cloud():
    with pytest.raises(InputError, match="extent"):
        rasterize(grid_cloud(5, 1.0), plane=FLAT, resolution=100.0)


def test_bad_aggregate():
    with pytest.raises(InputError, match="aggregate"):
        rasterize(grid_cloud(5, 1.0), aggregate="mode")  # type: ignore[arg-type]


def test_spacing_of_a_regular_grid():
    xyz = grid_cloud(40, 0.25)
    assert estimate_spacing(xyz, method="nn") == pytest.approx(0.25)
    assert estimate_spacing(xyz) == pytest.approx(0.25, rel=0.05)


@pytest.mark.parametrize("jitter", [0.0, 0.25, 0.5])
def test_mean_spacing_of_irregular_grids_is_the_pitch_nn_is_smaller(jitter):
    xyz = grid_cloud(300, 0.1, jitter=jitter, seed=1)
    assert estimate_spacing(xyz) == pytest.approx(0.1, rel=0.02)
    nn = estimate_spacing(xyz, method="nn")
    assert nn <= 0.1 + 1e-12
    if jitter >= 0.25:
        assert nn < 0.085


def test_mean_spacing_of_random_points():
    rng = np.random.default_rng(0)
    xyz = np.c_[rng.uniform(0, 10, (150_000, 2)), np.zeros(150_000)]
    assert estimate_spacing(xyz) == pytest.approx(np.sqrt(100 / 150_000), rel=0.02)
    assert estimate_spacing(xyz, method="nn") == pytest.approx(
        0.47 * np.sqrt(100 / 150_000),
        rel=0.05,  # median NN of Poisson points: sqrt(ln2/pi)
    )


def test_mean_spacing_ignores_holes_and_outline():
    xyz = grid_cloud(300, 0.1, jitter=0.2)
    keep = np.hypot(xyz[:, 0] - 15, xyz[:, 1] - 15) < 14  # a disc...
    keep &= np.hypot(xyz[:, 0] - 10, xyz[:, 1] - 12) > 4  # ...with a hole
    assert estimate_spacing(xyz[keep]) == pytest.approx(0.1, rel=0.03)


def test_spacing_windowed_estimate_agrees_with_the_exact_one():
    xyz = grid_cloud(400, 0.1, jitter=0.3, seed=2)  # 160 000 points
    exact = estimate_spacing(xyz, method="nn", sample=len(xyz))
    windowed = estimate_spacing(xyz, method="nn", sample=10_000)
    assert windowed == pytest.approx(exact, rel=0.03)


def test_spacing_ignores_duplicates_and_is_deterministic():
    xyz = grid_cloud(30, 0.5)
    doubled = np.r_[xyz, xyz]
    assert estimate_spacing(doubled, method="nn") == pytest.approx(0.5)
    # twice the points on the same sites: the mean spacing is that of twice the density
    assert estimate_spacing(doubled) == pytest.approx(0.5 / np.sqrt(2), rel=0.05)
    big = grid_cloud(300, 0.1, jitter=0.4)
    for method in ("mean", "nn"):
        assert estimate_spacing(big, method=method, sample=1000) == estimate_spacing(
            big, method=method, sample=1000
        )


def test_bad_spacing_method():
    with pytest.raises(InputError, match="method"):
        estimate_spacing(grid_cloud(10, 1.0), method="median")  # type: ignore[arg-type]


def test_default_resolution_is_the_mean_spacing():
    xyz = grid_cloud(30, 0.5, jitter=0.1)
    r = rasterize(xyz)
    assert r.grid.resolution == pytest.approx(estimate_spacing(xyz))
