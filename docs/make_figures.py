"""Regenerate the pictures in docs/ (run from the repository root).

    python docs/make_figures.py

``docs/synthetic_surface.png``: surface 0 of the default synthetic data set (the one
``microtopo synth`` writes), its appearance, depth, topography and ground-truth labels.
"""

from __future__ import annotations

from pathlib import Path

import microtopo
from microtopo.datasets import synthetic_dataset
from microtopo.viz import overview_figure

HERE = Path(__file__).resolve().parent


def main() -> None:
    spec = synthetic_dataset()[0]
    cloud = spec.generate()
    maps = microtopo.extract(cloud)
    fig = overview_figure(maps, panels=("appearance", "depth", "topography", "labels"), dpi=110)
    fig.suptitle(
        f"synthetic surface 0 of the default data set: {len(cloud):,} points, "
        f"{100 * cloud.meta['label_fraction']:.1f} % engraved; maps at "
        f"{maps.resolution:.3g} mm, sigma {maps.sigma:.3g} mm"
    )
    out = HERE / "synthetic_surface.png"
    fig.savefig(out, metadata={"Software": None})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
