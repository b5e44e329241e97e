import numpy as np
import pytest

import microtopo
from microtopo import InputError, PointCloud, extract
from microtopo.topography import gaussian
from tests.conftest import grid_cloud, rotation

SPACING = 0.1
SIGMA = 1.0  # 10 px


def sinusoid(x, y):
    return 0.02 * np.sin(2 * np.pi * x / 1.6) * np.cos(2 * np.pi * y / 2.2)


def shaped(x, y):
    """Tilted plane + parabolic bend + sinusoidal micro-relief.

    (Much steeper bends add sub-pixel aliasing: a pixel's points sit off its centre.)
    """
    return 0.2 * x - 0.1 * y + 0.003 * (x - 10) ** 2 + sinusoid(x, y)


def test_topography_recovers_the_sinusoid_on_a_bent_tilted_plane():
    xyz = grid_cloud(200, SPACING, shaped, jitter=0.2)
    maps = extract(xyz, resolution=SPACING, sigma=SIGMA)
    t = maps.at_points()["topography"]
    truth = -sinusoid(xyz[:, 0], xyz[:, 1])  # depth is minus height
    margin, size = 3 * SIGMA, 200 * SPACING  # 3 sigma away from the scan's borders
    inside = np.all((xyz[:, :2] > margin) & (xyz[:, :2] < size - margin), axis=1)
    assert np.corrcoef(t[inside], truth[inside])[0, 1] >= 0.99


def pit(x, y, depth=0.3, r=0.6):
    return -depth * np.exp(-((x - 6) ** 2 + (y - 6) ** 2) / (2 * (r / 2) ** 2))


def test_a_single_pit_is_a_valley():
    xyz = grid_cloud(120, SPACING, pit)
    maps = extract(xyz, resolution=SPACING, sigma=SIGMA)
    r, c = np.unravel_index(np.nanargmax(maps.depth), maps.grid.shape)
    assert maps.topography[r, c] > 0.2
    assert maps.valleys[r, c] == pytest.approx(np.nanmax(maps.valleys), abs=0.05)
    far = np.hypot(xyz[:, 0] - 6, xyz[:, 1] - 6) > 3
    # log scale: e^3 = 20x weaker far away
    assert np.nanmax(maps.at_points(["valleys"])["valleys"][far]) < maps.valleys[r, c] - 3
    assert maps.peaks[r, c] < maps.valleys[r, c] - 0.5  # the valley dominates at the pit
    assert np.all(maps.valleys_raw[np.isfinite(maps.valleys_raw)] >= 0)
    assert np.all(maps.peaks_raw[np.isfinite(maps.peaks_raw)] >= 0)


def test_a_bump_is_a_peak():
    xyz = grid_cloud(120, SPACING, lambda x, y: -pit(x, y))
    maps = extract(xyz, resolution=SPACING, sigma=SIGMA)
    r, c = np.unravel_index(np.nanargmin(maps.depth), maps.grid.shape)
    assert maps.topography[r, c] < -0.2
    assert maps.peaks[r, c] == pytest.approx(np.nanmax(maps.peaks), abs=0.05)


def test_the_enhanced_maps_are_the_log_of_the_smoothed_parts():
    xyz = grid_cloud(150, SPACING, shaped, jitter=0.2)
    xyz = xyz[np.hypot(xyz[:, 0] - 7, xyz[:, 1] - 7) > 1.5]  # a hole: NaN must stay NaN
    maps = extract(xyz, resolution=SPACING, sigma=SIGMA, log_floor=0.004)
    for smoothed, logged in (
        (maps.valleys_smoothed, maps.valleys),
        (maps.peaks_smoothed, maps.peaks),
    ):
        assert np.array_equal(np.isnan(smoothed), np.isnan(logged)) and np.isnan(logged).any()
        ok = np.isfinite(smoothed)
        ref = np.log(np.maximum(smoothed[ok].astype(np.float64), np.float32(maps.log_floor)))
        # the fast log is within one float32 step of np.log (|values| < 16: 9.5e-7)
        assert np.abs(logged[ok] - ref).max() <= 9.6e-7
        # below the floor the log is the floor's
        low = ok & (smoothed <= maps.log_floor)
        assert low.any() and np.allclose(logged[low], np.log(maps.log_floor), atol=1e-6)
    # and the smoothed parts are G*Tv / G*M, G*Tp / G*M (Tv = max(T, 0), Tp = max(-T, 0))
    cov = maps.coverage.astype(np.float64)
    tv = np.nan_to_num(np.maximum(maps.topography.astype(np.float64), 0.0))
    g = gaussian(tv, maps.sigma_px)
    ok = np.isfinite(maps.valleys_smoothed)
    assert np.allclose(maps.valleys_smoothed[ok], (g / cov)[ok], rtol=1e-5, atol=1e-9)


