"""Shared fixtures: analytic point clouds with known answers."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

#: Hypothesis profiles: ``ci`` (the default) is derandomized with no example database, so a
#: run is reproducible and leaves nothing behind; ``dev`` searches more widely, at random,
#: and remembers failing examples (``HYPOTHESIS_PROFILE=dev pytest``).
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("dev", max_examples=500, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

#: The real scans: ``$MICROTOPO_REAL_DATA``, else ``../shared/data/real`` beside the checkout.
REAL_DATA = Path(
    os.environ.get(
        "MICROTOPO_REAL_DATA",
        Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real",
    )
)


def grid_cloud(
    side: int,
    spacing: float,
    height: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    *,
    jitter: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """A (side*side, 3) cloud on a (jittered) square grid with z = height(x, y)."""
    rng = np.random.default_rng(seed)
    ij = np.mgrid[0:side, 0:side].reshape(2, -1).T.astype(float)
    xy = ij * spacing + rng.uniform(-jitter, jitter, ij.shape) * spacing
    z = np.zeros(len(xy)) if height is None else height(xy[:, 0], xy[:, 1])
    return np.c_[xy, z]


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about ``axis`` by ``angle`` radians (Rodrigues)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def kernels_in_a_fresh_process(code: str) -> str:
    """What ``code`` prints, run in a fresh interpreter (where no kernel is loaded yet):
    for the warm-ups, which drop their errors, so that a test checks what they loaded.
    Skips without the JIT (no kernels to load)."""
    import subprocess
    import sys

    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        pytest.skip("no kernels without the JIT")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return run.stdout


@pytest.fixture
def real_data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real data folder {REAL_DATA} is not present")
    return REAL_DATA
