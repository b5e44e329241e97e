"""microtopo's hand-written format readers against maintained libraries (issue 18 item 4).

For each format a seeded test file is written to a scratch folder, then read by
microtopo and by every library that reads it (plyfile, trimesh, meshio, pypcd4, laspy,
numpy/pandas for text; Open3D when importable), the best of ``--repeat`` runs each, in
the same process. Prints each time, the ratio library / microtopo (> 1: microtopo is
faster) and whether the values read are equal (coordinates, colours, normals, labels,
triangle corners).

``--hostile`` then feeds small corrupt files (a header that declares 10**9 points, a
flipped LAZ layer size, an LZF block that claims 4 GB, a face index past the vertices...)
to each reader in a child process whose address space is capped at 1 GiB above what it
holds after import, and prints what each did: refused (the exception), ran out of
memory (it tried to allocate more than 1 GiB), or returned data without complaint.

    python benchmarks/bench_formats.py [--points 2000000] [--ascii-points 500000]
        [--triangles 300000] [--repeat 3] [--only ply,las,...] [--hostile]

Libraries missing from the environment are skipped with a line that says so.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import struct
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

Arrays = dict[str, np.ndarray]
Reader = Callable[[Path], Arrays]


def _have(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except Exception:  # a missing or broken optional library is skipped
        return None


# ------------------------------------------------------------------------ test data


def _cloud(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 500.0, (n, 2))
    z = 2.0 * np.sin(xy[:, 0] / 20.0) + 0.01 * rng.standard_normal(n)
    normals = rng.standard_normal((n, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return {
        "xyz": np.asarray(np.round(np.c_[xy, z], 4)),  # mm at 0.1 um: exact in LAS at scale 1e-4
        "rgb": rng.integers(0, 256, (n, 3)).astype(np.uint8),
        "normals": normals,
        "labels": rng.integers(0, 5, n).astype(np.int32),
    }


def _mesh(triangles: int) -> tuple[np.ndarray, np.ndarray]:
    side = int(np.sqrt(triangles / 2)) + 1
    g = np.mgrid[0:side, 0:side].reshape(2, -1).T.astype(np.float64)
    xyz = np.c_[g * 0.25, 0.5 * np.sin(g[:, 0] / 7.0) * np.cos(g[:, 1] / 5.0)].astype(np.float32)
    r, c = np.mgrid[0 : side - 1, 0 : side - 1].reshape(2, -1)
    a = r * side + c
    faces = np.r_[np.c_[a, a + 1, a + side], np.c_[a + 1, a + side + 1, a + side]]
    return xyz.astype(np.float64), faces.astype(np.int64)


def _write_pcd(path: Path, d: dict[str, np.ndarray], kind: str) -> Path:
    n = len(d["xyz"])
    rgb = d["rgb"].astype(np.uint32)
    packed = ((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).view(np.float32)
    names = ["x", "y", "z", "rgb", "normal_x", "normal_y", "normal_z", "label"]
    cols = [*d["xyz"].astype(np.float32).T, packed, *d["normals"].T, d["labels"].astype(np.uint32)]
    types = ["F"] * 7 + ["U"]
    head = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\nSIZE {' '.join(['4'] * 8)}\nTYPE {' '.join(types)}\n"
        f"COUNT {' '.join(['1'] * 8)}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\nDATA {kind}\n"
    ).encode()
    dtype = np.dtype(
        [(nm, "<f4" if t == "F" else "<u4") for nm, t in zip(names, types, strict=True)]
    )
    rec = np.empty(n, dtype)
    for nm, col in zip(names, cols, strict=True):
        rec[nm] = col
    with open(path, "wb") as f:
        f.write(head)
        if kind == "binary":
            f.write(rec.tobytes())
        elif kind == "binary_compressed":
            lzf = importlib.import_module("lzf")
            raw = b"".join(np.ascontiguousarray(rec[nm]).tobytes() for nm in names)
            packed_data = lzf.compress(raw)
            f.write(struct.pack("<II", len(packed_data), len(raw)) + packed_data)
        else:
            fmt = " ".join(["%.9g"] * 7 + ["%d"])
            np.savetxt(f, np.c_[[c.astype(np.float64) for c in cols]].T, fmt=fmt)
    return path


def _write_obj(path: Path, xyz: np.ndarray, faces: np.ndarray) -> Path:
    with open(path, "w") as f:
        f.write("# microtopo bench\n")
        np.savetxt(f, xyz, fmt="v %.9g %.9g %.9g")
        np.savetxt(f, faces + 1, fmt="f %d %d %d")
    return path


def _write_stl(path: Path, xyz: np.ndarray, faces: np.ndarray, binary: bool) -> Path:
    corners = xyz.astype(np.float32)[faces]
    if binary:
        rec = np.zeros(len(faces), [("n", "<f4", 3), ("c", "<f4", 9), ("a", "<u2")])
        rec["c"] = corners.reshape(-1, 9)
        path.write_bytes(
            b"bench".ljust(80, b"\0") + np.uint32(len(faces)).tobytes() + rec.tobytes()
        )
        return path
    with open(path, "w") as f:
        f.write("solid bench\n")
        block = "facet normal 0 0 0\n outer loop\n" + "  vertex %.9g %.9g %.9g\n" * 3
        np.savetxt(f, corners.reshape(-1, 9), fmt=block + " endloop\nendfacet", delimiter="")
        f.write("endsolid bench\n")
    return path


# -------------------------------------------------------------------------- readers


def _mt(cloud: Any) -> Arrays:
    out: Arrays = {"xyz": cloud.xyz}
    for key in ("rgb", "normals", "labels"):
        if getattr(cloud, key) is not None:
            out[key] = getattr(cloud, key)
    if cloud.faces is not None and len(cloud.faces):
        out["corners"] = cloud.xyz[cloud.faces]
    return out


def _microtopo(path: Path) -> Arrays:
    from microtopo.io import read_points

    return _mt(read_points(path))


def _plyfile(path: Path) -> Arrays:
    import plyfile

    with open(path, "rb") as f:
        ascii_ = b"format ascii" in f.read(200)
    known = {} if ascii_ else {"face": {"vertex_indices": 3}}  # fast path, binary only
    ply = plyfile.PlyData.read(str(path), known_list_len=known)
    v = ply["vertex"].data
    names = v.dtype.names
    out: Arrays = {"xyz": np.c_[v["x"], v["y"], v["z"]].astype(np.float64)}
    if "red" in names:
        out["rgb"] = np.c_[v["red"], v["green"], v["blue"]]
    if "nx" in names:
        out["normals"] = np.c_[v["nx"], v["ny"], v["nz"]]
    if "label" in names:
        out["labels"] = np.asarray(v["label"])
    if "face" in ply:
        lists = ply["face"].data["vertex_indices"]
        faces = (np.stack(lists) if lists.dtype == object else lists).astype(np.int64)
        out["corners"] = out["xyz"][faces]
    return out


def _trimesh(path: Path) -> Arrays:
    import trimesh

    got: Any = trimesh.load(str(path), process=False)
    if isinstance(got, trimesh.Scene):  # what trimesh gives for a file it found nothing in
        got = got.to_geometry() if got.geometry else trimesh.PointCloud(np.zeros((0, 3)))
    out: Arrays = {"xyz": np.asarray(got.vertices, dtype=np.float64)}
    if hasattr(got, "faces") and len(got.faces):
        out["corners"] = out["xyz"][np.asarray(got.faces)]
    return out


def _meshio(path: Path) -> Arrays:
    import meshio

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = meshio.read(str(path))
    out: Arrays = {"xyz": np.asarray(m.points, dtype=np.float64)}
    tri = m.cells_dict.get("triangle")
    if tri is not None and len(tri):
        out["corners"] = out["xyz"][np.asarray(tri)]
    return out


def _laspy(path: Path) -> Arrays:
    import laspy

    las = laspy.read(str(path))
    out: Arrays = {"xyz": np.c_[las.x, las.y, las.z]}
    if "red" in las.point_format.dimension_names:
        red = np.c_[las.red, las.green, las.blue]
        out["rgb"] = (red >> 8 if red.max() > 255 else red).astype(np.uint8)
    out["labels"] = np.asarray(las.classification)
    return out


def _mt_las_header(path: Path) -> Arrays:
    from microtopo.io.las import read_las_header

    return {"count": np.array([read_las_header(path)["point_count"]])}


def _laspy_header(path: Path) -> Arrays:
    import laspy

    with laspy.open(str(path)) as f:
        return {"count": np.array([f.header.point_count])}


def _pypcd4(path: Path) -> Arrays:
    from pypcd4 import PointCloud as Pcd

    pc = Pcd.from_path(path)
    d = pc.pc_data
    rgb = np.asarray(d["rgb"], dtype=np.float32).view(np.uint32)
    return {
        "xyz": np.c_[d["x"], d["y"], d["z"]].astype(np.float64),
        "rgb": np.c_[(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255].astype(np.uint8),
        "normals": np.c_[d["normal_x"], d["normal_y"], d["normal_z"]],
        "labels": np.asarray(d["label"]),
    }


def _open3d(path: Path) -> Arrays:
    import open3d as o3d

    if path.suffix in (".stl", ".obj") or "mesh" in path.name:
        m = o3d.io.read_triangle_mesh(str(path))
        xyz = np.asarray(m.vertices)
        return {"xyz": xyz, "corners": xyz[np.asarray(m.triangles)]}
    pcd = o3d.io.read_point_cloud(str(path))
    return {"xyz": np.asarray(pcd.points)}


def _loadtxt(path: Path) -> Arrays:
    a = np.loadtxt(path, comments="#")
    return {"xyz": a[:, :3], "rgb": a[:, 3:6].astype(np.uint8)}


def _pandas(path: Path) -> Arrays:
    import pandas as pd

    a = pd.read_csv(path, sep=" ", header=None, comment="#", engine="c").to_numpy()
    return {"xyz": a[:, :3].astype(np.float64), "rgb": a[:, 3:6].astype(np.uint8)}


LIBS: dict[str, tuple[str, Reader]] = {
    "plyfile": ("plyfile", _plyfile),
    "trimesh": ("trimesh", _trimesh),
    "meshio": ("meshio", _meshio),
    "laspy": ("laspy", _laspy),
    "laspy.open().header": ("laspy", _laspy_header),
    "pypcd4": ("pypcd4", _pypcd4),
    "open3d": ("open3d", _open3d),
    "numpy.loadtxt": ("numpy", _loadtxt),
    "pandas.read_csv": ("pandas", _pandas),
}


# ---------------------------------------------------------------------------- cases


def build_cases(tmp: Path, args: argparse.Namespace) -> list[tuple[str, Path, Reader, list[str]]]:
    from microtopo import PointCloud
    from microtopo.io import write_las, write_ply

    d = _cloud(args.points)
    cloud = PointCloud(d["xyz"], rgb=d["rgb"], normals=d["normals"], labels=d["labels"])
    small = _cloud(args.ascii_points, seed=1)
    small_cloud = PointCloud(small["xyz"], rgb=small["rgb"], labels=small["labels"])
    xyz, faces = _mesh(args.triangles)
    mesh = PointCloud(xyz, faces=faces)
    meta = {
        "format": "las",
        "las": {"point_format": 7, "version": "1.4", "scales": [1e-4] * 3, "offsets": [0.0] * 3},
    }
    las_cloud = PointCloud(d["xyz"], rgb=d["rgb"], labels=d["labels"] % 32, meta=meta)
    lazy: dict[str, Callable[[], Path]] = {
        "ply binary points": lambda: write_ply(tmp / "points.ply", cloud),
        "ply ascii points": lambda: write_ply(tmp / "ascii.ply", small_cloud, binary=False),
        "ply binary mesh": lambda: write_ply(tmp / "mesh.ply", mesh),
        "ply ascii mesh": lambda: write_ply(tmp / "ascii_mesh.ply", mesh, binary=False),
        "las": lambda: write_las(tmp / "points.las", las_cloud),
        "laz": lambda: write_las(tmp / "points.laz", las_cloud),
        "las header": lambda: _existing(tmp / "points.las", lazy["las"]),
        "laz header": lambda: _existing(tmp / "points.laz", lazy["laz"]),
        "pcd binary": lambda: _write_pcd(tmp / "binary.pcd", d, "binary"),
        "pcd binary_compressed": lambda: _write_pcd(tmp / "lzf.pcd", d, "binary_compressed"),
        "pcd ascii": lambda: _write_pcd(tmp / "ascii.pcd", small, "ascii"),
        "obj": lambda: _write_obj(tmp / "mesh.obj", xyz, faces),
        "stl binary": lambda: _write_stl(tmp / "mesh.stl", xyz, faces, binary=True),
        "stl ascii": lambda: _write_stl(tmp / "ascii.stl", xyz, faces, binary=False),
        "xyz text": lambda: _write_xyz(tmp / "points.xyz", small),
    }
    libs = {
        "ply": ["plyfile", "trimesh", "meshio", "open3d"],
        "las": ["laspy"],
        "laz": ["laspy"],
        "header": ["laspy.open().header"],
        "pcd": ["pypcd4", "open3d"],
        "obj": ["trimesh", "meshio", "open3d"],
        "stl": ["trimesh", "meshio", "open3d"],
        "xyz": ["numpy.loadtxt", "pandas.read_csv"],
    }
    cases: list[tuple[str, Path, Reader, list[str]]] = []
    for name, make in lazy.items():
        if args.only and not any(word in name for word in args.only.split(",")):
            continue
        words = name.split()
        key = "header" if words[-1] == "header" else words[0]
        reader = _mt_las_header if key == "header" else _microtopo
        cases.append((name, make(), reader, libs[key]))
    return cases


def _existing(path: Path, make: Callable[[], Path]) -> Path:
    return path if path.exists() else make()


def _write_xyz(path: Path, d: dict[str, np.ndarray]) -> Path:
    with open(path, "w") as f:
        f.write("# x y z r g b\n")
        np.savetxt(f, np.c_[d["xyz"], d["rgb"]], fmt="%.4f %.4f %.4f %d %d %d")
    return path


def _best(fn: Reader, path: Path, repeat: int) -> tuple[float, Arrays]:
    best, out = float("inf"), {}
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(path)
        best = min(best, time.perf_counter() - t0)
    return best, out


def _compare(ours: Arrays, theirs: Arrays) -> str:
    notes = []
    for key in ("count", "xyz", "rgb", "normals", "labels", "corners"):
        if key not in ours or key not in theirs:
            continue
        a, b = np.asarray(ours[key]), np.asarray(theirs[key])
        mesh = "corners" in ours and "corners" in theirs
        if key == "xyz" and mesh and not np.array_equal(a, b):  # STL: corners merged or not
            notes.append(f"{len(a)} vs {len(b)} vertices, other order")
        elif a.shape != b.shape:
            notes.append(f"{key} shape {a.shape} vs {b.shape}")
        elif not np.array_equal(a.astype(np.float64), b.astype(np.float64)):
            diff = np.abs(a.astype(np.float64) - b.astype(np.float64)).max()
            notes.append(f"{key} differs by {diff:.3g}")
        else:
            notes.append(f"{key} =")
    return ", ".join(notes) or "nothing to compare"


def run_speed(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-formats-") as tmpdir:
        tmp = Path(tmpdir)
        t0 = time.perf_counter()
        cases = build_cases(tmp, args)
        print(f"# files written in {time.perf_counter() - t0:.1f} s to {tmp}")
        print(f"{'case':24} {'MB':>7} {'reader':22} {'s':>8} {'lib/ours':>9}  values")
        for name, path, reader, libs in cases:
            mb = path.stat().st_size / 1e6
            t_ours, ours = _best(reader, path, args.repeat)
            print(f"{name:24} {mb:7.1f} {'microtopo':22} {t_ours:8.3f} {'':>9}")
            for lib in libs:
                module, fn = LIBS[lib]
                if _have(module) is None:
                    print(f"{'':24} {'':7} {lib:22} {'not installed':>18}")
                    continue
                try:
                    t_lib, theirs = _best(fn, path, args.repeat)
                except Exception as exc:  # a library that fails is a finding
                    print(f"{'':24} {'':7} {lib:22} failed: {type(exc).__name__}: {exc!s:.60}")
                    continue
                print(
                    f"{'':24} {'':7} {lib:22} {t_lib:8.3f} {t_lib / t_ours:9.2f}  "
                    f"{_compare(ours, theirs)}"
                )
            sys.stdout.flush()


# -------------------------------------------------------------------------- hostile


def _hostile_files(tmp: Path) -> dict[str, tuple[Path, list[str]]]:
    """Small corrupt files, each with the readers to try on it (microtopo is always tried)."""
    import laspy

    from microtopo import PointCloud
    from microtopo.io import write_ply

    d = _cloud(2000)
    xyz, faces = _mesh(2000)
    out: dict[str, tuple[Path, list[str]]] = {}

    good = write_ply(tmp / "good.ply", PointCloud(d["xyz"])).read_bytes()
    p = tmp / "count.ply"
    p.write_bytes(good.replace(b"element vertex 2000", b"element vertex 900000000"))
    out["ply: header says 9e8 vertices, file has 2000"] = (p, ["plyfile", "trimesh", "meshio"])

    good = write_ply(tmp / "good_mesh.ply", PointCloud(xyz, faces=faces)).read_bytes()
    start = good.index(b"end_header\n") + 11 + 24 * len(xyz)
    bad = bytearray(good)
    bad[start] = 255  # the first face's index count
    p = tmp / "facecount.ply"
    p.write_bytes(bytes(bad))
    out["ply: one face's list count byte 3 -> 255"] = (p, ["plyfile", "trimesh", "meshio"])

    header = laspy.LasHeader(point_format=7, version="1.4")
    las = laspy.LasData(header)
    rng = np.random.default_rng(0)
    las.x, las.y, las.z = rng.uniform(0, 10, (3, 120_000))
    las.write(tmp / "good.laz")
    good = (tmp / "good.laz").read_bytes()
    from microtopo.io.las import read_las_header

    first = read_las_header(tmp / "good.laz")["offset_to_points"] + 8
    bad = bytearray(good)
    bad[first + 36 + 4 : first + 36 + 8] = struct.pack("<I", 2**31)  # first layer's size
    p = tmp / "layer.laz"
    p.write_bytes(bytes(bad))
    out["laz: one layer size -> 2**31 (LAZ 1.4, format 7)"] = (p, ["laspy"])

    las.write(tmp / "good.las")
    bad = bytearray((tmp / "good.las").read_bytes())
    bad[247:255] = struct.pack("<Q", 10**10)  # the 1.4 point count
    p = tmp / "count.las"
    p.write_bytes(bytes(bad))
    out["las: header says 1e10 points, file has 120000"] = (p, ["laspy"])

    good = _write_pcd(tmp / "good.pcd", d, "binary").read_bytes()
    p = tmp / "count.pcd"
    p.write_bytes(
        good.replace(b"WIDTH 2000", b"WIDTH 900000000").replace(b"POINTS 2000", b"POINTS 900000000")
    )
    out["pcd: header says 9e8 points, file has 2000"] = (p, ["pypcd4"])

    if _have("lzf") is not None:
        good = _write_pcd(tmp / "good_lzf.pcd", d, "binary_compressed").read_bytes()
        at = good.index(b"DATA binary_compressed\n") + 23
        bad = bytearray(good)
        bad[at + 4 : at + 8] = struct.pack("<I", 0xFFFFFF00)  # the uncompressed size
        p = tmp / "lzf.pcd"
        p.write_bytes(bytes(bad))
        out["pcd: LZF block claims 4 GB uncompressed"] = (p, ["pypcd4"])

    good = _write_stl(tmp / "good.stl", xyz, faces, binary=True).read_bytes()
    p = tmp / "count.stl"
    p.write_bytes(good[:80] + struct.pack("<I", 10**9) + good[84:])
    out["stl: header says 1e9 triangles, file has 2000"] = (p, ["trimesh", "meshio"])

    p = tmp / "index.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 1000000\n")
    out["obj: face index 1000000 with 3 vertices"] = (p, ["trimesh", "meshio"])
    return out


def _child(lib: str, path: str) -> None:
    """Read ``path`` with ``lib`` under a 1 GiB address-space allowance; print one JSON."""
    importlib.import_module("microtopo.io" if lib == "microtopo" else LIBS[lib][0])
    fn = _microtopo if lib == "microtopo" else LIBS[lib][1]
    with open("/proc/self/status") as f:
        vm = next(int(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmSize:"))
    resource.setrlimit(resource.RLIMIT_AS, (vm + 2**30, resource.RLIM_INFINITY))
    t0 = time.perf_counter()
    try:
        got = fn(Path(path))
        what = f"returned {len(got['xyz'])} points" + (
            f", {len(got['corners'])} faces" if "corners" in got else ""
        )
    except MemoryError:
        what = "MemoryError: tried to allocate more than 1 GiB"
    except Exception as exc:  # what the reader raised is the result
        what = f"refused: {type(exc).__name__}: {' '.join(str(exc).split())[:70]}"
    print(json.dumps({"what": what, "s": time.perf_counter() - t0}))


def run_hostile() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-hostile-") as tmpdir:
        files = _hostile_files(Path(tmpdir))
        print(f"\n{'hostile file / reader':52} {'s':>6}  outcome (address space +1 GiB)")
        for case, (path, libs) in files.items():
            print(case)
            for lib in ["microtopo", *libs]:
                if lib != "microtopo" and _have(LIBS[lib][0]) is None:
                    print(f"    {lib:48} not installed")
                    continue
                cmd = [sys.executable, __file__, "--child", lib, str(path)]
                try:
                    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
                    line = res.stdout.strip().splitlines()[-1] if res.stdout.strip() else ""
                    if res.returncode == 0 and line.startswith("{"):
                        got = json.loads(line)
                        print(f"    {lib:48} {got['s']:6.2f}  {got['what']}")
                    else:
                        tail = (res.stderr.strip().splitlines() or [""])[-1][:70]
                        print(f"    {lib:48} {'':6}  crashed (exit {res.returncode}): {tail}")
                except subprocess.TimeoutExpired:
                    print(f"    {lib:48} {'':6}  still running after 120 s (killed)")
            sys.stdout.flush()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=2_000_000)
    parser.add_argument("--ascii-points", type=int, default=500_000)
    parser.add_argument("--triangles", type=int, default=300_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", default="", help="comma-separated words of case names")
    parser.add_argument("--hostile", action="store_true", help="also the corrupt files")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(*args.child)
        return
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    run_speed(args)
    if args.hostile:
        run_hostile()


if __name__ == "__main__":
    main()
