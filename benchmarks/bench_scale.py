"""Benchmark: out-of-core extraction (streaming and Dask) of a large scan on disk.

Generates scan-like point files (a tilted, bent, jittered grid with micro-relief, written in
scan order, coordinates far from the origin, streamed block by block and seeded) as binary
PLY, LAS and LAZ, then extracts them in child processes and prints, per run, the wall time,
points per second (of the whole job, and of the passes over the points alone), the peak
resident memory of the process (and, for Dask, of its largest worker process), and the disk
used (input, scratch, outputs):

- streaming on the large PLY (target: >= 2 M points/s, peak RSS <= 2 GB whatever the number
  of points), on a LAS of the same points and on the LAZ (target >= 1 M points/s);
- in memory and streaming (the same default filter) on the largest size that fits in
  memory, with the max |difference| / range of every map between the two (target <= 1e-6);
- Dask ``LocalCluster`` with 1 and 2 worker processes on the large PLY (target: every
  worker <= 2 GB, 2 workers >= 1.6x faster than 1, the maps equal to streaming's); on a
  shared host the speed-up of one pair moves by +-0.3 within minutes, so ``--dask-rounds
  K`` runs K pairs (every other one in the other order) and prints their median, each
  beside the host's own parallel
  capacity (two CPU loops at once against one, measured before each pair); with
  ``--dask-pair`` each round also runs two 1-worker jobs at once, the host's ceiling for
  the 2-worker speed-up on this very job.

    python benchmarks/bench_scale.py [--points 200000000] [--laz-points 20000000]
        [--las-points 0] [--inmem-points 30000000] [--dask 1 2] [--dask-rounds 1]
        [--dask-pair] [--workdir /tmp/microtopo-bench-scale]

The billion-point demonstration (not run by default; results.md, "Issue 19, session 7":
261 s, peak 1.46 GiB). ``--float32`` writes x y z as floats in the scanner's frame (11.2
GiB instead of 22); at ``--resolution 0.1`` (a quarter of the default's 1.31 G pixels) the
job's scratch and outputs add about 14-21 GiB; each job is stopped, and its files
removed, if the disk's free space falls below ``--min-free-gb`` (12):

    python benchmarks/bench_scale.py --points 1e9 --float32 --resolution 0.1 \
        --skip las laz inmem dask --clean

Files are generated once per size and kept in ``--workdir`` (``--clean`` removes them). Each
measurement runs in a fresh child process, so the peak RSS is that of the extraction alone.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SPACING = 0.05  # mm: a rock panel scanned at 0.05 mm
#: Largest grid whose maps are compared (two float64 maps whole: 16 B per pixel).
COMPARE_MAX_PIXELS = 50_000_000


def surface_rows(n_points: int, rows_per_block: int, seed: int = 0, offset: float = 1.0e5):
    """Blocks of (x, y, z) world points of a scan of ``n_points``, in scan (row) order,
    ``offset * (1, 2, 3)`` from the origin."""
    side = math.isqrt(n_points - 1) + 1
    rng = np.random.default_rng(seed)
    a, b = np.radians(25.0), np.radians(10.0)
    rot = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1.0]]) @ np.array(
        [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    )
    done = 0
    width = side * SPACING
    for j0 in range(0, side, rows_per_block):
        j = np.arange(j0, min(side, j0 + rows_per_block), dtype=np.float64)
        gi, gj = np.meshgrid(np.arange(side, dtype=np.float64), j)
        ii, jj = gi.ravel(), gj.ravel()
        take = min(ii.size, n_points - done)
        if take <= 0:
            return
        ii, jj = ii[:take], jj[:take]
        x = (ii + rng.uniform(-0.3, 0.3, take)) * SPACING
        y = (jj + rng.uniform(-0.3, 0.3, take)) * SPACING
        z = 0.02 * ((x - width / 2) ** 2) / width + 0.3 * np.sin(x / 7.0) * np.cos(y / 9.0)
        z += 0.05 * np.sin(2 * np.pi * x / 1.5) * np.exp(-(((y % 40.0) - 20.0) ** 2) / 8.0)
        z += 0.01 * rng.standard_normal(take)
        xyz: np.ndarray = np.empty((take, 3))
        for k in range(3):
            xyz[:, k] = rot[k, 0] * x + rot[k, 1] * y + rot[k, 2] * z + offset * (k + 1)
        done += take
        yield xyz


def make_ply(path: Path, n_points: int, *, float32: bool = False) -> None:
    """Binary PLY of x y z as doubles far from the origin (24 B a point), or with
    ``float32`` as floats in the scanner's own frame (12 B a point: float32 holds
    1.2e-4 mm at the 1.6 m of a billion-point scan; 0.0078 mm at 1e5 mm, too coarse for
    0.05 mm spacing)."""
    kind, offset, dtype = ("float", 0.0, np.float32) if float32 else ("double", 1.0e5, np.float64)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment units mm\n"
        f"element vertex {n_points}\nproperty {kind} x\nproperty {kind} y\n"
        f"property {kind} z\nend_header\n"
    ).encode()
    tmp = path.with_suffix(".partial")
    with open(tmp, "wb") as f:
        f.write(header)
        rows = max(1, 4_000_000 // (math.isqrt(n_points) + 1))
        for xyz in surface_rows(n_points, rows, offset=offset):
            f.write(np.ascontiguousarray(xyz, dtype=dtype).tobytes())
    os.replace(tmp, path)


def make_las(path: Path, n_points: int) -> None:
    """LAS (``.las``) or LAZ (``.laz``), point format 6, 0.1 um scale."""
    import laspy

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([1e-4, 1e-4, 1e-4])
    header.offsets = np.array([1.0e5, 2.0e5, 3.0e5])
    tmp = path.with_suffix(".partial" + path.suffix)
    compress = path.suffix == ".laz"
    with laspy.open(tmp, mode="w", header=header, do_compress=compress) as writer:
        for xyz in surface_rows(n_points, max(1, 2_000_000 // (math.isqrt(n_points) + 1))):
            rec = laspy.ScaleAwarePointRecord.zeros(len(xyz), header=header)
            rec.x, rec.y, rec.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
            writer.write_points(rec)
    os.replace(tmp, path)


def ensure(path: Path, n_points: int, kind: str, *, float32: bool = False) -> Path:
    if not path.exists():
        t = time.perf_counter()
        if kind == "ply":
            make_ply(path, n_points, float32=float32)
        else:
            make_las(path, n_points)
        print(
            f"generated {path.name}: {n_points / 1e6:.0f} M points, "
            f"{path.stat().st_size / 2**30:.2f} GiB, {time.perf_counter() - t:.0f} s",
            flush=True,
        )
    return path


def free_bytes(path: Path) -> int:
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


# ------------------------------------------------------------------------------ children


def child(args: argparse.Namespace) -> None:
    """Run one extraction in this process and print a JSON line with the measurements."""
    import microtopo
    from microtopo.scale import ScaleOptions, extract_dask, extract_streaming

    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    t = time.perf_counter()
    from microtopo.outputs.maps import OutputOptions

    outputs = (
        OutputOptions(maps=tuple(args.outputs.split(","))) if args.outputs else OutputOptions()
    )
    options = ScaleOptions(
        chunk_size=args.chunk_size,
        tile_size=args.tile_size,
        resolution=args.resolution,
        outputs=outputs,
    )
    if args.child == "stream":
        extract_streaming(args.input, out, options, quiet=True)
    elif args.child == "dask":
        extract_dask(args.input, out, options, workers=args.workers, quiet=True)
    else:
        from microtopo.pipeline import ExtractOptions, extract_to_folder

        extract_to_folder(args.input, out, ExtractOptions(), quiet=True)
    wall = time.perf_counter() - t
    meta = json.loads((out / "metadata.json").read_text())
    out_bytes = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    self_rss, kids_rss = own_peak_rss(me.ru_maxrss * 1024), kids.ru_maxrss * 1024
    print(
        json.dumps(
            {
                "wall_s": wall,
                "n_points": meta["n_points"],
                "grid": [meta["grid"]["rows"], meta["grid"]["cols"]],
                "peak_rss": self_rss,
                "peak_rss_workers": kids_rss,
                # CPU seconds of this process (the client) and of its ended children (the
                # LocalCluster's workers): wall time on a loaded machine says little
                "cpu_s": me.ru_utime + me.ru_stime,
                "cpu_workers_s": kids.ru_utime + kids.ru_stime,
                "timings": meta.get("timings", {}),
                "input_bytes": Path(args.input).stat().st_size,
                "scratch_bytes": scratch_bytes(meta),
                "output_bytes": out_bytes,
                "version": microtopo.__version__,
            }
        )
    )


def own_peak_rss(fallback: int) -> int:
    """This process's peak resident memory since it was started (``VmHWM``): Linux's
    ``ru_maxrss`` also holds the parent's peak at the fork, so a child started by a
    parent that had read the in-memory job's maps reported 1.36 GiB for a 0.5 GiB client
    (session 13); ``fallback`` where ``/proc`` is missing."""
    try:
        status = Path("/proc/self/status").read_text()
    except OSError:
        return fallback
    for line in status.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return fallback


def scratch_bytes(meta: dict) -> int:
    """The most scratch the job held at a time: the buckets (with the spill, until pass 3
    ends) plus the raw grids (depth, count, and the seven float32 maps of the chain where
    they went to scratch grids rather than being encoded as they were made)."""
    scale = meta.get("scale", {})
    pixels = meta["grid"]["rows"] * meta["grid"]["cols"] if "rows" in meta["grid"] else 0
    grids = pixels * (8 + 4 + (4 * 7 if scale.get("chain_maps") == "scratch grids" else 0))
    return int(scale.get("bucket_bytes", 0) + scale.get("spill_bytes", 0) + grids)


def run_child(mode: str, src: Path, out: Path, args: argparse.Namespace, **extra: object) -> dict:
    cmd = [
        sys.executable,
        __file__,
        "--child",
        mode,
        "--input",
        str(src),
        "--out",
        str(out),
        "--chunk-size",
        str(args.chunk_size),
        "--tile-size",
        str(args.tile_size),
    ]
    if args.resolution is not None:
        cmd += ["--resolution", str(args.resolution)]
    if args.outputs:
        cmd += ["--outputs", args.outputs]
    for k, v in extra.items():
        cmd += [f"--{k.replace('_', '-')}", str(v)]
    # the disk is watched while the child runs: it is stopped (and its files removed)
    # before the free space drops below --min-free-gb; the lowest free space gives the
    # disk the job used at its peak
    floor = args.min_free_gb * 2**30
    before = lowest = free_bytes(out.parent)
    with (
        open(out.parent / f".{out.name}.stdout", "w+") as stdout,
        open(out.parent / f".{out.name}.stderr", "w+") as stderr,
    ):
        proc = subprocess.Popen(cmd, stdout=stdout, stderr=stderr, text=True)
        while proc.poll() is None:
            lowest = min(lowest, free_bytes(out.parent))
            if lowest < floor:
                proc.kill()
                proc.wait()
                remove_job_files(out)
                raise SystemExit(
                    f"{mode} on {src.name} stopped: the disk's free space fell to "
                    f"{lowest / 2**30:.1f} GiB (--min-free-gb {args.min_free_gb:g}); its "
                    "outputs and scratch were removed"
                )
            time.sleep(0.5)
        stdout.seek(0), stderr.seek(0)
        out_text, err_text = stdout.read(), stderr.read()
    for f in (f".{out.name}.stdout", f".{out.name}.stderr"):
        (out.parent / f).unlink(missing_ok=True)
    if proc.returncode != 0:
        raise SystemExit(f"{mode} on {src.name} failed:\n{err_text[-3000:]}")
    result = json.loads(out_text.strip().splitlines()[-1])
    result["disk_peak_bytes"] = before - lowest
    return result


def remove_job_files(out: Path) -> None:
    """A stopped job's output folder and the scratch and temporary folders it left."""
    shutil.rmtree(out, ignore_errors=True)
    for left in out.parent.glob(".microtopo-*"):
        shutil.rmtree(left, ignore_errors=True)


