"""Small labelled data sets for the classification tests (seconds, not minutes)."""

from __future__ import annotations

from pathlib import Path

from microtopo.datasets import write_synthetic_dataset

#: Block and tile sides (mm) small enough for the small surfaces below (about 17 mm).
BLOCK = 1.5
TILE = 4.5


def small_dataset(path: Path, *, surfaces: int = 3, seed: int = 0) -> Path:
    """``surfaces`` synthetic surfaces of 60 000 points (about 17 x 17 mm), easy ones."""
    write_synthetic_dataset(
        path, n_surfaces=surfaces, n_points=60_000 * surfaces, seed=seed, difficulty=0.0
    )
    return path
