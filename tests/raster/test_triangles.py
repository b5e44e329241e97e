"""Triangle rasterization (mesh_mode="faces"): z-buffer, barycentric depth, coverage."""

from __future__ import annotations

import numpy as np
import pytest

from microtopo import InputError, Plane, PointCloud, extract, rasterize
from microtopo.raster import _kernels
from microtopo.raster._rasterize import _barycentric
from tests.conftest import REAL_DATA, rotation

FLAT = Plane(origin=[0, 0, 0], e1=[1, 0, 0], e2=[0, 1, 0], normal=[0, 0, 1])
REAL = REAL_DATA


def grid_mesh(n: int, spacing: float = 1.0, height=None) -> PointCloud:  # type: ignore[no-untyped-def]
    ij = np.mgrid[0:n, 0:n].reshape(2, -1).T * spacing
    z = np.zeros(len(ij)) if height is None else height(ij[:, 0], ij[:, 1])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    return PointCloud(np.c_[ij, z], faces=tris)


def test_planar_mesh_gives_the_exact_plane_without_holes() -> None:
    mesh = grid_mesh(11, height=lambda x, y: 0.3 * x - 0.2 * y + 1.0)
    r = rasterize(mesh, plane=FLAT, resolution=0.13)
    u, v = r.grid.centre_of(*np.divmod(np.arange(r.grid.size), r.grid.cols))
    inside = (u > 0) & (u < 10) & (v > 0) & (v < 10)
    depth = r.depth.ravel()
    assert np.isfinite(depth[inside]).all()
    np.testing.assert_allclose(depth[inside], -(0.3 * u - 0.2 * v + 1.0)[inside], atol=1e-12)
    assert (r.count.ravel()[inside] == 1).all()  # no centre counted twice, none missed
    assert r.mesh_mode == "faces" and r.aggregate == "nearest"
    assert np.isnan(depth[~(r.count.ravel() > 0)]).all()


def test_centres_on_shared_edges_and_vertices_count_once() -> None:
    # resolution 0.5 with edges on integer coordinates: centres at .25/.75 hit diagonals
    mesh = grid_mesh(5)
    for res in (0.5, 1.0, 0.25):
        r = rasterize(mesh, plane=FLAT, resolution=res)
        u, v = r.grid.centre_of(*np.divmod(np.arange(r.grid.size), r.grid.cols))
        interior = (u > 0) & (u < 4) & (v > 0) & (v < 4)
        assert (r.count.ravel()[interior] == 1).all(), res
    # an integer lattice whose pixel centres fall exactly on vertices and on all edges
    shifted = PointCloud(mesh.xyz + np.array([0.5, 0.5, 0]), faces=mesh.faces)
    r = rasterize(shifted, plane=FLAT, resolution=1.0)
    u, v = r.grid.centre_of(*np.divmod(np.arange(r.grid.size), r.grid.cols))
    interior = (u > 0.5) & (u < 4.5) & (v > 0.5) & (v < 4.5)
    assert (r.count.ravel()[interior] == 1).all()


def test_overlapping_layers_nearest_farthest_and_count() -> None:
    sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    low = np.c_[sq, np.full(4, -1.0)]
    high = np.c_[sq, np.full(4, 2.0)]
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    mesh = PointCloud(np.r_[low, high], faces=np.r_[tri, tri + 4])
    near = rasterize(mesh, plane=FLAT, resolution=0.5)
    valid = near.count > 0
    assert (near.count[valid] == 2).all()
    assert np.allclose(near.depth[valid], -2.0)  # the top layer: highest above the plane
    far = rasterize(mesh, plane=FLAT, resolution=0.5, aggregate="max")
    assert np.allclose(far.depth[valid], 1.0) and far.aggregate == "farthest"
    layers = rasterize(mesh, plane=FLAT, resolution=0.5, aggregate="count")
    assert np.allclose(layers.depth[valid], 2.0) and layers.aggregate == "count"


