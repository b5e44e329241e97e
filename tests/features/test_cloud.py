"""The ``3d`` representation: dense 3D descriptors on the same blocks as the 2D features."""

from __future__ import annotations

import math

import numpy as np
import pytest

import microtopo
from microtopo import InputError, PointCloud, descriptors3d
from microtopo.features import (
    FPFH,
    PFH,
    SHOT,
    ShapeContext3D,
    block_features,
    cloud_representation,
    representation,
)
from tests.conftest import grid_cloud, rotation

RES = 0.1


@pytest.fixture(scope="module")
def scan() -> tuple[PointCloud, microtopo.TopographyMaps]:
    """A tilted, rough, labelled height field (0.1 spacing, 8 x 8) with a hole."""
    rng = np.random.default_rng(5)
    xyz = grid_cloud(80, RES, lambda x, y: 0.05 * np.sin(x * 2) * np.cos(y * 3), jitter=0.2)
    xyz[:, 2] += rng.normal(0.0, 0.005, len(xyz))
    keep = np.hypot(xyz[:, 0] - 2.0, xyz[:, 1] - 6.0) > 0.8  # a hole
    xyz = xyz[keep]
    labels = (xyz[:, 0] > 4.0).astype(np.int32)
    moved = xyz @ rotation(np.array([1.0, 0.5, 0.0]), 0.4).T + [100.0, 50.0, 20.0]
    cloud = PointCloud(moved, labels=labels)
    return cloud, microtopo.extract(cloud, resolution=RES, sigma=0.6)


def test_representation_in_support_coordinates(scan) -> None:
    cloud, maps = scan
    rep = cloud_representation(cloud, maps)
    assert rep.name == "3d" and len(rep) == len(cloud) and rep.grid == maps.grid
    assert np.all(np.diff(rep.pixel) >= 0)  # raster order
    u, v, h = maps.plane.project(cloud.xyz)
    order = np.argsort(maps.raster.pixel_of_point, kind="stable")
    np.testing.assert_allclose(rep.points, np.c_[u, v, h][order])
    assert np.array_equal(rep.data, maps.count > 0)
    with pytest.raises(InputError, match="points"):
        cloud_representation(cloud.xyz[:-1], maps)
    with pytest.raises(InputError, match="cloud_representation"):
        representation(maps, "3d")


def test_same_blocks_as_the_maps(scan) -> None:
    cloud, maps = scan
    rep = cloud_representation(cloud, maps)
    two_d = block_features(maps, representation="etm", feature="ghs", block=1.0)
    three_d = block_features(rep, feature="fpfh+shot", block=1.0)
    assert three_d.n_blocks == two_d.n_blocks
    assert np.array_equal(three_d.origins_px, two_d.origins_px)
    assert np.array_equal(three_d.labels, two_d.labels)
    np.testing.assert_array_equal(three_d.centres, two_d.centres)
    assert three_d.X.shape == (len(two_d), 33 + 352)
    assert three_d.feature_names[0] == "cloud:fpfh[f1,0]"
    assert three_d.feature_names[-1] == "cloud:shot[31,10]"
    assert three_d.representation == "3d" and three_d.feature == "fpfh+shot"


def test_centre_pooling_describes_the_nearest_point(scan) -> None:
    """Defaults: radius sqrt(50/pi) px, normal radius sqrt(20/50) of it; the descriptor is
    that of the point nearest (in u, v) to the block centre."""
    cloud, maps = scan
    rep = cloud_representation(cloud, maps)
    bf = block_features(rep, feature="pfh", block=1.0)
    info = bf.params["descriptors3d"]["pfh"]
    r = math.sqrt(50 / math.pi) * RES
    assert info["radius"] == pytest.approx(r) and info["radius_px"] == pytest.approx(r / RES)
    assert info["normal_radius"] == pytest.approx(math.sqrt(0.4) * r)
    assert info["expected_neighbours"] == pytest.approx(50.0)
    assert 30 < info["mean_neighbours"] < 60 and info["described_points"] == len(bf)
    d2 = ((rep.points[:, None, :2] - bf.centres[None, :, :]) ** 2).sum(axis=2)
    nearest = np.argmin(d2, axis=0)
    normals = descriptors3d.estimate_normals(rep.points, radius=info["normal_radius"])
    expected = descriptors3d.pfh(rep.points, normals, radius=r, indices=nearest)
    np.testing.assert_allclose(bf.X, expected, atol=1e-12)


