"""Regenerate the PCL reference fixtures in ``tests/descriptors3d/data``.

Needs the ``pcl_reference`` driver built against PCL (see README.md in this folder)::

    python tools/pcl_reference/make_fixtures.py --build      # compile with g++, then run
    python tools/pcl_reference/make_fixtures.py --driver PATH

The inputs are generated here with numpy from fixed seeds, so a rerun with the same PCL gives
the same files. Two fixtures are written:

``pcl_heightfield.npz``
    A noisy height field in raster order (with duplicates, a small far cluster and an isolated
    point), PCL's normals, 300 query points and PCL's PFH, FPFH, SPFH, SHOT (+ LRF) and 3DSC.
``pcl_plane.npz``
    A perfectly flat plane (z = 0, xy jittered) with normals exactly +z: known answers.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
DATA = REPO / "tests" / "descriptors3d" / "data"
DEFAULT_DRIVER = HERE / "build" / "pcl_reference"

#: Nominal radii at point spacing 1. The exact values are picked near these so that no pair
#: distance lies within MARGIN of a radius (see choose_radius) and stored in the fixtures.
#: Feature radius: about 50 neighbours (query included).
NOMINAL_RADIUS = 4.1
#: Normal radius, smaller than the feature radius (PCL tutorial advice).
NOMINAL_NORMAL_RADIUS = 2.5
#: 3DSC point-density radius, R / 2 (about 13 points).
NOMINAL_SC_DENSITY_RADIUS = 2.05
#: 3DSC minimal radius, R / 10 as in PCL's own test (only a bin edge).
SC_MIN_RADIUS = 0.41
#: Relative margin in squared distance, |d^2 - r^2| / r^2, kept between every pair and every
#: radius, so that float32 (PCL) vs float64 rounding cannot change a neighbourhood.
MARGIN = 1e-5

SEED = 20150927
SIDE = 64
PLANE_SIDE = 25


@dataclass(frozen=True)
class Params:
    radius: float
    normal_radius: float
    sc_min_radius: float
    sc_density_radius: float


def build_driver(out: Path) -> Path:
    """Compile pcl_reference.cpp with g++ against Debian's libpcl-dev (PCL 1.13)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [
        "g++",
        "-O2",
        "-std=c++17",
        "-I/usr/include/pcl-1.13",
        "-I/usr/include/eigen3",
        str(HERE / "pcl_reference.cpp"),
        "-o",
        str(out),
        "-lpcl_features",
        "-lpcl_search",
        "-lpcl_kdtree",
        "-lpcl_common",
    ]
    subprocess.run(cmd, check=True)
    return out