def report(label: str, r: dict) -> None:
    rate = r["n_points"] / r["wall_s"]
    passes = sum(
        r["timings"].get(k, 0.0) for k in ("pass1_survey", "pass2_bounds", "pass3_rasterize")
    )
    extra = f", CPU {r['cpu_s']:.1f} s"
    if r.get("peak_rss_workers"):
        extra += (
            f" + workers' {r['cpu_workers_s']:.1f} s, largest worker peak RSS "
            f"{r['peak_rss_workers'] / 2**30:.2f} GiB"
        )
    print(
        f"{label:<34} {r['n_points'] / 1e6:7.1f} M pts  grid {r['grid'][0]} x {r['grid'][1]}  "
        f"{r['wall_s']:7.1f} s  {rate / 1e6:6.2f} M pts/s (passes over the points: "
        f"{passes:.1f} s, {r['n_points'] / max(passes, 1e-9) / 1e6:.2f} M pts/s)  peak RSS "
        f"{r['peak_rss'] / 2**30:.2f} GiB{extra}",
        flush=True,
    )
    print(
        f"  disk: input {r['input_bytes'] / 2**30:.2f} GiB, scratch at most "
        f"{r['scratch_bytes'] / 2**30:.2f} GiB, outputs {r['output_bytes'] / 2**30:.2f} GiB; "
        f"the job's peak use of the disk (free space watched) "
        f"{r['disk_peak_bytes'] / 2**30:.2f} GiB",
        flush=True,
    )
    stages = {k: round(v, 1) for k, v in r.get("timings", {}).items() if isinstance(v, float)}
    if stages:
        print(f"  stages (s): {stages}", flush=True)


