"""Curved supports: cylinder and quadric fits, unrolling, distortion, back-projection."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

import microtopo
from microtopo import InputError, PointCloud
from microtopo.cli import main
from microtopo.geometry import (
    Cylinder,
    Quadric,
    distortion_bound,
    fit_cylinder,
    fit_quadric,
    support_from_dict,
    unroll,
)
from tests.conftest import rotation

R = 50.0  # mm
SPACING = 0.25
SIGMA = 2.0


def relief(u, v):
    """The known micro-relief (mm, out of the surface) in arc-length coordinates."""
    waves = 0.15 * np.sin(2 * np.pi * u / 4.0) * np.cos(2 * np.pi * v / 5.0)
    groove = -0.3 * np.exp(-((v - 0.3 * u - 5) ** 2) / (2 * 0.4**2))
    return waves + groove


def cylinder_scan(arc_deg=120.0, length=60.0, seed=1):
    """A partial cylinder of radius R carrying ``relief``: (xyz, u, v) (jittered grid)."""
    rng = np.random.default_rng(seed)
    arc = np.radians(arc_deg)
    nu, nv = int(R * arc / SPACING), int(length / SPACING)
    ij = np.mgrid[0:nu, 0:nv].reshape(2, -1).T + rng.uniform(-0.3, 0.3, (nu * nv, 2))
    u = ij[:, 0] * SPACING - R * arc / 2
    v = ij[:, 1] * SPACING - length / 2
    r = R + relief(u, v) + rng.normal(0, 0.005, len(u))
    theta = u / R
    xyz = np.c_[v, r * np.sin(theta), r * np.cos(theta) - 30.0]
    return xyz, u, v


def topography_error(maps, u, v, margin=8.0):
    """RMS error of the per-point topography against -relief, 8 mm inside the borders."""
    t = maps.at_points()["topography"]
    inside = (np.abs(u) < np.abs(u).max() - margin) & (np.abs(v) < np.abs(v).max() - margin)
    ok = inside & np.isfinite(t)
    assert ok.sum() > 0.4 * len(u)
    return float(np.sqrt(np.mean((t[ok] + relief(u[ok], v[ok])) ** 2)))


@pytest.fixture(scope="module")
def scan():
    return cylinder_scan()


def test_cylinder_support_recovers_the_relief_far_better_than_one_plane(scan):
    xyz, u, v = scan
    plane = microtopo.extract(xyz, sigma=SIGMA, resolution=SPACING)
    cyl = microtopo.extract(xyz, support="cylinder", sigma=SIGMA, resolution=SPACING)
    # the best the method can do: the same relief and sampling on a flat plane
    flat_xyz = np.c_[u, v, relief(u, v)]
    flat = microtopo.extract(flat_xyz, sigma=SIGMA, resolution=SPACING)
    e_plane, e_cyl, e_flat = (topography_error(m, u, v) for m in (plane, cyl, flat))
    # measured: plane 0.090 mm, cylinder 0.0185 mm, flat 0.0172 mm (relief +-0.15, -0.3 mm)
    assert e_cyl < 0.3 * e_plane
    assert e_cyl < 1.2 * e_flat
    assert cyl.raster.support.kind == "cylinder"
    assert cyl.metadata()["support"]["radius"] == pytest.approx(R, abs=0.02)
    d = cyl.metadata()["distortion"]
    assert d["area_scale"]["max"] == d["length_scale"]["max"] == 1.0


def test_cylinder_unrolling_is_arc_length_by_axial_length(scan):
    xyz, u, v = scan
    cyl = fit_cylinder(xyz)
    assert cyl.radius == pytest.approx(R, abs=0.02)
    assert abs(cyl.axis @ [1.0, 0.0, 0.0]) == pytest.approx(1.0, abs=1e-5)
    assert cyl.convex
    assert cyl.arc_degrees == pytest.approx(120.0, abs=1.0)
    pu, pv, ph = cyl.project(xyz)
    # the map coordinates are the arc length and the axial coordinate, up to a shift/sign
    du, dv = pu - np.sign(pu @ u) * u, pv - np.sign(pv @ v) * v
    assert np.ptp(du) < 0.05 and np.ptp(dv) < 0.05
    assert np.std(ph - relief(u, v)) < 0.01  # h is the relief (outward positive) + noise
    back = cyl.to_world(pu, pv, ph)
    assert np.abs(back - xyz).max() < 1e-9


@pytest.mark.parametrize("arc_deg", [60.0, 180.0, 360.0])
def test_fit_cylinder_in_any_pose_and_arc(arc_deg):
    xyz, _, _ = cylinder_scan(arc_deg=arc_deg, length=40.0, seed=3)
    rot = rotation(np.array([0.3, 1.0, 0.2]), 0.9)
    moved = xyz @ rot.T + np.array([1e3, -250.0, 40.0])
    cyl = fit_cylinder(moved, up=rot @ [0, 0, 1.0])
    assert cyl.radius == pytest.approx(R, abs=0.03)
    assert abs(cyl.axis @ (rot @ [1.0, 0, 0])) == pytest.approx(1.0, abs=1e-5)
    assert cyl.convex
    assert 0.07 < cyl.rms < 0.12  # the relief's RMS


def test_concave_cylinder_points_h_toward_the_axis():
    xyz, u, v = cylinder_scan(arc_deg=90.0, length=30.0)
    inside = xyz * [1, 1, -1]  # mirrored: the inside of a vault seen from below
    cyl = fit_cylinder(inside, up=[0, 0, 1.0])
    assert not cyl.convex
    _, _, h = cyl.project(inside)
    assert np.std(h + relief(u, v)) < 0.01  # positive away from the surface = up
    f = cyl.frame
    assert np.dot(np.cross(f.e1, f.e2), f.normal) == pytest.approx(1.0)
    assert f.normal @ [0, 0, 1.0] > 0.99


def test_cylinder_fit_refuses_flat_and_spherical_surfaces():
    g = np.mgrid[0:60, 0:60].reshape(2, -1).T * 0.5
    with pytest.raises(InputError, match="nearly flat"):
        fit_cylinder(np.c_[g, 0.001 * np.sin(g[:, 0])])
    xyz, _ = sphere_cap()
    with pytest.raises(InputError, match="not a cylinder"):
        fit_cylinder(xyz)


def sphere_cap(radius=R, cap=20.0, seed=2):
    """A spherical cap of ``cap`` mm radius (seen from above): (xyz, sphere centre)."""
    rng = np.random.default_rng(seed)
    n = int(2 * cap / SPACING)
    ij = (np.mgrid[0:n, 0:n].reshape(2, -1).T + rng.uniform(-0.3, 0.3, (n * n, 2))) * SPACING
    ij = ij - cap
    ij = ij[np.hypot(ij[:, 0], ij[:, 1]) < cap]
    return np.c_[ij, np.sqrt(radius**2 - (ij**2).sum(axis=1))], np.zeros(3)


def test_sphere_cap_distortion_is_reported_and_bounded_as_documented():
    xyz, _ = sphere_cap()
    maps = microtopo.extract(xyz, support="quadric", sigma=SIGMA, resolution=SPACING)
    q = maps.raster.support
    assert isinstance(q, Quadric)
    assert q.k1 == pytest.approx(q.k2, rel=1e-3) and q.k1 == pytest.approx(-1 / 48, rel=0.01)
    d = maps.metadata()["distortion"]
    # reported: lengths up to 4.3 % off, areas 0.3 % (measured 1.0427 and 0.9968)
    assert 1.03 < d["length_scale"]["max"] < 1.05
    assert 0.995 < d["area_scale"]["min"] < 0.999
    # bounded as documented: by the support's slope at the pixels with data
    rows, cols = np.nonzero(maps.count > 0)
    pu, pv = maps.grid.centre_of(rows, cols)
    length_bound, area_bound = distortion_bound(float(q.slope_deg(pu, pv).max()))
    assert d["length_scale"]["max"] <= length_bound * (1 + 1e-6)
    assert d["area_scale"]["min"] >= area_bound * (1 - 1e-6)
    assert maps.metadata()["support"]["distortion_bound"]["length_scale_max"] == pytest.approx(
        distortion_bound(q.max_slope_deg)[0]
    )
    # and true: lengths between neighbours on the sphere against their lengths on the map
    u, v, _ = q.project(xyz)
    _, nb = cKDTree(xyz).query(xyz, k=5)
    i, j = np.repeat(np.arange(len(xyz)), 4), nb[:, 1:].ravel()
    ratio = np.linalg.norm(xyz[i] - xyz[j], axis=1) / np.hypot(u[i] - u[j], v[i] - v[j])
    top = d["length_scale"]["max"]
    assert 1 / top - 0.005 < ratio.min() and ratio.max() < top + 0.005
    # an orthographic plane map of the cap stretches lengths twice as much (1/cos 23.6 deg)
    plane = microtopo.fit_plane(xyz)
    a, b, _ = plane.project(xyz)
    assert (
        np.linalg.norm(xyz[i] - xyz[j], axis=1) / np.hypot(a[i] - a[j], b[i] - b[j])
    ).max() > 1.08


def test_quadric_round_trip_and_exact_parabolic_cylinder():
    rng = np.random.default_rng(0)
    st = rng.uniform(-20, 20, (5000, 2))
    w = 0.5 + 0.1 * st[:, 0] + 0.015 * st[:, 0] ** 2  # developable: a parabolic cylinder
    rot = rotation(np.array([1.0, -0.4, 0.3]), 0.4)
    shift = np.array([5.0, 7.0, -3.0])
    xyz = np.c_[st, w] @ rot.T + shift
    base = microtopo.Plane(shift, rot[:, 0], rot[:, 1], rot[:, 2])
    q = fit_quadric(xyz, plane=base)
    assert q.rms < 1e-9
    assert (q.k1, q.k2, q.g1, q.g2) == pytest.approx((0.03, 0.0, 0.1, 0.0), abs=1e-9)
    u, v, h = q.project(xyz)
    assert np.abs(h).max() < 1e-9
    off = q.to_world(u, v, 0.2)  # 0.2 along the normal, and back
    u2, v2, h2 = q.project(off)
    assert np.abs(u2 - u).max() < 1e-9 and np.abs(v2 - v).max() < 1e-9
    assert np.abs(h2 - 0.2).max() < 1e-9
    area, length = q.distortion(u, v)
    assert np.abs(area - 1).max() < 1e-12 and np.abs(length - 1).max() < 1e-12  # isometric
    # a length along the curved direction on the surface is the same length on the map
    curve = q.to_world(np.linspace(-5.0, 15.0, 4001), np.full(4001, 3.0))
    assert np.linalg.norm(np.diff(curve, axis=0), axis=1).sum() == pytest.approx(20.0, abs=1e-5)


def test_pixels_and_points_back_project_on_curved_supports(scan):
    xyz, _, _ = scan
    for support in ("cylinder", "quadric"):
        maps = microtopo.extract(xyz, support=support, sigma=SIGMA, resolution=SPACING)
        r = maps.raster
        pix = r.pixel_of_point
        row, col = np.divmod(pix, r.grid.cols)
        # each point lies within half a pixel diagonal (on the map) of its pixel's centre
        centres = r.pixel_to_world(row, col, r.depth.ravel()[pix])
        assert np.abs(np.linalg.norm(centres - xyz, axis=1)).max() < 0.75 * SPACING + 0.35
        pu, pv, ph = r.surface.project(centres)
        cu, cv = r.grid.centre_of(row, col)
        assert np.abs(pu - cu).max() < 1e-6 and np.abs(pv - cv).max() < 1e-6
        assert np.abs(ph + r.depth.ravel()[pix]).max() < 1e-6


def test_support_metadata_round_trips_and_outputs_have_distortion_maps(scan, tmp_path):
    xyz, _, _ = scan
    ply = tmp_path / "cyl.ply"
    microtopo.write_points(ply, PointCloud(xyz[::3], units="mm"))
    out = tmp_path / "out"
    assert (
        main(
            [
                "extract",
                str(ply),
                "-o",
                str(out),
                "--support",
                "cylinder",
                "--sigma",
                "2",
                "--points",
                "-q",
            ]
        )
        == 0
    )
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["support"]["kind"] == "cylinder"
    cyl = support_from_dict(meta["support"])
    assert isinstance(cyl, Cylinder) and cyl.radius == pytest.approx(R, abs=0.05)
    for name in ("area_scale.tif", "length_scale.tif", "points.ply"):
        assert name in meta["files"] and (out / name).is_file()
    assert "georeferencing" not in meta
    q = fit_quadric(xyz[::7])
    assert support_from_dict(q.to_dict()).to_dict() == q.to_dict()


def test_mesh_faces_across_the_cut_of_a_full_turn_are_dropped():
    t = np.linspace(0, 2 * np.pi, 73)[:-1]
    x = np.linspace(0, 20, 21)
    tt, xx = np.meshgrid(t, x, indexing="ij")
    xyz = np.c_[xx.ravel(), R * np.sin(tt.ravel()), R * np.cos(tt.ravel())]
    n_t, n_x = len(t), len(x)
    faces = []
    for i in range(n_t):
        for j in range(n_x - 1):
            a, b = i * n_x + j, ((i + 1) % n_t) * n_x + j
            faces += [[a, b, b + 1], [a, b + 1, a + 1]]
    mesh = PointCloud(xyz, faces=faces)
    cyl = fit_cylinder(mesh, convex=True)
    flat = unroll(mesh, cyl)
    assert flat.n_faces == mesh.n_faces - 2 * (n_x - 1)  # one strip straddles the cut
    r = microtopo.rasterize(mesh, support=cyl, resolution=1.0)
    assert r.mesh_mode == "faces"
    # the unrolled mesh covers the whole turn but one strip: 2 pi R - 2 pi R / 72 wide
    filled = (r.count > 0).any(axis=0).sum() * 1.0
    assert filled == pytest.approx(2 * np.pi * R * 71 / 72, abs=3)


def test_support_errors_are_clear():
    xyz, _, _ = cylinder_scan(arc_deg=90, length=20)
    with pytest.raises(InputError, match="support must be one of"):
        microtopo.extract(xyz, support="sphere")
    with pytest.raises(InputError, match="do not pass a plane"):
        microtopo.extract(xyz, support="cylinder", plane=microtopo.fit_plane(xyz))
    with pytest.raises(InputError, match="edge-on"):
        fit_cylinder(xyz, up=[1.0, 0, 0])