def test_rigid_motion_leaves_the_maps_unchanged():
    xyz = grid_cloud(120, SPACING, lambda x, y: pit(x, y) + sinusoid(x, y))
    rot = rotation(np.array([0.3, -0.5, 0.2]), 0.7)
    moved = xyz @ rot.T + np.array([120.0, -40.0, 15.0])
    a = extract(xyz, resolution=SPACING, sigma=SIGMA)
    b = extract(moved, resolution=SPACING, sigma=SIGMA, up=rot @ [0, 0, 1.0])
    pa, pb = a.at_points(), b.at_points()
    # per point: each point reads its pixel; pixel phases differ, so compare smoothly varying maps
    for name in ("valleys", "peaks"):
        ok = np.isfinite(pa[name]) & np.isfinite(pb[name])
        assert np.corrcoef(pa[name][ok], pb[name][ok])[0, 1] > 0.995
    ok = np.isfinite(pa["topography"]) & np.isfinite(pb["topography"])
    assert np.abs(pa["topography"][ok] - pb["topography"][ok]).max() < 0.02


def test_holes_in_a_flat_plane_leave_no_relief_at_their_edges():
    xyz = grid_cloud(150, SPACING)
    holes = ((xyz[:, 0] - 5) ** 2 + (xyz[:, 1] - 7) ** 2 < 1.5**2) | (
        (np.abs(xyz[:, 0] - 11) < 1) & (np.abs(xyz[:, 1] - 4) < 2)
    )
    xyz = xyz[~holes] + np.array([0, 0, 2.0])
    maps = extract(xyz, resolution=SPACING, sigma=SIGMA)
    finite = np.isfinite(maps.topography)
    assert np.abs(maps.topography[finite]).max() < 1e-9
    assert np.isnan(maps.depth).sum() > 500  # the holes are there, as NaN


def test_a_huge_offset_changes_nothing():
    xyz = grid_cloud(100, SPACING, lambda x, y: pit(x, y) + sinusoid(x, y), jitter=0.2)
    a = extract(xyz, resolution=SPACING, sigma=SIGMA)
    b = extract(xyz + 1e6, resolution=SPACING, sigma=SIGMA)
    assert a.grid.shape == b.grid.shape
    assert np.allclose(a.topography, b.topography, atol=1e-7, equal_nan=True)
    assert np.allclose(a.valleys, b.valleys, atol=1e-5, equal_nan=True)


def test_window_and_sigma_are_equivalent_and_default_is_the_papers_w():
    xyz = grid_cloud(80, SPACING, pit)
    by_w = extract(xyz, resolution=SPACING, window=30)
    by_sigma = extract(xyz, resolution=SPACING, sigma=30 / 6 * SPACING)
    assert np.allclose(by_w.topography, by_sigma.topography, equal_nan=True)
    default = extract(xyz, resolution=SPACING)
    assert default.window_px == pytest.approx(62.0)
    assert default.sigma == pytest.approx(62 / 6 * SPACING)


@pytest.mark.parametrize("how", [None, "mean", "nn"])
def test_resolution_estimates(how):
    xyz = grid_cloud(120, SPACING, pit, jitter=0.3)
    maps = extract(xyz, resolution=how, sigma=0.5)
    expected = 0.1 if how in (None, "mean") else 0.075
    assert maps.resolution == pytest.approx(expected, rel=0.08)
    assert maps.metadata()["resolution_source"].startswith("estimated")
    assert extract(xyz, resolution=0.1, sigma=0.5).metadata()["resolution_source"] == "given"


