"""Quasi-planar patches: partition, orientation, per-patch maps, mosaic and back-projection."""

from __future__ import annotations

import json

import numpy as np
import pytest

import microtopo
from microtopo import InputError, PointCloud
from microtopo.cli import main
from microtopo.geometry import orient_patches, patch_planes, split_patches
from microtopo.geometry._patches import _spread_deg
from microtopo.io.tiff import read_tiff
from microtopo.topography import extract_patches
from tests.conftest import rotation
from tests.geometry.test_curved import R, relief

SPACING = 0.4


def half_column(seed=0, length=40.0):
    """Half a column (180 degrees) of radius R with the known relief: (xyz, u, v)."""
    rng = np.random.default_rng(seed)
    nu, nv = int(np.pi * R / SPACING), int(length / SPACING)
    ij = np.mgrid[0:nu, 0:nv].reshape(2, -1).T + rng.uniform(-0.3, 0.3, (nu * nv, 2))
    u = ij[:, 0] * SPACING - np.pi * R / 2
    v = ij[:, 1] * SPACING - length / 2
    r = R + relief(u, v)
    theta = u / R
    return np.c_[v, r * np.sin(theta), r * np.cos(theta)], u, v


def sphere(n=40_000, radius=30.0, seed=0):
    """Points all over a sphere (a boulder seen from every side)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return radius * d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def column():
    return half_column()


def test_patches_partition_the_points_and_respect_the_bound(column):
    xyz, _, _ = column
    parts = split_patches(xyz, max_normal_spread_deg=15.0, min_points=1000)
    assert len(parts) >= 6  # 180 degrees in pieces of at most 30
    everything = np.concatenate(parts)
    assert len(everything) == len(xyz)
    assert np.array_equal(np.sort(everything), np.arange(len(xyz)))  # each point once
    for idx in parts:
        assert np.all(np.diff(idx) > 0)
        centre = xyz[idx].mean(axis=0)
        evecs = np.linalg.eigh(np.cov((xyz[idx] - centre).T))[1]
        assert _spread_deg(xyz[idx], centre, evecs) <= 15.0 or len(idx) < 2000
    # deterministic
    again = split_patches(xyz, max_normal_spread_deg=15.0, min_points=1000)
    assert all(np.array_equal(a, b) for a, b in zip(parts, again, strict=True))


def test_split_by_rms_and_minimum_size():
    xyz, _, _ = half_column(length=20.0)
    parts = split_patches(xyz, max_rms=0.5, max_normal_spread_deg=None, min_points=500)
    assert all(
        np.sqrt(np.linalg.eigvalsh(np.cov(xyz[p].T))[0]) <= 0.5 or len(p) < 1000 for p in parts
    )
    assert len(split_patches(xyz, min_points=len(xyz))) == 1
    with pytest.raises(InputError, match="max_rms or max_normal_spread_deg"):
        split_patches(xyz, max_rms=None, max_normal_spread_deg=None)


def test_patch_normals_are_consistently_outward_on_a_closed_boulder():
    xyz = sphere()
    rot = rotation(np.array([0.2, 0.7, -0.4]), 1.1)
    moved = xyz @ rot.T + [300.0, 20.0, -7.0]
    parts = split_patches(moved, min_points=1000)
    normals = orient_patches(moved, parts)
    centre = moved.mean(axis=0)
    for n, idx in zip(normals, parts, strict=True):
        assert n @ (moved[idx].mean(axis=0) - centre) > 0
    # a bowl (the inside of the sphere, seen from above): every patch faces up, inward
    bowl = xyz[xyz[:, 2] < -5]
    parts = split_patches(bowl, min_points=800)
    normals = orient_patches(bowl, parts, up=[0, 0, 1.0])
    assert all(n @ (-bowl[idx].mean(axis=0)) > 0 for n, idx in zip(normals, parts, strict=True))
    # a column standing along up (every patch edge-on): away from the axis
    column, _, _ = half_column(length=30.0)
    standing = column[:, [1, 2, 0]]  # axis along z
    parts = split_patches(standing, min_points=1000)
    normals = orient_patches(standing, parts, up=[0, 0, 1.0])
    for n, idx in zip(normals, parts, strict=True):
        radial = standing[idx].mean(axis=0) * [1, 1, 0]
        assert n @ radial > 0
    # point normals, when given, decide
    inward = PointCloud(xyz, normals=-xyz)
    parts = split_patches(inward, min_points=2000)
    normals = orient_patches(inward, parts)
    assert all(n @ xyz[idx].mean(axis=0) < 0 for n, idx in zip(normals, parts, strict=True))
    assert len(patch_planes(inward, parts)) == len(parts)


def test_patch_maps_cover_every_point_and_recover_the_relief(column):
    xyz, u, v = column
    pm = extract_patches(xyz, min_points=1500, resolution=SPACING, sigma=2.0)
    assert pm.n_patches >= 4
    vals = pm.at_points()
    assert all(a.shape == (len(xyz),) for a in vals.values())
    finite = np.isfinite(vals["topography"])
    assert finite.all()
    ids = pm.patch_of_point()
    assert np.array_equal(np.sort(np.unique(ids)), np.arange(pm.n_patches))
    # far from patch borders the relief is recovered (a plane for the half column cannot)
    truth = -relief(u, v)
    t = vals["topography"]
    inside = np.ones(len(xyz), dtype=bool)
    for p, idx in enumerate(pm.indices):  # 6 mm (3 sigma) inside every patch
        a, b, _ = pm.patches[p].plane.project(xyz[idx])
        core = (np.abs(a - a.mean()) < np.ptp(a) / 2 - 6) & (
            np.abs(b - b.mean()) < np.ptp(b) / 2 - 6
        )
        inside[idx[~core]] = False
    assert inside.sum() > 0.1 * len(xyz)
    err = np.sqrt(np.mean((t[inside] - truth[inside]) ** 2))
    top = microtopo.Plane(xyz.mean(axis=0), [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0])
    one = microtopo.extract(xyz, plane=top, resolution=SPACING, sigma=2.0)
    t1 = one.at_points()["topography"]
    ok = inside & np.isfinite(t1)
    err_plane = np.sqrt(np.mean((t1[ok] - truth[ok]) ** 2))
    # measured: 16 patches 0.051 mm (mostly the curvature bias k sigma^2 / 2 = 0.04 mm of a
    # plane under a Gaussian), one plane 1.6 mm, a cylinder support 0.016 mm
    assert err < 0.07 and err < 0.1 * err_plane
    # the per-patch maps are views of the mosaic, at the patch's place
    for p, maps in enumerate(pm.patches):
        r0, c0 = pm.layout.offsets[p]
        rows, cols = maps.grid.shape
        win = pm.mosaic.topography[r0 : r0 + rows, c0 : c0 + cols]
        assert np.shares_memory(maps.topography, pm.mosaic.topography)
        assert np.array_equal(win, maps.topography, equal_nan=True)
        assert np.all(pm.layout.patch_id[r0 : r0 + rows, c0 : c0 + cols] == p)


def test_mosaic_pixels_back_project_to_their_points(column):
    xyz, _, _ = column
    pm = extract_patches(xyz, min_points=1500, resolution=SPACING, sigma=2.0)
    r = pm.mosaic.raster
    row, col = np.divmod(r.pixel_of_point, r.grid.cols)
    back = r.pixel_to_world(row, col, r.depth[row, col])
    # a point is within a pixel (and the relief of its pixel's mean) of its pixel centre
    assert np.linalg.norm(back - xyz, axis=1).max() < SPACING + 0.5
    gap = r.pixel_to_world(*np.nonzero(pm.layout.patch_id < 0))
    assert np.isnan(gap).all()
    area, _ = r.distortion()
    assert (
        np.all(area[pm.layout.patch_id >= 0] == 1) and np.isnan(area[pm.layout.patch_id < 0]).all()
    )
    meta = pm.metadata()
    assert meta["support"]["kind"] == "patches"
    assert len(meta["support"]["patches"]) == pm.n_patches
    assert meta["patches"]["max_normal_spread_deg"] == 15.0


def test_given_patches_must_partition_and_quadric_patches_work(column):
    xyz, _, _ = column
    half = np.arange(len(xyz)) < len(xyz) // 2
    with pytest.raises(InputError, match="partition"):
        extract_patches(xyz, patches=[np.flatnonzero(half)], resolution=SPACING, sigma=2.0)
    pm = extract_patches(
        xyz,
        patches=[np.flatnonzero(half), np.flatnonzero(~half)],
        support="quadric",
        resolution=SPACING,
        sigma=2.0,
    )
    assert [s.kind for s in pm.layout.supports] == ["quadric", "quadric"]
    assert pm.split == {"method": "given"}
    assert np.isfinite(pm.at_points()["valleys"]).mean() > 0.99


def test_cli_patches_writes_the_mosaic_and_per_point_patches(column, tmp_path):
    xyz, _, _ = column
    src = tmp_path / "column.ply"
    microtopo.write_points(src, PointCloud(xyz[::2], units="mm"))
    out = tmp_path / "out"
    assert (
        main(
            [
                "extract",
                str(src),
                "-o",
                str(out),
                "--patches",
                "auto",
                "--sigma",
                "2",
                "--points",
                "-q",
            ]
        )
        == 0
    )
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["support"]["kind"] == "patches" and meta["patches"]["n_patches"] >= 2
    pid, _ = read_tiff(out / "patch_id.tif")
    topo, _ = read_tiff(out / "topography.tif")
    assert pid.shape == topo.shape and pid.max() == meta["patches"]["n_patches"] - 1
    pts = microtopo.read_points(out / "points.ply")
    assert set(np.unique(pts.fields["patch"])) == set(range(meta["patches"]["n_patches"]))
    assert np.isfinite(pts.fields["topography"]).all()
