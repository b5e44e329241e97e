"""Benchmark: the user's job, end to end, as a user runs it (issue 14).

Times, each as a subprocess (a fresh interpreter, as from a shell):

- ``microtopo extract SCAN.ply -o OUT`` with the default outputs, on the paper-sized scan (one
  12.3 M-point binary PLY from ``microtopo synth``), warm (numba cache filled), next to the
  in-process ``read_points`` + ``extract`` of the same file in a child of its own: the ratio
  of the two is the price of the command over its kernel;
- ``microtopo demo``, warm and with an empty ``NUMBA_CACHE_DIR`` (the first run after an
  install, when every kernel the job uses is compiled);
- ``microtopo --help`` and ``microtopo --version``.

The package is byte-compiled first (``compileall``), as ``pip install`` leaves it: where
``PYTHONDONTWRITEBYTECODE`` is set (as on the project's machines) a source checkout is
otherwise compiled again by every run (~0.1-0.3 s of each start, measured). Each is run
``--repeat`` times (best reported, all listed); peak RSS and CPU time (user +
system, all threads) are the child's own (``wait4``): on a shared machine the CPU time of
a job is a steadier figure than its wall time. The stage times come from the run's
``metadata.json``.

    python benchmarks/bench_cli.py [--points 12300000] [--repeat 3] [--scan PATH] [--skip-cold]
                                   [--before TREE]

``--before TREE`` (a source tree: ``git worktree add TREE REV``) then times ``extract`` and
``demo`` of that tree and of this one, alternating ``--repeat`` times, and prints the ratio
of their best wall times: the price or the gain of a change, measured in the same minutes.

Targets on a 2-core machine: extract <= 5 s and <= 3x read + extract, peak RSS <= 2.5 GB;
demo <= 5 s warm, <= 30 s cold; --help <= 0.3 s.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MICROTOPO = [sys.executable, "-m", "microtopo"]

IN_PROCESS = """
import sys, time, json
t0 = time.perf_counter()
import microtopo
t1 = time.perf_counter()
cloud = microtopo.read_points(sys.argv[1])
t2 = time.perf_counter()
maps = microtopo.extract(cloud)
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "read": t2 - t1, "extract": t3 - t2,
                  "grid": list(maps.depth.shape)}))
"""


def run(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, str, float]:
    """(wall seconds, peak RSS in GB, stdout, CPU seconds) of one child process."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=env, text=True)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err.read()[-2000:]}")
        cpu = usage.ru_utime + usage.ru_stime
        return wall, usage.ru_maxrss / 2**20, out.read(), cpu