def test_metadata_and_at_points():
    cloud = PointCloud(grid_cloud(50, SPACING, pit), units="mm", meta={"source": "x.ply"})
    maps = extract(cloud, resolution=SPACING, sigma=0.5)
    meta = maps.metadata()
    for key in (
        "microtopo_version",
        "input",
        "n_points",
        "plane",
        "resolution",
        "sigma",
        "window_px",
        "grid",
        "units",
        "aggregate",
        "log_floor",
        "timings",
    ):
        assert key in meta
    assert meta["units"] == "mm" and meta["n_points"] == 2500 and meta["input"] == "x.ply"
    assert meta["log_floor"] == pytest.approx(1e-3 * SPACING)
    per_point = maps.at_points(["depth", "topography"])
    assert per_point["depth"].shape == (2500,)
    assert np.allclose(per_point["depth"], -maps.plane.project(cloud.xyz)[2], atol=1e-12)


def test_small_holes_get_smoothed_values_large_ones_stay_empty():
    xyz = grid_cloud(150, SPACING)
    rng = np.random.default_rng(0)
    keep = rng.random(len(xyz)) > 0.3  # 30 % of the pixels empty, scattered
    keep &= ~((xyz[:, 0] - 7) ** 2 + (xyz[:, 1] - 7) ** 2 < 3**2)  # one large hole
    maps = extract(xyz[keep], resolution=SPACING, sigma=0.5)
    empty = maps.count == 0
    scattered = np.zeros_like(empty)
    scattered[10:25, 10:140] = empty[10:25, 10:140]  # 2 sigma from the borders and the hole
    assert scattered.sum() > 400
    assert np.isfinite(maps.valleys[scattered]).all()
    assert np.isnan(maps.topography[empty]).all()
    assert np.isnan(maps.valleys[70, 70])


def test_input_not_mutated():
    xyz = grid_cloud(40, SPACING, pit)
    before = xyz.copy()
    extract(xyz, resolution=SPACING, sigma=0.5)
    assert np.array_equal(xyz, before)


@pytest.mark.parametrize(
    ("kwargs", "phrase"),
    [
        ({"sigma": 0.001}, "half a pixel"),
        ({"sigma": 1e6}, "smoothed surface would be a plane"),
        ({"sigma": -1.0}, "sigma"),
        ({"window": 0.0}, "window"),
        ({"sigma": 1.0, "window": 6.0}, "not both"),
        ({"resolution": -0.1}, "resolution"),
        ({"resolution": "median"}, "resolution"),
        ({"log_floor": 0.0}, "log_floor"),
        ({"min_coverage": 2.0}, "min_coverage"),
    ],
)
def test_bad_parameters(kwargs, phrase):
    kwargs.setdefault("resolution", SPACING)
    with pytest.raises(InputError, match=phrase):
        extract(grid_cloud(30, SPACING, pit), **kwargs)


@pytest.mark.parametrize(
    ("xyz", "phrase"),
    [
        (np.zeros((0, 3)), "empty"),
        (np.zeros((2, 3)), "at least 3"),
        (np.array([[0, 0, 0], [np.nan, 0, 0], [1, 1, 0.0]]), "NaN"),
        (np.array([[0, 0, 0], [np.inf, 0, 0], [1, 1, 0.0]]), "infinite"),
        (np.ones((10, 3)), "identical"),
        (np.c_[np.arange(10.0), np.arange(10.0), np.zeros(10)], "collinear"),
    ],
)
def test_bad_clouds(xyz, phrase):
    with pytest.raises(InputError, match=phrase):
        extract(xyz)


def test_lazy_public_api():
    assert microtopo.extract is extract
    assert "extract" in dir(microtopo)
    with pytest.raises(AttributeError):
        microtopo.no_such_thing  # noqa: B018