#: Loops of fixed work, each timed inside its own process (no import counted): pure
#: Python (the cores), and copies of a 256 MB array (the memory's bandwidth: the passes
#: over the points and the grids move hundreds of MB per second of work).
SPIN = {
    "CPU": (
        "import time; t = time.perf_counter(); x = sum(range(30_000_000)); "
        "print(time.perf_counter() - t)"
    ),
    "memory": (
        "import time, numpy as np; a = np.ones(2**25); b = a.copy(); "
        "t = time.perf_counter()\nfor _ in range(40): np.copyto(b, a)\n"
        "print(time.perf_counter() - t)"
    ),
}


def parallel_capacity(n: int, kind: str = "CPU") -> float:
    """How many cores' worth of work ``n`` processes get done at once on this machine:
    ``n`` x (one loop's time alone) / (the mean time of ``n`` loops run together), for the
    loop of :data:`SPIN` ``kind``. 2.0 on two free cores; less where the host's cores are
    shared (a VM whose virtual cores are one physical core's two threads, or busy
    neighbours) or, for ``memory``, where one core's copies already take most of the
    memory's bandwidth: the ceiling of any speed-up of ``n`` workers over one on work of
    that kind, measured in the same minutes."""

    def run(k: int) -> list[float]:
        procs = [
            subprocess.Popen([sys.executable, "-c", SPIN[kind]], stdout=subprocess.PIPE, text=True)
            for _ in range(k)
        ]
        return [float(p.communicate()[0]) for p in procs]

    ratios = []
    for _ in range(3):  # alternating, the median: the host's load moves within seconds
        alone = run(1)[0]
        ratios.append(n * alone / (sum(run(n)) / n))
    return sorted(ratios)[1]