def heightfield() -> dict[str, np.ndarray]:
    """The noisy height field: raster order, y major, with exact duplicates and outliers.

    z is a smooth wave, a bump and an engraved groove plus Gaussian noise. Six grid points are
    duplicated exactly, each copy right after its original. A cluster of four points and one
    isolated point lie far from the surface (more than 2 R away) at the end of the cloud;
    ``cluster_normals`` are the normals the cluster gets in place of PCL's (see main).
    """
    rng = np.random.default_rng(SEED)
    jj, ii = np.meshgrid(np.arange(SIDE), np.arange(SIDE), indexing="ij")
    x = ii.ravel() + rng.normal(0.0, 0.05, SIDE * SIDE)
    y = jj.ravel() + rng.normal(0.0, 0.05, SIDE * SIDE)
    z = (
        2.0 * np.sin(x / 7.0) * np.cos(y / 11.0)
        + 1.5 * np.exp(-((x - 40.0) ** 2 + (y - 22.0) ** 2) / 30.0)
        - 0.8 * np.exp(-((x - 0.5 * y - 12.0) ** 2) / 2.0)
        + rng.normal(0.0, 0.1, SIDE * SIDE)
    )
    grid = np.c_[x, y, z]
    # originals to duplicate: interior, near an edge, on an edge, a corner
    dup_rc = [(20, 20), (33, 45), (50, 10), (1, 30), (63, 17), (0, 0)]
    dup_src = sorted(r * SIDE + c for r, c in dup_rc)
    rows: list[np.ndarray] = []
    pairs: list[tuple[int, int]] = []
    for i, p in enumerate(grid):
        rows.append(p)
        if i in dup_src:
            rows.append(p.copy())
            pairs.append((len(rows) - 2, len(rows) - 1))
    n_surface = len(rows)
    cluster = np.array(
        [[-30.0, -30.0, 0.0], [-29.0, -30.2, 0.1], [-30.1, -29.0, -0.1], [-29.2, -29.1, 0.3]]
    )
    cluster_normals = np.array(
        [[0.1, 0.2, 1.0], [-0.3, 0.1, 1.0], [0.2, -0.25, 1.0], [0.05, 0.35, 1.0]]
    )
    cluster_normals /= np.linalg.norm(cluster_normals, axis=1, keepdims=True)
    isolated = np.array([[100.0, -40.0, 5.0]])
    xyz = np.vstack([np.array(rows), cluster, isolated]).astype(np.float32)
    return {
        "xyz": xyz,
        "duplicates": np.array(pairs, dtype=np.int32),
        "cluster": np.arange(n_surface, n_surface + 4, dtype=np.int32),
        "isolated": np.array([n_surface + 4], dtype=np.int32),
        "cluster_normals": cluster_normals.astype(np.float32),
    }


def heightfield_queries(hf: dict[str, np.ndarray], n: int = 300) -> np.ndarray:
    """Query points: all duplicates, corners, edges, near edges, the outliers, random interior."""
    rng = np.random.default_rng(SEED + 1)
    n_grid = int(hf["cluster"][0])
    col, row = np.rint(hf["xyz"][:n_grid, :2]).astype(int).T
    border = np.minimum.reduce([col, row, SIDE - 1 - col, SIDE - 1 - row])
    dups = hf["duplicates"].ravel()
    free = np.ones(n_grid, dtype=bool)
    free[dups] = False
    corner = free & np.isin(col, (0, SIDE - 1)) & np.isin(row, (0, SIDE - 1))
    edge = free & (border == 0) & ~corner
    near = free & (border >= 1) & (border <= 3)
    chosen = [
        dups,
        np.flatnonzero(corner),
        rng.choice(np.flatnonzero(edge), 24, replace=False),
        rng.choice(np.flatnonzero(near), 24, replace=False),
        hf["cluster"],
        hf["isolated"],
    ]
    rest = n - sum(len(c) for c in chosen)
    chosen.append(rng.choice(np.flatnonzero(free & (border > 3)), rest, replace=False))
    q = np.concatenate(chosen).astype(np.int32)
    assert len(np.unique(q)) == n
    return rng.permutation(q)