def test_mean_pooling_over_the_block_points(scan) -> None:
    cloud, maps = scan
    rep = cloud_representation(cloud, maps)
    feat = FPFH(radius=0.3, normal_radius=0.2, pooling="mean")
    bf = block_features(rep, feature=feat, block=1.0)
    normals = descriptors3d.estimate_normals(rep.points, radius=0.2)
    every = descriptors3d.fpfh(rep.points, normals, radius=0.3)
    row, col = np.divmod(rep.pixel, maps.grid.cols)
    for i in range(0, len(bf), 5):
        r0, c0 = bf.origins_px[i]
        b = bf.block_px[i]
        inside = (row >= r0) & (row < r0 + b) & (col >= c0) & (col < c0 + b)
        np.testing.assert_allclose(bf.X[i], every[inside].mean(axis=0), atol=1e-9)
    assert bf.params["descriptors3d"]["fpfh"]["described_points"] < len(rep)
    # overlapping blocks: every point counts in each block that covers it
    half = block_features(rep, feature=feat, block=1.0, stride=0.5)
    assert len(half) > 3 * len(bf)
    same = np.flatnonzero((half.origins_px % 10 == 0).all(axis=1))
    assert np.allclose(half.X[same], bf.X, atol=1e-9)


def test_all_descriptors_and_the_3dsc_reference(scan) -> None:
    cloud, maps = scan
    rep = cloud_representation(cloud, maps)
    bf = block_features(rep, feature=[PFH(), SHOT(), ShapeContext3D(min_radius=0.03)], block=1.0)
    assert bf.X.shape[1] == 125 + 352 + 1980 and np.isfinite(bf.X).all()
    assert bf.params["features"]["3dsc"]["min_radius"] == 0.03
    # the azimuth origin is the support's e1 (+u): the points rotated by 90 degrees about
    # the normal (u -> v) give descriptors shifted by 3 azimuth bins
    sc = ShapeContext3D(radius=0.3, normal_radius=0.2)
    q = rep.nearest(np.array([[5.0, 4.0]]))
    normals = descriptors3d.estimate_normals(rep.points, radius=0.2)
    ours = descriptors3d.shape_context(rep.points, normals, radius=0.3, indices=q)
    turn = rotation(np.array([0.0, 0.0, 1.0]), -np.pi / 2)
    shifted = descriptors3d.shape_context(
        rep.points @ turn.T, normals @ turn.T, radius=0.3, indices=q
    )
    np.testing.assert_allclose(np.roll(shifted.reshape(12, 165), 3, axis=0), ours.reshape(12, 165))
    assert sc.radii(RES) == (0.3, 0.2)


def test_refusals(scan) -> None:
    cloud, maps = scan
    rep = cloud_representation(cloud, maps)
    with pytest.raises(InputError, match="describes 2D maps"):
        block_features(rep, feature="lbp", block=1.0)
    with pytest.raises(InputError, match="representation '3d'"):
        block_features(maps, representation="etm", feature="fpfh", block=1.0)
    with pytest.raises(InputError, match="leave representation out"):
        block_features(rep, representation="etm", feature="fpfh", block=1.0)
    with pytest.raises(InputError, match="smaller than radius"):
        FPFH(radius=0.2, normal_radius=0.3)
    with pytest.raises(InputError, match="smaller than radius"):
        block_features(rep, feature=FPFH(normal_radius=1.0), block=1.0)
    with pytest.raises(InputError, match="pooling"):
        FPFH(pooling="max")


def test_features_command_on_the_points(scan, tmp_path, capsys) -> None:
    from microtopo.cli import main
    from microtopo.io import write_points

    cloud, _ = scan
    ply = write_points(tmp_path / "scan.ply", cloud)
    out = tmp_path / "f.npz"
    argv = ["features", str(ply), "-o", str(out), "--representation", "3d", "--block", "1.0"]
    assert main([*argv, "--feature", "fpfh", "-q"]) == 0
    with np.load(out) as z:
        assert z["X"].shape[1] == 33
    maps_dir = tmp_path / "maps"
    assert main(["extract", str(ply), "-o", str(maps_dir), "-q"]) == 0
    assert (
        main(["features", str(maps_dir), "-o", str(tmp_path / "g.npz"), "--representation", "3d"])
        == 2
    )
    assert "give the point cloud" in capsys.readouterr().err