def timed(
    label: str, cmd: list[str], repeat: int, env: dict[str, str] | None = None, before=None
) -> tuple[float, float, str]:
    walls, cpus, rss, out = [], [], 0.0, ""
    for _ in range(repeat):
        if before is not None:
            before()
        wall, rss, out, cpu = run(cmd, env)
        walls.append(wall)
        cpus.append(cpu)
    runs = ", ".join(f"{w:.2f}" for w in walls)
    print(
        f"{label:<44} best {min(walls):7.2f} s   (runs {runs}; CPU best {min(cpus):.2f} s; "
        f"load {os.getloadavg()[0]:.1f})"
    )
    return min(walls), rss, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=12_300_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scan", type=Path, help="an existing PLY to use instead")
    parser.add_argument("--skip-cold", action="store_true", help="no empty-cache demo run")
    parser.add_argument("--before", type=Path, metavar="TREE", help="also compare with TREE")
    args = parser.parse_args()

    spec = importlib.util.find_spec("microtopo")
    assert spec is not None and spec.submodule_search_locations
    package = spec.submodule_search_locations[0]
    subprocess.run([sys.executable, "-m", "compileall", "-q", package], check=True)
    work = Path(tempfile.mkdtemp(prefix="microtopo-bench-cli-"))
    cache = work / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    try:
        scan = args.scan
        if scan is None:
            print(f"generating a {args.points:,}-point scan (microtopo synth) ...", flush=True)
            subprocess.run(
                [
                    *MICROTOPO,
                    "synth",
                    str(work / "s"),
                    "--surfaces",
                    "1",
                    "--points",
                    str(args.points),
                    "--seed",
                    "0",
                    "--quiet",
                ],
                check=True,
                env=env,
            )
            scan = work / "s" / "surface_00.ply"
        print(f"scan: {scan} ({scan.stat().st_size / 2**20:.0f} MiB)")

        # --help / --version: no kernel, no numpy-heavy import
        timed("microtopo --help", [*MICROTOPO, "--help"], max(args.repeat, 5), env)
        timed("microtopo --version", [*MICROTOPO, "--version"], max(args.repeat, 5), env)

        # the in-process kernel of the same file (warm cache), in a child of its own
        subprocess.run(
            [*MICROTOPO, "demo", "-o", str(work / "warmup"), "--quiet", "--n-points", "20000"],
            check=True,
            env=env,
        )
        _, base_rss, base_out = timed(
            "in-process read_points + extract (child)",
            [sys.executable, "-c", IN_PROCESS, str(scan)],
            args.repeat,
            env,
        )
        base = json.loads(base_out.strip().splitlines()[-1])
        kernel = base["read"] + base["extract"]
        print(
            f"    import {base['import']:.2f} s, read {base['read']:.2f} s, extract "
            f"{base['extract']:.2f} s (grid {base['grid'][0]} x {base['grid'][1]}), "
            f"peak RSS {base_rss:.2f} GB"
        )

        out = work / "out"
        wall, rss, _ = timed(
            "microtopo extract SCAN -o OUT (warm)",
            [*MICROTOPO, "extract", str(scan), "-o", str(out), "--overwrite", "--quiet"],
            args.repeat,
            env,
        )
        meta = json.loads((out / "metadata.json").read_text())
        t = meta.get("timings", {})
        stages = ", ".join(f"{k} {v:.2f}" for k, v in t.items() if isinstance(v, float))
        size = sum(p.stat().st_size for p in out.iterdir() if p.is_file()) / 2**20
        print(f"    stages (s): {stages}")
        print(f"    {len(meta.get('files', []))} files, {size:.0f} MiB, peak RSS {rss:.2f} GB")
        print(
            f"    ratio extract command / in-process read + extract: {wall / kernel:.2f}x "
            f"(target <= 3x; command {wall:.2f} s, kernel {kernel:.2f} s)"
        )

        demo = work / "demo"
        timed(
            "microtopo demo (warm)",
            [*MICROTOPO, "demo", "-o", str(demo), "--quiet"],
            args.repeat,
            env,
        )
        if not args.skip_cold:
            cold = work / "cold-cache"

            def empty_cache() -> None:
                shutil.rmtree(cold, ignore_errors=True)

            timed(
                "microtopo demo (empty NUMBA_CACHE_DIR)",
                [*MICROTOPO, "demo", "-o", str(demo), "--quiet"],
                1,
                {**os.environ, "NUMBA_CACHE_DIR": str(cold)},
                before=empty_cache,
            )
        if args.before is not None:
            compare(args.before, Path(package).parent, scan, work, env, args.repeat)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def compare(
    before: Path, after: Path, scan: Path, work: Path, env: dict[str, str], repeat: int
) -> None:
    """``extract`` and ``demo`` of the tree ``before`` and of the source folder ``after``
    (each warm), alternating, ``repeat`` times: best wall and CPU of each, and the ratio."""
    trees = {
        "before": {**env, "PYTHONPATH": str(before.resolve() / "src")},
        "after": {**env, "PYTHONPATH": str(after)},
    }
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(before / "src")], check=True)
    for name, tree_env in trees.items():  # fill each tree's numba cache
        warm = [*MICROTOPO, "demo", "-o", str(work / f"warm-{name}"), "--quiet", "--n-points"]
        subprocess.run([*warm, "20000"], check=True, env=tree_env)
    jobs = {
        "extract": [*MICROTOPO, "extract", str(scan), "-o", str(work / "ab"), "--overwrite"],
        "demo": [*MICROTOPO, "demo", "-o", str(work / "ab-demo")],
    }
    for job, cmd in jobs.items():
        walls: dict[str, list[float]] = {name: [] for name in trees}
        cpus: dict[str, list[float]] = {name: [] for name in trees}
        for _ in range(repeat):
            for name, tree_env in trees.items():
                wall, _, _, cpu = run([*cmd, "--quiet"], tree_env)
                walls[name].append(wall)
                cpus[name].append(cpu)
        for name in trees:
            runs = ", ".join(f"{w:.2f}" for w in walls[name])
            print(
                f"{job} ({name}){'':<{34 - len(job) - len(name)}} best {min(walls[name]):7.2f} s"
                f"   (runs {runs}; CPU best {min(cpus[name]):.2f} s)"
            )
        ratio = min(walls["after"]) / min(walls["before"])
        print(f"    {job}: after / before = {ratio:.3f} (load {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