def plane() -> dict[str, np.ndarray]:
    """A perfectly flat plane z = 0 on a jittered grid, normals exactly +z.

    The xy jitter makes SHOT's local x-axis well defined (on an exact square grid the weighted
    covariance of an interior point is isotropic in xy and the x-axis is arbitrary).
    """
    rng = np.random.default_rng(SEED + 2)
    jj, ii = np.meshgrid(np.arange(PLANE_SIDE), np.arange(PLANE_SIDE), indexing="ij")
    x = ii.ravel() + rng.uniform(-0.1, 0.1, PLANE_SIDE**2)
    y = jj.ravel() + rng.uniform(-0.1, 0.1, PLANE_SIDE**2)
    xyz = np.c_[x, y, np.zeros_like(x)].astype(np.float32)
    normals = np.zeros_like(xyz)
    normals[:, 2] = 1.0
    center = (PLANE_SIDE // 2) * PLANE_SIDE + PLANE_SIDE // 2
    last = PLANE_SIDE - 1
    corners = [0, last, last * PLANE_SIDE, PLANE_SIDE**2 - 1]
    edges = [PLANE_SIDE // 2, (PLANE_SIDE // 2) * PLANE_SIDE, 3 * PLANE_SIDE + 1]
    rest = [i for i in range(PLANE_SIDE**2) if i not in {center, *corners, *edges}]
    q = [center, *corners, *edges, *rng.choice(rest, 40, replace=False)]
    return {"xyz": xyz, "normals": normals, "query": np.array(q, dtype=np.int32)}


def pair_d2(xyz: np.ndarray, r_max: float) -> np.ndarray:
    """Squared distances (float64, from the float32 points) of every pair closer than r_max."""
    p = xyz.astype(np.float32).astype(np.float64)
    pairs = cKDTree(p).query_pairs(r_max, output_type="ndarray")
    return ((p[pairs[:, 0]] - p[pairs[:, 1]]) ** 2).sum(axis=1)


def rel_gap(d2: np.ndarray, radius: float) -> float:
    """Smallest |d^2 - r^2| / r^2 over the given squared distances."""
    return float(np.min(np.abs(d2 - radius**2)) / radius**2)


def choose_radius(d2: np.ndarray, nominal: float, half_width: float = 0.01) -> float:
    """The radius within nominal * (1 +- half_width), on a 1e-4 grid, farthest from any pair.

    PCL compares float32 squared distances with a float32 r^2; an implementation in float64
    would put a pair that lies within about 1e-6 of the radius on the other side. The chosen
    radius leaves every pair at least MARGIN away (relative, in squared distance).
    """
    cand = np.round(np.arange(nominal * (1 - half_width), nominal * (1 + half_width), 1e-4), 4)
    s = np.sort(d2)
    pos = np.clip(np.searchsorted(s, cand**2), 1, len(s) - 1)
    gap = np.minimum(np.abs(s[pos] - cand**2), np.abs(s[pos - 1] - cand**2)) / cand**2
    best = int(np.argmax(gap))
    assert gap[best] > MARGIN, f"no radius near {nominal} is {MARGIN:g} away from every pair"
    return float(cand[best])


def run_pcl(driver: Path, *args: str) -> None:
    subprocess.run([str(driver), *args], check=True)


def pcl_normals(
    driver: Path, xyz: np.ndarray, normal_radius: float, viewpoint: np.ndarray
) -> np.ndarray:
    with tempfile.TemporaryDirectory() as tmp:
        xyz.astype(np.float32).tofile(Path(tmp) / "points.f32")
        vp = [repr(float(v)) for v in viewpoint]
        run_pcl(driver, "normals", tmp, repr(normal_radius), *vp)
        out = np.fromfile(Path(tmp) / "normals_out.f32", dtype=np.float32).reshape(-1, 4)
    return out[:, :3].copy()


def pcl_describe(
    driver: Path, prm: Params, xyz: np.ndarray, normals: np.ndarray, query: np.ndarray
) -> dict[str, np.ndarray]:
    dims = {
        "pfh": 125,
        "fpfh": 33,
        "spfh": 33,
        "shot": 352,
        "shot_rf": 9,
        "sc": 1980,
        "sc_rf": 9,
        "sc_xaxis": 3,
    }
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        xyz.astype(np.float32).tofile(d / "points.f32")
        normals.astype(np.float32).tofile(d / "normals.f32")
        query.astype(np.int32).tofile(d / "queries.i32")
        args = (repr(prm.radius), repr(prm.sc_min_radius), repr(prm.sc_density_radius))
        run_pcl(driver, "describe", tmp, *args)
        return {
            k: np.fromfile(d / f"{k}.f32", dtype=np.float32).reshape(len(query), n)
            for k, n in dims.items()
        }


def sc_edges(prm: Params) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """3DSC bin edges (radial, elevation and azimuth in degrees) and the 1/cbrt(V) table."""
    j = np.arange(16)
    r_edges = np.exp(np.log(prm.sc_min_radius) + j / 15 * np.log(prm.radius / prm.sc_min_radius))
    t_edges = np.arange(12) * 180.0 / 11
    p_edges = np.arange(13) * 30.0
    vr = (r_edges[1:] ** 3 - r_edges[:-1] ** 3) / 3
    vt = np.cos(np.deg2rad(t_edges[:-1])) - np.cos(np.deg2rad(t_edges[1:]))
    vol = np.deg2rad(30.0) * vt[:, None] * vr[None, :]  # (11 elevations, 15 radii)
    return r_edges, t_edges, p_edges, vol ** (-1.0 / 3.0)


def check_sc_xaxis(
    prm: Params,
    xyz: np.ndarray,
    normals: np.ndarray,
    query: np.ndarray,
    xaxis: np.ndarray,
    sc: np.ndarray,
) -> float:
    """Recompute 3DSC in float64 with the reconstructed x-axes; return the max relative error.

    A self-check of ``sc_xaxis`` (the azimuth origin PCL drew), run when the fixtures are made.
    """
    p = xyz.astype(np.float64)
    nrm = normals.astype(np.float64)
    tree = cKDTree(p)
    density = tree.query_ball_point(p, prm.sc_density_radius, return_length=True)
    r_edges, t_edges, p_edges, inv_cbrt = sc_edges(prm)
    worst = 0.0
    for row, i in enumerate(query):
        nb = np.array(tree.query_ball_point(p[i], prm.radius))
        v = p[nb] - p[i]
        d = np.sqrt((v**2).sum(1))
        keep = d > 0
        v, d, nb = v[keep], d[keep], nb[keep]
        n = nrm[i]
        x = xaxis[row].astype(np.float64)
        proj = v - (v @ n)[:, None] * n
        proj /= np.linalg.norm(proj, axis=1, keepdims=True)
        cross = np.cross(x, proj)
        phi = np.rad2deg(np.arctan2(np.linalg.norm(cross, axis=1), proj @ x))
        phi = np.where(cross @ n < 0, 360.0 - phi, phi)
        theta = np.rad2deg(np.arccos(np.clip((v / d[:, None]) @ n, -1, 1)))
        jr = np.searchsorted(r_edges[1:], d, side="left")
        kt = np.searchsorted(t_edges[1:], theta, side="left")
        lp = np.searchsorted(p_edges[1:], phi, side="left")
        desc = np.zeros((12, 11, 15))
        np.add.at(desc, (lp, kt, jr), inv_cbrt[kt, jr] / density[nb])
        ref = sc[row].astype(np.float64).reshape(12, 11, 15)
        scale = np.abs(ref).max()
        worst = max(worst, float(np.abs(desc - ref).max() / (scale if scale > 0 else 1.0)))
    return worst


def pcl_version(driver: Path) -> str:
    out = subprocess.run([str(driver), "version"], check=True, capture_output=True, text=True)
    return out.stdout.strip()


def sc_azimuth_sum(sc: np.ndarray) -> np.ndarray:
    """Sum PCL's 1980 bins (index l*165 + k*15 + j, azimuth l major) over the 12 azimuths."""
    return sc.reshape(-1, 12, 11 * 15).sum(axis=1, dtype=np.float64).astype(np.float32)


def describe(
    driver: Path, prm: Params, xyz: np.ndarray, normals: np.ndarray, query: np.ndarray
) -> dict[str, Any]:
    """PCL's descriptors at the query points, checked, as fixture entries."""
    out = pcl_describe(driver, prm, xyz, normals, query)
    assert not out["sc_rf"].any(), "PCL 1.13's 3DSC rf is expected to be all zeros"
    err = check_sc_xaxis(prm, xyz, normals, query, out["sc_xaxis"], out["sc"])
    assert err < 1e-5, f"3DSC with the reconstructed x-axes differs from PCL by {err:.2e}"
    print(f"  3DSC recomputed with sc_xaxis: max relative difference {err:.1e}")
    return {
        "pfh": out["pfh"],
        "fpfh": out["fpfh"],
        "spfh": out["spfh"],
        "shot": out["shot"],
        "shot_rf": out["shot_rf"],
        "sc": out["sc"],
        "sc_azsum": sc_azimuth_sum(out["sc"]),
        "sc_xaxis": out["sc_xaxis"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--driver", type=Path, default=DEFAULT_DRIVER, help="pcl_reference binary")
    ap.add_argument("--build", action="store_true", help="compile the driver first (g++)")
    ap.add_argument("--out", type=Path, default=DATA, help="output folder")
    args = ap.parse_args(argv)
    driver: Path = build_driver(args.driver) if args.build else args.driver
    version = pcl_version(driver)
    args.out.mkdir(parents=True, exist_ok=True)

    hf = heightfield()
    pl = plane()
    # one set of radii for both clouds, each clear of every pair distance in either cloud
    r_max = NOMINAL_RADIUS * 1.02
    d2 = np.concatenate([pair_d2(hf["xyz"], r_max), pair_d2(pl["xyz"], r_max)])
    prm = Params(
        radius=choose_radius(d2, NOMINAL_RADIUS),
        normal_radius=choose_radius(d2, NOMINAL_NORMAL_RADIUS),
        sc_min_radius=SC_MIN_RADIUS,
        sc_density_radius=choose_radius(d2, NOMINAL_SC_DENSITY_RADIUS),
    )
    gaps = {k: rel_gap(d2, v) for k, v in vars(prm).items() if k != "sc_min_radius"}
    print(f"PCL {version}; {prm}; smallest relative gaps in d^2: {gaps}")
    common = {
        "pcl_version": np.array(version),
        "radius": np.array(prm.radius),
        "normal_radius": np.array(prm.normal_radius),
        "sc_min_radius": np.array(prm.sc_min_radius),
        "sc_density_radius": np.array(prm.sc_density_radius),
    }

    # --- height field: PCL normals, oriented toward a viewpoint far above -------------------
    xyz = hf["xyz"]
    query = heightfield_queries(hf)
    viewpoint = np.array([SIDE / 2, SIDE / 2, 1.0e4])
    normals = pcl_normals(driver, xyz, prm.normal_radius, viewpoint)
    bad = ~np.isfinite(normals).all(axis=1)
    # PCL leaves NaN where fewer than 3 points lie within the normal radius: only the isolated
    # point. It gets +z so that every descriptor input is finite.
    assert np.array_equal(np.flatnonzero(bad), hf["isolated"]), np.flatnonzero(bad)
    normals[bad] = (0.0, 0.0, 1.0)
    # PCL gives the four cluster points the same normal (they share one neighbourhood), which
    # makes every pair among them a tie of PFH's source/target test, decided by float rounding.
    # They get fixed, distinct normals instead.
    normals[hf["cluster"]] = hf["cluster_normals"]
    assert (normals[: hf["cluster"][0], 2] > 0).all(), "viewpoint did not orient normals to +z"
    print(f"height field: {len(xyz)} points, {len(query)} queries")
    fixture = {
        **common,
        "xyz": xyz,
        "normals": normals,
        "viewpoint": viewpoint,
        "query": query,
        "duplicates": hf["duplicates"],
        "cluster": hf["cluster"],
        "isolated": hf["isolated"],
        **describe(driver, prm, xyz, normals, query),
    }
    np.savez_compressed(args.out / "pcl_heightfield.npz", **fixture)

    # --- flat plane: normals exactly +z -----------------------------------------------------
    print(f"plane: {len(pl['xyz'])} points, {len(pl['query'])} queries")
    fixture = {**common, **pl, **describe(driver, prm, pl["xyz"], pl["normals"], pl["query"])}
    np.savez_compressed(args.out / "pcl_plane.npz", **fixture)

    for f in ("pcl_heightfield.npz", "pcl_plane.npz"):
        print(f"{f}: {(args.out / f).stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
