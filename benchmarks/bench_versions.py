"""Benchmark: the in-memory extraction of two source trees, same cloud, same run.

A change that should not cost speed (a refactoring) is measured against the tree before
it: each tree's ``extract`` runs in its own child process (``PYTHONPATH=TREE/src``, warm
numba cache of that tree), the two alternating ``--rounds`` times, each child the best of
``--repeat`` runs; the ratio of the best times is printed (> 1: the new tree is slower).

    git worktree add /tmp/before <rev>
    python benchmarks/bench_versions.py --before /tmp/before [--after .] [--points 12300000]

The cloud is that of ``bench_extract.py --data synthetic`` (one synthetic rock-art surface
at 0.07 mm spacing), generated once and saved.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = """
import sys, time
import numpy as np
import microtopo
cloud = microtopo.PointCloud(np.load(sys.argv[1]))
microtopo.extract(cloud)  # compile or load the kernels, touch the pages once
best = min(
    (lambda t: (microtopo.extract(cloud), time.perf_counter() - t)[1])(time.perf_counter())
    for _ in range(int(sys.argv[2]))
)
print(best)
"""


def run(tree: Path, cloud: str, repeat: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, cloud, str(repeat)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return float(done.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--before", type=Path, required=True, help="the tree before the change")
    parser.add_argument("--after", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--points", type=int, default=12_300_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    import numpy as np

    from microtopo.datasets import synthetic_scan

    with tempfile.TemporaryDirectory(prefix="microtopo-versions-") as tmp:
        path = os.path.join(tmp, "cloud.npy")
        side = float(np.sqrt(args.points) * 0.07)
        np.save(path, synthetic_scan(seed=0, size=(side, side), spacing=0.07).xyz)
        times: dict[str, list[float]] = {"before": [], "after": []}
        for r in range(args.rounds):
            for name in ("before", "after") if r % 2 == 0 else ("after", "before"):
                t = run(getattr(args, name).resolve(), path, args.repeat)
                times[name].append(t)
                print(f"round {r + 1} {name:6s} {t:.3f} s", flush=True)
    before, after = min(times["before"]), min(times["after"])
    print(f"best before {before:.3f} s, after {after:.3f} s: after / before = {after / before:.3f}")
    print(f"(load while measuring: {os.getloadavg()[0]:.1f}; {time.strftime('%H:%M')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
