"""A 4000 x 4000 height map -> maps + ISO 25178-2 parameters, against surfalize's ISO
Gaussian high-pass of the same map (the reference library's filter alone), same process.

    python benchmarks/bench_heightmap.py [--size 4000] [--repeat 3]

Prints the best of ``--repeat`` runs of each and the ratio. Needs surfalize for the
baseline (``pip install surfalize``).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def surface(n: int) -> np.ndarray:
    """Rough surface (filtered noise) on a tilt and a bow, in um."""
    from scipy import ndimage

    rng = np.random.default_rng(0)
    rough = ndimage.gaussian_filter(rng.standard_normal((n, n)), 3.0) * 2.0
    y, x = np.mgrid[0:n, 0:n] / n
    return rough + 5.0 * x + 3.0 * (y - 0.5) ** 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--size", type=int, default=4000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    import microtopo

    hm = microtopo.HeightMap(surface(args.size), pixel_size=0.5, units="um")
    cutoff = args.size * hm.pixel_size / 5
    microtopo.extract(microtopo.HeightMap(hm.heights[:64, :64], 0.5), sigma=2.0).parameters()
    ours, params = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        maps = microtopo.extract(hm, cutoff=cutoff)
        t1 = time.perf_counter()
        p = maps.parameters()
        t2 = time.perf_counter()
        ours.append(t2 - t)
        params.append(t2 - t1)
    print(
        f"microtopo maps + parameters, {args.size}^2, cutoff {cutoff:g} um: best "
        f"{min(ours):.3f} s (parameters {min(params):.3f} s); Sa {p['Sa']:.4f} Sq {p['Sq']:.4f}"
    )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import surfalize
    except ImportError:
        print("surfalize not installed: no baseline")
        return
    ref = []
    for _ in range(args.repeat):
        s = surfalize.Surface(hm.heights, hm.pixel_size, hm.pixel_size)
        t = time.perf_counter()
        s.level().filter("highpass", cutoff)
        ref.append(time.perf_counter() - t)
    print(f"surfalize level + ISO Gaussian high-pass alone: best {min(ref):.3f} s")
    print(f"ratio surfalize filter / microtopo maps + parameters: {min(ref) / min(ours):.2f}x")


if __name__ == "__main__":
    main()