def _brute(u, v, d, faces, grid):  # type: ignore[no-untyped-def]
    """Reference z-buffer with a tolerance band: centres near an edge are left out."""
    rows, cols = np.divmod(np.arange(grid.size), grid.cols)
    pu, pv = grid.centre_of(rows, cols)
    best = np.full(grid.size, np.inf)
    count = np.zeros(grid.size, int)
    unsure = np.zeros(grid.size, bool)
    for t in faces:
        x, y, z = u[t], v[t], d[t]
        den = (y[1] - y[2]) * (x[0] - x[2]) + (x[2] - x[1]) * (y[0] - y[2])
        if abs(den) < 1e-12:
            continue
        w0 = ((y[1] - y[2]) * (pu - x[2]) + (x[2] - x[1]) * (pv - y[2])) / den
        w1 = ((y[2] - y[0]) * (pu - x[2]) + (x[0] - x[2]) * (pv - y[2])) / den
        w2 = 1 - w0 - w1
        w = np.minimum(np.minimum(w0, w1), w2)
        unsure |= np.abs(w) < 1e-9
        inside = w > 0
        count += inside
        depth = w0 * z[0] + w1 * z[1] + w2 * z[2]
        best = np.where(inside & (depth < best), depth, best)
    return np.where(count > 0, best, np.nan), count, unsure


def test_random_triangles_match_a_brute_force_z_buffer() -> None:
    rng = np.random.default_rng(5)
    xyz = np.c_[rng.uniform(0, 10, (60, 2)), rng.normal(size=60)]
    faces = rng.integers(0, 60, (80, 3))
    mesh = PointCloud(xyz, faces=faces)
    r = rasterize(mesh, plane=FLAT, resolution=0.37)
    u, v, h = FLAT.project(xyz)
    ref, count, unsure = _brute(u, v, -h, faces, r.grid)
    ok = ~unsure
    np.testing.assert_allclose(r.depth.ravel()[ok], ref[ok], atol=1e-9, equal_nan=True)
    np.testing.assert_array_equal(r.count.ravel()[ok], count[ok])


def test_result_does_not_depend_on_the_number_of_bands() -> None:
    rng = np.random.default_rng(6)
    xyz = np.c_[rng.uniform(0, 10, (200, 2)), rng.normal(size=200)]
    faces = rng.integers(0, 200, (400, 3))
    u, v, d = FLAT.project(xyz)
    out = []
    for nbands in (1, 3, 7):
        depth = np.full(40 * 40, np.inf)
        count = np.zeros(40 * 40, np.int32)
        winner = np.full(40 * 40, -1, np.int64)
        _kernels.rasterize_triangles(
            u, v, -d, faces, 0.0, 10.0, 0.25, 40, 40, nbands, False, depth, count, winner
        )
        out.append((depth, count, winner))
    for depth, count, winner in out[1:]:
        assert np.array_equal(depth, out[0][0]) and np.array_equal(count, out[0][1])
        assert np.array_equal(winner, out[0][2])


def test_colours_are_interpolated_and_labels_come_from_the_nearest_vertex() -> None:
    xyz = [[0, 0, 0], [8, 0, 0], [0, 8, 0]]
    rgb = [[0, 0, 0], [240, 0, 0], [0, 240, 0]]
    mesh = PointCloud(xyz, rgb=rgb, labels=[0, 1, 2], faces=[[0, 1, 2]])
    r = rasterize(mesh, plane=FLAT, resolution=1.0)
    assert r.rgb is not None and r.labels is not None
    u, v = r.grid.centre_of(*np.divmod(np.arange(r.grid.size), r.grid.cols))
    valid = r.count.ravel() > 0
    np.testing.assert_allclose(r.rgb.reshape(-1, 3)[valid, 0], np.rint(30 * u[valid]), atol=1)
    np.testing.assert_allclose(r.rgb.reshape(-1, 3)[valid, 1], np.rint(30 * v[valid]), atol=1)
    d = np.stack([u**2 + v**2, (u - 8) ** 2 + v**2, u**2 + (v - 8) ** 2], axis=1)
    np.testing.assert_array_equal(r.labels.ravel()[valid], np.argmin(d, axis=1)[valid])
    assert (r.labels.ravel()[~valid] == -1).all()
    w = _barycentric(
        np.array([[0.0, 1, 0]]), np.array([[0.0, 0, 1]]), np.array([0.25]), np.array([0.5])
    )
    np.testing.assert_allclose(w, [[0.25, 0.25, 0.5]])