def pair_capacity(src: Path, work: Path, args: argparse.Namespace, n: int, alone: float) -> None:
    """Run ``n`` 1-worker Dask jobs on ``src`` at once and print how much of the work of
    one job alone (``alone`` s, the same round) the host gets done: no way of sharing one
    job among ``n`` workers gains more than that, since each of these jobs has its own
    workers, client and files (session 13: the ceiling is the host's, not Dask's)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(n) as pool:
        runs = [
            pool.submit(run_child, "dask", src, work / f"out_pair{k}", args, workers=1)
            for k in range(n)
        ]
        walls = [r.result()["wall_s"] for r in runs]
    for k in range(n):
        shutil.rmtree(work / f"out_pair{k}", ignore_errors=True)
    capacity = n * alone / (sum(walls) / n)
    print(
        f"  {n} 1-worker jobs at once: {', '.join(f'{w:.1f}' for w in walls)} s, "
        f"{capacity:.2f}x the work of one alone ({alone:.1f} s): the ceiling of the speed-up "
        f"of {n} workers on this job, this round",
        flush=True,
    )


def compare(a: Path, b: Path) -> dict[str, float]:
    from microtopo.io.tiff import read_tiff

    out = {}
    for name in ("depth", "smoothed", "topography", "valleys", "peaks", "coverage", "count"):
        x, _ = read_tiff(a / f"{name}.tif")
        y, _ = read_tiff(b / f"{name}.tif")
        x, y = x.astype(np.float64), y.astype(np.float64)
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            out[name] = math.inf
            continue
        rng = float(np.nanmax(y) - np.nanmin(y)) or 1.0
        out[name] = float(np.nanmax(np.abs(x - y))) / rng
        del x, y
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--points", type=float, default=200e6)
    ap.add_argument("--laz-points", type=float, default=20e6)
    ap.add_argument("--las-points", type=float, default=0, help="default: --points")
    ap.add_argument("--inmem-points", type=float, default=30e6)
    ap.add_argument("--dask", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--dask-points", type=float, default=None, help="default: --points")
    ap.add_argument(
        "--dask-rounds",
        type=int,
        default=1,
        help="run the Dask sizes this many times, alternating (the median speed-up)",
    )
    ap.add_argument(
        "--dask-pair",
        action="store_true",
        help="each round also runs as many 1-worker jobs at once as the most workers: the "
        "host's ceiling for their speed-up on this very job",
    )
    ap.add_argument("--chunk-size", type=int, default=2_000_000)
    ap.add_argument("--tile-size", type=int, default=1024)
    ap.add_argument("--resolution", type=float, default=None, help="default: the mean spacing")
    ap.add_argument("--outputs", default=None, help="maps to write, e.g. topography,valleys")
    ap.add_argument("--workdir", default="/tmp/microtopo-bench-scale")
    ap.add_argument("--clean", action="store_true", help="remove the generated files at the end")
    ap.add_argument(
        "--float32", action="store_true", help="the large PLY as float x y z (12 B a point)"
    )
    ap.add_argument(
        "--min-free-gb",
        type=float,
        default=12.0,
        help="stop a job (and remove its files) before the disk's free space drops below this",
    )
    ap.add_argument("--skip", nargs="*", default=[], help="stream las laz inmem dask")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--input", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args)
        return
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    n = int(args.points)
    print(f"microtopo out-of-core benchmark, {os.cpu_count()} cores, workdir {work}", flush=True)
    name = f"scan_{n // 10**6}M{'_f32' if args.float32 else ''}.ply"
    need = n * (12 if args.float32 else 24)
    if not (work / name).exists() and free_bytes(work) - need < args.min_free_gb * 2**30:
        raise SystemExit(
            f"{name} needs {need / 2**30:.1f} GiB and would leave less than "
            f"{args.min_free_gb:g} GiB free on {work}'s disk"
        )
    big = ensure(work / name, n, "ply", float32=args.float32)
    if "stream" not in args.skip:
        report("streaming, binary PLY", run_child("stream", big, work / "out_stream", args))
    if "las" not in args.skip:
        m = int(args.las_points or args.points)
        las = ensure(work / f"scan_{m // 10**6}M.las", m, "las")
        report("streaming, LAS", run_child("stream", las, work / "out_las", args))
    if "laz" not in args.skip:
        m = int(args.laz_points)
        laz = ensure(work / f"scan_{m // 10**6}M.laz", m, "laz")
        report("streaming, LAZ", run_child("stream", laz, work / "out_laz", args))
    if "inmem" not in args.skip:
        m = int(args.inmem_points)
        mid = ensure(work / f"scan_{m // 10**6}M.ply", m, "ply")
        mem = run_child("inmem", mid, work / "out_inmem", args)
        report("in memory, PLY", mem)
        st = run_child("stream", mid, work / "out_stream_mid", args)
        report("streaming, same PLY", st)
        print(f"  streaming / in-memory time: {st['wall_s'] / mem['wall_s']:.2f}x", flush=True)
        diffs = compare(work / "out_stream_mid", work / "out_inmem")
        print(
            "  max |streaming - in memory| / range: "
            + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()),
            flush=True,
        )
    if "dask" not in args.skip:
        dn = int(args.dask_points or args.points)
        src = big if dn == n else ensure(work / f"scan_{dn // 10**6}M.ply", dn, "ply")
        top = max(args.dask)
        speedups: dict[int, list[float]] = {w: [] for w in args.dask if w != 1}
        for k in range(args.dask_rounds):
            if k:
                print(f"  round {k + 1} of {args.dask_rounds}", flush=True)
            if top > 1:
                for kind in SPIN:
                    print(
                        f"  host: {top} {kind} loops at once do "
                        f"{parallel_capacity(top, kind):.2f}x the work of one (the ceiling "
                        f"of the speed-up of {top} workers on such work; {top:.2f} on {top} "
                        "free cores)",
                        flush=True,
                    )
            walls = {}
            # every other round in the other order, so that the order does not decide
            # the figure (session 12: 1.46-1.65x in rounds with 1 worker first,
            # 1.50-1.78x in three pairs with 2 workers first)
            for w in args.dask if k % 2 == 0 else args.dask[::-1]:
                r = run_child("dask", src, work / f"out_dask{w}", args, workers=w)
                report(f"dask LocalCluster, {w} worker(s)", r)
                walls[w] = r["wall_s"]
            if args.dask_pair and 1 in walls and top > 1:
                pair_capacity(src, work, args, top, walls[1])
            if 1 in walls and speedups:
                for w in speedups:
                    speedups[w].append(walls[1] / walls[w])
                print(
                    "  speed-up over 1 worker: "
                    + ", ".join(f"{w}: {v[-1]:.2f}x" for w, v in speedups.items()),
                    flush=True,
                )
        if args.dask_rounds > 1 and 1 in args.dask and speedups:
            print(
                f"  speed-up over 1 worker, median of {args.dask_rounds} rounds: "
                + ", ".join(
                    f"{w}: {float(np.median(v)):.2f}x (range {min(v):.2f}-{max(v):.2f})"
                    for w, v in speedups.items()
                ),
                flush=True,
            )
        stream_out = work / "out_stream"
        grid = (
            json.loads((stream_out / "metadata.json").read_text())["grid"]
            if stream_out.exists()
            else {}
        )
        if grid and dn == n and grid["rows"] * grid["cols"] > COMPARE_MAX_PIXELS:
            print("  dask = streaming: not compared here (the maps are read whole; see the tests)")
        elif stream_out.exists() and dn == n:
            for w in args.dask:
                diffs = compare(work / f"out_dask{w}", stream_out)
                print(
                    f"  max |dask {w} - streaming| / range: "
                    + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()),
                    flush=True,
                )
    for out in work.glob("out_*"):
        shutil.rmtree(out, ignore_errors=True)
    if args.clean:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