def test_mesh_mode_selection_and_errors() -> None:
    mesh = grid_mesh(6)
    assert rasterize(mesh, plane=FLAT, resolution=0.5).mesh_mode == "faces"
    verts = rasterize(mesh, plane=FLAT, resolution=0.5, mesh_mode="vertices")
    assert verts.mesh_mode == "vertices" and int(verts.count.sum()) == 36
    with pytest.raises(InputError, match="needs a mesh"):
        rasterize(mesh.subset(np.arange(36)), plane=FLAT, resolution=0.5, mesh_mode="faces")
    with pytest.raises(InputError, match="mesh_mode"):
        rasterize(mesh, plane=FLAT, resolution=0.5, mesh_mode="edges")  # type: ignore[arg-type]
    empty = PointCloud(mesh.xyz, faces=np.zeros((0, 3), int))
    assert rasterize(empty, plane=FLAT, resolution=0.5).mesh_mode == "vertices"


def test_pixel_of_point_is_still_the_pixel_of_each_vertex() -> None:
    mesh = grid_mesh(6)
    faces = rasterize(mesh, plane=FLAT, resolution=0.7)
    verts = rasterize(mesh, plane=FLAT, resolution=0.7, mesh_mode="vertices")
    np.testing.assert_array_equal(faces.pixel_of_point, verts.pixel_of_point)


def test_extract_on_a_tilted_mesh_uses_faces() -> None:
    mesh = grid_mesh(30, 0.5, height=lambda x, y: 0.05 * np.sin(x) * np.cos(y))
    rot = rotation(np.array([1.0, 1.0, 0.0]), 0.4)
    tilted = PointCloud(mesh.xyz @ rot.T, faces=mesh.faces)
    maps = extract(tilted, resolution=0.1, sigma=0.8)
    inner = maps.count[20:-20, 20:-20]
    assert (inner > 0).mean() > 0.99
    assert maps.raster.mesh_mode == "faces"
    vmaps = extract(tilted, resolution=0.1, sigma=0.8, mesh_mode="vertices")
    assert (vmaps.count[20:-20, 20:-20] > 0).mean() < 0.5


def _outline_mask(mesh: PointCloud, plane: Plane, grid) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Pixels whose centre is inside the outer boundary loop of the mesh (independent of the
    rasterizer: boundary edges -> longest loop -> point-in-polygon)."""
    from matplotlib.path import Path as MplPath

    assert mesh.faces is not None
    e = np.sort(
        np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]]),
        axis=1,
    )
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    boundary = uniq[counts == 1]
    nxt: dict[int, list[int]] = {}
    for a, b in boundary.tolist():
        nxt.setdefault(a, []).append(b)
        nxt.setdefault(b, []).append(a)
    seen: set[int] = set()
    loops = []
    for start in nxt:
        if start in seen:
            continue
        loop, prev, cur = [start], -1, start
        seen.add(start)
        while True:
            options = [w for w in nxt[cur] if w != prev and w not in seen]
            if not options:
                break
            prev, cur = cur, options[0]
            seen.add(cur)
            loop.append(cur)
        loops.append(loop)
    longest = max(loops, key=len)
    u, v, _ = plane.project(mesh.xyz[longest])
    rows, cols = np.divmod(np.arange(grid.size), grid.cols)
    pu, pv = grid.centre_of(rows, cols)
    return MplPath(np.c_[u, v]).contains_points(np.c_[pu, pv]).reshape(grid.shape)


@pytest.mark.realdata
def test_mont_bego_faces_cover_the_mesh_where_vertices_leave_holes() -> None:
    from microtopo import fit_plane, read_points

    path = REAL / "montbego-rockart-3dhop" / "ply_decoded" / "7_1_8.ply"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    mesh = read_points(path)
    plane = fit_plane(mesh, up=[0, 1, 0])
    res = 0.1  # about half the mean vertex spacing of this decimated model
    faces = rasterize(mesh, plane=plane, resolution=res)
    verts = rasterize(mesh, plane=plane, resolution=res, mesh_mode="vertices")
    inside = _outline_mask(mesh, plane, faces.grid)
    assert inside.sum() > 10_000
    assert (faces.count > 0)[inside].mean() >= 0.99
    assert (verts.count > 0)[inside].mean() < 0.5
